"""The cycle monitor: it records both agents' phases, the distances, the
true clearance and the protective stops of a run at the control instants
(summary.py turns the records into cycle times, waits and safety
figures)."""

import numpy as np
from pydrake.common.containers import namedview
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from cell.control.controller import (
    ControllerDiagnostics,
    ControllerStatus,
    StopReason,
)
from cell.control.safety import BODY_REGIONS, LIMITING_CLASSES
from cell.core.geometry import (
    capsule_separations,
    capsule_witness,
    segment_distances,
)
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import Capsules
from cell.human.operator import HUMAN_PHASES, HumanPhase
from cell.task.sequencer import ROBOT_OPERATIONS, RobotStatus

# Columns of a record row.
COLUMNS = ("time", "human_cycle", "human_phase", "human_waiting",
           "human_phase_start", "robot_cycle", "robot_operation",
           "robot_segment", "robot_waiting", "robot_in_zone", "stopped",
           "stop_reason", "min_distance", "clearance", "path_deviation",
           "tcp_x", "tcp_y", "tcp_z", "ref_x", "ref_y", "ref_z",
           "rep_tcp_x", "rep_tcp_y", "rep_tcp_z",
           # Speed and separation monitoring (as the controller saw it).
           "separation", "protective_distance", "speed_scale",
           "ssm_violation",
           # The measured arm: fastest joint [rad/s], joint positions.
           "max_joint_speed", "q0", "q1", "q2", "q3", "q4", "q5",
           # Where the true clearance occurs: body capsule, robot capsule,
           # the blend along the robot capsule, direction body -> robot.
           "clearance_body", "clearance_robot", "clearance_param",
           "clearance_nx", "clearance_ny", "clearance_nz",
           # The measured joint velocities [rad/s].
           "qd0", "qd1", "qd2", "qd3", "qd4", "qd5",
           # The truth beside the perception: 1 where the controller had no
           # valid estimate (no skeleton, or no update this period); the
           # least true S - S_p over the (body, robot capsule) pairs: the
           # controller's S_p of each pair, less the human's travel in its
           # data's age, against the true body's S at the instant of its
           # update (nan when unknown), and the pair where it occurs; the
           # terms of the controller's critical S_p.
           "ssm_unknown", "true_ssm_margin", "true_ssm_body",
           "true_ssm_robot", "S_h", "S_r", "S_s", "Z_d",
           # The pair that limited the speed scale (body and robot
           # capsule, -1 for none), how (LIMITING_CLASSES: by S_p, or by
           # a free or a pinned contact at its permissible speed [m/s]).
           "limiting_body", "limiting_robot", "limiting_class",
           "permissible_speed")
_C = {name: i for i, name in enumerate(COLUMNS)}


class CycleLog:
    """The records of one run (one per monitor sample). Mutable on purpose:
    it is the monitor's log sink, kept in the context like Drake's
    VectorLogSink keeps its log. The rows live in an array that doubles
    when full, so that reading all of them (every simulated second, for
    the cycle count) costs no copy."""

    def __init__(self):
        self._data = np.zeros((1024, len(COLUMNS)))
        self._size = 0
        # The true pair separations of the last record (the monitor holds
        # the next record's diagnostics against them).
        self.previous_pairs = np.zeros((0, 0))

    def append(self, row):
        if self._size == len(self._data):
            self._data = np.concatenate([self._data,
                                         np.zeros_like(self._data)])
        self._data[self._size] = row
        self._size += 1

    def __deepcopy__(self, memo):
        return self

    def copy(self):
        """A log of its own with the same records (a run that goes on from
        another's state keeps what the other recorded so far)."""
        other = CycleLog()
        other._data, other._size = self._data.copy(), self._size
        other.previous_pairs = self.previous_pairs.copy()
        return other

    def array(self):
        """All records as an (n, len(COLUMNS)) array (a read-only view)."""
        view = self._data[:self._size]
        view.setflags(write=False)
        return view


# The true clearance output: the clearance [m], the body and the robot
# capsule where it occurs (indices, -1 when either side has none), the
# blend along the robot capsule and the unit direction body -> robot.
Clearance = namedview("Clearance", ["clearance", "body", "robot", "blend",
                                    "nx", "ny", "nz"])
CLEARANCE_SIZE = len(Clearance.get_fields())


class HumanRobotClearance(LeafSystem):
    """The true clearance [m] between the operator's body capsules and the
    robot's capsules (negative where they overlap), computed once per
    instant for every system that reads it.

    Outputs: clearance (7, a Clearance); pair_separations (ndarray
    (body capsules, robot capsules), each pair's surface distance).
    """

    def __init__(self):
        super().__init__()
        self._body = self.DeclareAbstractInputPort(
            "body", AbstractValue.Make(Capsules.none()))
        self._robot = self.DeclareAbstractInputPort(
            "robot_geometry", AbstractValue.Make(Capsules.none()))
        self.DeclareVectorOutputPort("clearance", CLEARANCE_SIZE, self._Calc)
        self.DeclareAbstractOutputPort(
            "pair_separations", lambda: AbstractValue.Make(np.zeros((0, 0))),
            self._CalcPairs)

    def _Calc(self, context, output):
        clearance, (i, j), t, normal = capsule_witness(
            self._body.Eval(context), self._robot.Eval(context))
        output.SetFromVector([clearance, i, j, t, *normal])

    def _CalcPairs(self, context, output):
        output.set_value(capsule_separations(self._body.Eval(context),
                                             self._robot.Eval(context)))


class CycleMonitor(LeafSystem):
    """Records the cell (LeafSystem, periodic publish at the control rate).

    Inputs: human_phase (4, a HumanPhase), robot_status (7, a
    RobotStatus), controller_status (3, a ControllerStatus),
    diagnostics (ControllerDiagnostics), tcp_pose (RigidTransform),
    reference (13), clearance (7, from HumanRobotClearance),
    pair_separations (its per-pair distances), q and qdot (6 each, the
    measured arm).
    """

    def __init__(self, plan, period=CONTROL_PERIOD):
        super().__init__()
        self._plan = plan
        self._period = period
        self._human = self.DeclareVectorInputPort("human_phase", 4)
        self._robot = self.DeclareVectorInputPort("robot_status", 7)
        self._controller = self.DeclareVectorInputPort("controller_status", 3)
        self._diagnostics = self.DeclareAbstractInputPort(
            "diagnostics", AbstractValue.Make(ControllerDiagnostics.empty(9)))
        self._tcp = self.DeclareAbstractInputPort(
            "tcp_pose", AbstractValue.Make(RigidTransform()))
        self._reference = self.DeclareVectorInputPort("reference", 13)
        self._clearance = self.DeclareVectorInputPort("clearance",
                                                      CLEARANCE_SIZE)
        self._pairs = self.DeclareAbstractInputPort(
            "pair_separations", AbstractValue.Make(np.zeros((0, 0))))
        self._q = self.DeclareVectorInputPort("q", 6)
        self._qdot = self.DeclareVectorInputPort("qdot", 6)
        self._log = self.DeclareAbstractState(AbstractValue.Make(CycleLog()))
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0,
                                         publish=self._Record)

    def log(self, root_context):
        """The CycleLog in a root context."""
        return self.GetMyContextFromRoot(root_context).get_abstract_state(
            self._log).get_value()

    def reset_log(self, context, log=None):
        """A fresh, empty log in this context (call before a run), or
        `log`."""
        own = self.GetMyMutableContextFromRoot(context)
        own.SetAbstractState(self._log, CycleLog() if log is None else log)

    def _Record(self, context):
        human = HumanPhase(self._human.Eval(context))
        robot = RobotStatus(self._robot.Eval(context))
        controller = ControllerStatus(self._controller.Eval(context))
        tcp = self._tcp.Eval(context).translation()
        reference = self._reference.Eval(context)[:3]
        clearance = Clearance(self._clearance.Eval(context))
        diagnostics = self._diagnostics.Eval(context)
        repulsive = diagnostics.repulsive[4]
        ssm = diagnostics.ssm
        deviation = self._path_deviation(robot, tcp)
        qdot = self._qdot.Eval(context)
        now = context.get_time()
        # A publish at t comes before the updates at t (the Simulator
        # handles those at the start of its next step): the newest
        # diagnostics are one period old, two when an update was missed.
        unknown = not np.isfinite(ssm.protective_distance) or \
            diagnostics.time < now - 1.5 * self._period
        log = context.get_abstract_state(self._log).get_value()
        # The diagnostics were computed at the previous sample's instant:
        # hold them against the true body of that instant.
        margin, body, robot_part = self._true_margin(
            None if unknown else ssm, log.previous_pairs)
        log.previous_pairs = self._pairs.Eval(context)
        terms = [ssm.terms[k] for k in ("S_h", "S_r", "S_s", "Z_d")]
        row = [now, human.cycle, human.phase, human.waiting,
               human.start, robot.cycle, robot.operation, robot.segment,
               robot.waiting, robot.in_zone, controller.stopped,
               controller.reason, controller.min_distance,
               clearance.clearance, deviation, *tcp, *reference, *repulsive,
               ssm.separation, ssm.protective_distance, ssm.speed_scale,
               ssm.violation, np.max(np.abs(qdot)),
               *self._q.Eval(context), clearance.body, clearance.robot,
               clearance.blend, clearance.nx, clearance.ny, clearance.nz,
               *qdot, unknown, margin, body, robot_part, *terms,
               ssm.limiting_body, ssm.limiting_robot,
               LIMITING_CLASSES.index(ssm.limiting_class),
               ssm.permissible_speed]
        log.append(row)

    @staticmethod
    def _true_margin(ssm, separations):
        """The least true S - S_p over the pairs, with the pair (nan, -1,
        -1 without an estimate or a body)."""
        if ssm is None or separations.size == 0 or \
                ssm.pair_protective.shape != separations.shape:
            return np.nan, -1, -1
        margins = separations - ssm.pair_protective
        i, j = np.unravel_index(np.argmin(margins), margins.shape)
        return margins[i, j], i, j

    def _path_deviation(self, robot, tcp):
        """Distance from the TCP to the planned segment it is on."""
        op = int(robot.operation)
        if op < 0 or not robot.running:
            return 0.0
        segment = self._plan[op][int(robot.segment)]
        return float(segment_distances(segment.start, segment.end, tcp,
                                       tcp))


def named_rows(data, robot_parts):
    """Record rows (`CycleLog.array()`) for a CSV a person reads: the
    operator's phase, the robot's operation, the stop reason and the
    capsules of the true clearance by name ("" for none), every other
    column a number. robot_parts: the robot capsules' names."""
    names = {"human_phase": HUMAN_PHASES,
             "robot_operation": ROBOT_OPERATIONS,
             "stop_reason": [r.name.lower() for r in StopReason],
             "clearance_body": BODY_REGIONS,
             "clearance_robot": tuple(robot_parts),
             "true_ssm_body": BODY_REGIONS,
             "true_ssm_robot": tuple(robot_parts),
             "limiting_body": BODY_REGIONS,
             "limiting_robot": tuple(robot_parts),
             "limiting_class": LIMITING_CLASSES}
    columns = [(COLUMNS.index(c), n) for c, n in names.items()]
    rows = data.tolist()
    for row in rows:
        for k, labels in columns:
            index = int(row[k])
            row[k] = labels[index] if 0 <= index < len(labels) else ""
    return rows
