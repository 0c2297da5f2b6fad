"""The cycle monitor: it records both agents' phases, the distances, the
true clearance and the protective stops of a run, and turns the records
into cycle times, waits and safety figures."""

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from cell.control.controller import ControllerDiagnostics, StopReason
from cell.control.safety import BODY_REGIONS, permissible_contact_speed
from cell.core.geometry import capsule_witness, segment_distances
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import Capsules
from cell.human.operator import HUMAN_PHASES, TAKE_STATIONS
from cell.task.sequencer import ROBOT_OPERATIONS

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
           "clearance_nx", "clearance_ny", "clearance_nz")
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

    def append(self, row):
        if self._size == len(self._data):
            self._data = np.concatenate([self._data,
                                         np.zeros_like(self._data)])
        self._data[self._size] = row
        self._size += 1

    def __deepcopy__(self, memo):
        return self

    def array(self):
        """All records as an (n, len(COLUMNS)) array (a read-only view)."""
        view = self._data[:self._size]
        view.setflags(write=False)
        return view


CLEARANCE_SIZE = 7


class HumanRobotClearance(LeafSystem):
    """The true clearance [m] between the operator's body capsules and the
    robot's capsules (negative where they overlap), computed once per
    instant for every system that reads it.

    Output clearance (7): [clearance, body capsule index, robot capsule
    index, blend along the robot capsule, unit direction body -> robot
    (3)] (indices -1 when either side has no capsules).
    """

    def __init__(self):
        super().__init__()
        self._body = self.DeclareAbstractInputPort(
            "body", AbstractValue.Make(Capsules.none()))
        self._robot = self.DeclareAbstractInputPort(
            "robot_geometry", AbstractValue.Make(Capsules.none()))
        self.DeclareVectorOutputPort("clearance", CLEARANCE_SIZE, self._Calc)

    def _Calc(self, context, output):
        clearance, (i, j), t, normal = capsule_witness(
            self._body.Eval(context), self._robot.Eval(context))
        output.SetFromVector([clearance, i, j, t, *normal])


class CycleMonitor(LeafSystem):
    """Records the cell (LeafSystem, periodic publish at the control rate).

    Inputs: human_phase (4), robot_status (7), controller_status (3),
    diagnostics (ControllerDiagnostics), tcp_pose (RigidTransform),
    reference (13), clearance (7, from HumanRobotClearance), q and qdot
    (6 each, the measured arm).
    """

    def __init__(self, plan, period=CONTROL_PERIOD):
        super().__init__()
        self._plan = plan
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
        self._q = self.DeclareVectorInputPort("q", 6)
        self._qdot = self.DeclareVectorInputPort("qdot", 6)
        self._log = self.DeclareAbstractState(AbstractValue.Make(CycleLog()))
        self.DeclarePeriodicPublishEvent(period_sec=period, offset_sec=0.0,
                                         publish=self._Record)

    def log(self, root_context):
        """The CycleLog in a root context."""
        return self.GetMyContextFromRoot(root_context).get_abstract_state(
            self._log).get_value()

    def reset_log(self, context):
        """A fresh, empty log in this context (call before a run)."""
        own = self.GetMyMutableContextFromRoot(context)
        own.SetAbstractState(self._log, CycleLog())

    def _Record(self, context):
        human = self._human.Eval(context)
        robot = self._robot.Eval(context)
        controller = self._controller.Eval(context)
        tcp = self._tcp.Eval(context).translation()
        reference = self._reference.Eval(context)[:3]
        clearance = self._clearance.Eval(context)
        diagnostics = self._diagnostics.Eval(context)
        repulsive = diagnostics.repulsive[4]
        ssm = diagnostics.ssm
        deviation = self._path_deviation(robot, tcp)
        row = [context.get_time(), human[0], human[1], human[3], human[2],
               robot[0], robot[1], robot[2], robot[3], robot[5],
               controller[0], controller[1], controller[2], clearance[0],
               deviation, *tcp, *reference, *repulsive,
               ssm.separation, ssm.protective_distance, ssm.speed_scale,
               ssm.violation, np.max(np.abs(self._qdot.Eval(context))),
               *self._q.Eval(context), *clearance[1:]]
        context.get_abstract_state(self._log).get_value().append(row)

    def _path_deviation(self, robot, tcp):
        """Distance from the TCP to the planned segment it is on."""
        op = int(robot[1])
        if op < 0 or not robot[4]:
            return 0.0
        segment = self._plan[op][int(robot[2])]
        return float(segment_distances(segment.start, segment.end, tcp,
                                       tcp))


@dataclasses.dataclass
class CycleSummary:
    """One assembly cycle, measured."""

    index: int
    start: float
    end: float
    time: float
    human_end: float
    robot_end: float
    human_waits: dict          # phase waited before -> seconds
    robot_waits: dict          # operation that waited at the gate -> s


@dataclasses.dataclass
class RunSummary:
    """What a run measured (the summary table and the --json output)."""

    scenario: str
    collaboration: str
    seed: int
    cycles: list
    mean_cycle_time: float
    min_control_point_distance: float
    min_clearance: float
    protective_stops: int
    protective_stop_time: float
    fail_closed_stops: int
    fail_closed_time: float
    max_path_deviation: float
    max_path_deviation_operation: str
    # Speed and separation monitoring: S as the controller saw it, the
    # control samples with S < S_p while the arm moved, and the true
    # contacts (clearance <= 0) while it moved, each contact assessed
    # against ISO/TS 15066 Annex A.
    min_separation: float = float("inf")
    ssm_violations: dict = dataclasses.field(
        default_factory=lambda: {"count": 0, "seconds": 0.0})
    contacts_while_moving: dict = dataclasses.field(
        default_factory=lambda: {"count": 0, "seconds": 0.0})
    max_contact_speed: float = 0.0
    contacts: list = dataclasses.field(default_factory=list)
    # ssm mode: stops because S < S_p even at the lowest speed.
    ssm_stops: int = 0
    ssm_stop_time: float = 0.0
    simulated_time: float = 0.0
    wall_time: float = 0.0
    real_time_factor: float = 0.0

    def to_dict(self):
        return dataclasses.asdict(self)


def _intervals(times, values):
    """(value, start, end) runs of a sampled series."""
    if len(times) == 0:
        return []
    change = np.flatnonzero(np.any(np.diff(values, axis=0) != 0, axis=1)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(times)]])
    return [(tuple(values[s]), times[s],
             times[e] if e < len(times) else times[-1])
            for s, e in zip(starts, ends)]


def _flag_runs(times, flag):
    """Count and total duration of the runs where flag is true."""
    count, total = 0, 0.0
    for (value,), start, end in _intervals(times, flag[:, None]):
        if value:
            count += 1
            total += end - start
    return count, total


def _count_and_seconds(times, flag):
    count, seconds = _flag_runs(times, flag)
    return {"count": int(count), "seconds": float(seconds)}


def _run_starts(flag):
    """Indices where runs of a boolean series begin."""
    flag = np.asarray(flag, dtype=bool)
    return np.flatnonzero(flag & ~np.concatenate([[False], flag[:-1]]))


def safety_figures(data, standstill_speed, effective_mass=None):
    """The SSM and contact figures of RunSummary from record rows.

    "Moving" is the measured joint velocity above standstill_speed. Each
    contact while moving is reported with its body region, the relative
    approach speed (the rate at which the true clearance fell into it),
    and, given effective_mass(q, robot_capsule, blend, direction) [kg],
    ISO/TS 15066 Annex A's permissible transient-contact speed.
    """
    t = data[:, _C["time"]]
    moving = data[:, _C["max_joint_speed"]] > standstill_speed
    separation = data[:, _C["separation"]]
    finite = np.isfinite(separation)
    violation = (data[:, _C["ssm_violation"]] > 0.5) & moving
    clearance = data[:, _C["clearance"]]
    contact = (clearance <= 0.0) & moving
    figures = {
        "min_separation": float(np.min(separation[finite]))
        if np.any(finite) else float("inf"),
        "ssm_violations": _count_and_seconds(t, violation),
        "contacts_while_moving": _count_and_seconds(t, contact),
    }
    contacts = []
    for k in _run_starts(contact):
        before = max(k - 1, 0)
        dt = t[k] - t[before]
        speed = max(0.0, (clearance[before] - clearance[k]) / dt) \
            if dt > 0 else 0.0
        region = BODY_REGIONS[int(data[k, _C["clearance_body"]])]
        entry = {"time": float(t[k]), "body_capsule": region,
                 "relative_speed": float(speed)}
        if effective_mass is not None:
            mass = effective_mass(
                data[k, _C["q0"]:_C["q5"] + 1],
                int(data[k, _C["clearance_robot"]]),
                float(data[k, _C["clearance_param"]]),
                data[k, _C["clearance_nx"]:_C["clearance_nz"] + 1])
            name, limit = permissible_contact_speed(region, mass)
            entry.update(region=name, robot_effective_mass=mass,
                         permissible_speed=float(limit),
                         within_pfl=bool(speed <= limit))
        contacts.append(entry)
    figures["contacts"] = contacts
    figures["max_contact_speed"] = max(
        [c["relative_speed"] for c in contacts], default=0.0)
    return figures


def _finished_cycles(data):
    """The CycleSummary of every cycle both agents finished, from the
    records (n, len(COLUMNS))."""
    t = data[:, _C["time"]]
    human = data[:, [_C["human_cycle"], _C["human_phase"],
                     _C["human_waiting"]]]
    cycles = []
    human_runs = _intervals(t, human)
    robot = data[:, [_C["robot_cycle"], _C["robot_operation"],
                     _C["robot_waiting"]]]
    robot_runs = _intervals(t, robot)
    n_cycles = int(human[:, 0].max()) + 1 if len(t) else 0
    for k in range(n_cycles):
        take_a = [s for (c, p, w), s, e in human_runs
                  if c == k and p == 0 and w == 0]
        deliver_end = [e for (c, p, w), s, e in human_runs
                       if c == k and p == len(HUMAN_PHASES) - 1]
        next_started = np.any(human[:, 0] > k)
        robot_home = [e for (c, op, w), s, e in robot_runs
                      if c == k + 1 and op == len(ROBOT_OPERATIONS) - 1]
        robot_idle_after = [s for (c, op, w), s, e in robot_runs
                            if c == k + 1 and op < 0]
        if not (take_a and deliver_end and next_started and robot_home and
                robot_idle_after):
            continue
        # The exact start of take A is the operator's own phase start.
        first = np.flatnonzero((human[:, 0] == k) & (human[:, 1] == 0) &
                               (human[:, 2] == 0))[0]
        start = data[first, _C["human_phase_start"]]
        human_end = deliver_end[-1]
        robot_end = robot_idle_after[0]
        end = max(human_end, robot_end)
        human_waits = {}
        for (c, p, w), s, e in human_runs:
            if c == k and w == 1 and int(p) in TAKE_STATIONS:
                name = HUMAN_PHASES[int(p)]
                human_waits[name] = human_waits.get(name, 0.0) + \
                    float(e - s)
        robot_waits = {}
        for (c, op, w), s, e in robot_runs:
            if c == k + 1 and w == 1:
                name = ROBOT_OPERATIONS[int(op)]
                robot_waits[name] = robot_waits.get(name, 0.0) + \
                    float(e - s)
        cycles.append(CycleSummary(k, float(start), float(end),
                                   float(end - start), float(human_end),
                                   float(robot_end), human_waits,
                                   robot_waits))
    return cycles


def summarize(log, scenario_name="", collaboration="", seed=0,
              standstill_speed=0.01, effective_mass=None):
    """Cycle times, waits and safety figures from a CycleLog's records.

    A cycle starts when the operator begins "take A" and ends when both
    agents have finished it: the operator "check and deliver", the robot
    "home". Only cycles that both finished are reported. standstill_speed
    and effective_mass: see safety_figures.
    """
    data = log.array()
    cycles = _finished_cycles(data)
    t = data[:, _C["time"]]
    reason = data[:, _C["stop_reason"]]
    stops, stop_time = _flag_runs(t, reason == StopReason.TOO_CLOSE)
    blind = (reason == StopReason.SKELETON_INVALID) | \
        (reason == StopReason.SKELETON_STALE)
    # Before the operator is first seen the controller is blind by design.
    seen = np.flatnonzero(~blind)
    first_seen = t[seen[0]] if len(seen) else np.inf
    blind_stops, blind_time = _flag_runs(t, blind & (t > first_seen))
    distance = data[:, _C["min_distance"]]
    ssm_stops, ssm_time = _flag_runs(t, reason == StopReason.SEPARATION)
    deviation = data[:, _C["path_deviation"]]
    worst = int(np.argmax(deviation)) if len(t) else 0
    worst_op = int(data[worst, _C["robot_operation"]]) if len(t) else -1
    return RunSummary(
        scenario=scenario_name,
        collaboration=collaboration,
        seed=seed,
        cycles=[dataclasses.asdict(c) for c in cycles],
        mean_cycle_time=float(np.mean([c.time for c in cycles]))
        if cycles else float("nan"),
        min_control_point_distance=float(np.min(distance[np.isfinite(
            distance)])) if np.any(np.isfinite(distance)) else float("inf"),
        min_clearance=float(np.min(data[:, _C["clearance"]]))
        if len(t) else float("inf"),
        protective_stops=stops,
        protective_stop_time=float(stop_time),
        fail_closed_stops=blind_stops,
        fail_closed_time=float(blind_time),
        max_path_deviation=float(deviation[worst]) if len(t) else 0.0,
        max_path_deviation_operation=ROBOT_OPERATIONS[worst_op]
        if worst_op >= 0 else "idle",
        ssm_stops=ssm_stops,
        ssm_stop_time=float(ssm_time),
        **safety_figures(data, standstill_speed, effective_mass),
    )


def completed_cycles(log):
    """How many cycles both agents have finished so far (the cycles alone,
    not the safety figures: it runs every simulated second)."""
    return len(_finished_cycles(log.array()))
