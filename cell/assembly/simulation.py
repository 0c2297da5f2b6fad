"""Runs a cell simulation until the requested cycles are done, with
progress, and returns its measured summary."""

import dataclasses
from pathlib import Path
import time

from pydrake.systems.analysis import Simulator

from cell.assembly.diagram import build_cell
from cell.assembly.scenario import dump_scenario
from cell.logs.mcap_file import McapLog, TeeLog
from cell.logs.visualization import REPLAY_FRAMES_PER_SECOND, html_replay
from cell.task.contacts import ContactModel
from cell.task.summary import completed_cycles, summarize


class RunTimeout(RuntimeError):
    """A cycle did not finish within the scenario's max_cycle_time."""


@dataclasses.dataclass
class Run:
    """A finished run: its summary, the cell and the final context."""

    summary: object
    cell: object
    context: object


def simulate(scenario, cycles=None, progress=None, chunk=1.0, log_path=None,
             meshcat=None, html_path=None, realtime=False, duration=None,
             recording=None, go_home=False, skeletons=None, live=None,
             wall_time=None, stop_requested=None):
    """Simulates `cycles` assembly cycles (default: scenario.cycles).

    progress(sim_time, cycles_done, cycles_wanted) is called after every
    `chunk` seconds of simulated time. log_path: write an MCAP log there;
    meshcat: draw the run in this Meshcat (live); html_path: record the
    drawing and write it as a self-contained HTML replay (needs meshcat);
    realtime: pace the simulation at wall-clock speed (for watching);
    duration: stop after this much simulated time even if the cycles are
    not done (their summary then lists only the finished ones);
    recording: replay this replay.Recording instead of simulating the
    operator and the Kinects; go_home: a robot over RTDE that is not at
    home is moved there (else refused); skeletons: FrameReceivers of
    networked Kinects (body_stream.py) instead of the simulated ones;
    live: a live_view.FoxgloveLiveView to serve the log's channels on (as
    they are made; the caller closes it); wall_time: stop after this many
    wall-clock seconds (a real-time run's limit); stop_requested(): checked
    every `chunk`, True ends the run there (Ctrl-C or SIGTERM).
    Raises RunTimeout when the cycles take longer than
    scenario.max_cycle_time each. The log is closed (readable) whatever
    happens.
    """
    wanted = cycles or scenario.cycles
    log = McapLog(log_path, dump_scenario(scenario)) if log_path else None
    sink = log if live is None else TeeLog(log, live)
    try:
        cell = build_cell(scenario, log=sink, meshcat=meshcat,
                          recording=recording, go_home=go_home,
                          skeletons=skeletons)
        simulator = Simulator(cell.diagram)
        if realtime:
            simulator.set_target_realtime_rate(1.0)
        context = simulator.get_mutable_context()
        cell.initialize(context)
        if html_path:
            meshcat.StartRecording(
                frames_per_second=REPLAY_FRAMES_PER_SECOND,
                set_visualizations_while_recording=bool(realtime))
        simulator.Initialize()
        monitor_log = cell.monitor.log(context)
        limit = scenario.operator.start_delay + \
            wanted * scenario.max_cycle_time
        start = time.perf_counter()
        done = 0
        while done < wanted:
            if stop_requested is not None and stop_requested():
                break
            if duration is not None and context.get_time() >= duration:
                break
            if wall_time is not None and \
                    time.perf_counter() - start >= wall_time:
                break
            t = context.get_time() + chunk
            if duration is not None:
                t = min(t, duration)
            if t > limit:
                raise RunTimeout(
                    f"{done} of {wanted} cycles finished after {limit:.0f} s"
                    f" of simulated time (max_cycle_time "
                    f"{scenario.max_cycle_time} s): the cell is stuck; see "
                    "the log for where")
            simulator.AdvanceTo(t)
            done = completed_cycles(monitor_log)
            if progress:
                progress(t, done, wanted)
        wall = time.perf_counter() - start
    finally:
        if log is not None:
            log.close()
    if html_path:
        meshcat.StopRecording()
        cell.drawer.draw_trace()
        meshcat.PublishRecording()
        Path(html_path).write_text(html_replay(meshcat, scenario.name))
    return Run(run_summary(scenario, cell, context, wall, wanted), cell,
               context)


def run_summary(scenario, cell, context, wall, cycles=None):
    """The RunSummary of a cell's run so far (its first `cycles` cycles,
    default all), `wall` [s] its wall time."""
    summary = summarize(cell.monitor.log(context),
                        ContactModel.of_cell(cell, scenario.safety),
                        scenario.name, scenario.collaboration, scenario.seed,
                        scenario.safety.mode)
    summary.cycles = summary.cycles[:cycles]
    summary.mean_cycle_time = (
        sum(c["time"] for c in summary.cycles) / len(summary.cycles)
        if summary.cycles else float("nan"))
    summary.simulated_time = context.get_time()
    summary.wall_time = wall
    summary.real_time_factor = context.get_time() / wall
    summary.hands_tracked_share = cell.fusion.hands_tracked_share(
        cell.fusion.GetMyContextFromRoot(context))
    return summary


def requested_span(scenario, cycles=None, duration=None):
    """The simulated seconds a run is asked for: `duration`, or what its
    cycles take at the operator's nominal phase durations (an estimate:
    waits and stops make a cycle longer)."""
    if duration is not None:
        return duration
    nominal = float(scenario.operator.durations.as_array().sum())
    return scenario.operator.start_delay + (cycles or scenario.cycles) * \
        nominal


def warm_up(scenario, seconds=1.0):
    """Simulates `seconds` of the scenario's cell, robot and Kinects
    simulated, and discards it: the cell's compiled kernels (numba) are
    then loaded from their cache, or compiled on a fresh install, before a
    real-time program starts, whose first control periods would otherwise
    stall for that long (UR's watchdog stops the robot after 100 ms).
    Returns the wall time it took [s]."""
    start = time.perf_counter()
    simulated = dataclasses.replace(scenario, robot=dataclasses.replace(
        scenario.robot, interface="sim"))
    simulate(simulated, duration=seconds)
    return time.perf_counter() - start
