"""UR3 kinematics for the controller: the flange pose from UR's DH table,
the TCP pose and its geometric Jacobian, and the control points of the
paper's Figure 6 with their partial Jacobians."""

import dataclasses
import math

import numba
import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex, JacobianWrtVariable

from cell.core.arrays import read_only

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
# The arm is at rest while every joint turns slower than this [rad/s]: the
# measurement's threshold (the monitor's "moving", the stopping table), so
# fixed here and not a scenario setting. At the UR3's 0.5 m reach it is
# 5 mm/s of the TCP; the resting simulated servo drifts by far less
# (tests/unit/test_ur3_station.py).
STANDSTILL_SPEED = 0.01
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

    tcp_pose: (4, 4) the TCP pose as a homogeneous matrix; X_WT: the same
        as a RigidTransform.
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

    tcp_pose: np.ndarray
    tcp_jacobian: np.ndarray
    points: np.ndarray
    point_jacobians: np.ndarray
    capsule_ends: np.ndarray = None
    capsule_jacobians: np.ndarray = None

    @property
    def X_WT(self):
        return RigidTransform(self.tcp_pose)


@numba.njit(cache=True)
def _compose(A, B):
    """A B of two 4x4 rigid transforms (rotation and translation only)."""
    C = np.zeros((4, 4))
    C[3, 3] = 1.0
    for i in range(3):
        for j in range(4):
            value = A[i, 3] if j == 3 else 0.0
            for k in range(3):
                value += A[i, k] * B[k, j]
            C[i, j] = value
    return C


@numba.njit(cache=True)
def _revolute(axis, angle):
    """The 4x4 rotation by `angle` about the unit `axis` (Rodrigues)."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    R = np.zeros((4, 4))
    R[0, 0], R[0, 1], R[0, 2] = t * x * x + c, t * x * y - s * z, \
        t * x * z + s * y
    R[1, 0], R[1, 1], R[1, 2] = t * x * y + s * z, t * y * y + c, \
        t * y * z - s * x
    R[2, 0], R[2, 1], R[2, 2] = t * x * z - s * y, t * y * z + s * x, \
        t * z * z + c
    R[3, 3] = 1.0
    return R


@numba.njit(cache=True)
def _chain(q, X_W_base, X_PF, axes, X_MC, links, offsets, X_LT, tcp_link,
           jacobians):
    """Forward kinematics of a serial chain of revolute joints: the pose
    of link k is X_W_base X_PF[0] R(axes[0], q[0]) X_MC[0] ... up to joint
    k (Drake's joint frames F on the parent, M on the child). Returns the
    points offsets[i] of links[i] (-1: the base) in W, (n, 3); their
    translational Jacobians z_j x (p - o_j) for the joints j that move
    them (n, 3, 6) when `jacobians`; X_WT (4, 4) of the frame X_LT on link
    tcp_link and its spatial Jacobian, rows [v; omega] (6, 6)."""
    num = q.shape[0]
    poses = np.empty((num, 4, 4))
    origins, z = np.empty((num, 3)), np.empty((num, 3))
    X = X_W_base
    for k in range(num):
        X_WF = _compose(X, X_PF[k])
        for i in range(3):
            origins[k, i] = X_WF[i, 3]
            z[k, i] = X_WF[i, 0] * axes[k, 0] + X_WF[i, 1] * axes[k, 1] + \
                X_WF[i, 2] * axes[k, 2]
        X = _compose(_compose(X_WF, _revolute(axes[k], q[k])), X_MC[k])
        poses[k] = X
    n = offsets.shape[0]
    points = np.empty((n, 3))
    point_jacobians = np.zeros((n if jacobians else 0, 3, num))
    for p in range(n):
        L = links[p]
        X_WL = X_W_base if L < 0 else poses[L]
        for i in range(3):
            points[p, i] = X_WL[i, 3] + X_WL[i, 0] * offsets[p, 0] + \
                X_WL[i, 1] * offsets[p, 1] + X_WL[i, 2] * offsets[p, 2]
        if jacobians:
            for j in range(L + 1):
                r = points[p] - origins[j]
                point_jacobians[p, 0, j] = z[j, 1] * r[2] - z[j, 2] * r[1]
                point_jacobians[p, 1, j] = z[j, 2] * r[0] - z[j, 0] * r[2]
                point_jacobians[p, 2, j] = z[j, 0] * r[1] - z[j, 1] * r[0]
    X_WT = _compose(poses[tcp_link], X_LT)
    tcp_jacobian = np.zeros((6, num))
    if jacobians:
        for j in range(tcp_link + 1):
            r = X_WT[:3, 3] - origins[j]
            tcp_jacobian[0, j] = z[j, 1] * r[2] - z[j, 2] * r[1]
            tcp_jacobian[1, j] = z[j, 2] * r[0] - z[j, 0] * r[2]
            tcp_jacobian[2, j] = z[j, 0] * r[1] - z[j, 1] * r[0]
            tcp_jacobian[3:, j] = z[j]
    return points, point_jacobians, X_WT, tcp_jacobian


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
        self._robot_instance = robot_instance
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
        # Every point (control points, then each capsule's two ends), as
        # an offset in the frame of the arm link that carries it.
        located = [(plant.GetFrameByName(p.body), p.offset)
                   for p in self.control_points]
        for capsule in self.capsules:
            frame = plant.GetBodyByName(
                capsule.body, plant.GetModelInstanceByName(capsule.model)
            ).body_frame()
            located += [(frame, capsule.start), (frame, capsule.end)]
        self._chain = self._serial_chain(plant, robot_instance)
        self._links, self._offsets = self._on_links(
            plant, robot_instance, located)
        tcp_links, _ = self._on_links(plant, robot_instance,
                                      [(self._tcp, np.zeros(3))])
        self._tcp_link = int(tcp_links[0])
        if self._tcp_link < 0:
            raise ValueError("the TCP frame does not move with the arm")
        self._X_LT = (RigidTransform(self._link_pose(
            plant, robot_instance, self._tcp_link).inverse().multiply(
                self._tcp.CalcPoseInWorld(self._context)))).GetAsMatrix4()
        first_end = len(self.control_points)
        self._capsule_links = np.ascontiguousarray(self._links[first_end:])
        self._capsule_offsets = np.ascontiguousarray(
            self._offsets[first_end:])
        self.joint_counts = self._links[:first_end] + 1
        self._check_against_plant(plant)

    def _serial_chain(self, plant, robot_instance):
        """The arm's joints as a chain for the compiled kinematics: the
        base body's pose in W, and per joint the fixed poses of its frames
        F (in the parent body) and M^-1 (in the child) and its axis."""
        X_PF, axes, X_MC = [], [], []
        parent = None
        for name in JOINT_NAMES:
            joint = plant.GetJointByName(name, robot_instance)
            if joint.type_name() != "revolute" or (
                    parent is not None and
                    joint.parent_body().index() != parent.index()):
                raise ValueError("the arm kinematics expect the UR3's six "
                                 "revolute joints in one serial chain")
            X_PF.append(joint.frame_on_parent().GetFixedPoseInBodyFrame()
                        .GetAsMatrix4())
            X_MC.append(joint.frame_on_child().GetFixedPoseInBodyFrame()
                        .inverse().GetAsMatrix4())
            axes.append(joint.revolute_axis())
            parent = joint.child_body()
        base = plant.GetJointByName(JOINT_NAMES[0],
                                    robot_instance).parent_body()
        X_W_base = plant.EvalBodyPoseInWorld(self._context, base)
        return (X_W_base.GetAsMatrix4(), np.array(X_PF), np.array(axes),
                np.array(X_MC))

    def _link_pose(self, plant, robot_instance, link):
        """X_W of arm link `link` (0-5, the child of joint link; -1: the
        base) in the scratch context."""
        name = JOINT_NAMES[max(link, 0)]
        joint = plant.GetJointByName(name, robot_instance)
        body = joint.child_body() if link >= 0 else joint.parent_body()
        return plant.EvalBodyPoseInWorld(self._context, body)

    def _on_links(self, plant, robot_instance, located):
        """For each (frame, offset): the index of the arm link it moves
        with (-1: fixed to the base) and the offset in that link's frame."""
        links, offsets = [], []
        for frame, offset in located:
            link = self._joints_moving(plant, robot_instance,
                                       frame.body()) - 1
            p_W = frame.CalcPoseInWorld(self._context).multiply(
                np.asarray(offset, dtype=float))
            links.append(link)
            offsets.append(self._link_pose(plant, robot_instance, link)
                           .inverse().multiply(p_W))
        return np.array(links, dtype=np.int64), np.array(offsets).reshape(
            -1, 3)

    def _check_against_plant(self, plant):
        """Fails the construction if the compiled chain disagrees with the
        plant at a test configuration (a joint or frame the chain does not
        model, such as a non-rigid attachment)."""
        q = np.linspace(-1.0, 1.3, NUM_JOINTS)
        self._set_positions(q)
        world = plant.world_frame()
        result = self.evaluate(q)
        for i, p in enumerate(self.control_points):
            truth = plant.CalcPointsPositions(
                self._context, plant.GetFrameByName(p.body),
                np.asarray(p.offset, dtype=float), world).ravel()
            if not np.allclose(truth, result.points[i], atol=1e-9):
                raise ValueError(f"the compiled arm kinematics disagree "
                                 f"with the plant at control point {i}")
        if not np.allclose(self._tcp.CalcPoseInWorld(
                self._context).GetAsMatrix4(), result.X_WT.GetAsMatrix4(),
                atol=1e-9):
            raise ValueError("the compiled arm kinematics disagree with the "
                             "plant at the TCP")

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
        self._plant.SetPositions(self._context, self._validated(q))

    def joint_axis(self, q, name):
        """The unit axis of the arm's revolute joint `name` in W at joint
        positions q."""
        self._set_positions(q)
        joint = self._plant.GetJointByName(name)
        X_WM = joint.frame_on_child().CalcPoseInWorld(self._context)
        return X_WM.rotation().multiply(joint.revolute_axis())

    def _validated(self, q):
        q = read_only(q)
        if q.shape != (NUM_JOINTS,) or not all(map(math.isfinite, q)):
            raise ValueError(f"joint positions must be 6 finite numbers: {q}")
        return q

    def locate(self, q):
        """(X_WT, capsule_ends (m, 2, 3)) at joint positions q: the TCP
        pose and the capsules' segment ends, without Jacobians (what the
        station's outputs need)."""
        ends, _, X_WT, _ = _chain(
            self._validated(q), *self._chain, self._capsule_links,
            self._capsule_offsets, self._X_LT, self._tcp_link, False)
        return RigidTransform(X_WT), ends.reshape(len(self.capsules), 2, 3)

    def evaluate(self, q):
        """Kinematics at joint positions q (6,), compiled (_chain) from the
        plant's joint frames; raises ValueError on a wrong size or a
        non-finite entry."""
        points, jacobians, X_WT, tcp_jacobian = _chain(
            self._validated(q), *self._chain, self._links, self._offsets,
            self._X_LT, self._tcp_link, True)
        n, m = len(self.control_points), len(self.capsules)
        return ArmKinematicsResult(
            tcp_pose=X_WT,
            tcp_jacobian=tcp_jacobian,
            points=points[:n],
            point_jacobians=jacobians[:n],
            capsule_ends=points[n:].reshape(m, 2, 3),
            capsule_jacobians=jacobians[n:].reshape(m, 2, 3, NUM_JOINTS),
        )

    def moving_masses(self):
        """(arm, tool) [kg]: the masses of the bodies that move with the
        joints, the UR3's links and what is mounted on its flange."""
        plant = self._plant
        fixed = {body.index() for body in
                 plant.GetBodiesWeldedTo(plant.world_body())}
        arm = tool = 0.0
        for index in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(index))
            if body.index() in fixed:
                continue
            mass = body.default_mass()
            if body.model_instance() == self._robot_instance:
                arm += mass
            else:
                tool += mass
        return arm, tool

    def effective_mass(self, q, capsule, parameter, direction,
                       armature=None):
        """The robot's reflected mass [kg] at a point of one of its capsules
        (the blend `parameter` in [0, 1] of its ends) along a unit direction
        in W: 1 / (u^T J M^-1 J^T u), the mass the point presents to a
        contact along u, with `armature` (6,) [kg m^2], the motors' rotor
        inertia reflected through the gears, added to M's diagonal."""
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
        if armature is not None:
            M = M + np.diag(armature)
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


@numba.njit(cache=True)
def rotation_vector(R):
    """Axis * angle of a rotation matrix (3, 3), robust near 0 and pi."""
    cos_angle = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    angle = math.acos(cos_angle)
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-6:
        return skew / 2.0
    if math.pi - angle < 1e-6:
        # (R + R^T)/2 - cos(angle) I = (1 - cos(angle)) a a^T; the sign of
        # the axis does not matter at pi.
        M = (R + R.T) / 2.0 - cos_angle * np.eye(3)
        i = np.argmax(np.diag(M))
        axis = M[i] / math.sqrt(M[i, i])
        return axis / np.linalg.norm(axis) * angle
    return skew * angle / (2.0 * math.sin(angle))
