"""What several system tests share: the long tier's switch, the seeds of
the randomized sweeps, whole-cell runs made once per process, and the
command line run in the test's own process.

HRC_CELL_LONG=1 runs the long tier: 20 seeds in the sweeps (6 by
default) and the campaigns that are skipped otherwise.
HRC_CELL_SEED_SHARE=K/N runs the K-th of N shares of the sweeps' seeds
(every N-th from the K-th): tools/test deals them between the two Drake
flavours it runs side by side, so that the two together cover every seed
once and each binding runs half the seeds' simulations."""

import contextlib
import functools
import io
import os
from pathlib import Path

from pydrake.systems.analysis import Simulator

from cell.assembly.diagram import build_cell
from cell.assembly.scenario import load_scenario
from cell.assembly.simulation import simulate
from cell.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
LONG = os.environ.get("HRC_CELL_LONG") == "1"
LONG_ONLY = "the long tier (HRC_CELL_LONG=1)"


def seed_share(text):
    """(K, N) of HRC_CELL_SEED_SHARE's 'K/N', 0 <= K < N, or a ValueError
    that names the variable."""
    try:
        share, shares = (int(part) for part in text.split("/"))
    except ValueError:
        share = shares = None
    if shares is None or not 0 <= share < shares:
        raise ValueError(f"HRC_CELL_SEED_SHARE={text!r}: expected K/N with "
                         f"0 <= K < N, e.g. 0/2")
    return share, shares


ALL_SEEDS = range(1, 21) if LONG else range(1, 7)
SHARE, SHARES = seed_share(os.environ.get("HRC_CELL_SEED_SHARE", "0/1"))
SEEDS = ALL_SEEDS[SHARE::SHARES]


def run_window(path, seconds, *overrides):
    """(summary, records) of `seconds` of diagrams/`path` with the
    `overrides`, simulated now (for tests that need a run of their own)."""
    scenario = load_scenario(ROOT / "diagrams" / path, list(overrides))
    run = simulate(scenario, duration=seconds)
    return run.summary, run.cell.monitor.log(run.context).array()


def started_cell(path, *overrides):
    """(scenario, cell, simulator, root context) of diagrams/`path` with
    the `overrides`, initialized at t = 0, for a test to step itself."""
    scenario = load_scenario(ROOT / "diagrams" / path, list(overrides))
    cell = build_cell(scenario)
    simulator = Simulator(cell.diagram)
    context = simulator.get_mutable_context()
    cell.initialize(context)
    return scenario, cell, simulator, context


@functools.cache
def window(path, seconds, *overrides):
    """run_window's result, made once per process and shared (read-only:
    the records are not to be changed)."""
    summary, records = run_window(path, seconds, *overrides)
    records.setflags(write=False)
    return summary, records


@functools.cache
def paper_cycle(mode, *overrides):
    """(scenario, summary, records, layout) of one cycle of the paper's
    `mode` cell (responsive or sequential), made once per process."""
    scenario = load_scenario(ROOT / "diagrams" / f"{mode}.yaml",
                             list(overrides))
    run = simulate(scenario, cycles=1)
    records = run.cell.monitor.log(run.context).array()
    records.setflags(write=False)
    return scenario, run.summary, records, run.cell.layout


def command_line(*argv):
    """(exit status, stderr) of `hrc-cell ARGV` run by its main() in this
    process (its stdout dropped): argparse's refusals exit, the commands
    return."""
    stderr = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), \
            contextlib.redirect_stderr(stderr):
        try:
            status = main(list(argv))
        except SystemExit as e:
            status = e.code
    return status, stderr.getvalue()
