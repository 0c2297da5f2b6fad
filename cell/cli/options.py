"""What the commands share: the argument types, the scenario options, the
scenario loading with overrides, the progress bar, the log, Meshcat and
Foxglove set-up, and strict JSON output."""

import argparse
import json
import math
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parents[2]
DIAGRAMS = ROOT / "diagrams"
# Foxglove's default WebSocket port (the SDK loads only for --foxglove).
DEFAULT_FOXGLOVE_PORT = 8765


def positive(text):
    """argparse type: a finite number above zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(
            f"must be a finite number above 0, not {text}")
    return value


def count(minimum):
    """argparse type: an integer of at least `minimum`."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"not an integer: {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(
                f"must be at least {minimum}, not {value}")
        return value
    return parse


def optional_scenario(p):
    """The scenario argument, defaulting to the paper's responsive cell."""
    p.add_argument("scenario", nargs="?",
                   default=str(DIAGRAMS / "responsive.yaml"),
                   help="scenario YAML (default: the paper's "
                        "responsive cell, diagrams/responsive.yaml)")

def foxglove_option(p):
    """--foxglove [PORT]: the live view of the log's channels."""
    p.add_argument("--foxglove", nargs="?", type=count(0),
                   const=DEFAULT_FOXGLOVE_PORT, metavar="PORT",
                   help="serve the log's channels live to the Foxglove "
                        "app (WebSocket on 127.0.0.1, default port "
                        f"{DEFAULT_FOXGLOVE_PORT}; 0: any free one), "
                        "at real-time speed")

def engine_options(p):
    """--workers or --scheduler: where a study's or a search's trials
    run."""
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(1), metavar="N",
                       help="worker processes of the local cluster "
                            "(default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler, e.g. "
                            "tcp://127.0.0.1:8786")


def scenario_options(p, cycles=True):
    """--seed, --cycles (where `cycles`), --set and -q."""
    p.add_argument("--seed", type=count(0),
                   help="override the scenario seed (default: the "
                        "scenario's `seed`)")
    if cycles:
        p.add_argument("--cycles", type=count(1),
                       help="assembly cycles to simulate (default: the "
                            "scenario's `cycles`, 3 in the committed "
                            "scenarios)")
    p.add_argument("--set", action="append", metavar="FIELD=VALUE",
                   help="override a scenario field, e.g. "
                        "avoidance.rho_min=0.12 (repeatable)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress output")


def overrides(args):
    """The scenario overrides of `args`: --set, --seed and --cycles."""
    changes = list(getattr(args, "set", None) or [])
    if getattr(args, "seed", None) is not None:
        changes.append(f"seed={args.seed}")
    if getattr(args, "cycles", None) is not None:
        changes.append(f"cycles={args.cycles}")
    return changes


def shorter(*durations):
    """The shortest of the durations that are given (None: none is)."""
    given = [d for d in durations if d is not None]
    return min(given) if given else None


def load(path, args):
    """The scenario at `path` with the overrides of `args` applied."""
    from cell.assembly.scenario import load_scenario
    return load_scenario(path, overrides(args))


def run_cell(scenario, quiet, **options):
    """simulate() with a progress bar (unless quiet); returns its Run."""
    from cell.assembly.simulation import requested_span, simulate
    from cell.cli.progress import RunProgress
    # A real-time run's wall-clock limit is its simulated span too.
    limit = options.get("duration") or options.get("wall_time")
    span = requested_span(scenario, options.get("cycles"), limit)
    progress = RunProgress(scenario.name, span, quiet,
                           count_cycles=limit is None)
    try:
        return simulate(scenario, progress=progress, **options)
    finally:
        progress.close()


def warm_up(scenario):
    """warm_up (cell/assembly/simulation.py) before a real-time program, with
    a line on stderr saying how long it took."""
    from cell.assembly.simulation import warm_up as simulate_warm_up
    print("loading the compiled kernels (one simulated second; the first "
          "run after an install or a code change compiles them: about 30 "
          "s)...",
          file=sys.stderr, flush=True)
    print(f"compiled kernels ready in {simulate_warm_up(scenario):.1f} s",
          file=sys.stderr, flush=True)


def log_path(args, scenario):
    """Where --log writes: the given file, or runs/NAME-seedS-TIME.mcap."""
    if args.log is None:
        return None
    if args.log != "auto":
        return Path(args.log)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = ROOT / "runs" / f"{scenario.name}-seed{scenario.seed}-{stamp}.mcap"
    path.parent.mkdir(exist_ok=True)
    return path


def meshcat(args):
    """The Meshcat of --meshcat or --html, or None."""
    if not (args.meshcat or args.html):
        return None
    from pydrake.geometry import Meshcat, MeshcatParams
    meshcat = Meshcat(MeshcatParams(port=args.meshcat_port))
    if args.meshcat:
        print(f"Meshcat: open {meshcat.web_url()} in a browser",
              file=sys.stderr)
    return meshcat


def live_view(args):
    """The Foxglove live view of --foxglove, or None."""
    if args.foxglove is None:
        return None
    from cell.logs.live_view import FoxgloveLiveView
    live = FoxgloveLiveView(args.foxglove)
    print(f"Foxglove: open a connection to {live.url} (Foxglove "
          "WebSocket); the run is paced in real time", file=sys.stderr)
    return live


def close(live):
    """Closes a live view (None: nothing to close)."""
    if live is not None:
        live.close()


def dumps_strict(data):
    """JSON with non-finite numbers as null (JSON has no NaN)."""
    from cell.logs.schemas import finite_json
    return json.dumps(finite_json(data), indent=2, allow_nan=False)


def write_json(path, data):
    """Writes `data` as strict JSON (non-finite numbers as null)."""
    Path(path).write_text(dumps_strict(data) + "\n")


def write_result(path, command, scenario, span, **results):
    """Writes the result document of `command` (cell/cli/results.py)."""
    from cell.cli.results import result_document, scenario_reference
    write_json(path, result_document(command, scenario_reference(scenario),
                                     span, **results))


def print_summary(summary):
    """Prints a run's summary table (task/summary.py)."""
    from cell.task.summary import format_summary
    print(format_summary(summary))
