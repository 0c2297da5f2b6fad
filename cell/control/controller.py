"""The potential-field collision-avoidance controller of the paper (§3,
equations (1)-(4)), as a 62.5 Hz Drake system that commands UR speedj."""

import copy
import dataclasses
import enum
import math

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem

from cell.control.contact_limits import ts_robot_mass
from cell.control.equations import (
    REFERENCE_SIZE,
    potential_field,
)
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
)
from cell.robot.speedj import ramp_travel

NUM_CLUSTERS = 5
# The status output: whether the robot is stopped (0/1), why (a
# StopReason), the human-robot distance [m].
ControllerStatus = namedview("ControllerStatus",
                             ["stopped", "reason", "min_distance"])
# The discrete state: the qdot command (6), the status, the SSM stop latch,
# the time of this update (the command's stamp) and the sample time of the
# newest skeleton data the command used.
ControllerState = namedview("ControllerState", [
    *(f"qdot_{i}" for i in range(NUM_JOINTS)), *ControllerStatus
    .get_fields(), "ssm_stopped", "command_stamp", "data_stamp"])


def _part(first, last):
    """The slice of ControllerState from field `first` to `last`."""
    fields = ControllerState.get_fields()
    return slice(fields.index(first), fields.index(last) + 1)


_QDOT = _part("qdot_0", f"qdot_{NUM_JOINTS - 1}")
_STATUS = _part("stopped", "min_distance")
_COMMAND_STAMP = _part("command_stamp", "command_stamp")
_DATA_STAMP = _part("data_stamp", "data_stamp")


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
    "ssm" and "pfl" modes it is scaled by the monitor's speed scale, and
    zero (reason SEPARATION) while the scale is below
    safety.min_speed_scale. robot_capsules: the robot's RobotCapsules
    (from the station); fixed_boxes: the cell's fixed surfaces (pfl: where
    a body part could be pinned) and force_limit [N], the robot's own
    (pfl: it ends a pinned part's push);
    speedj_acceleration [rad/s^2] and sensor_latency [s] enter T_s and T_r.
    Output command_stamp (1): the time of the update that made the command
    (the station's speedj watchdog reads it); data_stamp (1): the sample
    time of the newest skeleton data it used (a real station measures the
    frame-to-command latency from it); controller_overrun faults
    (cell/core/faults.py) make the updates in their window miss their deadline.
    """

    def __init__(self, config, control_plant, safety=None,
                 robot_capsules=(), speedj_acceleration=3.0,
                 sensor_latency=0.0, faults=(), fixed_boxes=(),
                 force_limit=np.inf):
        super().__init__()
        self._overruns = [f for f in faults if f.kind == "controller_overrun"]
        self._tilts = [f for f in faults if f.kind == "wrist_singularity"]
        self._wrist_margin = np.radians(config.wrist_singularity_angle)
        self._speedj_acceleration = speedj_acceleration
        self._config = config
        self._safety = safety or SafetyConfig()
        self._ssm_mode = self._safety.mode in ("ssm", "pfl")
        if self._ssm_mode and not robot_capsules:
            raise ValueError(f"{self._safety.mode} mode needs the robot's "
                             "capsules")
        self._kinematics = ArmKinematics(control_plant, config.control_points,
                                         capsules=robot_capsules)
        # The TS robot mass with the heaviest payload (a part always held).
        arm, tool = self._kinematics.moving_masses()
        self._separation = SeparationMonitor(
            self._safety, self._kinematics.capsule_radii,
            speedj_acceleration, CONTROL_PERIOD, sensor_latency,
            ts_robot_mass(arm, tool + self._safety.part_mass),
            fixed_boxes, force_limit) if robot_capsules else None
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
        initial = ControllerState(np.zeros(len(ControllerState.get_fields())))
        initial.stopped, initial.reason = 1.0, StopReason.SKELETON_INVALID
        initial.min_distance = np.inf
        initial.command_stamp = initial.data_stamp = -np.inf
        self._state = self.DeclareDiscreteState(initial[:])
        self._diagnostics = self.DeclareAbstractState(AbstractValue.Make(
            ControllerDiagnostics.empty(len(clusters))))
        ticket = {self.discrete_state_ticket(self._state)}
        for name, part in (("qdot_command", _QDOT), ("status", _STATUS),
                           ("command_stamp", _COMMAND_STAMP),
                           ("data_stamp", _DATA_STAMP)):
            self.DeclareVectorOutputPort(
                name, part.stop - part.start,
                lambda context, output, part=part: output.SetFromVector(
                    context.get_discrete_state(self._state).value()[part]),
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
        x = ControllerState(context.get_discrete_state(self._state).value())
        human = self._human.Eval(context) if self._separation else None
        time, q = context.get_time(), self._q.Eval(context)
        fused = self._fused.Eval(context)
        diagnostics = self.compute(
            time, fused, q, self._qdot.Eval(context),
            self._tilted(time, q, self._reference.Eval(context)),
            stopped=bool(x.stopped) and x.reason not in (
                StopReason.SEPARATION, StopReason.WRIST_SINGULARITY),
            human=human, ssm_stopped=bool(x.ssm_stopped))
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
            tcp_resultant, command = potential_field(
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

