"""A run's records turned into what a reader wants to know: the cycle times
and waits, the distances, the stops, the S_p violations and the contacts
while the arm moved (each assessed against ISO/TS 15066 Annex A); and
the summary as the table `hrc-cell simulate` prints."""

import dataclasses
import math

import numpy as np

from cell.control.controller import StopReason
from cell.human.operator import HUMAN_PHASES, TAKE_STATIONS
from cell.robot.kinematics import STANDSTILL_SPEED
from cell.task.contacts import contact_counts, judge_contacts
from cell.task.monitor import COLUMNS
from cell.task.sequencer import ROBOT_OPERATIONS

_C = {name: i for i, name in enumerate(COLUMNS)}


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


def _no_episodes():
    return {"count": 0, "seconds": 0.0}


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
    # Each count of episodes as {count, seconds}: how many, how long in
    # total.
    protective_stops: dict
    fail_closed_stops: dict
    max_path_deviation: float
    max_path_deviation_operation: str
    # Speed and separation monitoring: S as the controller saw it, the
    # control samples with S < S_p while the arm moved, by the perceived
    # and by the true body, and those in which the controller had no
    # valid estimate; the true contacts (clearance <= 0) while it moved.
    min_separation: float = float("inf")
    ssm_violations: dict = dataclasses.field(default_factory=_no_episodes)
    true_ssm_violations: dict = dataclasses.field(
        default_factory=_no_episodes)
    unknown_while_moving: dict = dataclasses.field(
        default_factory=_no_episodes)
    # The least true S - S_p while the arm moved [m] (how near the true
    # body came to a violation; inf: never known while moving).
    min_true_ssm_margin: float = float("inf")
    contacts_while_moving: dict = dataclasses.field(
        default_factory=_no_episodes)
    # Every contact judged against ISO/TS 15066 Annex A (contacts.py), the
    # fastest (relative speed), and the counts of those the robot drove
    # beyond the limits (at its own speed), beyond them at the relative
    # speed (the body's motion included) and into the head.
    max_contact_speed: float = 0.0
    contacts: list = dataclasses.field(default_factory=list)
    contacts_above_limits: dict = dataclasses.field(
        default_factory=lambda: {"count": 0})
    relative_speed_above_limits: dict = dataclasses.field(
        default_factory=lambda: {"count": 0})
    head_contacts: dict = dataclasses.field(
        default_factory=lambda: {"count": 0})
    # How long the arm moved (its measured joint speeds above standstill)
    # [s], the share of the control samples it moved in, and the safety
    # mode it ran under (paper or ssm).
    moving_time: float = 0.0
    moving_share: float = 0.0
    safety_mode: str = ""
    # The robot operations (pick, place, home) it finished: progress
    # where no cycle finished.
    task_progress: int = 0
    # ssm mode: stops because S < S_p even at the lowest speed.
    ssm_stops: dict = dataclasses.field(default_factory=_no_episodes)
    simulated_time: float = 0.0
    wall_time: float = 0.0
    real_time_factor: float = 0.0
    # The share of the fusion's steps in which both Kinects tracked both
    # hands (Tracked, not Inferred): what the sensors' layout buys against
    # occlusion (nan: no step, or no fusion measured it).
    hands_tracked_share: float = float("nan")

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


def safety_figures(data, contact_model):
    """The SSM and contact figures of RunSummary from record rows.

    "Moving" is the measured joint velocity above STANDSTILL_SPEED. The
    S_p violations as the controller saw them (its perceived body) and
    against the true body (each pair's true S below the controller's S_p
    of that pair); the moving samples in which the controller had no valid
    estimate; every contact judged against ISO/TS 15066 Annex A
    (contacts.judge_contacts, with contact_model a ContactModel).
    """
    t = data[:, _C["time"]]
    moving = data[:, _C["max_joint_speed"]] > STANDSTILL_SPEED
    separation = data[:, _C["separation"]]
    finite = np.isfinite(separation)
    violation = (data[:, _C["ssm_violation"]] > 0.5) & moving
    true_margin = data[:, _C["true_ssm_margin"]]
    known = moving & np.isfinite(true_margin)
    true_violation = known & (true_margin < 0)
    unknown = moving & (data[:, _C["ssm_unknown"]] > 0.5)
    contact = (data[:, _C["clearance"]] <= 0.0) & moving
    contacts = judge_contacts(data, contact_model)
    return {
        "min_separation": float(np.min(separation[finite]))
        if np.any(finite) else float("inf"),
        "ssm_violations": _count_and_seconds(t, violation),
        "true_ssm_violations": _count_and_seconds(t, true_violation),
        "unknown_while_moving": _count_and_seconds(t, unknown),
        "min_true_ssm_margin": float(np.min(true_margin[known]))
        if np.any(known) else float("inf"),
        "contacts_while_moving": _count_and_seconds(t, contact),
        "moving_time": float(_flag_runs(t, moving)[1]),
        "moving_share": float(np.mean(moving)) if len(t) else 0.0,
        "contacts": contacts,
        "max_contact_speed": max(
            [c["peak_relative_speed"] for c in contacts], default=0.0),
        **contact_counts(contacts),
    }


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


def summarize(log, contact_model, scenario_name="", collaboration="",
              seed=0, safety_mode=""):
    """Cycle times, waits and safety figures from a CycleLog's records.

    A cycle starts when the operator begins "take A" and ends when both
    agents have finished it: the operator "check and deliver", the robot
    "home". Only cycles that both finished are reported. contact_model:
    see safety_figures.
    """
    data = log.array()
    cycles = _finished_cycles(data)
    t = data[:, _C["time"]]
    reason = data[:, _C["stop_reason"]]
    blind = (reason == StopReason.SKELETON_INVALID) | \
        (reason == StopReason.SKELETON_STALE)
    # Before the operator is first seen the controller is blind by design.
    seen = np.flatnonzero(~blind)
    first_seen = t[seen[0]] if len(seen) else np.inf
    distance = data[:, _C["min_distance"]]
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
        protective_stops=_count_and_seconds(
            t, reason == StopReason.TOO_CLOSE),
        fail_closed_stops=_count_and_seconds(t, blind & (t > first_seen)),
        max_path_deviation=float(deviation[worst]) if len(t) else 0.0,
        max_path_deviation_operation=ROBOT_OPERATIONS[worst_op]
        if worst_op >= 0 else "idle",
        ssm_stops=_count_and_seconds(t, reason == StopReason.SEPARATION),
        task_progress=_operations_done(data),
        safety_mode=safety_mode,
        **safety_figures(data, contact_model),
    )


def _operations_done(data):
    """How many robot operations (pick, place, home) the records saw end:
    each (cycle, operation) left for another."""
    robot = data[:, [_C["robot_cycle"], _C["robot_operation"]]]
    left = np.any(np.diff(robot, axis=0) != 0, axis=1)
    return int(np.count_nonzero(left & (robot[:-1, 1] >= 0)))


def completed_cycles(log):
    """How many cycles both agents have finished so far (the cycles alone,
    not the safety figures: it runs every simulated second)."""
    return len(_finished_cycles(log.array()))


# What an S_p violation means under each safety mode.
_VIOLATION_MEANING = {
    "paper": "measured, not enforced in paper mode",
    "ssm": "the SSM layer failed: each is a defect",
    "pfl": "allowed where contact is: a contact beyond Annex A's limits is "
           "the defect",
}


def format_verdict(summary):
    """The lines a safety engineer reads first: the mode, the worst true
    clearance, the contacts (those beyond Annex A's limits, those with the
    head), the S_p violations by the perceived and by the true body and
    what they mean, the moving samples without an estimate, how much the
    arm moved."""
    violations = summary.ssm_violations
    true = summary.true_ssm_violations
    unknown = summary.unknown_while_moving
    meaning = _VIOLATION_MEANING.get(summary.safety_mode, "")
    driven = sum(1 for c in summary.contacts if c["robot_driven"])
    return [
        f"safety (mode {summary.safety_mode or '?'}):",
        f"  worst true clearance        {_metres(summary.min_clearance)}   "
        "(body to robot; <= 0: touching)",
        f"  contacts the robot drove    {driven:8d}     "
        f"({summary.contacts_above_limits['count']} beyond Annex A's "
        f"limits, {summary.head_contacts['count']} with the head; "
        f"{len(summary.contacts) - driven} more it did not move into)",
        f"    beyond at relative speed  "
        f"{summary.relative_speed_above_limits['count']:8d}     "
        "(the body's own motion into the robot included)",
        f"  S_p violations while moving {violations['count']:8d}     "
        f"({violations['seconds']:.2f} s, perceived body; {meaning})",
        f"    against the true body     {true['count']:8d}     "
        f"({true['seconds']:.2f} s; least true S - S_p "
        f"{_metres(summary.min_true_ssm_margin).strip()})",
        f"  moving without an estimate  {unknown['count']:8d}     "
        f"({unknown['seconds']:.2f} s: blind, stale or overrun)",
        f"  arm moving                  {100 * summary.moving_share:8.0f} %"
        f"   of {summary.simulated_time:.1f} s",
        f"  both Kinects track the hands{_percent(summary.hands_tracked_share)}"
        "   of the fusion's frames (Tracked, not Inferred)",
    ]


def _percent(share):
    """A share of the summary as a percentage; none where nothing was
    measured."""
    return f"{100 * share:8.0f} %" if math.isfinite(share) else \
        f"{'none':>8s}  "


def _metres(distance):
    """A distance of the summary; none where there was nothing to measure
    (no true body: a real cell's trackers)."""
    return f"{distance:8.3f} m" if math.isfinite(distance) else \
        f"{'none':>8s}  "


def _episodes(label, episodes, more=""):
    """A summary line of a {count, seconds} figure."""
    return (f"{label:29s} {episodes['count']:8d}   "
            f"({episodes['seconds']:.2f} s in total{more})")


def format_summary(summary):
    """The run summary as a person reads it: the safety verdict first,
    then the cycles and the figures."""
    lines = [f"scenario {summary.scenario} ({summary.collaboration}), seed "
             f"{summary.seed}", "", *format_verdict(summary), "",
             f"{'cycle':>5s} {'start [s]':>10s} {'time [s]':>9s} "
             f"{'human end':>10s} {'robot end':>10s}  waits"]
    for c in summary.cycles:
        waits = [f"operator before {k} {v:.1f} s"
                 for k, v in c["human_waits"].items()]
        waits += [f"robot before {k} {v:.1f} s"
                  for k, v in c["robot_waits"].items()]
        lines.append(f"{c['index'] + 1:5d} {c['start']:10.2f} "
                     f"{c['time']:9.2f} {c['human_end']:10.2f} "
                     f"{c['robot_end']:10.2f}  {'; '.join(waits) or '-'}")
    lines += [
        "",
        f"mean cycle time               {summary.mean_cycle_time:8.2f} s"
        if summary.cycles else
        f"mean cycle time               no cycle completed in "
        f"{summary.simulated_time:.1f} s",
        f"min control-point distance    "
        f"{summary.min_control_point_distance:8.3f} m",
        f"min true clearance            {_metres(summary.min_clearance)}",
        _episodes("protective stops", summary.protective_stops),
        _episodes("fail-closed stops (blind)", summary.fail_closed_stops),
        f"min separation S (controller) {summary.min_separation:8.3f} m",
        _episodes("S_p violations while moving", summary.ssm_violations),
        _episodes("contacts while moving", summary.contacts_while_moving,
                  f", fastest {summary.max_contact_speed:.2f} m/s"),
        _episodes("SSM stops", summary.ssm_stops),
        f"largest path deviation        "
        f"{summary.max_path_deviation * 1000:8.1f} mm "
        f"(during {summary.max_path_deviation_operation})",
        f"simulated / wall time         {summary.simulated_time:8.1f} s / "
        f"{summary.wall_time:.1f} s = {summary.real_time_factor:.2f}x "
        "real time",
    ]
    for c in summary.contacts:
        lines.append(_contact_line(c))
    return "\n".join(lines)


def _contact_line(c):
    """One contact of the summary: when, what touched what, how it was
    judged."""
    where = (f"  contact at t = {c['time']:.2f} s, {c['body_capsule']} "
             f"({c['region']}) and {c['robot_capsule']}, {c['class']}")
    if not c["robot_driven"]:
        return f"{where}: the robot did not move into it (not judged)"
    verdict = "within" if c["within_limits"] else "BEYOND"
    return (f"{where}: robot {c['robot_speed']:.2f} m/s, relative "
            f"{c['peak_relative_speed']:.2f} m/s (limit "
            f"{c['speed_limit']:.2f}), {c['force']:.0f} N (limit "
            f"{c['force_limit']:.0f}), {c['pressure']:.0f} N/cm^2 (limit "
            f"{c['pressure_limit']:.0f}), m_R {c['robot_mass']:.2f} kg: "
            f"{verdict} Annex A's limits")
