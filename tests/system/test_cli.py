"""The hrc-cell command line, run as a user runs it (a subprocess)."""

import json
from pathlib import Path
import subprocess
import sys
import tempfile
import unittest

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
            data = json.loads(summary.read_text())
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

    def test_log_then_replay_and_plot(self):
        with tempfile.TemporaryDirectory() as out:
            log = Path(out) / "short.mcap"
            result = hrc_cell("simulate", RESPONSIVE, "--duration", "6",
                              "--log", str(log), "-q")
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn(str(log), result.stdout)
            result = hrc_cell("replay", str(log), "-q")
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn("TCP path against the recording: largest "
                          "difference 0.000 mm", result.stdout)
            result = hrc_cell("plot", str(log), "--out", out)
            # Six seconds hold no place a->A: Figure 10 is skipped, said so.
            self.assertEqual(result.returncode, 0, result.stderr)
            self.assertIn("Figure 10 skipped", result.stderr)
            for name in ("fig7_repulsive_speed", "fig11_workflow",
                         "distance_clearance"):
                self.assertTrue((Path(out) / f"{name}.png").is_file())
            result = hrc_cell("replay", str(Path(out) / "missing.mcap"))
            self.assertEqual(result.returncode, 2)
            self.assertIn("missing.mcap: log file not found", result.stderr)

    def test_bench_prints_its_table(self):
        with tempfile.TemporaryDirectory() as out:
            path = Path(out) / "bench.json"
            result = hrc_cell("bench", "--repeats", "20", "--memory-cycles",
                              "0", "--profile", "--profile-seconds", "1",
                              "--json", str(path))
            self.assertEqual(result.returncode, 0, result.stderr)
            for row in ("controller update", "fusion step", "Kinect step",
                        "kinematics", "full cell", "UR3 station alone, 2 ms",
                        "UR3 station alone, 8 ms", "build the cell",
                        "full cell / station alone 2 ms",
                        "empty Python updates/s"):
                self.assertIn(row, result.stdout)
            self.assertIn("machine:", result.stdout)
            profile = json.loads(path.read_text())["profile"]
            systems = {row["system"] for row in profile}
            self.assertLessEqual({"PotentialFieldController", "KinectSensor",
                                  "SkeletonFusion"}, systems)


if __name__ == "__main__":
    unittest.main()
