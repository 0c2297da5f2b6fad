"""The commands that run the cell: simulate a scenario, replay a log's
body frames, compare the collaboration modes."""

import csv
import sys

from cell.cli import options
from cell.cli.results import requested, scenario_reference


def command_simulate(args):
    scenario = options.load(args.scenario, args)
    log = options.log_path(args, scenario)
    if log:
        print(f"logging to {log}", file=sys.stderr)
    live = options.live_view(args)
    try:
        run = options.run_cell(scenario, args.quiet, log_path=log,
                   meshcat=options.meshcat(args), html_path=args.html,
                   realtime=args.meshcat or live is not None,
                   duration=args.duration, live=live)
    finally:
        options.close(live)
    options.print_summary(run.summary)
    if log:
        print(f"\nMCAP log (open it in Foxglove): {log}")
    if args.html:
        print(f"HTML replay (opens offline in a browser): {args.html}")
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat stays open until you press Enter... ")
    if args.json:
        options.write_result(args.json, "simulate", scenario, requested(
            args.cycles or scenario.cycles, args.duration),
            summary=run.summary.to_dict())
        print(f"\nsummary written to {args.json}")
    if args.records:
        from cell.task.monitor import COLUMNS, named_rows
        parts = [c.name for c in run.cell.controller.kinematics.capsules]
        with open(args.records, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(COLUMNS)
            writer.writerows(named_rows(
                run.cell.monitor.log(run.context).array(), parts))
        print(f"records ({len(COLUMNS)} columns at the control rate) "
              f"written to {args.records}")
    return 0


def command_compare(args):
    from cell.experiments.compare import (
        PAPER,
        compare_modes,
        format_comparison,
        run_label,
    )
    # What each run was asked for (compare_modes gives the other safety
    # mode's run its own span), by scenario.
    spans = {}

    def run(scenario, duration=None):
        spans[id(scenario)] = requested(
            scenario.cycles, options.shorter(duration, args.duration))
        return options.run_cell(scenario, args.quiet,
                                duration=spans[id(scenario)]["duration"]
                                ).summary
    responsive = options.load(args.responsive, args)
    runs = compare_modes(responsive, options.load(args.sequential, args),
                         run)
    print(format_comparison(runs))
    if args.json:
        options.write_result(
            args.json, "compare", responsive,
            requested(responsive.cycles, args.duration),
            runs=[{"label": run_label(s), "scenario": scenario_reference(s),
                   "requested": spans[id(s)], "summary": r.to_dict()}
                  for s, r in runs],
            paper=PAPER)
        print(f"comparison written to {args.json}")
    return 0


def command_replay(args):
    from cell.assembly.scenario import recorded_scenario
    from cell.logs.replay import compare_tcp, load_recording
    recording = load_recording(args.log_file)
    scenario = (options.load(args.scenario, args) if args.scenario
                else recorded_scenario(recording, args.log_file,
                                       options.overrides(args)))
    duration = options.shorter(args.duration, recording.duration)
    live = options.live_view(args)
    try:
        run = options.run_cell(scenario, args.quiet, recording=recording,
                               duration=duration, log_path=args.log,
                               cycles=scenario.cycles, live=live,
                               realtime=live is not None)
    finally:
        options.close(live)
    print(f"replayed {recording.duration:.1f} s of body frames from "
          f"{args.log_file}")
    if recording.truncated_after is not None:
        print(f"the log is truncated after t = "
              f"{recording.truncated_after:.3f} s (no footer: the run that "
              "wrote it was cut); replayed what it holds")
    for kinect in run.cell.kinects:
        if kinect.dropped:
            print(f"dropped {kinect.dropped} unusable frames of "
                  f"{kinect.get_name()} (first at {kinect.first_problem})")
    options.print_summary(run.summary)
    comparison = compare_tcp(recording, run.cell.monitor.log(run.context))
    if comparison:
        print(f"TCP path against the recording: largest difference "
              f"{comparison['max'] * 1000:.3f} mm, RMS "
              f"{comparison['rms'] * 1000:.3f} mm over "
              f"{comparison['samples']} control instants")
    if args.json:
        options.write_result(
            args.json, "replay", scenario,
            requested(scenario.cycles, duration),
            summary=run.summary.to_dict(), tcp_vs_recording=comparison)
        print(f"summary written to {args.json}")
    if args.log:
        print(f"MCAP log of the replay (open it in Foxglove): {args.log}")
    return 0


def add_parsers(commands):
    """Adds this group's commands to the `commands` subparsers."""
    p = commands.add_parser(
        "simulate", help="run a scenario and print its summary",
        description="Runs the cell of a scenario file for N cycles and "
                    "prints the measured cycle times, waits, distances, "
                    "clearance and stops.")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                                    "diagrams/responsive.yaml")
    options.scenario_options(p)
    p.add_argument("--json", metavar="FILE", help="also write the summary "
                   "as JSON")
    p.add_argument("--records", metavar="FILE.csv", help="also write the "
                   "monitor's records (phases, distances, TCP) as CSV")
    p.add_argument("--log", nargs="?", const="auto", metavar="FILE.mcap",
                   help="record an MCAP log for Foxglove (default file: "
                        "runs/NAME-seedS-TIME.mcap)")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat, at real-time speed")
    options.foxglove_option(p)
    p.add_argument("--meshcat-port", type=options.count(0), default=0,
                   help="Meshcat's port (default: any free one)")
    p.add_argument("--html", metavar="FILE.html",
                   help="write a self-contained HTML replay of the run")
    p.add_argument("--duration", type=options.positive, metavar="S",
                   help="stop after S simulated seconds (default: when "
                        "the cycles are done)")
    p.set_defaults(run=command_simulate)

    p = commands.add_parser(
        "compare", help="responsive (paper, ssm) vs sequential",
        description="Runs a responsive scenario under both safety modes "
                    "(paper and ssm) and a sequential scenario, and prints "
                    "their mean cycle times, the saving, the S_p "
                    "violations and the contacts while moving beside the "
                    "paper's 112 s, 138 s and 18 %.")
    p.add_argument("responsive", nargs="?",
                   default=str(options.DIAGRAMS / "responsive.yaml"),
                   help="the responsive scenario (default: "
                        "diagrams/responsive.yaml)")
    p.add_argument("sequential", nargs="?",
                   default=str(options.DIAGRAMS / "sequential.yaml"),
                   help="the sequential scenario (default: "
                        "diagrams/sequential.yaml)")
    options.scenario_options(p)
    p.add_argument("--duration", type=options.positive, metavar="S",
                   help="stop each run after S simulated seconds (default: "
                        "when its cycles are done)")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    p.set_defaults(run=command_compare)

    p = commands.add_parser(
        "replay", help="drive the robot with the skeletons of a log",
        description="Runs fusion, controller, task and robot on the "
                    "body-tracker frames recorded in an MCAP log (the "
                    "operator is open-loop), and compares the robot's path "
                    "with the recorded one. A log from a real tracker in "
                    "the documented schema works too.")
    p.add_argument("log_file", metavar="LOG.mcap",
                   help="a log with body-tracker frames")
    p.add_argument("--scenario", help="scenario to replay in (default: the "
                                      "one stored in the log)")
    options.foxglove_option(p)
    p.add_argument("--log", metavar="FILE.mcap",
                   help="record the replayed run as a new log")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    p.add_argument("--duration", type=options.positive, metavar="S",
                   help="replay only the first S seconds (default: the "
                        "whole log)")
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_replay)
