"""Benchmarks of every component, in one table: per-step costs in
microseconds (median and p99) and real-time factors, measured in the same
run so their ratios can be compared on a noisy machine."""

import dataclasses
import importlib.metadata
import json
import os
from pathlib import Path
import platform
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from scipy.spatial import cKDTree

from cell.assembly.diagram import build_cell
from cell.control.controller import PotentialFieldController
from cell.control.equations import nearest_joints
from cell.core.geometry import segment_grid
from cell.core.rates import CONTROL_PERIOD, KINECT_PERIOD
from cell.core.scheduling import RECOMMENDED_PRIORITY
from cell.core.skeleton import body_capsules
from cell.experiments.profiling import SystemProfile, profiled_systems
from cell.human.operator import OperatorModel
from cell.perception.fusion import SkeletonFusion
from cell.perception.human_motion import FilterState, HumanState, kalman_step
from cell.perception.kinect import KinectSensor
from cell.robot.kinematics import ArmKinematics
from cell.robot.models import station_layout
from cell.robot.ur3_station import (
    Ur3Station,
    make_control_plant,
    set_station_configuration,
)


def _time_in_turns(functions, repeats):
    """Median and p99 of one call [us] of each function, after one untimed
    call each (a first call loads the compiled kernels it uses: 0.3-0.9 s,
    which would be the p99 of a short run), called in turns (call i of
    each, then call i + 1 of each), so that they meet the same moments of
    a busy machine: [(median, p99)] in their order."""
    for function in functions:
        function(0)
    samples = np.empty((len(functions), repeats))
    for i in range(repeats):
        for k, function in enumerate(functions):
            start = time.perf_counter()
            function(i)
            samples[k, i] = time.perf_counter() - start
    return [(float(np.median(row) * 1e6), float(np.percentile(row, 99) * 1e6))
            for row in samples]


def _time_calls(function, repeats):
    """(median, p99) of one call of `function` [us] (_time_in_turns)."""
    return _time_in_turns([function], repeats)[0]


def _numpy_closest_points(p1, q1, p2, q2):
    """The segment-segment closest points (Ericson §5.1.9) as numpy
    broadcasts, without the degenerate cases: the baseline that the
    compiled cell.core.geometry.closest_pair is measured against."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e = np.sum(d1 * d1, axis=-1), np.sum(d2 * d2, axis=-1)
    b, c, f = (np.sum(d1 * d2, axis=-1), np.sum(d1 * r, axis=-1),
               np.sum(d2 * r, axis=-1))
    s = np.clip((b * f - c * e) / np.maximum(a * e - b * b, 1e-12), 0, 1)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1),
                 np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0, 1)
    gap = p1 + d1 * s[..., None] - p2 - d2 * t[..., None]
    return np.sqrt(np.sum(gap * gap, axis=-1)), s, t


def _real_time_factors(cases, repeats=3):
    """Simulated over wall time of each case (diagram, initialize,
    duration [simulated s]), the best of `repeats` runs: the least
    disturbed one on a shared machine (a neighbour's load only ever slows
    a run down). The cases take turns, so that a burst of load spreads
    over all of them instead of deciding one ratio."""
    best = [0.0] * len(cases)
    for _ in range(repeats):
        for k, (diagram, initialize, duration) in enumerate(cases):
            simulator = Simulator(diagram)
            context = simulator.get_mutable_context()
            initialize(context)
            simulator.Initialize()
            start = time.perf_counter()
            simulator.AdvanceTo(duration)
            best[k] = max(best[k], duration / (time.perf_counter() - start))
    return best


# Empty Python systems beside the station, each updating at every plant
# step: 11 at the CB3's 125 Hz make about as many Python callbacks as the
# full cell makes per simulated second (about 1350: the profile's calls/s
# column), without any of their work and without adding event instants.
CALLBACK_FLOOR_SYSTEMS = 11


class _EmptyUpdate(LeafSystem):
    """A Python system whose periodic update does nothing: what Drake's call
    into a Python callback costs, without the callback's work."""

    def __init__(self, period):
        super().__init__()
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=period, offset_sec=0.0, update=self._Update)

    def _Update(self, context, discrete_state):
        pass


def machine():
    """One line naming the machine and the Drake build."""
    import pydrake.common
    binder = getattr(pydrake.common, "_binder", "pybind11")
    return (f"{platform.processor() or platform.machine()}, "
            f"{os.cpu_count()} cores, Python {platform.python_version()}, "
            f"drake {importlib.metadata.version('drake')} ({binder})")


def run_benchmarks(scenario, repeats=1000, cell_seconds=10.0,
                   plant_seconds=5.0, build_repeats=3):
    """Returns a list of rows {name, median_us, p99_us, rtf, budget}."""
    rng = np.random.default_rng(0)
    directives = scenario.resolve(scenario.model_directives)
    control_plant = make_control_plant(directives)
    layout = station_layout(control_plant)
    cell = build_cell(scenario)
    q_home = cell.q_home
    configurations = q_home + rng.uniform(-0.3, 0.3, (repeats, 6))

    kinematics = ArmKinematics(control_plant)
    rows = [dict(name="kinematics (9 points, all Jacobians)",
                 **dict(zip(("median_us", "p99_us"), _time_calls(
                     lambda i: kinematics.evaluate(configurations[i]),
                     repeats))))]

    # A moment of the cycle with the operator's hand near the robot.
    operator = OperatorModel(scenario.operator, layout, "responsive",
                             scenario.seed)
    truth = operator.skeleton_at([0, 2, 0.0, 0], 0.6)
    body = body_capsules(truth)
    robot = cell.station.GetOutputPort("robot_geometry").Eval(
        cell.station.GetMyContextFromRoot(cell.diagram.CreateDefaultContext()))
    sensor = KinectSensor(scenario.kinects[0], 0, scenario.seed)
    frames = [KinectSensor(k, i, scenario.seed).measure(
        truth, body, robot, np.random.default_rng(i), 0.0, 0.0)[0]
        for i, k in enumerate(scenario.kinects)]
    rows.append(dict(name="Kinect step (errors, FOV, occlusion)",
                     budget_us=KINECT_PERIOD * 1e6, **dict(zip(
                         ("median_us", "p99_us"), _time_calls(
                             lambda i: sensor.measure(
                                 truth, body, robot,
                                 np.random.default_rng(i), 0.0, 0.0),
                             repeats)))))

    fusion = SkeletonFusion(scenario.fusion,
                            [k.pose() for k in scenario.kinects])
    state = fusion.CreateDefaultContext().get_abstract_state(0).get_value()
    state = fusion.fuse(state, frames, 0.0)
    rows.append(dict(name="fusion step (2 skeletons)",
                     budget_us=KINECT_PERIOD * 1e6, **dict(zip(
                         ("median_us", "p99_us"), _time_calls(
                             lambda i: fusion.fuse(state, frames, 0.0),
                             repeats)))))

    fused = state.fused
    reference = cell.sequencer.GetOutputPort("reference").Eval(
        cell.sequencer.GetMyContextFromRoot(
            cell.diagram.CreateDefaultContext()))
    # The plain update, the same with speed and separation monitoring
    # against the robot's capsules (ssm mode: S, S_p per pair and the
    # speed scale), and with the shield (pfl mode: each pair's
    # permissible contact speed and clamping class against the cell's
    # fixed boxes as well), timed in turns, so that the machine's
    # slower and faster moments fall on all three alike and the shield's
    # cost is their difference in one run.
    human = kalman_step(
        FilterState(HumanState.invalid(), np.zeros((15, 2, 2)),
                    np.full(15, -np.inf)), fused, 10.0, 1.0, 0.5).human
    controllers = {"controller update (eqs. 1-4)": (
        PotentialFieldController(scenario.avoidance, control_plant), None)}
    for name, mode in (("controller update with SSM", "ssm"),
                       ("controller update with the shield (pfl)", "pfl")):
        controllers[name] = (PotentialFieldController(
            scenario.avoidance, control_plant,
            dataclasses.replace(scenario.safety, mode=mode),
            cell.station.capsules, scenario.robot.speedj_acceleration,
            fixed_boxes=cell.station.fixed_boxes,
            force_limit=scenario.robot.force_limit), human)
    timings = _time_in_turns([
        lambda i, controller=controller, human=human: controller.compute(
            fused.stamp, fused, configurations[i], np.zeros(6), reference,
            human=human) for controller, human in controllers.values()],
        repeats)
    for name, (median_us, p99_us) in zip(controllers, timings):
        rows.append(dict(name=name, budget_us=CONTROL_PERIOD * 1e6,
                         median_us=median_us, p99_us=p99_us))
    rows.append(dict(name="  the shield's cost over the plain update",
                     median_us=timings[2][0] - timings[0][0]))

    # The paper's knnsearch for 9 points against 15 joints: numpy's
    # vectorized search and SciPy's k-d tree against the compiled loop the
    # controller uses.
    points = kinematics.evaluate(q_home).points

    def vectorized(i):
        d = np.linalg.norm(points[:, None] - fused.positions[None], axis=2)
        return np.argmin(d, axis=1)
    rows.append(dict(name="nearest joints, vectorized (9 x 15)", **dict(
        zip(("median_us", "p99_us"), _time_calls(vectorized, repeats)))))
    rows.append(dict(name="nearest joints, SciPy k-d tree", **dict(
        zip(("median_us", "p99_us"), _time_calls(
            lambda i: cKDTree(fused.positions).query(points), repeats)))))
    rows.append(dict(name="nearest joints, compiled (numba)", **dict(
        zip(("median_us", "p99_us"), _time_calls(
            lambda i: nearest_joints(points, fused.positions), repeats)))))
    # The separation's pair geometry, body capsules x robot capsules: the
    # numpy broadcast of the previous rounds against the compiled loop.
    ends = cell.controller.kinematics.evaluate(q_home).capsule_ends
    pairs = f"({len(body.radii)} x {len(ends)})"
    rows.append(dict(name=f"capsule pairs {pairs}, numpy", **dict(zip(
        ("median_us", "p99_us"), _time_calls(
            lambda i: _numpy_closest_points(
                body.starts[:, None], body.ends[:, None],
                ends[None, :, 0], ends[None, :, 1]), repeats)))))
    rows.append(dict(name=f"capsule pairs {pairs}, compiled (numba)",
                     **dict(zip(("median_us", "p99_us"), _time_calls(
                         lambda i: segment_grid(body.starts, body.ends,
                                                ends[:, 0], ends[:, 1]),
                         repeats)))))

    def station_case(time_step, empty_systems=0):
        config = dataclasses.replace(scenario.robot, time_step=time_step)
        builder = DiagramBuilder()
        station = builder.AddSystem(Ur3Station(config, directives,
                                                     q_home))
        for _ in range(empty_systems):
            builder.AddSystem(_EmptyUpdate(time_step))
        diagram = builder.Build()

        def init_station(context):
            set_station_configuration(station, context, q_home)
            station_context = station.GetMyMutableContextFromRoot(context)
            station.GetInputPort("qdot_command").FixValue(station_context,
                                                          np.zeros(6))
            station.GetInputPort("gripper_command").FixValue(
                station_context, [0.085])
        return diagram, init_station, plant_seconds

    # The station at 2 ms and at the scenario's step, the full cell, and
    # the floor under "full cell / station alone": the station with as
    # many Python callbacks as the cell makes, each doing nothing.
    step = scenario.robot.time_step
    e_series_rtf, plant_rtf, cell_rtf, floor_rtf = _real_time_factors([
        station_case(0.002), station_case(step),
        (cell.diagram, cell.initialize, cell_seconds),
        station_case(step, CALLBACK_FLOOR_SYSTEMS)])
    rows.append(dict(name="UR3 station alone, 2 ms step", rtf=e_series_rtf))
    if step != 0.002:
        rows.append(dict(name=f"UR3 station alone, {step * 1e3:g} ms step",
                         rtf=plant_rtf))
    rows.append(dict(name="full cell (responsive)", rtf=cell_rtf))
    rows.append(dict(name="full cell / station alone", ratio=cell_rtf /
                     plant_rtf))
    rows.append(dict(name="full cell / station alone 2 ms",
                     ratio=cell_rtf / e_series_rtf))
    rows.append(dict(name=f"station + {CALLBACK_FLOOR_SYSTEMS / step:.0f} "
                          "empty Python updates/s", rtf=floor_rtf))
    rows.append(dict(name="  the same / station alone",
                     ratio=floor_rtf / plant_rtf))
    rows.append(dict(name="build the cell (parse, diagram)", **dict(zip(
        ("median_us", "p99_us"), _time_calls(
            lambda i: build_cell(scenario), build_repeats)))))
    return rows


def profile_cell(scenario, seconds):
    """The full cell's wall time per system over `seconds` of simulated
    time (cell/experiments/profiling.py): rows (system, share, us per simulated
    second, calls per simulated second)."""
    profile = SystemProfile()
    with profiled_systems(profile):
        cell = build_cell(scenario)
    simulator = Simulator(cell.diagram)
    cell.initialize(simulator.get_mutable_context())
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(seconds)
    return profile.table(time.perf_counter() - start, seconds)


def peak_memory_mb(scenario_path, overrides, cycles):
    """Peak resident memory [MB] of `hrc-cell simulate` running `cycles`
    cycles of a scenario, in a child process of its own."""
    command = [sys.executable, "-m", "cell.cli", "simulate",
               str(scenario_path), "--cycles", str(cycles), "-q"]
    for override in overrides:
        command += ["--set", override]
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return max(peak, before) / 1024.0       # Linux reports kB


def _start(command, banner):
    """A child `hrc-cell` process, once it has printed `banner`."""
    child = subprocess.Popen([sys.executable, "-m", "cell.cli", *command],
                             stdout=subprocess.PIPE,
                             stderr=subprocess.DEVNULL, text=True)
    line = child.stdout.readline()
    if banner not in line:
        child.kill()
        raise RuntimeError(f"{command[0]} did not start: {line}")
    return child


def real_time_rows(scenario_path, seconds, host):
    """The real-time path's rows: control-loop jitter and frame-to-command
    latency of `hrc-cell run` for `seconds` against `hrc-cell
    ur-emulator` on `host`, the Kinects in-process, then as two
    kinect-nodes over ZeroMQ; every program in a process of its own on
    this machine (a lab has the robot and the trackers elsewhere). Each
    set-up runs twice in the same bench, with real-time scheduling asked
    for (`--priority`, the default) and without (`--priority 0`), so
    that the two compare under the same load."""
    rows = []
    for networked in (False, True):
        for priority in (RECOMMENDED_PRIORITY, 0):
            result = _real_time_run(scenario_path, seconds, host, networked,
                                    str(priority))
            kinects = "2 kinect-nodes" if networked else "Kinects in-process"
            policy = result["control_loop"].get("scheduling", "")
            loop = result["control_loop"]
            for name, key, budget in (("loop jitter", "jitter", 2e-3),
                                      ("frame->speedJ", "latency", 0.1)):
                rows.append(dict(
                    name=f"RTDE run, {kinects}, {policy}: {name}",
                    median_us=loop[key]["median"] * 1e6,
                    p99_us=loop[key]["p99"] * 1e6, budget_us=budget * 1e6,
                    rtf=result["summary"]["real_time_factor"]))
    return rows


def _real_time_run(scenario_path, seconds, host, networked, priority):
    """One `hrc-cell run` against the emulator (and two kinect-nodes when
    `networked`), the emulator and the run at SCHED_FIFO `priority` (0:
    not asked); its --json document."""
    children = [_start(["ur-emulator", str(scenario_path), "--host", host,
                        "--priority", priority], "UR3 emulator")]
    options = []
    try:
        if networked:
            endpoints = [f"tcp://{host}:{port}" for port in (5901, 5902)]
            epoch = time.time() + 3.0
            children += [_start(
                ["kinect-node", str(scenario_path), "--sensor", sensor,
                 "--simulate", "--publish", where, "--epoch", str(epoch)],
                "kinect-node")
                for sensor, where in zip(("master", "slave"), endpoints)]
            options = ["--skeletons", *endpoints]
        with tempfile.TemporaryDirectory() as out:
            summary = Path(out) / "run.json"
            subprocess.run(
                [sys.executable, "-m", "cell.cli", "run", str(scenario_path),
                 "--robot", host, "-q", "--wall-time", str(seconds),
                 "--priority", priority, "--json", str(summary), *options],
                check=True, stdout=subprocess.DEVNULL)
            return json.loads(summary.read_text())
    finally:
        for child in children:
            child.terminate()
            child.wait()


def study_rows(loaded, trials, workers=None):
    """The study's throughput: its first `trials` trials (every grid cell
    in turn), run as a study runs them (lean: no log, no scene) on a
    LocalCluster of `workers` processes (default: one per core) but kept
    nowhere. Rows: each grid cell's wall time per trial (median, p99) and
    the trials an hour the cluster made, counted over its whole wall
    time."""
    from distributed import as_completed

    from cell.experiments.study import run_trial, trial_cell
    from cell.experiments.study_runner import dask_engine
    start = time.perf_counter()
    with dask_engine(workers) as client:
        n = len(client.scheduler_info()["workers"])
        futures = [client.submit(run_trial, loaded, trial, pure=False)
                   for trial in range(trials)]
        rows = [future.result() for future in as_completed(futures)]
    wall = time.perf_counter() - start
    failed = [r["error"] for r in rows if r["error"] is not None]
    if failed:
        raise RuntimeError(f"a study trial failed: {failed[0]}")
    table = []
    for cell in loaded.cells():
        label = ", ".join(f"{f}={v}" for f, v in cell) or "all"
        walls = [r["wall_time"] for r in rows
                 if trial_cell(loaded, r["trial"]) == cell]
        if walls:
            table.append(dict(
                name=f"study trial (lean), {label}",
                median_us=float(np.median(walls)) * 1e6,
                p99_us=float(np.percentile(walls, 99)) * 1e6))
    table.append(dict(name=f"study: trials an hour ({trials} trials, "
                           f"{n} workers)",
                      ratio=3600.0 * trials / wall))
    return table


def format_table(rows):
    """The benchmark rows as a text table."""
    width = max([40] + [len(row["name"]) for row in rows])
    lines = [f"{'benchmark':{width}s} {'median':>10s} {'p99':>10s} "
             f"{'budget':>10s} {'RTF':>7s}"]
    for row in rows:
        def us(key):
            return f"{row[key]:8.1f}us" if key in row else " " * 10
        rtf = (f"{row['rtf']:6.2f}x" if "rtf" in row else
               f"{row['ratio']:6.2f} " if "ratio" in row else " " * 7)
        median = f"{row['mb']:8.0f}MB" if "mb" in row else us("median_us")
        lines.append(f"{row['name']:{width}s} {median} {us('p99_us')} "
                     f"{us('budget_us')} {rtf}")
    return "\n".join(lines)
