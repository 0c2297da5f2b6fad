"""The potential-field collision-avoidance controller of the paper (§3,
equations (1)-(4)), as a 62.5 Hz Drake system that commands UR speedj."""

import copy
import dataclasses
import enum
import math

import numba
import numpy as np
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem

from cell.control.safety import SafetyConfig, SeparationMonitor, SsmResult
from cell.core.faults import wrist_tilt
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import FusedSkeleton, ImmutableValue
from cell.perception.human_motion import HumanState
from cell.robot.kinematics import (
    DEFAULT_CONTROL_POINTS,
    NUM_JOINTS,
    VELOCITY_LIMITS,
    ArmKinematics,
    ControlPoint,
    rotation_vector,
)
from cell.robot.ur3_station import ramp_travel

NUM_CLUSTERS = 5
# Task reference vector: desired TCP position (3), orientation as a
# quaternion w, x, y, z (4), task velocity [v; omega] (6).
REFERENCE_SIZE = 13


@numba.njit(cache=True)
def _repulsive_speeds(distance, v_max, rho, alpha):
    exponent = np.minimum((2.0 * np.abs(distance) / rho - 1.0) * alpha, 700)
    return v_max / (1.0 + np.exp(exponent))


def repulsive_speed(distance, v_max=0.3, rho=0.4, alpha=5.0):
    """Equation (1): the magnitude of the repulsive velocity [m/s] at a
    human-robot distance [m],
        V = V_MAX / (1 + exp((2 |d| / rho - 1) alpha)).
    Accepts arrays. With the paper's V_MAX = 0.3 m/s, rho = 0.4 m and
    alpha = 5 it is 0.298 at 0, 0.150 at rho / 2 and 0.002 at rho.
    """
    distance = np.asarray(distance, dtype=float)
    return _repulsive_speeds(distance.ravel(), v_max, rho, alpha).reshape(
        distance.shape)


def make_reference(X_WT, v_task=np.zeros(6)):
    """Packs a desired TCP pose and task velocity into the reference
    vector."""
    q = X_WT.rotation().ToQuaternion()
    return np.concatenate([X_WT.translation(), [q.w(), q.x(), q.y(), q.z()],
                           v_task])


@numba.njit(cache=True)
def _reference_pose_error(reference, X_WT):
    w, x, y, z = reference[3:7] / np.linalg.norm(reference[3:7])
    R_desired = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    R = np.empty((3, 3))                       # R_desired R_actual^T
    for i in range(3):
        for j in range(3):
            R[i, j] = R_desired[i, 0] * X_WT[j, 0] + \
                R_desired[i, 1] * X_WT[j, 1] + R_desired[i, 2] * X_WT[j, 2]
    error = np.empty(6)
    error[:3] = reference[:3] - X_WT[:3, 3]
    error[3:] = rotation_vector(R)
    return error


def reference_pose_error(reference, X_WT):
    """kinematics.pose_error of the reference's desired pose against X_WT,
    read straight from the reference vector (position, unit quaternion w,
    x, y, z): [position; axis * angle of R_desired R_actual^T]."""
    return _reference_pose_error(np.asarray(reference, dtype=float),
                                 X_WT.GetAsMatrix4())


@numba.njit(cache=True)
def symmetric_eigen(A):
    """Eigenvalues (descending) and unit eigenvectors (columns) of a small
    symmetric matrix, by cyclic Jacobi rotations (Golub & Van Loan §8.5):
    for the 3 x 3 and 6 x 6 Gram matrices of the Jacobians it is several
    times faster than LAPACK's call overhead."""
    n = A.shape[0]
    A = A.copy()
    V = np.eye(n)
    scale = np.sum(A * A)
    for _ in range(60):
        off = 0.0
        for p in range(n - 1):
            for q in range(p + 1, n):
                off += A[p, q] * A[p, q]
        if off <= 1e-32 * scale:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if A[p, q] == 0.0:
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * A[p, q])
                t = (1.0 if theta >= 0 else -1.0) / (
                    abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(n):
                    akp, akq = A[k, p], A[k, q]
                    A[k, p], A[k, q] = c * akp - s * akq, s * akp + c * akq
                for k in range(n):
                    apk, aqk = A[p, k], A[q, k]
                    A[p, k], A[q, k] = c * apk - s * aqk, s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p], V[k, q] = c * vkp - s * vkq, s * vkp + c * vkq
    values = np.diag(A).copy()
    order = np.argsort(-values)
    return values[order], V[:, order]


@numba.njit(cache=True)
def _damped_pseudoinverses(J, ranks, damping, threshold):
    """J^T sum_k u_k u_k^T / (sigma_k^2 + lambda^2) over each matrix's own
    singular directions (sigma_k^2, u_k: the eigenpairs of J J^T), which is
    the damped sum_k sigma_k / (sigma_k^2 + lambda^2) v_k u_k^T."""
    batch, rows, columns = J.shape
    inverses = np.zeros((batch, columns, rows))
    for b in range(batch):
        gram = np.zeros((rows, rows))
        for i in range(rows):
            for j in range(i, rows):
                value = 0.0
                for k in range(columns):
                    value += J[b, i, k] * J[b, j, k]
                gram[i, j] = gram[j, i] = value
        sigma2, U = symmetric_eigen(gram)
        rank = min(ranks[b], rows, columns)
        smallest = math.sqrt(max(sigma2[rank - 1], 0.0))
        lam2 = (1.0 - (smallest / threshold) ** 2) * damping ** 2 \
            if smallest < threshold else 0.0
        projector = np.zeros((rows, rows))
        for k in range(rank):
            gain = 1.0 / max(sigma2[k] + lam2, 1e-300)
            for i in range(rows):
                for j in range(rows):
                    projector[i, j] += gain * U[i, k] * U[j, k]
        for c in range(columns):
            for i in range(rows):
                value = 0.0
                for j in range(rows):
                    value += J[b, j, c] * projector[j, i]
                inverses[b, c, i] = value
    return inverses


def damped_pseudoinverses(J, ranks, damping, threshold):
    """J^T (J J^T + lambda^2 I)^-1 of each matrix of a stack J (b, r, c),
    with lambda growing from 0 as its smallest singular value falls below
    `threshold` (Nakamura & Hanafusa; Chiaverini): exact away from
    singularities, bounded near them. ranks (b,): how many leading columns
    of each matrix are its own (the partial Jacobian of a point on link k
    has k columns; the zero columns after them get zero rows in its
    pseudo-inverse)."""
    return _damped_pseudoinverses(np.ascontiguousarray(J, dtype=float),
                                  np.asarray(ranks, dtype=np.int64),
                                  damping, threshold)


@numba.njit(cache=True)
def nearest_joints(points, joints):
    """The paper's knnsearch: for each point (n, 3) the index of its
    nearest joint (m, 3), the distance and the vector joint -> point."""
    n = points.shape[0]
    nearest = np.zeros(n, dtype=np.int64)
    distances = np.full(n, np.inf)
    vectors = np.zeros((n, 3))
    for i in range(n):
        for j in range(joints.shape[0]):
            x, y, z = points[i, 0] - joints[j, 0], \
                points[i, 1] - joints[j, 1], points[i, 2] - joints[j, 2]
            distance = math.sqrt(x * x + y * y + z * z)
            if distance < distances[i]:
                distances[i], nearest[i] = distance, j
                vectors[i, 0], vectors[i, 1], vectors[i, 2] = x, y, z
    return nearest, distances, vectors


@numba.njit(cache=True)
def _potential_field(points, point_jacobians, tcp_jacobian, X_WT, joints,
                     clusters, counts, reference, K, v_max, rho, alpha,
                     damping, threshold, velocity_limits):
    """Equations (1)-(4) for one update, compiled: the nearest joint of
    every control point (the paper's knnsearch), each cluster's nearest
    point, its repulsive velocity, the TCP's resultant task velocity and
    the joint velocity command, saturated at velocity_limits keeping its
    direction. Returns (nearest,
    point distances, cluster points, cluster distances, repulsive,
    tcp_resultant, command)."""
    n = points.shape[0]
    nearest, point_distances, d_vectors = nearest_joints(points, joints)
    num_clusters = clusters.max()
    cluster_points = np.zeros(num_clusters, dtype=np.int64)
    d = np.full(num_clusters, np.inf)
    for i in range(n):
        c = clusters[i] - 1
        if point_distances[i] < d[c]:
            d[c], cluster_points[c] = point_distances[i], i
    speeds = _repulsive_speeds(d, v_max, rho, alpha)
    repulsive = np.empty((num_clusters, 3))                 # eq. (2)
    for c in range(num_clusters):
        repulsive[c] = speeds[c] * d_vectors[cluster_points[c]] / \
            max(d[c], 1e-9)
    tcp_resultant = reference[7:13] + K * _reference_pose_error(
        reference, X_WT)                                    # eq. (3)
    tcp_resultant[:3] += repulsive[num_clusters - 1]
    tcp_inverse = _damped_pseudoinverses(
        tcp_jacobian.reshape(1, 6, tcp_jacobian.shape[1]),
        np.array([min(tcp_jacobian.shape)]), damping, threshold)[0]
    # Equation (4); the other clusters' partial pseudo-inverses: their
    # Jacobians' columns beyond the joints moving the point are zero.
    chosen = cluster_points[:num_clusters - 1]
    partial = _damped_pseudoinverses(point_jacobians[chosen], counts[chosen],
                                     damping, threshold)
    command = np.zeros(tcp_inverse.shape[0])
    for j in range(command.shape[0]):
        for k in range(6):
            command[j] += tcp_inverse[j, k] * tcp_resultant[k]
        for c in range(num_clusters - 1):
            for k in range(3):
                command[j] += partial[c, j, k] * repulsive[c, k]
    scale = 0.0
    for j in range(command.shape[0]):
        scale = max(scale, abs(command[j]) / velocity_limits[j])
    if scale > 1.0:
        command /= scale
    return nearest, point_distances, cluster_points, d, repulsive, \
        tcp_resultant, command


@dataclasses.dataclass
class AvoidanceConfig:
    """The controller (the `avoidance:` block of a scenario)."""

    # Equation (1), the paper's values.
    v_max: float = 0.3
    rho: float = 0.4
    alpha: float = 5.0
    # K of equation (3), diagonal: position [1/s] and orientation [1/s].
    # 4/s holds the lag behind the reference to V / K = 5 mm against the
    # 0.02 m/s that the operator's resting hands push with, and keeps the
    # 62.5 Hz loop with its 16 ms delay far from instability (K T = 0.06).
    gain_position: float = 4.0
    gain_orientation: float = 4.0
    # Protective stop: below rho_min the robot stops, and it moves again
    # above rho_min + resume_hysteresis [m]. The paper gives no value:
    # 0.15 m point-to-point is about the robot's link radius plus the
    # hand's half thickness plus three sigma of the fused hand error.
    rho_min: float = 0.15
    resume_hysteresis: float = 0.03
    # Damped least squares: damping lambda_max and the singular-value
    # threshold below which it fades in.
    damping: float = 0.04
    singular_threshold: float = 0.04
    # A fused skeleton older than this stops the robot (fail closed) [s].
    max_skeleton_age: float = 0.25
    # A command that turns wrist 2 toward its singularity (0 or 180 deg:
    # wrist 1 and wrist 3 in line) stops the robot when the arm, braking
    # on the speedj ramp, would end within this angle [deg] of it, as a
    # UR controller stops a tool-space motion there instead of spinning
    # the wrist; a command that turns it away is obeyed. The task keeps
    # wrist 2 at 90 deg.
    wrist_singularity_angle: float = 10.0
    # The nine control points (cluster, body, offset in the body frame).
    control_points: list[ControlPoint] = dataclasses.field(
        default_factory=lambda: copy.deepcopy(list(DEFAULT_CONTROL_POINTS)))


class StopReason(enum.IntEnum):
    """Why the controller commands zero velocity."""

    NONE = 0
    TOO_CLOSE = 1            # minimum distance below rho_min
    SKELETON_INVALID = 2     # no sensor sees the operator
    SKELETON_STALE = 3       # the newest data is too old
    BAD_ROBOT_STATE = 4      # non-finite joint positions or velocities
    SEPARATION = 5           # ssm mode: S below S_p even at the lowest speed
    WRIST_SINGULARITY = 6    # the command turns wrist 2 into its singularity


@dataclasses.dataclass(frozen=True, eq=False)
class ControllerDiagnostics(ImmutableValue):
    """What the controller computed in its last update (all in W).

    points (9, 3): control points; nearest_joint (9,): index into the
    optimized skeleton; point_distances (9,); cluster_distances (5,);
    cluster_points (5,): the point each cluster used; repulsive (5, 3):
    v_rep of each cluster; tcp_resultant (6,): v_res,TCP; qdot (6,);
    stopped, reason (StopReason), min_distance; ssm (SsmResult): the
    speed and separation monitoring of this update (in both modes).
    """

    time: float
    points: np.ndarray
    nearest_joint: np.ndarray
    point_distances: np.ndarray
    cluster_distances: np.ndarray
    cluster_points: np.ndarray
    repulsive: np.ndarray
    tcp_resultant: np.ndarray
    qdot: np.ndarray
    stopped: bool
    reason: int
    min_distance: float
    ssm: SsmResult = SsmResult.unknown()

    @staticmethod
    def empty(num_points):
        return ControllerDiagnostics(
            0.0, np.zeros((num_points, 3)), np.zeros(num_points, int),
            np.full(num_points, np.inf), np.full(NUM_CLUSTERS, np.inf),
            np.zeros(NUM_CLUSTERS, int), np.zeros((NUM_CLUSTERS, 3)),
            np.zeros(6), np.zeros(NUM_JOINTS), True,
            int(StopReason.SKELETON_INVALID), np.inf)


class PotentialFieldController(LeafSystem):
    """Equations (1)-(4) at 62.5 Hz (LeafSystem), with speed and separation
    monitoring (cell/control/safety.py) against the robot's capsules.

    Inputs: fused (FusedSkeleton), human (HumanState, for the SSM), q (6),
    qdot (6), reference (13, see make_reference). Outputs: qdot_command
    (6, held between updates), status (3): [stopped, reason, min
    distance], diagnostics (ControllerDiagnostics).

    safety (SafetyConfig): in "paper" mode the command is the paper's; in
    "ssm" mode it is scaled by the SSM speed scale, and zero (reason
    SEPARATION) while the scale is below safety.min_speed_scale.
    robot_capsules: the robot's RobotCapsules (from the station);
    speedj_acceleration [rad/s^2] and sensor_latency [s] enter T_s and T_r.
    Output command_stamp (1): the time of the update that made the command
    (the station's speedj watchdog reads it); data_stamp (1): the sample
    time of the newest skeleton data it used (a real station measures the
    frame-to-command latency from it); controller_overrun faults
    (cell/core/faults.py) make the updates in their window miss their deadline.
    """

    def __init__(self, config, control_plant, safety=None,
                 robot_capsules=(), speedj_acceleration=3.0,
                 sensor_latency=0.0, faults=()):
        super().__init__()
        self._overruns = [f for f in faults if f.kind == "controller_overrun"]
        self._tilts = [f for f in faults if f.kind == "wrist_singularity"]
        self._wrist_margin = np.radians(config.wrist_singularity_angle)
        self._speedj_acceleration = speedj_acceleration
        self._config = config
        self._safety = safety or SafetyConfig()
        self._ssm_mode = self._safety.mode == "ssm"
        if self._ssm_mode and not robot_capsules:
            raise ValueError("ssm mode needs the robot's capsules")
        self._kinematics = ArmKinematics(control_plant, config.control_points,
                                         capsules=robot_capsules)
        self._separation = SeparationMonitor(
            self._safety, self._kinematics.capsule_radii,
            speedj_acceleration, CONTROL_PERIOD, sensor_latency) \
            if robot_capsules else None
        clusters = self._kinematics.clusters
        self._counts = self._kinematics.joint_counts
        self._K = np.array([config.gain_position] * 3 +
                           [config.gain_orientation] * 3)
        self._fused = self.DeclareAbstractInputPort(
            "fused", AbstractValue.Make(FusedSkeleton.invalid()))
        self._human = self.DeclareAbstractInputPort(
            "human", AbstractValue.Make(HumanState.invalid()))
        self._q = self.DeclareVectorInputPort("q", NUM_JOINTS)
        self._qdot = self.DeclareVectorInputPort("qdot", NUM_JOINTS)
        self._reference = self.DeclareVectorInputPort("reference",
                                                      REFERENCE_SIZE)
        # [qdot command (6), stopped, reason, min distance, SSM stop latch,
        # time of this update (the command's stamp), the sample time of the
        # newest skeleton data the command used]
        self._state = self.DeclareDiscreteState(
            np.concatenate([np.zeros(NUM_JOINTS),
                            [1.0, StopReason.SKELETON_INVALID, np.inf, 0.0,
                             -np.inf, -np.inf]]))
        self._diagnostics = self.DeclareAbstractState(AbstractValue.Make(
            ControllerDiagnostics.empty(len(clusters))))
        ticket = {self.discrete_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "qdot_command", NUM_JOINTS,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._state).value()[:6]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "status", 3,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._state).value()[6:9]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "command_stamp", 1,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._state).value()[10:11]),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "data_stamp", 1,
            lambda context, output: output.SetFromVector(
                context.get_discrete_state(self._state).value()[11:12]),
            prerequisites_of_calc=ticket)
        self.DeclareStateOutputPort("diagnostics", self._diagnostics)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=CONTROL_PERIOD, offset_sec=0.0, update=self._Update)

    @property
    def kinematics(self):
        """The controller's ArmKinematics (with the robot's capsules)."""
        return self._kinematics

    def _Update(self, context, state):
        if any(f.active(context.get_time()) for f in self._overruns):
            return         # a missed deadline: command and stamp are held
        x = context.get_discrete_state(self._state).value()
        human = self._human.Eval(context) if self._separation else None
        time, q = context.get_time(), self._q.Eval(context)
        fused = self._fused.Eval(context)
        diagnostics = self.compute(
            time, fused, q, self._qdot.Eval(context),
            self._tilted(time, q, self._reference.Eval(context)),
            stopped=bool(x[6]) and x[7] not in (
                StopReason.SEPARATION, StopReason.WRIST_SINGULARITY),
            human=human, ssm_stopped=bool(x[9]))
        state.get_mutable_discrete_state(self._state).set_value(
            np.concatenate([diagnostics.qdot,
                            [diagnostics.stopped, diagnostics.reason,
                             diagnostics.min_distance,
                             self._ssm_mode and diagnostics.ssm.speed_scale <
                             self._safety.min_speed_scale,
                             time, fused.stamp]]))
        state.get_mutable_abstract_state(self._diagnostics).set_value(
            diagnostics)

    def _tilted(self, time, q, reference):
        """The task reference with the tool turned about the wrist 2 axis
        (as it is at q) by the wrist_singularity faults active at time."""
        angle = wrist_tilt(self._tilts, time)
        if angle == 0.0 or not np.all(np.isfinite(q)):
            return reference
        turn = RotationMatrix(AngleAxis(
            angle, self._kinematics.joint_axis(q, "wrist_2_joint")))
        tilted = np.array(reference, dtype=float)
        task = RotationMatrix(Quaternion(tilted[3:7] /
                                         np.linalg.norm(tilted[3:7])))
        turned = (turn @ task).ToQuaternion()
        tilted[3:7] = turned.w(), turned.x(), turned.y(), turned.z()
        return tilted

    def compute(self, time, fused, q, qdot, reference, stopped=False,
                human=None, ssm_stopped=False):
        """One controller update; returns ControllerDiagnostics with the
        joint velocity command in .qdot. `stopped` and `ssm_stopped` are
        the latches of the rho_min stop and the SSM stop from the previous
        update (hysteresis); `human` (HumanState) feeds the SSM (None: no
        SSM)."""
        config = self._config
        n = len(self._counts)
        # (map over math.isfinite: a third of np.all(np.isfinite()) on six
        # numbers, and it runs every update.)
        if not (all(map(math.isfinite, q)) and all(map(math.isfinite, qdot))):
            return self._stop(time, n, StopReason.BAD_ROBOT_STATE)
        if not fused.valid:
            return self._stop(time, n, StopReason.SKELETON_INVALID)
        if fused.age(time) > config.max_skeleton_age:
            return self._stop(time, n, StopReason.SKELETON_STALE)
        kinematics = self._kinematics.evaluate(q)
        points = kinematics.points
        # knnsearch: for 9 x 15 points a direct compiled search is faster
        # than building and querying a k-d tree (`hrc-cell bench` measures
        # both).
        nearest, point_distances, cluster_points, d, repulsive, \
            tcp_resultant, command = _potential_field(
                points, kinematics.point_jacobians, kinematics.tcp_jacobian,
                kinematics.tcp_pose, fused.positions,
                self._kinematics.clusters, self._counts,
                np.asarray(reference, dtype=float), self._K, config.v_max,
                config.rho, config.alpha, config.damping,
                config.singular_threshold, VELOCITY_LIMITS)
        min_distance = float(np.min(point_distances))
        if stopped:
            stopped = min_distance <= config.rho_min + config.resume_hysteresis
        else:
            stopped = min_distance < config.rho_min
        reason = StopReason.TOO_CLOSE if stopped else StopReason.NONE
        if not stopped and self._into_wrist_singularity(q, qdot, command):
            reason = StopReason.WRIST_SINGULARITY
        ssm = SsmResult.unknown()
        if human is not None:
            if self._ssm_mode and not human.valid:
                return self._stop(time, n, StopReason.SKELETON_INVALID)
            safety = self._safety
            ssm = self._separation.evaluate(
                time, human, kinematics.capsule_ends,
                kinematics.capsule_jacobians, qdot, command,
                margin=safety.resume_hysteresis if ssm_stopped else 0.0)
            if self._ssm_mode:
                command = command * ssm.speed_scale
                if ssm.speed_scale < safety.min_speed_scale and \
                        reason == StopReason.NONE:
                    reason = StopReason.SEPARATION
        stopped = reason != StopReason.NONE
        if stopped:
            command = np.zeros(NUM_JOINTS)
        return ControllerDiagnostics(
            time, points, nearest, point_distances, d, cluster_points,
            repulsive, tcp_resultant, command, stopped, int(reason),
            min_distance, ssm)

    def _into_wrist_singularity(self, q, qdot, command):
        """Whether the command turns wrist 2 toward its singularity (0 or
        180 deg) and, once stopped by the speedj ramp (synchronized to the
        fastest joint, measured or commanded), it would end nearer than
        wrist_singularity_angle."""
        offset = np.remainder(q[4] + np.pi / 2, np.pi) - np.pi / 2
        if offset * command[4] >= 0:
            return False                 # turning away, or not turning
        speeds = np.maximum(np.abs(qdot), np.abs(command))
        braking = ramp_travel(speeds, self._speedj_acceleration)[4] + \
            speeds[4] * 2 * CONTROL_PERIOD
        return abs(offset) - braking < self._wrist_margin

    @staticmethod
    def _stop(time, num_points, reason):
        empty = ControllerDiagnostics.empty(num_points)
        return dataclasses.replace(empty, time=time, reason=int(reason))

