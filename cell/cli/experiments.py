"""The commands that measure: randomized studies, the fault campaign, the
robot's stops, the Kinects' calibration and the benchmarks."""

from pathlib import Path

from cell.cli import options
from cell.cli.results import requested
from cell.core.errors import CellInputError, did_you_mean


def command_study(args):
    from cell.experiments.study import load_study, run_trial_summary
    loaded = load_study(args.study)
    if args.trial is not None:
        if args.trial >= loaded.study.trials:
            raise CellInputError(args.study, f"--trial {args.trial}: the "
                                 f"study has {loaded.study.trials} trials")
        row, scenario, summary = run_trial_summary(loaded, args.trial,
                                                   log_path=args.log)
        for key, value in row.items():
            print(f"{key:24s} {value}")
        if args.json:
            values = {column: row[column] for column in loaded.columns()}
            if scenario is None:    # the trial's values were refused
                scenario = options.load(loaded.scenario_source, args)
            options.write_result(
                args.json, "study", scenario,
                requested(loaded.study.cycles,
                               loaded.study.duration or None),
                trial={"index": row["trial"], "seed": row["seed"],
                       "values": values, "error": row["error"],
                       "wall_time": row["wall_time"]},
                summary=summary and summary.to_dict())
        if args.log:
            print(f"wrote {args.log}")
        return 0 if row["error"] is None else 1

    from cell.cli.progress import StudyProgress
    from cell.experiments.study_report import (
        format_report,
        write_contacts,
        write_figures,
    )
    from cell.experiments.study_runner import run_study
    out = Path(args.out or Path(args.study).with_suffix(""))
    store, ran, wall = run_study(
        loaded, out, args.trials, args.workers, args.scheduler, args.force,
        progress=lambda total: StudyProgress(total, args.quiet),
        check=not args.no_check, cells=args.cell)
    if store.checked:
        print(f"re-ran the stored trials {store.checked}: their rows are "
              "unchanged, so the new trials belong to the same study")
    table = store.table()
    print(f"{ran} trials run now in {wall:.0f} s, {table.num_rows} in "
          f"{out}/trials")
    report = format_report(table, loaded)
    print(report)
    (out / "report.txt").write_text(report + "\n")
    print(f"wrote {out / 'report.txt'}")
    for path in (write_contacts(table, loaded, out),
                 *write_figures(table, loaded, out)):
        print(f"wrote {path}")
    return 0


def command_layout(args):
    from cell.cli.progress import ITEMS, Bar
    from cell.experiments.layout import load_layout
    from cell.experiments.layout_search import (
        candidates_table,
        run_search,
        write_results,
    )
    loaded = load_layout(args.layout)
    out = Path(args.out or Path(args.layout).with_suffix(""))

    def progress(total, done, infeasible):
        bar = Bar("layout", total, ITEMS, "candidates", args.quiet)
        bar.show(done, f"{infeasible} infeasible")

        def report(done, infeasible, trials=0):
            bar.show(done, f"{infeasible} infeasible, {trials} operator "
                     "trials run")
        report.close = bar.close
        return report
    if args.validate:
        return _validate_layouts(args, loaded, out)
    if args.dashboard:
        from cell.experiments.layout_search import serve_dashboard
        try:
            serve_dashboard(out, args.host, args.port, lambda: print(
                f"serving {out} at http://{args.host}:{args.port}/"
                "dashboard (Ctrl-C ends it)", flush=True))
        except KeyboardInterrupt:
            return 130
        return 0
    store, study, run = run_search(
        loaded, out, args.candidates, args.operators, args.workers,
        args.scheduler, progress)
    print(f"{run.evaluated} candidates evaluated and {run.infeasible} "
          f"found infeasible now, in {run.wall:.0f} s (the engine's share "
          f"{run.engine / max(run.wall, 1e-9):.1%}); {len(study.trials)} "
          f"in {out}")
    paths = write_results(loaded, store, study)
    print((store.out / "report.txt").read_text(), end="")
    for path in paths:
        print(f"wrote {path}")
    if args.json:
        scenario = options.load(loaded.scenario_source, args)
        rows = candidates_table(loaded, store, study)
        names = [v.name for v in loaded.search.variables]
        candidates = [
            {**{k: r[k] for k in ("candidate", "base", "state", "feasible",
                                  "reason", "on_front", "trials")},
             "variables": {n: r[n] for n in names},
             "objectives": {o.metric: r[o.metric]
                            for o in loaded.search.objectives}}
            for r in rows]
        options.write_result(
            args.json, "layout", scenario,
            requested(loaded.search.operators.cycles,
                      loaded.search.operators.duration),
            candidates=candidates)
        print(f"wrote {args.json}")
    return 0


def _validate_layouts(args, loaded, out):
    """layout --validate K: the front and the base layout re-run with K
    new operators each; the table printed and written to
    OUT/validation.txt."""
    from cell.cli.progress import StudyProgress
    from cell.experiments.layout_search import (
        format_validation,
        open_search,
        run_validation,
    )
    if not (out / "search.json").is_file():
        raise CellInputError(out, "--validate: holds no search; run the "
                             "search first (without --validate)")
    store, study = open_search(loaded, out, args.operators)
    results = run_validation(
        loaded, store, study, args.validate, args.workers, args.scheduler,
        lambda total: StudyProgress(total, args.quiet, label="validate"))
    text = format_validation(loaded, study, results)
    print(text)
    (out / "validation.txt").write_text(text + "\n")
    print(f"wrote {out / 'validation.txt'}")
    return 0


def command_faults(args):
    from cell.cli.progress import ITEMS, Bar
    from cell.experiments.fault_campaign import (
        CAMPAIGN,
        DEFAULT_TIME,
        campaign_at_work,
        fault_name,
        format_campaign,
        run_campaign,
    )
    scenario = options.load(args.scenario, args)
    wanted = args.fault or []
    for name in wanted:
        if not any(name in (f.kind, fault_name(f)) for f in CAMPAIGN):
            kinds = sorted({f.kind for f in CAMPAIGN})
            hint = did_you_mean(name, kinds)
            raise CellInputError("--fault", f"unknown fault {name!r}{hint} "
                                 f"(the faults: {', '.join(kinds)})")
    chosen = [not wanted or any(name in (f.kind, fault_name(f))
                                for name in wanted) for f in CAMPAIGN]
    try:
        faults, prefix = campaign_at_work(
            scenario, DEFAULT_TIME if args.time is None else args.time)
    except ValueError as e:
        raise CellInputError(args.scenario, str(e)) from None
    limit = next(f for f in faults if f.kind == "joint_limit")
    faults = [f for f, keep in zip(faults, chosen) if keep]

    bar = Bar("faults", len(faults), ITEMS, "faults", args.quiet)

    def progress(i, n, name):
        bar.show(i, f"now {name}")
    try:
        results = run_campaign(scenario, faults, args.window, progress,
                               prefix)
        bar.show(len(faults))
    finally:
        bar.close()
    print(f"faults injected at t = {limit.time:.3f} s (the robot at work,"
          f" {limit.robot_joint} the fastest joint, its limits closing in "
          f"to {limit.angle:.2f} deg) into {args.scenario} (safety mode "
          f"{scenario.safety.mode}):")
    print(format_campaign(results))
    if args.json:
        options.write_result(
            args.json, "faults", scenario,
            # Without a window each fault's run lasts until its cycle.
            requested(cycles=None if args.window else 1),
            faults=[r.to_dict() for r in results])
        print(f"campaign written to {args.json}")
    return 0 if all(r.safe for r in results) else 1


def command_stopping(args):
    from cell.assembly.diagram import build_cell
    from cell.robot.stopping import (
        LEAD_SPEEDS,
        SWEEP_SPEEDS,
        format_stopping_table,
        stopping_table,
    )
    scenario = options.load(args.scenario, args)
    rows = stopping_table(scenario, build_cell(scenario).q_home,
                          SWEEP_SPEEDS if args.sweep else LEAD_SPEEDS)
    print(f"speedj stops of the simulated UR3 (acceleration "
          f"{scenario.robot.speedj_acceleration} rad/s^2, stop_delay "
          f"{scenario.safety.stop_delay * 1e3:.0f} ms), from home:")
    print(format_stopping_table(rows))
    if args.json:
        options.write_result(args.json, "stopping", scenario,
                             requested(), rows=rows)
    return 0


def command_calibrate(args):
    from pydrake.common.yaml import yaml_dump_typed

    from cell.experiments.calibration import calibrate, to_extrinsics_file
    scenario = options.load(args.scenario, args)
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
    scenario = options.load(args.scenario, args)
    rows = run_benchmarks(scenario, repeats=args.repeats,
                          cell_seconds=args.duration,
                          plant_seconds=args.duration / 2)
    if args.real_time:
        rows += real_time_rows(args.scenario, args.real_time,
                               args.real_time_host)
    if args.study:
        from cell.experiments.bench import study_rows
        from cell.experiments.study import load_study
        rows += study_rows(load_study(args.study), args.study_trials)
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
    span = requested(duration=args.duration)
    if args.profile:
        profile = profile_cell(scenario, args.profile_seconds)
        print(f"\nfull cell, {args.profile_seconds:g} s simulated: where "
              "the wall time goes (each system's own callbacks)")
        print(format_profile(profile))
        result["profile"] = [dict(zip(("system", "share", "us_per_second",
                                       "calls_per_second"), row))
                             for row in profile]
    if args.json:
        options.write_result(args.json, "bench", scenario, span, **result)
    return 0


def add_parsers(commands):
    """Adds this group's commands to the `commands` subparsers."""
    p = commands.add_parser(
        "study", help="run a randomized study on Dask, results in Parquet",
        description="Runs the study's trials (randomized scenarios, an "
                    "optional grid) on dask.distributed: a LocalCluster "
                    "of single-threaded worker processes, or a running "
                    "cluster with --scheduler. Each finished trial is "
                    "written to OUT/trials as Parquet; a rerun skips the "
                    "finished ones. Prints a summary per grid cell, "
                    "lists every contact in OUT/contacts.csv and "
                    "writes figures beside the results. --trial K reruns "
                    "one trial in this process, with its log.")
    p.add_argument("study", help="study YAML, e.g. studies/paper.yaml")
    p.add_argument("--trials", type=options.count(1), metavar="N",
                   help="run trials 0 .. N-1 (default: the study's)")
    p.add_argument("--cell", action="append", default=[],
                   metavar="FIELD=VALUE",
                   help="run only the trials of the grid cells with this "
                        "value, e.g. safety.mode=pfl (repeatable; the "
                        "report covers every stored trial)")
    options.engine_options(p)
    p.add_argument("--out", metavar="DIR", help="results folder (default: "
                   "the study file's name without .yaml)")
    p.add_argument("--force", action="store_true",
                   help="start over in a folder that holds another "
                        "study's results")
    p.add_argument("--no-check", action="store_true",
                   help="resume without first re-running the first stored "
                        "trial of each grid cell to check that the code "
                        "still gives its row")
    p.add_argument("--trial", type=options.count(0), metavar="K",
                   help="run only trial K, here, and print its row")
    p.add_argument("--json", metavar="FILE",
                   help="with --trial: write its row as JSON")
    p.add_argument("--log", metavar="FILE.mcap",
                   help="with --trial: write its MCAP log")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines")
    p.set_defaults(run=command_study)

    p = commands.add_parser(
        "layout", help="search the cell's layout on Optuna and Dask",
        description="Searches the layout file's design variables (the "
                    "stations, the operator, the robot's base and its "
                    "yaw, the Kinects' positions and aims) for its "
                    "objectives: Optuna proposes "
                    "candidates, the infeasible ones are set aside without "
                    "simulating, the rest are tried with the file's "
                    "randomized operators on dask.distributed. OUT holds "
                    "Optuna's journal (a rerun resumes), each trial's "
                    "row, candidates.parquet, the Pareto front as "
                    "scenarios in front/ and report.txt.")
    p.add_argument("layout", help="layout search YAML, e.g. "
                   "studies/layout-pfl.yaml")
    p.add_argument("--candidates", type=options.count(1), metavar="N",
                   help="candidates to decide in all (default: the "
                        "file's)")
    p.add_argument("--operators", type=options.count(1), metavar="K",
                   help="randomized operator trials per candidate "
                        "(default: the file's)")
    options.engine_options(p)
    p.add_argument("--out", metavar="DIR", help="results folder (default: "
                   "the layout file's name without .yaml)")
    p.add_argument("--validate", type=options.count(1), metavar="K",
                   help="instead of searching, re-run the front's layouts "
                        "and the base one with K new randomized operators "
                        "each, with 95 %% bounds")
    p.add_argument("--dashboard", action="store_true",
                   help="instead of searching, serve OUT's search to a "
                        "browser with optuna-dashboard (it can watch a "
                        "running search)")
    p.add_argument("--host", default="127.0.0.1",
                   help="with --dashboard: the address to serve on")
    p.add_argument("--port", type=options.count(1), default=8080,
                   help="with --dashboard: the port to serve on")
    p.add_argument("--json", metavar="FILE",
                   help="also write the candidates as JSON")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines")
    p.set_defaults(run=command_layout)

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
    options.optional_scenario(p)
    p.add_argument("--fault", metavar="NAME", action="append",
                   help="only this fault kind, e.g. frozen_frames "
                        "(repeatable; default: every fault)")
    p.add_argument("--time", type=options.positive, metavar="S",
                   help="each fault starts at the first instant from S "
                        "on at which the fault-free robot moves (default "
                        "15 s: the robot crosses p_B while the operator "
                        "takes B)")
    p.add_argument("--window", type=options.positive, metavar="S",
                   help="simulate only this long after each fault (default:"
                        " until the first cycle is complete)")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_faults)

    p = commands.add_parser(
        "stopping", help="the robot's measured stops beside the SSM model",
        description="Measures the simulated UR3's stop (a speedj command "
                    "held, then zero) for several joint directions and "
                    "speeds, and prints stopping time and TCP distance "
                    "beside the model the SSM layer uses for T_s and S_s, "
                    "the joints' return after the stop, and where the "
                    "model's margins are least.")
    options.optional_scenario(p)
    p.add_argument("--sweep", action="store_true",
                   help="every leading-joint speed from 0.01 to 1.00 rad/s "
                        "in 0.01 steps (400 stops, about a minute) instead "
                        "of 0.1, 0.2, 0.4 and 0.8")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_stopping)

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
    p.add_argument("--duration", type=options.positive, default=20.0,
                   help="seconds of calibration motion (default 20)")
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_calibrate)

    p = commands.add_parser(
        "bench", help="benchmark this machine against the budgets",
        description="Times the controller, fusion, Kinect and kinematics "
                    "steps and the real-time factors, in one table.")
    options.optional_scenario(p)
    p.add_argument("--repeats", type=options.count(1), default=1000,
                   help="calls per component row (default 1000)")
    p.add_argument("--duration", type=options.positive, default=10.0,
                   metavar="S",
                   help="simulated seconds of each real-time-factor run of "
                        "the full cell (default 10; the station alone runs "
                        "half of it)")
    p.add_argument("--memory-cycles", type=options.count(0), default=3,
                   metavar="N",
                   help="measure the peak memory of an N-cycle run in a "
                        "child process (default 3; 0 skips it)")
    p.add_argument("--profile", action="store_true",
                   help="also print the share of a full-cell tick per "
                        "system")
    p.add_argument("--real-time", type=options.positive, metavar="S",
                   help="also run `hrc-cell run` for S seconds against "
                        "the UR3 emulator, with the Kinects in-process and "
                        "as two kinect-nodes, each program in a process of "
                        "its own: the control loop's jitter and the "
                        "frame-to-command latency")
    p.add_argument("--real-time-host", default="127.0.0.2", metavar="HOST",
                   help="loopback address for those runs (default "
                        "127.0.0.2)")
    p.add_argument("--study", metavar="STUDY.yaml",
                   help="also run the study's first trials as a study runs "
                        "them, one worker per core: each grid cell's wall "
                        "time per trial and the trials an hour")
    p.add_argument("--study-trials", type=options.count(1), default=40,
                   metavar="N", help="with --study: how many trials")
    p.add_argument("--profile-seconds", type=options.positive, default=20.0,
                   metavar="S", help="simulated seconds profiled "
                                     "(default 20)")
    p.add_argument("--json", metavar="FILE", help="also write JSON")
    options.scenario_options(p, cycles=False)
    p.set_defaults(run=command_bench)
