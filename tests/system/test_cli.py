"""The hrc-cell command line, run as a user runs it (a subprocess)."""

from pathlib import Path
import subprocess
import sys
import tempfile
import time
import unittest

from tests.system.results_schema import check_result

ROOT = Path(__file__).resolve().parents[2]
RESPONSIVE = str(ROOT / "diagrams" / "responsive.yaml")
# A quick cell for the command line: same layout and controller, a brisk
# robot and a short human cycle (about 40 s simulated).
QUICK = ["--set", "task.pick_zone_speed=0.4",
         "--set", "task.collaborative_zone_speed=0.2",
         "--set", "operator.durations.glue_A=6",
         "--set", "operator.durations.prepare_AB=8",
         "--set", "operator.durations.assemble=8",
         "--set", "operator.durations.check_deliver=8"]


def hrc_cell(*args):
    return subprocess.run([sys.executable, "-m", "cell.cli", *args],
                          cwd=ROOT, capture_output=True, text=True,
                          timeout=600)


class TestCommandLine(unittest.TestCase):
    def test_help_on_every_command(self):
        result = hrc_cell("--help")
        self.assertEqual(result.returncode, 0)
        for command in ("simulate", "compare", "graph", "calibrate",
                        "bench", "plot", "replay", "stopping", "faults",
                        "study"):
            self.assertIn(command, result.stdout)
            sub = hrc_cell(command, "--help")
            self.assertEqual(sub.returncode, 0, command)
            self.assertIn("usage: hrc-cell " + command, sub.stdout)

    def test_every_argument_of_every_command_has_help(self):
        import argparse

        from cell.cli.main import make_parser
        parser = make_parser()
        commands = next(a for a in parser._actions
                        if isinstance(a, argparse._SubParsersAction))
        self.assertGreaterEqual(len(commands.choices), 10)
        for name, sub in commands.choices.items():
            for action in sub._actions:
                with self.subTest(command=name, argument=action.dest):
                    self.assertTrue(action.help, "no help text")

    def test_broken_scenario_is_one_clear_error(self):
        with tempfile.NamedTemporaryFile("w", suffix=".yaml",
                                         delete=False) as f:
            f.write("avoidance:\n  rho: far\n")
        result = hrc_cell("simulate", f.name)
        self.assertEqual(result.returncode, 2)
        self.assertIn(f.name, result.stderr)
        self.assertIn("avoidance.rho", result.stderr)
        self.assertNotIn("Traceback", result.stderr)

    def test_simulate_prints_the_summary_and_writes_json_and_records(self):
        with tempfile.TemporaryDirectory() as out:
            summary = Path(out) / "summary.json"
            records = Path(out) / "records.csv"
            result = hrc_cell("simulate", RESPONSIVE, "--cycles", "1",
                              "--json", str(summary), "--records",
                              str(records), *QUICK)
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn("mean cycle time", result.stdout)
            self.assertIn("cycle 1/1", result.stderr)       # progress
            data = check_result(summary, "simulate")["summary"]
            self.assertEqual(len(data["cycles"]), 1)
            for key in ("mean_cycle_time", "min_control_point_distance",
                        "min_clearance", "protective_stops",
                        "real_time_factor"):
                self.assertIn(key, data)
            self.assertGreater(data["mean_cycle_time"], 20)
            # The table and the JSON say the same.
            self.assertIn(f"{data['mean_cycle_time']:8.2f} s", result.stdout)
            self.assertIn(f"{data['min_clearance']:8.3f} m", result.stdout)
            lines = records.read_text().splitlines()
            self.assertTrue(lines[0].startswith("time,human_cycle"))
            self.assertGreater(len(lines), 1000)
            # Categories by name: every phase of the cycle, the robot's
            # operations, the stop reasons.
            import csv
            rows = list(csv.DictReader(lines))
            phases = {row["human_phase"] for row in rows}
            self.assertLessEqual({"take_A", "glue_A", "check_deliver"},
                                 phases)
            self.assertIn("place_a_A", {row["robot_operation"]
                                        for row in rows})
            self.assertLessEqual({row["stop_reason"] for row in rows},
                                 {"none", "too_close", "skeleton_invalid",
                                  "skeleton_stale", "separation"})
            float(rows[-1]["clearance"])                # still numbers

    def test_graph_and_calibrate(self):
        with tempfile.TemporaryDirectory() as out:
            result = hrc_cell("graph", RESPONSIVE, "--out", out)
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertTrue((Path(out) / "responsive.dot").is_file())
            extrinsics = Path(out) / "extrinsics.yaml"
            result = hrc_cell("calibrate", RESPONSIVE, "--duration", "3",
                              "--out", str(extrinsics))
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn("master", result.stdout)
            # The fusion reads what calibrate wrote.
            from cell.assembly.scenario import load_scenario, sensor_extrinsics
            scenario = load_scenario(RESPONSIVE, [
                f"fusion.extrinsics_file={extrinsics}"])
            poses = sensor_extrinsics(scenario)
            for pose, kinect in zip(poses, scenario.kinects):
                error = pose.translation() - kinect.pose().translation()
                self.assertLess(abs(error).max(), 0.02)

    def test_a_short_run_logged_then_replayed_and_plotted(self):
        with tempfile.TemporaryDirectory() as out:
            log = Path(out) / "short.mcap"
            result = hrc_cell("simulate", RESPONSIVE, "--duration", "6",
                              "--log", str(log))
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn(str(log), result.stdout)
            self.assert_a_short_run_said_so(result)
            again = Path(out) / "replayed.mcap"
            result = hrc_cell("replay", str(log), "-q", "--log", str(again))
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn("TCP path against the recording: largest "
                          "difference 0.000 mm", result.stdout)
            self.assertIn(f"MCAP log of the replay (open it in Foxglove): "
                          f"{again}", result.stdout)
            self.assertTrue(again.is_file())
            result = hrc_cell("plot", str(log), "--out", out)
            # Six seconds hold no place a->A: Figure 10 is skipped, said so.
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn("Figure 10 skipped", result.stderr)
            for name in ("fig7_repulsive_speed", "fig11_workflow",
                         "distance_clearance"):
                path = Path(out) / f"{name}.png"
                self.assertTrue(path.is_file())
                self.assertIn(f"wrote {path}", result.stdout)
            result = hrc_cell("replay", str(Path(out) / "missing.mcap"))
            self.assertEqual(result.returncode, 2)
            self.assertIn("missing.mcap: log file not found", result.stderr)

    def assert_a_short_run_said_so(self, result):
        # The progress (a log's lines: stderr is not a terminal) against
        # the 6 s asked for, with the remaining time; no cycle promised.
        lines = [line for line in result.stderr.splitlines()
                 if "s simulated" in line]
        self.assertGreaterEqual(len(lines), 2)
        self.assertIn("remaining", lines[0])
        self.assertIn("6.0/6 s simulated", lines[-1])
        self.assertNotIn("/3", lines[-1])
        # The summary says what happened, the safety verdict first.
        self.assertIn("no cycle completed in 6.0 s", result.stdout)
        self.assertNotIn("nan", result.stdout)
        self.assertLess(result.stdout.index("worst true clearance"),
                        result.stdout.index("mean cycle time"))
        self.assertIn("safety (mode paper)", result.stdout)

    def test_bench_prints_its_table(self):
        with tempfile.TemporaryDirectory() as out:
            path = Path(out) / "bench.json"
            result = hrc_cell("bench", "--repeats", "20", "--duration", "2",
                              "--memory-cycles", "0", "--profile",
                              "--profile-seconds", "1", "--json", str(path))
            self.assertEqual(result.returncode, 0, result.stderr)
            for row in ("controller update", "fusion step", "Kinect step",
                        "controller update with the shield (pfl)",
                        "the shield's cost over the plain update",
                        "kinematics", "full cell", "UR3 station alone, 2 ms",
                        "UR3 station alone, 8 ms", "build the cell",
                        "full cell / station alone 2 ms",
                        "empty Python updates/s"):
                self.assertIn(row, result.stdout)
            self.assertIn("machine:", result.stdout)
            profile = check_result(path, "bench")["profile"]
            systems = {row["system"] for row in profile}
            self.assertLessEqual({"PotentialFieldController", "KinectSensor",
                                  "SkeletonFusion"}, systems)


# Each command with the arguments it requires, for the parser tests.
REQUIRED = {
    "simulate": [RESPONSIVE], "compare": [], "replay": ["run.mcap"],
    "study": ["studies/paper.yaml"], "layout": ["studies/layout-pfl.yaml"],
    "faults": [], "stopping": [],
    "calibrate": [RESPONSIVE], "bench": [], "plot": ["run.mcap"],
    "graph": [RESPONSIVE], "run": [RESPONSIVE, "--robot", "127.0.0.1"],
    "kinect-node": [RESPONSIVE, "--sensor", "master", "--simulate",
                    "--publish", "tcp://127.0.0.1:1"],
    "keys": ["keys"], "ur-emulator": [],
}


class TestOptions(unittest.TestCase):
    """The options every command shares, parsed as the user types them."""

    def setUp(self):
        import argparse

        from cell.cli.main import make_parser
        self.parser = make_parser()
        self.commands = next(
            a for a in self.parser._actions
            if isinstance(a, argparse._SubParsersAction)).choices

    def test_every_command_is_listed_here(self):
        self.assertEqual(set(self.commands), set(REQUIRED))

    def test_v_and_q_after_every_command(self):
        for name, required in REQUIRED.items():
            with self.subTest(command=name):
                plain = self.parser.parse_args([name, *required])
                self.assertFalse(plain.verbose)
                self.assertFalse(plain.quiet)
                args = self.parser.parse_args([name, *required, "-v", "-q"])
                self.assertTrue(args.verbose)
                self.assertTrue(args.quiet)
                # Before the command, -v still works.
                self.assertTrue(self.parser.parse_args(
                    ["-v", name, *required]).verbose)

    def test_duration_and_overrides_where_a_run_is_made(self):
        for name in ("simulate", "compare", "replay"):
            args = self.parser.parse_args(
                [name, *REQUIRED[name], "--duration", "10", "--set",
                 "seed=2", "--seed", "3"])
            self.assertEqual(args.duration, 10.0, name)
            self.assertEqual(args.set, ["seed=2"], name)
            self.assertEqual(args.seed, 3, name)

    def test_every_help_shows_its_defaults(self):
        for name, sub in self.commands.items():
            text = sub.format_help()
            for action in sub._actions:
                if not action.option_strings or action.default in (
                        None, False, "==SUPPRESS=="):
                    continue
                with self.subTest(command=name, option=action.dest):
                    helped = sub._get_formatter()._get_help_string(action)
                    self.assertIn("default", helped)
            self.assertNotIn("%%", text)

    def test_version(self):
        result = hrc_cell("--version")
        self.assertEqual(result.returncode, 0)
        self.assertRegex(result.stdout, r"^hrc-cell \S+ \(drake 1\.\d+")


class TestHelpWhenWrong(unittest.TestCase):
    """Mistakes get an error that says what to do, before any work."""

    def test_a_mistyped_command_gets_the_nearest(self):
        result = hrc_cell("simulat", RESPONSIVE)
        self.assertEqual(result.returncode, 2)
        self.assertIn("did you mean 'simulate'?", result.stderr)

    def test_a_mistyped_field_gets_the_nearest_and_its_block(self):
        result = hrc_cell("simulate", RESPONSIVE, "--set",
                          "avoidance.rhoo=0.3")
        self.assertEqual(result.returncode, 2)
        self.assertIn("did you mean 'rho'?", result.stderr)
        self.assertIn("rho_min", result.stderr)      # the block's fields
        self.assertNotIn("Traceback", result.stderr)

    def test_an_unknown_operation_lists_them(self):
        result = hrc_cell("plot", "run.mcap", "--operation", "place_a")
        self.assertEqual(result.returncode, 2)
        self.assertIn("did you mean 'place_a_A'?", result.stderr)
        self.assertIn("pick_a, place_a_A", result.stderr)

    def test_a_bad_output_path_fails_before_the_run(self):
        for option in ("--json", "--records", "--log", "--html"):
            with self.subTest(option=option):
                start = time.monotonic()
                result = hrc_cell("simulate", RESPONSIVE, option,
                                  "/nonexistent/out.file")
                self.assertEqual(result.returncode, 2)
                self.assertIn("/nonexistent does not exist", result.stderr)
                # No simulation ran (one would take far longer).
                self.assertLess(time.monotonic() - start, 5.0)
                self.assertNotIn("simulated", result.stderr)

    def test_a_json_summary_is_not_a_log(self):
        with tempfile.TemporaryDirectory() as out:
            path = Path(out) / "summary.json"
            path.write_text('{"mean_cycle_time": 112.0}\n')
            for command in ("replay", "plot"):
                result = hrc_cell(command, str(path))
                self.assertEqual(result.returncode, 2, command)
                self.assertIn("this is a --json summary", result.stderr)
                self.assertIn("simulate --log", result.stderr)

    def test_graph_writes_into_its_own_folder(self):
        import os
        with tempfile.TemporaryDirectory() as out:
            result = subprocess.run(
                [sys.executable, "-m", "cell.cli", "graph", RESPONSIVE],
                cwd=out, capture_output=True, text=True, timeout=600,
                env={**os.environ, "PYTHONPATH": str(ROOT)})
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertTrue((Path(out) / "graphs" / "responsive.dot")
                            .is_file())
            svg = (Path(out) / "graphs" / "responsive.svg").is_file()
            self.assertEqual(svg, "not installed" not in result.stderr)


if __name__ == "__main__":
    unittest.main()
