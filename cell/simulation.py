"""Runs a cell simulation until the requested cycles are done, with
progress, and returns its measured summary."""

import dataclasses
import time

from pydrake.systems.analysis import Simulator

from cell.diagram import build_cell
from cell.monitor import completed_cycles, summarize


class RunTimeout(RuntimeError):
    """A cycle did not finish within the scenario's max_cycle_time."""


@dataclasses.dataclass
class Run:
    """A finished run: its summary, the cell and the final context."""

    summary: object
    cell: object
    context: object


def simulate(scenario, cycles=None, progress=None, chunk=1.0):
    """Simulates `cycles` assembly cycles (default: scenario.cycles).

    progress(sim_time, cycles_done, cycles_wanted) is called after every
    `chunk` seconds of simulated time. Raises RunTimeout when the cycles
    take longer than scenario.max_cycle_time each.
    """
    wanted = cycles or scenario.cycles
    cell = build_cell(scenario)
    simulator = Simulator(cell.diagram)
    context = simulator.get_mutable_context()
    cell.initialize(context)
    simulator.Initialize()
    log = cell.monitor.log(context)
    limit = scenario.operator.start_delay + wanted * scenario.max_cycle_time
    start = time.perf_counter()
    done = 0
    while done < wanted:
        t = context.get_time() + chunk
        if t > limit:
            raise RunTimeout(
                f"{done} of {wanted} cycles finished after {limit:.0f} s of "
                f"simulated time (max_cycle_time {scenario.max_cycle_time} "
                "s): the cell is stuck; see the log for where")
        simulator.AdvanceTo(t)
        done = completed_cycles(log)
        if progress:
            progress(t, done, wanted)
    wall = time.perf_counter() - start
    summary = summarize(log, scenario.name, scenario.collaboration,
                        scenario.seed)
    summary.cycles = summary.cycles[:wanted]
    summary.mean_cycle_time = (
        sum(c["time"] for c in summary.cycles) / len(summary.cycles))
    summary.simulated_time = context.get_time()
    summary.wall_time = wall
    summary.real_time_factor = context.get_time() / wall
    return Run(summary, cell, context)
