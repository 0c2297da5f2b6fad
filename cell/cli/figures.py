"""The commands that draw: the paper's figures from logs, the system graph."""

from pathlib import Path
import shutil
import sys

from cell.cli import options
from cell.core.errors import CellInputError, did_you_mean


def command_plot(args):
    from cell.assembly.scenario import recorded_scenario
    from cell.logs.plots import (
        plot_distances,
        plot_repulsive_speed,
        plot_tcp_path,
        plot_workflow,
    )
    from cell.logs.replay import load_recording
    from cell.task.sequencer import ROBOT_OPERATIONS
    if args.operation not in ROBOT_OPERATIONS:
        hint = did_you_mean(args.operation, ROBOT_OPERATIONS)
        raise CellInputError("--operation", f"unknown operation "
                             f"{args.operation!r}{hint} (the operations: "
                             f"{', '.join(ROBOT_OPERATIONS)})")
    logs, scenario = {}, None
    for path in args.logs:
        recording = load_recording(path)
        scenario = recorded_scenario(recording, path)
        logs[f"{scenario.name} ({Path(path).name})"] = recording.messages
    first = next(iter(logs.values()))
    out = Path(args.out)
    written = plot_repulsive_speed(scenario.avoidance, out)
    try:
        written += plot_tcp_path(first, out, args.operation)
    except ValueError as e:   # a log too short for that operation
        print(f"hrc-cell: Figure 10 skipped: {e}", file=sys.stderr)
    written += plot_workflow(logs, out)
    written += plot_distances(first, scenario.avoidance, out)
    for path in written:
        print(f"wrote {path}")
    return 0


def command_graph(args):
    from cell.assembly.diagram import build_cell
    from cell.logs.graph import write_graph
    scenario = options.load(args.scenario, args)
    name = Path(args.scenario).stem
    for path in write_graph(build_cell(scenario).diagram, Path(args.out),
                            name):
        print(f"wrote {path}")
    if not shutil.which("dot"):
        print("hrc-cell: Graphviz's `dot` is not installed: the .dot only, "
              "no SVG (apt-get install graphviz)", file=sys.stderr)
    return 0


def add_parsers(commands):
    """Adds this group's commands to the `commands` subparsers."""
    p = commands.add_parser(
        "plot", help="the paper's figures from MCAP logs",
        description="Draws Figure 7 (repulsive speed), Figure 10 (planned "
                    "and actual TCP path with repulsive vectors, from the "
                    "first log), Figure 11 (the workflow Gantt chart of "
                    "every log given, e.g. a responsive and a sequential "
                    "run) and distance/clearance over time, as PNG and "
                    "SVG.")
    p.add_argument("logs", nargs="+", metavar="LOG.mcap",
                   help="logs of `simulate --log` or `replay --log`")
    p.add_argument("--out", default="plots", metavar="DIR",
                   help="output folder (default: plots)")
    p.add_argument("--operation", default="place_a_A",
                   help="the robot operation of Figure 10")
    p.set_defaults(run=command_plot)

    p = commands.add_parser(
        "graph", help="export the system graph (dot, SVG)",
        description="Writes the scenario's Diagram as Graphviz dot (and SVG "
                    "if Graphviz's `dot` is installed).")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                   "diagrams/responsive.yaml")
    p.add_argument("--out", metavar="DIR", default="graphs",
                   help="output folder (default: graphs; the committed "
                        "graphs are diagrams/*.dot, *.svg)")
    p.set_defaults(run=command_graph)
