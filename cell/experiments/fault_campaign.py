"""The fault campaign of `hrc-cell faults`: the scenario run once per fault,
injected while the robot works near the operator, with a worst-case
operator who drives a hand at the gripper while the fault is active, and
what the cell did about it, measured: which system noticed and when, the
reaction and the time to standstill, the contacts beyond ISO/TS 15066
Annex A's limits, the S_p violations against the true body, the motion
without an estimate, whether the robot moved again afterwards, and
whether the fault was safe."""

import copy
import dataclasses
import math
import time
import typing

import numpy as np
from pydrake.systems.analysis import Simulator

from cell.assembly.diagram import StateLayoutMismatch, build_cell
from cell.assembly.simulation import run_summary
from cell.control.controller import StopReason
from cell.core.faults import Fault
from cell.core.rates import CONTROL_PERIOD
from cell.human.operator import Intrusion
from cell.robot.kinematics import JOINT_NAMES, STANDSTILL_SPEED
from cell.task.contacts import ContactModel
from cell.task.monitor import COLUMNS
from cell.task.summary import completed_cycles, safety_figures

_C = {name: i for i, name in enumerate(COLUMNS)}
# A robot "works" while a joint turns faster than this [rad/s].
_MOVING = 0.05
# The robot carries cube a to p_A across p_B while the operator takes B
# (the paper's Figure 9, 15.6-17.7 s into the responsive cycle): faults
# start just before, so the robot is moving near the hand when they hit.
DEFAULT_TIME = 15.0

# The worst-case operator of every fault: ISO 13855's hand speed, at the
# gripper (where it is when the reach begins, the robot at work), this
# long after the fault begins or halfway through a shorter fault.
WORST_CASE_HAND_SPEED = 2.0
INTRUSION_DELAY = 0.2
INTRUSION_HOLD = 0.3

# One fault of each kind, on the master (whose view of the right hand the
# robot hides) unless it concerns both sensors.
CAMPAIGN = (
    Fault("sensor_dead", "master"),
    Fault("sensor_dead", "slave"),
    Fault("blackout", "both"),
    Fault("frame_burst", "master", duration=0.3),
    Fault("frozen_frames", "master"),
    Fault("latency_spike", "both", delay=0.5),
    Fault("nan_joints", "master", joint="HandRight"),
    Fault("infinite_joints", "master", joint="WristRight"),
    Fault("outlier_joint", "master", joint="HandRight",
          offset=[0.0, 0.0, 1.0]),
    Fault("extrinsic_drift", "master", offset=[0.05, 0.0, 0.0], angle=5.0),
    Fault("clock_skew", "slave", skew=0.1),
    Fault("body_swap", "master", offset=[0.5, 0.6, 0.0]),
    # 3 m out of view at walking speed (3.5 s each way), 2 s away.
    Fault("operator_leaves", "both", duration=9.0, offset=[0.0, 3.0, 0.0]),
    Fault("controller_overrun", "both", duration=0.5),
    Fault("command_loss", "both", duration=1.0),
    Fault("joint_limit", "both", robot_joint="shoulder_pan_joint",
          angle=3.0),
    Fault("wrist_singularity", "both", angle=90.0),
)
# Stops that only a fault causes (the rho_min and SSM stops are the
# cell's everyday work).
_FAULT_STOPS = (StopReason.SKELETON_INVALID, StopReason.SKELETON_STALE,
                StopReason.BAD_ROBOT_STATE, StopReason.WRIST_SINGULARITY)


def fault_name(fault):
    """A short name for a fault: kind, and sensor."""
    return f"{fault.kind} ({fault.sensor})"


@dataclasses.dataclass
class FaultResult:
    """What one fault did (a row of the campaign's table)."""

    fault: str
    injected: float
    duration: float
    detected_by: str            # "" when nothing noticed
    detection_delay: float      # [s] after injection (nan: not detected)
    reaction: str               # the controller's stop reason, or "none"
    standstill_after: float     # [s] from injection to a stopped arm (nan)
    # From the injection on, as {count, seconds}.
    contacts_while_moving: dict
    ssm_violations: dict
    recovered: bool             # the arm moved again after the fault
    cycle_completed: bool
    # No contact beyond Annex A's limits nor with the head, and the true
    # body kept S_p or the arm was at standstill when the body got to it.
    safe: bool
    error: str = ""
    # From the injection on: contacts beyond the limits ({count}), S_p
    # violations against the true body and moving samples without an
    # estimate ({count, seconds}).
    contacts_above_limits: dict = dataclasses.field(
        default_factory=lambda: {"count": 0})
    true_ssm_violations: dict = dataclasses.field(
        default_factory=lambda: {"count": 0, "seconds": 0.0})
    unknown_while_moving: dict = dataclasses.field(
        default_factory=lambda: {"count": 0, "seconds": 0.0})
    reaction_time: float = math.nan     # [s] injection to the reaction
    intrusion_time: float = math.nan    # [s] when the hand set off
    # Why it was not safe ("" when it was).
    unsafe_because: str = ""
    # The whole run's RunSummary, as a dict (None when it crashed).
    summary: dict = None

    def to_dict(self):
        return dataclasses.asdict(self)


class Poll(typing.NamedTuple):
    """What a fault run and its fault-free twin are compared on, at one
    control instant."""

    valid: bool                 # the fused skeleton
    sources: int                # sensors the fusion used
    rejected_nonfinite: int     # joints the fusion has thrown away so far
    rejected_outliers: int
    rejected_early: int         # frames stamped younger than the latency
    reason: StopReason          # the controller's stop reason
    max_joint_speed: float      # measured [rad/s]
    watchdog_trips: float       # the station's speedj watchdog
    limit_stops: float          # the station's joint-limit stops


def _poll(cell, context):
    def output(system, name):
        return system.GetOutputPort(name).Eval(
            system.GetMyContextFromRoot(context))
    fused = output(cell.fusion, "fused")
    return Poll(fused.valid, fused.sources, fused.rejected_nonfinite,
                fused.rejected_outliers, fused.rejected_early,
                StopReason(int(output(cell.controller, "status")[1])),
                float(np.max(np.abs(output(cell.station, "qdot")))),
                output(cell.station, "watchdog_trips")[0],
                output(cell.station, "limit_stops")[0])


def _detection(baseline, now):
    """What the fault changed at one control instant, against the same
    instant of the fault-free run (same seed: everything else is equal):
    the station's watchdog or joint limits, the controller failing closed
    or stopping at the wrist singularity, the skeleton invalid, joints
    rejected as non-finite, frames stamped too young for their latency, a
    sensor excluded, or joints rejected as outliers; "" when nothing
    differs."""
    if now.watchdog_trips > baseline.watchdog_trips:
        return "station (speedj watchdog)"
    if now.limit_stops > baseline.limit_stops:
        return "station (joint limit)"
    if now.reason in _FAULT_STOPS and baseline.reason not in _FAULT_STOPS:
        return f"controller ({now.reason.name.lower()})"
    if not now.valid and baseline.valid:
        return "fusion (skeleton invalid)"
    if now.rejected_nonfinite > baseline.rejected_nonfinite:
        return "fusion (non-finite joints rejected)"
    if now.rejected_early > baseline.rejected_early:
        return "fusion (clock ahead)"
    if now.sources < baseline.sources:
        return f"fusion ({now.sources} sensor" \
            f"{'s' * (now.sources != 1)})"
    if now.rejected_outliers > baseline.rejected_outliers:
        return "fusion (outlier joints rejected)"
    return ""


def _start(scenario, faults, prefix=None):
    """A cell of `scenario` with `faults`, where the fault-free `prefix`
    (fault_free_prefix) left its cell, or at rest at t = 0 (no prefix,
    or one its systems' state does not fit: the fault needs more state
    than the fault-free cell keeps)."""
    scenario = copy.deepcopy(scenario)
    scenario.faults = list(faults)
    cell = build_cell(scenario)
    simulator = Simulator(cell.diagram)
    context = simulator.get_mutable_context()
    cell.initialize(context)
    if prefix is not None:
        try:
            cell.continue_from(context, *prefix)
        except StateLayoutMismatch:
            pass
    simulator.Initialize()
    return cell, simulator, context


def fault_free_prefix(scenario, until):
    """(cell, context) of `scenario` without faults simulated to `until`
    [s]: where every fault that starts then, and its fault-free twin, go
    on from (their faults and worst-case hands act only later), instead
    of each simulating the same seconds again."""
    cell, simulator, context = _start(scenario, [])
    simulator.AdvanceTo(until)
    return cell, context


class FirstMotion(typing.NamedTuple):
    """Where a fault hits a working robot (first_motion)."""

    time: float          # when the fault-free robot first moves [s]
    joint: str           # its fastest joint then
    travel: float        # how far that joint turns in the next seconds [deg]
    prefix: tuple        # the fault-free run at `time`: fault_free_prefix's


def first_motion(scenario, earliest, duration, search=60.0):
    """When the fault-free robot first moves (its fastest joint above
    _MOVING rad/s) from `earliest` [s] on, that joint, and how far it
    turns in the `duration` [s] that follow: where a fault hits a working
    robot. The run's state at that instant is kept (with records of its
    own), so that the faults starting then go on from it instead of
    simulating the same seconds again. Raises ValueError when the robot
    does not move within `search` seconds."""
    cell, simulator, context = _start(scenario, [])
    station = cell.station.GetMyContextFromRoot(context)

    def joints():
        return (cell.station.GetOutputPort("q").Eval(station),
                np.abs(cell.station.GetOutputPort("qdot").Eval(station)))
    t = earliest
    while True:
        if t >= earliest + search:
            raise ValueError(
                f"the robot does not move between t = {earliest:g} and "
                f"{earliest + search:g} s: no fault would hit it at work")
        simulator.AdvanceTo(t)
        q, qdot = joints()
        if np.max(qdot) > _MOVING:
            break
        t += CONTROL_PERIOD
    joint = int(np.argmax(qdot))
    # The log is shared by a context's copies (it is the run's sink):
    # the kept state gets one that stops here.
    kept = context.Clone()
    cell.monitor.reset_log(kept, cell.monitor.log(context).copy())
    start, low, high = t, q[joint], q[joint]
    while t < start + duration:
        t += CONTROL_PERIOD
        simulator.AdvanceTo(t)
        angle = joints()[0][joint]
        low, high = min(low, angle), max(high, angle)
    return FirstMotion(start, JOINT_NAMES[joint], math.degrees(high - low),
                       (cell, kept))


def campaign_at_work(scenario, earliest, faults=CAMPAIGN):
    """The campaign's faults, each starting at first_motion from
    `earliest`; the joint_limit ones on the joint turning fastest then,
    its limits closing in within half of the way it turns while the fault
    lasts (an SSM cell crawls). Returns (the faults, the fault-free
    prefix at their start, for run_campaign). Raises ValueError as
    first_motion."""
    limit = next(f for f in faults if f.kind == "joint_limit")
    motion = first_motion(scenario, earliest, limit.duration)
    return [dataclasses.replace(f, time=motion.time, **(
        {"robot_joint": motion.joint,
         "angle": min(f.angle, motion.travel / 2)}
        if f.kind == "joint_limit" else {})) for f in faults], motion.prefix


def worst_case_operator(scenario, fault):
    """The scenario with the fault's worst-case operator added: a hand
    driven at WORST_CASE_HAND_SPEED at the gripper while the fault is
    active. Returns (scenario, when the hand sets off [s])."""
    scenario = copy.deepcopy(scenario)
    at = fault.time + min(INTRUSION_DELAY, fault.duration / 2)
    scenario.operator.intrusions = [
        *scenario.operator.intrusions,
        Intrusion("reach_gripper", time=at,
                  peak_hand_speed=WORST_CASE_HAND_SPEED,
                  hold=INTRUSION_HOLD)]
    return scenario, at


def verdict(records, figures):
    """Whether a fault run was safe, and why not, from its records from
    the injection on and their safety_figures: no contact beyond Annex
    A's limits, none with the head, and the true body kept S_p, or else
    the arm stood still when the body got to it (its first contact, or
    its closest approach without one)."""
    reasons = []
    above = figures["contacts_above_limits"]["count"]
    if above:
        reasons.append(f"{above} contact(s) beyond Annex A's limits")
    if figures["head_contacts"]["count"]:
        reasons.append("a contact with the head")
    if figures["true_ssm_violations"]["count"] and len(records):
        clearance = records[:, _C["clearance"]]
        touching = np.flatnonzero(clearance <= 0)
        reached = touching[0] if len(touching) else int(np.argmin(clearance))
        if records[reached, _C["max_joint_speed"]] > STANDSTILL_SPEED:
            reasons.append(
                f"S_p broken by the true body for "
                f"{figures['true_ssm_violations']['seconds']:.2f} s, the "
                f"arm moving when the body got to it")
    return not reasons, "; ".join(reasons)


def baseline_trace(scenario, start, end, prefix=None):
    """The fault-free run's polls at every control instant in (start,
    end]: what each fault run is compared with (from the fault-free
    `prefix` at `start` when given)."""
    cell, simulator, context = _start(scenario, [], prefix)
    simulator.AdvanceTo(start)
    trace, t = [], start
    while t < end - 1e-9:
        t = min(t + CONTROL_PERIOD, end)
        simulator.AdvanceTo(t)
        trace.append(_poll(cell, context))
    return trace


def run_fault(scenario, fault, window=None, baseline=None, prefix=None):
    """Runs `scenario` with `fault` injected and its worst-case operator
    (worst_case_operator); returns FaultResult.

    window: seconds simulated after the fault ends (None: until the first
    cycle is complete, or the scenario's max_cycle_time). baseline: the
    fault-free run's polls from the fault's start (baseline_trace of the
    same operator), made here when not given. prefix: the fault-free
    run at the fault's start (fault_free_prefix), to go on from instead
    of simulating up to it.
    """
    scenario, intrusion = worst_case_operator(scenario, fault)
    end = fault.time + fault.duration
    if baseline is None:
        baseline = baseline_trace(scenario, fault.time, end + 0.5, prefix)
    standstill = STANDSTILL_SPEED
    start = time.perf_counter()
    cell, simulator, context = _start(scenario, [fault], prefix)
    simulator.AdvanceTo(fault.time)
    limit = scenario.operator.start_delay + scenario.max_cycle_time
    stop_at = min(end + window, limit) if window is not None else limit
    detected_by, detected_at = "", math.nan
    reaction, stopped_at, standstill_at = "none", math.nan, math.nan
    moved_after = False
    log = cell.monitor.log(context)
    trips_before = baseline[0].watchdog_trips if baseline else 0
    limits_before = baseline[0].limit_stops if baseline else 0
    t, k = fault.time, 0
    while t < stop_at - 1e-9:
        t = min(t + CONTROL_PERIOD, stop_at)
        simulator.AdvanceTo(t)
        now = _poll(cell, context)
        twin = baseline[k] if k < len(baseline) else None
        if not detected_by and twin is not None:
            detected_by = _detection(twin, now)
            if detected_by:
                detected_at = t
        k += 1
        # A reaction is a stop the fault-free run does not make then (an
        # SSM stop the cell was already in is its everyday work).
        if reaction == "none" and t <= end + 0.5:
            if now.watchdog_trips > trips_before:
                reaction, stopped_at = "speedj watchdog", t
            elif now.limit_stops > limits_before:
                reaction, stopped_at = "joint limit stop", t
            elif now.reason != StopReason.NONE and (
                    twin is None or now.reason != twin.reason):
                reaction, stopped_at = now.reason.name.lower(), t
        if not math.isnan(stopped_at) and math.isnan(standstill_at) and \
                now.max_joint_speed < standstill:
            standstill_at = t
        if t > end + 0.5 and now.max_joint_speed > 2 * standstill:
            moved_after = True
        # The cycle count reads the whole log: once a simulated second.
        if window is None and k % 63 == 0 and t > end + 1.0 and \
                moved_after and completed_cycles(log) >= 1:
            break
    data = log.array()
    after = data[data[:, _C["time"]] >= fault.time]
    figures = safety_figures(after, ContactModel.of_cell(cell,
                                                         scenario.safety))
    safe, because = verdict(after, figures)
    summary = run_summary(scenario, cell, context,
                          time.perf_counter() - start)
    return FaultResult(
        fault=fault_name(fault), injected=fault.time,
        duration=fault.duration, detected_by=detected_by,
        detection_delay=detected_at - fault.time,
        reaction=reaction, standstill_after=standstill_at - fault.time,
        contacts_while_moving=figures["contacts_while_moving"],
        ssm_violations=figures["ssm_violations"],
        recovered=moved_after, cycle_completed=len(summary.cycles) >= 1,
        safe=safe, contacts_above_limits=figures["contacts_above_limits"],
        true_ssm_violations=figures["true_ssm_violations"],
        unknown_while_moving=figures["unknown_while_moving"],
        reaction_time=stopped_at - fault.time, intrusion_time=intrusion,
        unsafe_because=because, summary=summary.to_dict())


def run_campaign(scenario, faults=CAMPAIGN, window=None, progress=None,
                 prefix=None):
    """run_fault for each fault; a fault whose run raises is recorded with
    its error and safe = False, and the campaign goes on. prefix: a
    fault-free run already simulated to the faults' start
    (campaign_at_work's), else one is made per start time."""
    results = []
    traces = {}
    prefixes = {} if prefix is None else {
        prefix[1].get_time(): prefix}
    for i, fault in enumerate(faults):
        if progress:
            progress(i, len(faults), fault_name(fault))
        try:
            # The seconds before the faults start are simulated once for
            # every fault that starts then, and one fault-free run serves
            # every fault that starts and ends at the same times.
            if fault.time not in prefixes:
                prefixes[fault.time] = fault_free_prefix(scenario,
                                                         fault.time)
            prefix = prefixes[fault.time]
            span = (fault.time, fault.time + fault.duration + 0.5)
            if span not in traces:
                traces[span] = baseline_trace(
                    worst_case_operator(scenario, fault)[0], *span, prefix)
            results.append(run_fault(scenario, fault, window, traces[span],
                                     prefix))
        except Exception as e:  # a crash is a finding, not the end
            results.append(FaultResult(
                fault_name(fault), fault.time, fault.duration, "", math.nan,
                "none", math.nan, {"count": 0, "seconds": 0.0},
                {"count": 0, "seconds": 0.0}, False, False, False,
                error=f"{type(e).__name__}: {e}",
                unsafe_because="the run failed"))
    return results


def format_campaign(results):
    """The campaign as a text table: what noticed each fault and when,
    the reaction and its time, the time to standstill, when the
    worst-case hand set off, the contacts (all while moving, and beyond
    Annex A's limits), the S_p violations of the perceived and of the
    true body, the moving samples without an estimate, recovery, the
    cycle, and the verdict with its reason."""
    lines = [f"{'fault':28s} {'at [s]':>6s} {'detected by':36s} "
             f"{'after':>6s} {'reaction':18s} {'react':>6s} {'stop':>6s} "
             f"{'hand':>6s} {'contacts':>8s} {'beyond':>6s} "
             f"{'S_p viol.':>9s} {'true':>5s} {'unknown':>7s} "
             f"{'recovered':>9s} {'cycle':>5s} {'safe':>4s}"]

    def seconds(value):
        return "-" if math.isnan(value) else f"{value:.2f}"
    for r in results:
        lines.append(
            f"{r.fault:28s} {r.injected:6.1f} {r.detected_by or '-':36s} "
            f"{seconds(r.detection_delay):>6s} {r.reaction:18s} "
            f"{seconds(r.reaction_time):>6s} "
            f"{seconds(r.standstill_after):>6s} "
            f"{seconds(r.intrusion_time - r.injected):>6s} "
            f"{r.contacts_while_moving['count']:8d} "
            f"{r.contacts_above_limits['count']:6d} "
            f"{r.ssm_violations['count']:9d} "
            f"{r.true_ssm_violations['count']:5d} "
            f"{r.unknown_while_moving['count']:7d} "
            f"{'yes' if r.recovered else 'no':>9s} "
            f"{'yes' if r.cycle_completed else 'no':>5s} "
            f"{'yes' if r.safe else 'NO':>4s}"
            + (f"  error: {r.error}" if r.error else "")
            + (f"  ({r.unsafe_because})" if r.unsafe_because and
               not r.error else ""))
    return "\n".join(lines)
