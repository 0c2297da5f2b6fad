"""UR3 kinematics for the controller: the flange pose from UR's DH table,
the TCP pose and its geometric Jacobian, and the control points of the
paper's Figure 6 with their partial Jacobians."""

import dataclasses
import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

# (a [m], d [m], alpha [rad]) of the CB3 UR3, standard DH, theta_i = q_i.
# Universal Robots, "DH parameters for calculations of kinematics and
# dynamics". models/ur3.urdf is generated from this table.
UR3_DH = (
    (0.0, 0.1519, math.pi / 2),
    (-0.24365, 0.0, 0.0),
    (-0.21325, 0.0, 0.0),
    (0.0, 0.11235, math.pi / 2),
    (0.0, 0.08535, -math.pi / 2),
    (0.0, 0.0819, 0.0),
)
JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")
NUM_JOINTS = 6
# 180 deg/s for joints 1-3, 360 deg/s for joints 4-6 (UR3 CB3 manual).
VELOCITY_LIMITS = np.array([math.pi] * 3 + [2 * math.pi] * 3)
TCP_FRAME = "tcp"


def flange_pose_dh(q):
    """The pose (4x4 homogeneous matrix) of UR's tool flange (`tool0`) in
    the UR base frame, as the product of the official DH transforms
    Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i).

    This is independent of Drake so that anyone can check the plant's
    kinematics against UR's table.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (NUM_JOINTS,):
        raise ValueError(f"q must have shape (6,), not {q.shape}")
    pose = np.eye(4)
    for theta, (a, d, alpha) in zip(q, UR3_DH):
        ct, st = math.cos(theta), math.sin(theta)
        ca, sa = math.cos(alpha), math.sin(alpha)
        pose = pose @ np.array([
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ])
    return pose


@dataclasses.dataclass
class ControlPoint:
    """A point on the robot whose distance to the human is watched.

    cluster: 1-5 as in the paper's Figure 6 (5 = the TCP).
    body: the link (body name in the plant) it is fixed to.
    offset: its position in that body's frame [m].
    """

    cluster: int = 5
    body: str = TCP_FRAME
    offset: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 0.0])


# The paper's Figure 6 places nine points in five clusters but gives no
# coordinates. Ours: cluster 1 = three points along the upper-arm tube
# (from a third of the way out to the elbow: a point at the shoulder
# housing could not be moved away by joints 1-2), cluster 2 = three along
# the forearm,
# cluster 3 = the wrist-1 housing, cluster 4 = the wrist-3 housing (where
# the gripper is mounted), cluster 5 = the TCP. Clusters 1 and 2 use the
# nearest of their points, as in the paper. The tube offsets along the
# joint axes (0.1198 m, 0.0273 m) put the points on the links' axes.
DEFAULT_CONTROL_POINTS = (
    ControlPoint(1, "upper_arm_link", [-0.07, 0.0, 0.1198]),
    ControlPoint(1, "upper_arm_link", [-0.155, 0.0, 0.1198]),
    ControlPoint(1, "upper_arm_link", [-0.24, 0.0, 0.1198]),
    ControlPoint(2, "forearm_link", [-0.03, 0.0, 0.0273]),
    ControlPoint(2, "forearm_link", [-0.107, 0.0, 0.0273]),
    ControlPoint(2, "forearm_link", [-0.184, 0.0, 0.0273]),
    ControlPoint(3, "wrist_1_link", [0.0, 0.0, 0.11235]),
    ControlPoint(4, "wrist_3_link", [0.0, 0.0, 0.0]),
    ControlPoint(5, TCP_FRAME, [0.0, 0.0, 0.0]),
)


@dataclasses.dataclass(frozen=True)
class RobotCapsule:
    """One capsule of the robot's collision geometry, fixed to a body:
    its segment's end points in the body frame [m] and its radius."""

    model: str
    body: str
    start: tuple
    end: tuple
    radius: float
    name: str = ""


@dataclasses.dataclass(frozen=True)
class ArmKinematicsResult:
    """Kinematics of one configuration, all in the world frame W.

    X_WT: TCP pose (RigidTransform).
    tcp_jacobian: (6, 6) geometric Jacobian of the TCP, rows [v; omega].
    points: (n, 3) control-point positions.
    point_jacobians: (n, 3, 6) translational Jacobians; the columns of the
        joints that do not move a point's link are zero, so the partial
        Jacobian of the paper is point_jacobians[i][:, :joint_counts[i]].
    capsule_ends: (m, 2, 3) start and end of each robot capsule (when the
        kinematics were given capsules), capsule_jacobians (m, 2, 3, 6)
        their translational Jacobians: the velocity of any point on a
        capsule's segment is the same blend of its ends' velocities.
    """

    X_WT: object
    tcp_jacobian: np.ndarray
    points: np.ndarray
    point_jacobians: np.ndarray
    capsule_ends: np.ndarray = None
    capsule_jacobians: np.ndarray = None


class ArmKinematics:
    """Evaluates the TCP and the control points of the UR3 in a plant, and
    the end points of the robot's capsules when given them.

    It keeps a private plant context (scratch, as in Drake's and
    manipulation's controllers), so it must not be shared between threads.
    """

    def __init__(self, plant, control_points=DEFAULT_CONTROL_POINTS,
                 robot_instance=None, capsules=()):
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._world = plant.world_frame()
        if robot_instance is None:
            robot_instance = plant.GetModelInstanceByName("ur3")
        self._positions = plant.num_positions()
        if self._positions != NUM_JOINTS:
            raise ValueError(
                f"the plant has {self._positions} positions; the arm "
                "kinematics expect a plant whose only joints are the UR3's")
        self._tcp = plant.GetFrameByName(TCP_FRAME)
        self._flange = plant.GetFrameByName("tool0", robot_instance)
        self.control_points = tuple(control_points)
        self.capsules = tuple(capsules)
        self.capsule_radii = np.array([c.radius for c in self.capsules])
        self.clusters = np.array([p.cluster for p in self.control_points])
        if set(self.clusters) != {1, 2, 3, 4, 5} or \
                np.count_nonzero(self.clusters == 5) != 1:
            raise ValueError("control points must cover clusters 1-5 with "
                             "exactly one TCP point (cluster 5)")
        # Every point (control points, then each capsule's two ends),
        # grouped by frame so that each frame costs one Drake call.
        located = [(plant.GetFrameByName(p.body), p.offset)
                   for p in self.control_points]
        for capsule in self.capsules:
            frame = plant.GetBodyByName(
                capsule.body, plant.GetModelInstanceByName(capsule.model)
            ).body_frame()
            located += [(frame, capsule.start), (frame, capsule.end)]
        self._num_points = len(located)
        self._groups = []
        frames = {}
        for i, (frame, _) in enumerate(located):
            frames.setdefault(int(frame.index()), (frame, []))[1].append(i)
        for frame, indices in frames.values():
            offsets = np.array([located[i][1] for i in indices],
                               dtype=float).T
            self._groups.append((frame, np.array(indices), offsets))
        # The same groups restricted to the capsule ends (for locate()).
        first_end = len(self.control_points)
        self._capsule_groups = [
            (frame, indices[indices >= first_end],
             offsets[:, indices >= first_end])
            for frame, indices, offsets in self._groups
            if np.any(indices >= first_end)]
        self.joint_counts = np.array([
            self._joints_moving(plant, robot_instance,
                                plant.GetFrameByName(p.body).body())
            for p in self.control_points])

    @staticmethod
    def _joints_moving(plant, robot_instance, body):
        """How many of the arm's joints (from the base) move `body`."""
        count = 0
        for j, name in enumerate(JOINT_NAMES):
            joint = plant.GetJointByName(name, robot_instance)
            if body.index() in plant.GetBodiesKinematicallyAffectedBy(
                    [joint.index()]):
                count = j + 1
        return count

    def _set_positions(self, q):
        """Sets q in the scratch context; raises ValueError on a wrong size
        or a non-finite entry instead of handing it to Drake."""
        q = np.asarray(q, dtype=float)
        if q.shape != (NUM_JOINTS,) or not np.all(np.isfinite(q)):
            raise ValueError(f"joint positions must be 6 finite numbers: {q}")
        self._plant.SetPositions(self._context, q)

    def joint_axis(self, q, name):
        """The unit axis of the arm's revolute joint `name` in W at joint
        positions q."""
        self._set_positions(q)
        joint = self._plant.GetJointByName(name)
        X_WM = joint.frame_on_child().CalcPoseInWorld(self._context)
        return X_WM.rotation().multiply(joint.revolute_axis())

    def locate(self, q):
        """(X_WT, capsule_ends (m, 2, 3)) at joint positions q: the TCP
        pose and the capsules' segment ends, without Jacobians (what the
        station's outputs need, at about a third of evaluate()'s cost)."""
        self._set_positions(q)
        plant, context, world = self._plant, self._context, self._world
        ends = np.empty((len(self.capsules) * 2, 3))
        first_end = len(self.control_points)
        for frame, indices, offsets in self._capsule_groups:
            ends[indices - first_end] = plant.CalcPointsPositions(
                context, frame, offsets, world).T
        return (self._tcp.CalcPoseInWorld(context),
                ends.reshape(len(self.capsules), 2, 3))

    def evaluate(self, q):
        """Kinematics at joint positions q (6,); raises ValueError on a
        wrong size or a non-finite entry instead of handing it to Drake."""
        self._set_positions(q)
        plant, context, world = self._plant, self._context, self._world
        points = np.empty((self._num_points, 3))
        jacobians = np.empty((self._num_points, 3, NUM_JOINTS))
        for frame, indices, offsets in self._groups:
            points[indices] = plant.CalcPointsPositions(
                context, frame, offsets, world).T
            jv = plant.CalcJacobianTranslationalVelocity(
                context, JacobianWrtVariable.kV, frame, offsets, world, world)
            jacobians[indices] = jv.reshape(len(indices), 3, NUM_JOINTS)
        spatial = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, self._tcp, np.zeros(3), world,
            world)
        n, m = len(self.control_points), len(self.capsules)
        return ArmKinematicsResult(
            X_WT=self._tcp.CalcPoseInWorld(context),
            tcp_jacobian=np.vstack([spatial[3:], spatial[:3]]),
            points=points[:n],
            point_jacobians=jacobians[:n],
            capsule_ends=points[n:].reshape(m, 2, 3),
            capsule_jacobians=jacobians[n:].reshape(m, 2, 3, NUM_JOINTS),
        )

    def effective_mass(self, q, capsule, parameter, direction):
        """The robot's effective mass [kg] at a point of one of its capsules
        (the blend `parameter` in [0, 1] of its ends) along a unit direction
        in W: 1 / (u^T J M^-1 J^T u), the mass the point presents to a
        contact along u (ISO/TS 15066 Annex A, m_R)."""
        self._set_positions(q)
        plant, context = self._plant, self._context
        spec = self.capsules[capsule]
        frame = plant.GetBodyByName(
            spec.body, plant.GetModelInstanceByName(spec.model)).body_frame()
        offset = (1 - parameter) * np.array(spec.start) + \
            parameter * np.array(spec.end)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, offset, self._world,
            self._world)
        M = plant.CalcMassMatrix(context)
        u = np.asarray(direction, dtype=float)
        Ju = J.T @ u
        return float(1.0 / (Ju @ np.linalg.solve(M, Ju)))

    def flange_pose(self, q):
        """The pose of UR's `tool0` in W computed by the plant."""
        self._set_positions(q)
        return self._flange.CalcPoseInWorld(self._context)

    def tcp_pose(self, q):
        """The TCP pose X_WT alone (cheaper than evaluate())."""
        self._set_positions(q)
        return self._tcp.CalcPoseInWorld(self._context)


# The UR "tool down, elbow up" posture; at q1 = 0 its TCP lies at the
# azimuth below, so a seed for another TCP position turns q1 by the
# difference.
_TOOL_DOWN_POSTURE = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2,
                               -math.pi / 2, 0.0])
_TOOL_DOWN_AZIMUTH = math.atan2(-0.11235, -0.2986)


def tool_down_seed(p_WT):
    """A seed for solve_tcp_ik: the elbow-up, tool-down posture turned
    toward the horizontal direction of the TCP position p_WT."""
    q = _TOOL_DOWN_POSTURE.copy()
    q[0] = math.remainder(math.atan2(p_WT[1], p_WT[0]) - _TOOL_DOWN_AZIMUTH,
                          2 * math.pi)
    return q


def solve_tcp_ik(kinematics, X_WT_desired, q_seed=None, iterations=300,
                 tolerance=1e-10, max_step=0.1):
    """Joint positions that put the TCP at a desired pose: damped Newton
    steps on the pose error (each at most max_step rad), from q_seed or
    from tool_down_seed(). Raises ValueError when the pose is out of
    reach."""
    if q_seed is None:
        q_seed = tool_down_seed(X_WT_desired.translation())
    q = np.array(q_seed, dtype=float)
    for _ in range(iterations):
        result = kinematics.evaluate(q)
        error = pose_error(X_WT_desired, result.X_WT)
        if np.linalg.norm(error) < tolerance:
            return q
        J = result.tcp_jacobian
        step = J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), error)
        q = q + step * min(1.0, max_step / np.max(np.abs(step)))
    raise ValueError(f"TCP pose out of reach (error {np.linalg.norm(error)}"
                     f" after {iterations} steps): "
                     f"{X_WT_desired.translation()}")


def pose_error(X_desired, X_actual):
    """The 6-D pose error [position; orientation], the orientation part as
    axis * angle of R_desired R_actual^T, both in W (Siciliano's
    axis-angle error)."""
    position = X_desired.translation() - X_actual.translation()
    R = (X_desired.rotation() @ X_actual.rotation().inverse()).matrix()
    return np.concatenate([position, rotation_vector(R)])


def rotation_vector(R):
    """Axis * angle of a rotation matrix, robust near 0 and pi."""
    cos_angle = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return skew / 2.0
    if math.pi - angle < 1e-6:
        # (R + R^T)/2 - cos(angle) I = (1 - cos(angle)) a a^T; the sign of
        # the axis does not matter at pi.
        M = (R + R.T) / 2.0 - cos_angle * np.eye(3)
        i = int(np.argmax(np.diag(M)))
        axis = M[i] / math.sqrt(M[i, i])
        return axis / np.linalg.norm(axis) * angle
    return skew * angle / (2.0 * math.sin(angle))
