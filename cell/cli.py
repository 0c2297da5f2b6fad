"""The `hrc-cell` command line: simulate the cell, compare the two
collaboration modes, export the system graph, calibrate the Kinects, and
benchmark a machine."""

import argparse
import csv
import json
import logging
import math
from pathlib import Path
import sys
import time

from cell.core.errors import CellInputError

ROOT = Path(__file__).resolve().parents[1]
DIAGRAMS = ROOT / "diagrams"
PAPER = {"responsive": 112.0, "sequential": 138.0, "saving": 18.0}
# Foxglove's default WebSocket port (the SDK loads only for --foxglove).
DEFAULT_FOXGLOVE_PORT = 8765


class Progress:
    """A one-line progress bar on stderr (when stderr is not a terminal, a
    plain line every 10 simulated seconds and at each finished cycle, so
    logs stay readable)."""

    def __init__(self, label, quiet=False, stream=sys.stderr):
        self._label = label
        self._quiet = quiet
        self._stream = stream
        self._tty = stream.isatty()
        self._start = time.perf_counter()
        self._last = None

    def __call__(self, sim_time, done, wanted):
        if self._quiet:
            return
        wall = time.perf_counter() - self._start
        fraction = min(1.0, done / wanted)
        bar = "#" * int(20 * fraction) + "-" * (20 - int(20 * fraction))
        line = (f"{self._label} [{bar}] cycle {done}/{wanted}, "
                f"{sim_time:6.1f} s simulated, {sim_time / wall:4.1f}x "
                "real time")
        if self._tty:
            self._stream.write("\r" + line)
            self._stream.flush()
        elif (int(sim_time // 10), done) != self._last:
            self._last = (int(sim_time // 10), done)
            self._stream.write(line + "\n")

    def close(self):
        if self._tty and not self._quiet:
            self._stream.write("\n")


def format_summary(summary):
    """The run summary as a table a person reads."""
    lines = [f"scenario {summary.scenario} ({summary.collaboration}), seed "
             f"{summary.seed}", "",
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
        f"mean cycle time               {summary.mean_cycle_time:8.2f} s",
        f"min control-point distance    "
        f"{summary.min_control_point_distance:8.3f} m",
        f"min true clearance            {summary.min_clearance:8.3f} m",
        f"protective stops              {summary.protective_stops:8d}   "
        f"({summary.protective_stop_time:.2f} s in total)",
        f"fail-closed stops (blind)     {summary.fail_closed_stops:8d}   "
        f"({summary.fail_closed_time:.2f} s in total)",
        f"min separation S (controller) {summary.min_separation:8.3f} m",
        f"S_p violations while moving   "
        f"{summary.ssm_violations['count']:8d}   "
        f"({summary.ssm_violations['seconds']:.2f} s in total)",
        f"contacts while moving         "
        f"{summary.contacts_while_moving['count']:8d}   "
        f"({summary.contacts_while_moving['seconds']:.2f} s in total, "
        f"fastest {summary.max_contact_speed:.2f} m/s)",
        f"SSM stops                     {summary.ssm_stops:8d}   "
        f"({summary.ssm_stop_time:.2f} s in total)",
        f"largest path deviation        "
        f"{summary.max_path_deviation * 1000:8.1f} mm "
        f"(during {summary.max_path_deviation_operation})",
        f"simulated / wall time         {summary.simulated_time:8.1f} s / "
        f"{summary.wall_time:.1f} s = {summary.real_time_factor:.2f}x "
        "real time",
    ]
    for c in summary.contacts:
        pfl = ""
        if "permissible_speed" in c:
            verdict = "within" if c["within_pfl"] else "ABOVE"
            pfl = (f", {verdict} the {c['permissible_speed']:.2f} m/s of "
                   f"ISO/TS 15066 Annex A for the {c['region']} (robot "
                   f"effective mass {c['robot_effective_mass']:.2f} kg)")
        lines.append(f"  contact at t = {c['time']:.2f} s, "
                     f"{c['body_capsule']}, {c['relative_speed']:.2f} m/s"
                     f"{pfl}")
    return "\n".join(lines)


def _load(path, args):
    from cell.assembly.scenario import load_scenario
    overrides = list(getattr(args, "set", None) or [])
    if getattr(args, "seed", None) is not None:
        overrides.append(f"seed={args.seed}")
    if getattr(args, "cycles", None) is not None:
        overrides.append(f"cycles={args.cycles}")
    return load_scenario(path, overrides)


def _run(scenario, quiet, **options):
    from cell.assembly.simulation import simulate
    progress = Progress(scenario.name, quiet)
    try:
        return simulate(scenario, progress=progress, **options)
    finally:
        progress.close()


def _warm_up(scenario):
    """warm_up (cell/assembly/simulation.py) before a real-time program, with
    a line on stderr saying how long it took."""
    from cell.assembly.simulation import warm_up
    print("loading the compiled kernels (one simulated second; the first "
          "run after an install or a code change compiles them: about 30 "
          "s)...",
          file=sys.stderr, flush=True)
    print(f"compiled kernels ready in {warm_up(scenario):.1f} s",
          file=sys.stderr, flush=True)


def _log_path(args, scenario):
    """Where --log writes: the given file, or runs/NAME-seedS-TIME.mcap."""
    if args.log is None:
        return None
    if args.log != "auto":
        return Path(args.log)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = ROOT / "runs" / f"{scenario.name}-seed{scenario.seed}-{stamp}.mcap"
    path.parent.mkdir(exist_ok=True)
    return path


def _meshcat(args):
    if not (args.meshcat or args.html):
        return None
    from pydrake.geometry import Meshcat, MeshcatParams
    meshcat = Meshcat(MeshcatParams(port=args.meshcat_port))
    if args.meshcat:
        print(f"Meshcat: open {meshcat.web_url()} in a browser",
              file=sys.stderr)
    return meshcat


def _live_view(args):
    """The Foxglove live view of --foxglove, or None."""
    if args.foxglove is None:
        return None
    from cell.logs.live_view import FoxgloveLiveView
    live = FoxgloveLiveView(args.foxglove)
    print(f"Foxglove: open a connection to {live.url} (Foxglove "
          "WebSocket); the run is paced in real time", file=sys.stderr)
    return live


def _close(live):
    if live is not None:
        live.close()


def command_simulate(args):
    scenario = _load(args.scenario, args)
    log = _log_path(args, scenario)
    if log:
        print(f"logging to {log}", file=sys.stderr)
    live = _live_view(args)
    try:
        run = _run(scenario, args.quiet, log_path=log,
                   meshcat=_meshcat(args), html_path=args.html,
                   realtime=args.meshcat or live is not None,
                   duration=args.duration, live=live)
    finally:
        _close(live)
    print(format_summary(run.summary))
    if log:
        print(f"\nMCAP log (open it in Foxglove): {log}")
    if args.html:
        print(f"HTML replay (opens offline in a browser): {args.html}")
    if args.meshcat and sys.stdin.isatty():
        input("Meshcat stays open until you press Enter... ")
    if args.json:
        Path(args.json).write_text(dumps_strict(run.summary.to_dict()) +
                                   "\n")
        print(f"\nsummary written to {args.json}")
    if args.records:
        from cell.task.monitor import COLUMNS
        with open(args.records, "w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(COLUMNS)
            writer.writerows(run.cell.monitor.log(run.context).array()
                             .tolist())
        print(f"records ({len(COLUMNS)} columns at the control rate) "
              f"written to {args.records}")
    return 0


def command_compare(args):
    runs = []
    for path in (args.responsive, args.sequential):
        scenario = _load(path, args)
        runs.append((scenario, _run(scenario, args.quiet).summary))
    modes = [scenario.collaboration for scenario, _ in runs]
    if modes != ["responsive", "sequential"]:
        raise CellInputError(args.sequential, "compare needs one responsive "
                             "and one sequential scenario")
    # The responsive cell again under the other safety mode.
    responsive = runs[0][0]
    other = "ssm" if responsive.safety.mode == "paper" else "paper"
    scenario = _load(args.responsive, args)
    scenario.safety.mode = other
    # Under ssm the cell may not finish a cycle at all (README, "The price,
    # and what is not met"): that run ends after the time the others were
    # allowed, and its finished cycles (maybe none) are reported.
    cycles = args.cycles or scenario.cycles
    allowed = scenario.operator.start_delay + cycles * \
        scenario.max_cycle_time
    runs.insert(1, (scenario, _run(scenario, args.quiet,
                                   duration=allowed).summary))
    runs.sort(key=lambda run: (run[0].collaboration,
                               run[0].safety.mode != "paper"))
    sequential = runs[-1][1].mean_cycle_time
    columns = [f"{s.collaboration} ({s.safety.mode})" for s, _ in runs]
    rows = [("mean cycle [s]", [r.mean_cycle_time for _, r in runs],
             "{:.1f}", [PAPER["responsive"], None, PAPER["sequential"]]),
            ("saving vs sequential [%]",
             [100.0 * (sequential - r.mean_cycle_time) / sequential
              for _, r in runs], "{:.1f}", [PAPER["saving"], None, None]),
            ("S_p violations", [r.ssm_violations["count"] for _, r in runs],
             "{:d}", [None] * 3),
            ("  seconds", [r.ssm_violations["seconds"] for _, r in runs],
             "{:.2f}", [None] * 3),
            ("contacts while moving",
             [r.contacts_while_moving["count"] for _, r in runs], "{:d}",
             [None] * 3),
            ("min true clearance [m]", [r.min_clearance for _, r in runs],
             "{:.3f}", [None] * 3),
            ("stops (rho_min + SSM)",
             [r.protective_stops + r.ssm_stops for _, r in runs], "{:d}",
             [None] * 3)]
    print(f"{'':26s}" + "".join(f"{c:>22s}" for c in columns) +
          f"{'paper':>16s}")
    for label, values, fmt, paper in rows:
        cells = "".join(f"{fmt.format(v) if v == v else 'no cycle':>22s}"
                        for v in values)
        known = [p for p in paper if p is not None]
        print(f"{label:26s}{cells}"
              f"{('/'.join(f'{p:g}' for p in known) if known else '-'):>16s}")
    waits = runs[-1][1].cycles[0]["human_waits"] if runs[-1][1].cycles \
        else {}
    for phase, seconds in waits.items():
        print(f"{'sequential wait, ' + phase:26s}{seconds:>66.1f}")
    if args.json:
        Path(args.json).write_text(dumps_strict({
            "runs": {c: r.to_dict() for c, (_, r) in zip(columns, runs)},
            "paper": PAPER}) + "\n")
    return 0


def dumps_strict(data):
    """JSON with non-finite numbers as null (JSON has no NaN)."""
    from cell.logs.recording import finite_json
    return json.dumps(finite_json(data), indent=2, allow_nan=False)


def command_stopping(args):
    from cell.assembly.diagram import build_cell
    from cell.robot.stopping import format_stopping_table, stopping_table
    scenario = _load(args.scenario, args)
    rows = stopping_table(scenario, build_cell(scenario).q_home)
    print(f"speedj stops of the simulated UR3 (acceleration "
          f"{scenario.robot.speedj_acceleration} rad/s^2, stop_delay "
          f"{scenario.safety.stop_delay * 1e3:.0f} ms), from home:")
    print(format_stopping_table(rows))
    if args.json:
        Path(args.json).write_text(dumps_strict({"rows": rows}) + "\n")
    return 0


def command_faults(args):
    from cell.experiments.fault_campaign import (
        CAMPAIGN,
        DEFAULT_TIME,
        campaign_at_work,
        fault_name,
        format_campaign,
        run_campaign,
    )
    scenario = _load(args.scenario, args)
    chosen = [args.fault is None or args.fault in (f.kind, fault_name(f))
              for f in CAMPAIGN]
    if not any(chosen):
        names = sorted({f.kind for f in CAMPAIGN})
        raise CellInputError("--fault", f"unknown fault {args.fault!r}; "
                             f"one of {names}")
    try:
        faults = campaign_at_work(
            scenario, DEFAULT_TIME if args.time is None else args.time)
    except ValueError as e:
        raise CellInputError(args.scenario, str(e)) from None
    limit = next(f for f in faults if f.kind == "joint_limit")
    faults = [f for f, keep in zip(faults, chosen) if keep]

    def progress(i, n, name):
        if not args.quiet:
            print(f"[{i + 1}/{n}] {name}", file=sys.stderr, flush=True)
    results = run_campaign(scenario, faults, args.window, progress)
    print(f"faults injected at t = {limit.time:.3f} s (the robot at work,"
          f" {limit.robot_joint} the fastest joint, its limits closing in "
          f"to {limit.angle:.2f} deg) into {args.scenario} (safety mode "
          f"{scenario.safety.mode}):")
    print(format_campaign(results))
    if args.json:
        Path(args.json).write_text(dumps_strict(
            {"faults": [r.to_dict() for r in results]}) + "\n")
    return 0 if all(r.safe for r in results) else 1


def command_study(args):
    from cell.experiments.study import load_study, run_trial
    loaded = load_study(args.study)
    if args.trial is not None:
        if args.trial >= loaded.study.trials:
            raise CellInputError(args.study, f"--trial {args.trial}: the "
                                 f"study has {loaded.study.trials} trials")
        row = run_trial(loaded, args.trial, log_path=args.log)
        for key, value in row.items():
            print(f"{key:24s} {value}")
        if args.json:
            Path(args.json).write_text(dumps_strict(row) + "\n")
        if args.log:
            print(f"wrote {args.log}")
        return 0 if row["error"] is None else 1

    from cell.experiments.study_report import format_report, write_figures
    from cell.experiments.study_runner import run_study
    out = Path(args.out or Path(args.study).with_suffix(""))
    store, ran, wall = run_study(
        loaded, out, args.trials, args.workers, args.scheduler, args.force,
        args.quiet)
    table = store.table()
    print(f"{ran} trials run now in {wall:.0f} s, {table.num_rows} in "
          f"{out}/trials")
    report = format_report(table, loaded)
    print(report)
    (out / "report.txt").write_text(report + "\n")
    print(f"wrote {out / 'report.txt'}")
    for path in write_figures(table, loaded, out):
        print(f"wrote {path}")
    return 0


def command_graph(args):
    from cell.assembly.diagram import build_cell
    from cell.logs.graph import write_graph
    scenario = _load(args.scenario, args)
    out = Path(args.out) if args.out else Path(args.scenario).parent
    name = Path(args.scenario).stem
    for path in write_graph(build_cell(scenario).diagram, out, name):
        print(f"wrote {path}")
    return 0


def command_calibrate(args):
    from pydrake.common.yaml import yaml_dump_typed

    from cell.experiments.calibration import calibrate, to_extrinsics_file
    scenario = _load(args.scenario, args)
    results, pairing = calibrate(scenario, args.duration)
    print(f"skeleton pairing (slave in the master's frame): "
          f"{pairing.samples} joint pairs, residual "
          f"{pairing.residual_rms * 1000:.1f} mm; vs true "
          f"{pairing.position_error * 1000:.1f} mm / "
          f"{pairing.angle_error_deg:.2f} deg")
    print(f"{'sensor':8s} {'placed by':15s} {'samples':>8s} "
          f"{'residual':>9s} {'vs true: position':>18s} {'angle':>8s}")
    for r in results:
        print(f"{r.name:8s} {r.method:15s} {r.samples:8d} "
              f"{r.residual_rms * 1000:7.1f}mm "
              f"{r.position_error * 1000:16.1f}mm {r.angle_error_deg:7.2f}d")
    Path(args.out).write_text(
        "# Kinect extrinsics X_WC estimated by `hrc-cell calibrate`.\n" +
        yaml_dump_typed(to_extrinsics_file(results)))
    print(f"wrote {args.out}; use it with "
          f"--set fusion.extrinsics_file={Path(args.out).resolve()}")
    return 0


def command_plot(args):
    from cell.assembly.scenario import recorded_scenario
    from cell.logs.plots import (
        plot_distances,
        plot_repulsive_speed,
        plot_tcp_path,
        plot_workflow,
    )
    from cell.logs.replay import load_recording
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


def command_replay(args):
    from cell.assembly.scenario import load_scenario, recorded_scenario
    from cell.logs.replay import compare_tcp, load_recording
    recording = load_recording(args.log_file)
    scenario = (load_scenario(args.scenario) if args.scenario
                else recorded_scenario(recording, args.log_file))
    live = _live_view(args)
    try:
        run = _run(scenario, args.quiet, recording=recording,
                   duration=recording.duration, log_path=args.log,
                   cycles=scenario.cycles, live=live,
                   realtime=live is not None)
    finally:
        _close(live)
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
    print(format_summary(run.summary))
    comparison = compare_tcp(recording, run.cell.monitor.log(run.context))
    if comparison:
        print(f"TCP path against the recording: largest difference "
              f"{comparison['max'] * 1000:.3f} mm, RMS "
              f"{comparison['rms'] * 1000:.3f} mm over "
              f"{comparison['samples']} control instants")
    if args.json:
        Path(args.json).write_text(dumps_strict(
            {"summary": run.summary.to_dict(), "tcp_vs_recording":
             comparison}) + "\n")
    return 0


def command_bench(args):
    from cell.experiments.bench import (
        format_table,
        machine,
        peak_memory_mb,
        profile_cell,
        real_time_rows,
        run_benchmarks,
    )
    from cell.experiments.profiling import format_profile
    scenario = _load(args.scenario, args)
    rows = run_benchmarks(scenario, repeats=args.repeats)
    if args.real_time:
        rows += real_time_rows(args.scenario, args.real_time,
                               args.real_time_host)
    if args.memory_cycles > 0:
        rows.append(dict(
            name=f"peak memory, {args.memory_cycles}-cycle run",
            mb=peak_memory_mb(args.scenario, [
                *(args.set or []),
                *([f"seed={args.seed}"] if args.seed is not None else [])],
                args.memory_cycles)))
    print(f"machine: {machine()}")
    print(format_table(rows))
    result = {"machine": machine(), "rows": rows}
    if args.profile:
        profile = profile_cell(scenario, args.profile_seconds)
        print(f"\nfull cell, {args.profile_seconds:g} s simulated: where "
              "the wall time goes (each system's own callbacks)")
        print(format_profile(profile))
        result["profile"] = [dict(zip(("system", "share", "us_per_second",
                                       "calls_per_second"), row))
                             for row in profile]
    if args.json:
        Path(args.json).write_text(dumps_strict(result) + "\n")
    return 0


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


def make_parser():
    parser = argparse.ArgumentParser(
        prog="hrc-cell",
        description="Simulate the safe, responsive human-robot "
                    "collaborative assembly cell of Scimmi et al. 2021.")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="log Drake's and the cell's messages")
    commands = parser.add_subparsers(dest="command", required=True)

    def optional_scenario(p):
        p.add_argument("scenario", nargs="?",
                       default=str(DIAGRAMS / "responsive.yaml"),
                       help="scenario YAML (default: the paper's "
                            "responsive cell, diagrams/responsive.yaml)")

    def foxglove_option(p):
        p.add_argument("--foxglove", nargs="?", type=count(0),
                       const=DEFAULT_FOXGLOVE_PORT, metavar="PORT",
                       help="serve the log's channels live to the Foxglove "
                            "app (WebSocket on 127.0.0.1, default port "
                            f"{DEFAULT_FOXGLOVE_PORT}; 0: any free one), "
                            "at real-time speed")

    def scenario_options(p, cycles=True):
        p.add_argument("--seed", type=count(0),
                       help="override the scenario seed")
        if cycles:
            p.add_argument("--cycles", type=count(1),
                           help="assembly cycles to simulate")
        p.add_argument("--set", action="append", metavar="FIELD=VALUE",
                       help="override a scenario field, e.g. "
                            "avoidance.rho_min=0.12 (repeatable)")
        p.add_argument("-q", "--quiet", action="store_true",
                       help="no progress bar")

    p = commands.add_parser(
        "simulate", help="run a scenario and print its summary",
        description="Runs the cell of a scenario file for N cycles and "
                    "prints the measured cycle times, waits, distances, "
                    "clearance and stops.")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                                    "diagrams/responsive.yaml")
    scenario_options(p)
    p.add_argument("--json", metavar="FILE", help="also write the summary "
                   "as JSON")
    p.add_argument("--records", metavar="FILE.csv", help="also write the "
                   "monitor's records (phases, distances, TCP) as CSV")
    p.add_argument("--log", nargs="?", const="auto", metavar="FILE.mcap",
                   help="record an MCAP log for Foxglove (default file: "
                        "runs/NAME-seedS-TIME.mcap)")
    p.add_argument("--meshcat", action="store_true",
                   help="show the run live in Meshcat, at real-time speed")
    foxglove_option(p)
    p.add_argument("--meshcat-port", type=count(0), default=0,
                   help="Meshcat's port (default: any free one)")
    p.add_argument("--html", metavar="FILE.html",
                   help="write a self-contained HTML replay of the run")
    p.add_argument("--duration", type=positive, metavar="S",
                   help="stop after S simulated seconds")
    p.set_defaults(run=command_simulate)

    p = commands.add_parser(
        "compare", help="responsive (paper, ssm) vs sequential",
        description="Runs a responsive scenario under both safety modes "
                    "(paper and ssm) and a sequential scenario, and prints "
                    "their mean cycle times, the saving, the S_p "
                    "violations and the contacts while moving beside the "
                    "paper's 112 s, 138 s and 18 %%.")
    p.add_argument("responsive", nargs="?",
                   default=str(DIAGRAMS / "responsive.yaml"),
                   help="the responsive scenario (default: "
                        "diagrams/responsive.yaml)")
    p.add_argument("sequential", nargs="?",
                   default=str(DIAGRAMS / "sequential.yaml"),
                   help="the sequential scenario (default: "
                        "diagrams/sequential.yaml)")
    scenario_options(p)
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    p.set_defaults(run=command_compare)

    p = commands.add_parser(
        "stopping", help="the robot's measured stops beside the SSM model",
        description="Measures the simulated UR3's stop (a speedj command "
                    "held, then zero) for several joint directions and "
                    "speeds, and prints stopping time and TCP distance "
                    "beside the model the SSM layer uses for T_s and S_s.")
    optional_scenario(p)
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_stopping)

    p = commands.add_parser(
        "faults", help="run the scenario once per fault, in a table",
        description="Injects each fault (a dead, blind, frozen, late or "
                    "lying Kinect, NaN joints, another person, a bumped "
                    "sensor, a skewed clock, the operator walking away, a "
                    "stalled controller, lost speedj commands, a joint "
                    "near its limit, the wrist singularity) while the "
                    "robot works near the operator, and "
                    "prints what noticed it and when, the reaction and the "
                    "time to standstill, contacts while moving, S_p "
                    "violations, recovery, and whether the outcome was "
                    "safe. Exit status 1 when a fault was not.")
    optional_scenario(p)
    p.add_argument("--fault", metavar="NAME",
                   help="only this fault kind, e.g. frozen_frames")
    p.add_argument("--time", type=positive, metavar="S",
                   help="each fault starts at the first instant from S "
                        "on at which the fault-free robot moves (default "
                        "15 s: the robot crosses p_B while the operator "
                        "takes B)")
    p.add_argument("--window", type=positive, metavar="S",
                   help="simulate only this long after each fault (default:"
                        " until the first cycle is complete)")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_faults)

    p = commands.add_parser(
        "study", help="run a randomized study on Dask, results in Parquet",
        description="Runs the study's trials (randomized scenarios, an "
                    "optional grid) on dask.distributed: a LocalCluster "
                    "of single-threaded worker processes, or a running "
                    "cluster with --scheduler. Each finished trial is "
                    "written to OUT/trials as Parquet; a rerun skips the "
                    "finished ones. Prints a summary per grid cell and "
                    "writes figures beside the results. --trial K reruns "
                    "one trial in this process, with its log.")
    p.add_argument("study", help="study YAML, e.g. studies/paper.yaml")
    p.add_argument("--trials", type=count(1), metavar="N",
                   help="run trials 0 .. N-1 (default: the study's)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=count(1), metavar="N",
                       help="worker processes of the local cluster "
                            "(default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="a running Dask scheduler, e.g. "
                            "tcp://127.0.0.1:8786")
    p.add_argument("--out", metavar="DIR", help="results folder (default: "
                   "the study file's name without .yaml)")
    p.add_argument("--force", action="store_true",
                   help="start over in a folder that holds another "
                        "study's results")
    p.add_argument("--trial", type=count(0), metavar="K",
                   help="run only trial K, here, and print its row")
    p.add_argument("--json", metavar="FILE",
                   help="with --trial: write its row as JSON")
    p.add_argument("--log", metavar="FILE.mcap",
                   help="with --trial: write its MCAP log")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines")
    p.set_defaults(run=command_study)

    p = commands.add_parser(
        "graph", help="export the system graph (dot, SVG)",
        description="Writes the scenario's Diagram as Graphviz dot (and SVG "
                    "if Graphviz's `dot` is installed).")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                   "diagrams/responsive.yaml")
    p.add_argument("--out", metavar="DIR", help="output folder (default: "
                   "the scenario's folder)")
    p.set_defaults(run=command_graph)

    p = commands.add_parser(
        "calibrate", help="estimate the Kinects' extrinsics",
        description="Calibrates as a lab would, without ground truth: the "
                    "slave's pose relative to the master from both "
                    "sensors' skeletons of the operator at work, and each "
                    "sensor's pose in the robot base from a marker on the "
                    "gripper moved to known poses (Umeyama fits). Prints "
                    "the residuals and, since the simulator knows them, "
                    "the errors against the true poses; writes the "
                    "extrinsics file the fusion reads.")
    p.add_argument("scenario", help="scenario YAML whose sensors to "
                   "calibrate, e.g. diagrams/responsive.yaml")
    p.add_argument("--out", default="extrinsics.yaml", metavar="FILE",
                   help="where to write the extrinsics (default: "
                        "extrinsics.yaml)")
    p.add_argument("--duration", type=positive, default=20.0,
                   help="seconds of calibration motion (default 20)")
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_calibrate)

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
    foxglove_option(p)
    p.add_argument("--log", metavar="FILE.mcap",
                   help="record the replayed run as a new log")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar")
    p.set_defaults(run=command_replay)

    p = commands.add_parser(
        "bench", help="benchmark this machine against the budgets",
        description="Times the controller, fusion, Kinect and kinematics "
                    "steps and the real-time factors, in one table.")
    optional_scenario(p)
    p.add_argument("--repeats", type=count(1), default=1000,
                   help="calls per component row (default 1000)")
    p.add_argument("--memory-cycles", type=count(0), default=3,
                   metavar="N",
                   help="measure the peak memory of an N-cycle run in a "
                        "child process (default 3; 0 skips it)")
    p.add_argument("--profile", action="store_true",
                   help="also print the share of a full-cell tick per "
                        "system")
    p.add_argument("--real-time", type=positive, metavar="S",
                   help="also run `hrc-cell run` for S seconds against "
                        "the UR3 emulator, with the Kinects in-process and "
                        "as two kinect-nodes, each program in a process of "
                        "its own: the control loop's jitter and the "
                        "frame-to-command latency")
    p.add_argument("--real-time-host", default="127.0.0.2", metavar="HOST",
                   help="loopback address for those runs (default "
                        "127.0.0.2)")
    p.add_argument("--profile-seconds", type=positive, default=20.0,
                   metavar="S", help="simulated seconds profiled "
                                     "(default 20)")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_bench)

    p = commands.add_parser(
        "run", help="the cell in real time, driving a UR3 over RTDE",
        description="Runs the cell in wall-clock time against a UR3 (or "
                    "`hrc-cell ur-emulator`) at --robot, over RTDE with "
                    "ur_rtde: the simulated operator and Kinects, the "
                    "fusion, controller, task and monitor in this process, "
                    "speedJ at 62.5 Hz. The same summary, JSON and MCAP as "
                    "simulate, and the control loop's jitter. The robot "
                    "must be at the scenario's home (--go-home moves it, "
                    "slowly). Ctrl-C or SIGTERM: speedStop, then exit.")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                                    "diagrams/responsive.yaml")
    p.add_argument("--robot", required=True, metavar="HOST",
                   help="the UR controller's address")
    p.add_argument("--go-home", action="store_true",
                   help="move a robot that is not at home there (moveJ at "
                        "0.2 rad/s) instead of refusing")
    p.add_argument("--duration", type=positive, metavar="S",
                   help="stop after S seconds")
    p.add_argument("--json", metavar="FILE",
                   help="also write the summary as JSON")
    p.add_argument("--log", nargs="?", const="auto", metavar="FILE.mcap",
                   help="record an MCAP log (default file: "
                        "runs/NAME-seedS-TIME.mcap)")
    foxglove_option(p)
    p.add_argument("--skeletons", nargs=2, metavar="ENDPOINT",
                   help="the body trackers' streams, tcp://HOST:PORT each, "
                        "in the scenario's kinects order (`hrc-cell "
                        "kinect-node` or a bridge in its schema); default: "
                        "the operator and Kinects simulated in-process")
    p.add_argument("--keys", metavar="DIR",
                   help="CurveZMQ keys (`hrc-cell keys`): accept only the "
                        "sensors' keys on --skeletons")
    scenario_options(p)
    p.set_defaults(run=command_run)

    p = commands.add_parser(
        "kinect-node", help="a body-tracker PC: one sensor's frames over "
                            "ZeroMQ",
        description="Publishes one Kinect's body frames (the BodyFrame "
                    "schema of the README with Unix times, a sequence "
                    "number and the send time) over ZeroMQ PUB at "
                    "--publish, at the wall-clock times they are "
                    "delivered: simulated (the scenario's operator seen by "
                    "this sensor alone; no robot here, so the operator is "
                    "open-loop) or replayed from a log. `hrc-cell run "
                    "--skeletons` subscribes.")
    p.add_argument("scenario", help="scenario YAML, e.g. "
                                    "diagrams/responsive.yaml")
    p.add_argument("--sensor", required=True, metavar="NAME",
                   help="the scenario's Kinect to be (e.g. master, slave)")
    source = p.add_mutually_exclusive_group(required=True)
    source.add_argument("--simulate", action="store_true",
                        help="simulate the operator and this sensor")
    source.add_argument("--replay", metavar="LOG.mcap",
                        help="send this sensor's frames of a log")
    p.add_argument("--publish", required=True, metavar="tcp://HOST:PORT",
                   help="where to publish (bound here)")
    p.add_argument("--keys", metavar="DIR",
                   help="CurveZMQ keys (`hrc-cell keys`): publish with "
                        "this sensor's key, to the keys in DIR only")
    p.add_argument("--epoch", type=float, metavar="UNIX_S",
                   help="the Unix time of the operator's (or log's) time "
                        "zero (default: now); simulated nodes of one "
                        "operator need the same epoch")
    p.add_argument("--duration", type=positive, metavar="S",
                   help="stop after S seconds of frames")
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_kinect_node)

    p = commands.add_parser(
        "keys", help="make CurveZMQ keys for the sensors and the fusion",
        description="Writes a CurveZMQ key pair for the fusion PC "
                    "(fusion.key, fusion.key_secret) and for each sensor "
                    "of the scenario (NAME.key, NAME.key_secret) into DIR, "
                    "keeping any already there. Give each PC its own "
                    "secret file and the others' public .key files.")
    p.add_argument("directory", metavar="DIR",
                   help="folder for the key files (made if missing)")
    optional_scenario(p)
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_keys)

    p = commands.add_parser(
        "ur-emulator", help="a simulated UR3 behind UR's RTDE, dashboard "
                            "and script ports",
        description="Serves the scenario's simulated UR3 (the station's "
                    "MultibodyPlant, in real time at the servo rate) "
                    "behind the interfaces ur_rtde uses: RTDE on 30004, "
                    "the dashboard server on 29999, the script port "
                    "30003, as a CB3 with PolyScope 3.15. For testing "
                    "hrc-cell's RTDE path and any ur_rtde client without "
                    "a robot.")
    optional_scenario(p)
    p.add_argument("--host", default="127.0.0.1",
                   help="the address to serve on (default 127.0.0.1)")
    p.add_argument("--duration", type=positive, metavar="S",
                   help="stop after S seconds (default: until Ctrl-C)")
    scenario_options(p, cycles=False)
    p.set_defaults(run=command_ur_emulator)
    return parser


def command_run(args):
    import signal

    import numpy as np

    from cell.perception.body_stream import FrameReceiver
    from cell.robot.rtde_station import stop_robots
    args.set = list(args.set or []) + ["robot.interface=rtde",
                                        f"robot.host={args.robot}"]
    scenario = _load(args.scenario, args)
    if args.keys and not args.skeletons:
        raise CellInputError(args.keys, "--keys secures --skeletons")
    _warm_up(scenario)
    receivers = None
    if args.skeletons:
        receivers = [FrameReceiver(endpoint, kinect.name, args.keys)
                     for endpoint, kinect in zip(args.skeletons,
                                                 scenario.kinects)]
    log = _log_path(args, scenario)
    if log:
        print(f"logging to {log}", file=sys.stderr)
    live = _live_view(args)
    # SIGTERM as Ctrl-C: the robot is stopped before the process ends.
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        run = _run(scenario, args.quiet, log_path=log, realtime=True,
                   duration=args.duration, go_home=args.go_home,
                   skeletons=receivers, live=live)
    except KeyboardInterrupt:
        print("hrc-cell: interrupted; the robot was stopped (speedStop)",
              file=sys.stderr)
        return 130
    finally:
        stop_robots()
        for receiver in receivers or ():
            receiver.close()
        _close(live)
    arm = run.cell.station.GetSubsystemByName("rtde_arm")

    def percentile(values, q):
        return float(np.percentile(values, q)) if len(values) else math.nan
    jitter, latency = (percentile(arm.jitter(), 99),
                       percentile(arm.latencies, 99))
    print(format_summary(run.summary))
    print(f"control loop (RTDE, 62.5 Hz)       jitter p99 {jitter * 1e3:.2f}"
          f" ms over {len(arm.jitter())} periods")
    print(f"frame sample to speedJ             latency p99 "
          f"{latency * 1e3:.1f} ms over {len(arm.latencies)} commands")
    streams = {r.sensor: r.counts() for r in receivers or ()}
    for sensor, counts in streams.items():
        print(f"{sensor + ' stream':34s} " + ", ".join(
            f"{v} {k.replace('_', ' ')}" for k, v in counts.items()))
    if log:
        print(f"\nMCAP log (open it in Foxglove): {log}")
    if args.json:
        result = run.summary.to_dict()
        result["control_loop_jitter_p99"] = jitter
        result["control_loop_jitter_median"] = percentile(arm.jitter(), 50)
        result["frame_to_command_latency_p99"] = latency
        result["frame_to_command_latency_median"] = percentile(
            arm.latencies, 50)
        result["streams"] = streams
        Path(args.json).write_text(dumps_strict(result) + "\n")
        print(f"\nsummary written to {args.json}")
    return 0


def command_kinect_node(args):
    import signal

    from cell.perception.body_stream import FramePublisher
    from cell.realtime.kinect_node import (
        replayed_frames,
        sensor_index,
        simulated_frames,
        stream,
    )
    scenario = _load(args.scenario, args)
    index = sensor_index(scenario, args.sensor)
    _warm_up(scenario)
    frames = (simulated_frames(scenario, index) if args.simulate else
              replayed_frames(args.replay, scenario, index))
    publisher = FramePublisher(args.publish, args.sensor, args.keys)
    epoch = time.time() if args.epoch is None else args.epoch
    print(f"kinect-node {args.sensor}: "
          f"{'simulating' if args.simulate else 'replaying ' + args.replay}"
          f", publishing on {args.publish}"
          f"{' (CurveZMQ)' if args.keys else ''}, time zero at Unix "
          f"{epoch:.3f}. Ctrl-C stops.", flush=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        sent, skipped = stream(frames, publisher, epoch, args.duration)
    except KeyboardInterrupt:
        sent, skipped = publisher.sent, None
    finally:
        publisher.close()
    print(f"kinect-node {args.sensor}: {sent} frames sent"
          f"{'' if skipped is None else f', {skipped} overdue skipped'}")
    return 0


def command_keys(args):
    from cell.perception.body_stream import create_keys
    scenario = _load(args.scenario, args)
    for path in create_keys(args.directory,
                            [k.name for k in scenario.kinects]):
        print(f"{path} (public: {path.with_suffix('.key').name})")
    print("Each PC keeps its own .key_secret; the fusion PC needs the "
          "sensors' .key files, each sensor PC fusion.key.")
    return 0


def command_ur_emulator(args):
    import signal
    import threading

    from cell.assembly.checks import home_configuration
    from cell.robot.ur_emulator import (
        CONTROLLER_VERSION,
        DASHBOARD_PORT,
        RTDE_PORT,
        SCRIPT_PORT,
        UrEmulator,
    )
    scenario = _load(args.scenario, args)
    _warm_up(scenario)
    emulator = UrEmulator(scenario.robot,
                          scenario.resolve(scenario.model_directives),
                          home_configuration(scenario), args.host)
    try:
        emulator.start()
    except OSError as e:
        raise CellInputError(f"{args.host}", f"cannot serve the UR ports: "
                             f"{e}") from None
    version = ".".join(str(v) for v in CONTROLLER_VERSION[:3])
    print(f"UR3 emulator (PolyScope {version}, "
          f"{1 / scenario.robot.time_step:.0f} Hz) on {args.host}: RTDE "
          f"{RTDE_PORT}, dashboard {DASHBOARD_PORT}, script {SCRIPT_PORT}; "
          "the arm at the scenario's home. Ctrl-C stops.", flush=True)
    done = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: done.set())
    done.wait(args.duration)
    emulator.stop()
    return 0


def main(argv=None):
    args = make_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else
                        logging.WARNING, format="%(levelname)s: %(message)s")
    try:
        return args.run(args)
    except CellInputError as e:
        print(f"hrc-cell: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:  # a stuck run, an unreadable path, ...
        if args.verbose:
            raise
        print(f"hrc-cell: error: {type(e).__name__}: {e} (run with -v for "
              "the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
