"""Every command's --json against the committed JSON Schema
(cell/cli/result.schema.json): simulate, replay, compare, faults, study
--trial and stopping here (in this process, on short spans); bench, run
and the full fault campaigns where their own tests make them (test_cli,
test_ur_emulator, test_faults)."""

import copy
from pathlib import Path
import shutil
import tempfile
import unittest

import jsonschema

from cell.cli.results import SCHEMA_NAME, load_schema
from tests.system.results_schema import check_result
from tests.system.shared_runs import command_line

ROOT = Path(__file__).resolve().parents[2]
RESPONSIVE = str(ROOT / "diagrams" / "responsive.yaml")
SMALL_STUDY = str(ROOT / "tests" / "system" / "data" / "small_study.yaml")


def run(*argv):
    """hrc-cell ARGV -q in this process; its exit status."""
    return command_line(*argv, "-q")[0]


class TestEveryJsonAgainstTheSchema(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.out = Path(tempfile.mkdtemp(prefix="hrc-cell-results-"))

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.out, ignore_errors=True)

    def test_simulate_and_replay(self):
        log, first, second = (self.out / name for name in (
            "run.mcap", "simulate.json", "replay.json"))
        self.assertEqual(run("simulate", RESPONSIVE, "--duration", "3",
                             "--log", str(log), "--json", str(first)), 0)
        simulated = check_result(first, "simulate")
        self.assertEqual(simulated["scenario"],
                         {"path": RESPONSIVE, "name": "responsive"})
        self.assertEqual(simulated["requested"],
                         {"cycles": 3, "duration": 3.0, "wall_time": None})
        summary = simulated["summary"]
        # Three seconds finish no cycle: no mean, not a NaN.
        self.assertEqual(summary["cycles"], [])
        self.assertIsNone(summary["mean_cycle_time"])
        self.assertAlmostEqual(summary["simulated_time"], 3.0)
        self.assertEqual(run("replay", str(log), "--json", str(second)), 0)
        replayed = check_result(second, "replay")
        self.assertLess(replayed["tcp_vs_recording"]["max"], 1e-6)
        self.assertEqual(set(replayed["summary"]), set(summary))

    def test_compare(self):
        path = self.out / "compare.json"
        self.assertEqual(run("compare", "--duration", "2", "--json",
                             str(path)), 0)
        document = check_result(path, "compare")
        self.assertEqual([r["label"] for r in document["runs"]],
                         ["responsive (paper)", "responsive (ssm)",
                          "responsive (pfl)", "sequential (paper)"])
        for entry in document["runs"]:
            self.assertEqual(entry["requested"]["duration"], 2.0)
            self.assertAlmostEqual(entry["summary"]["simulated_time"], 2.0)

    def test_faults(self):
        path = self.out / "faults.json"
        status = run("faults", "--fault", "blackout", "--time", "2",
                     "--window", "0.5", "--json", str(path))
        self.assertIn(status, (0, 1))
        document = check_result(path, "faults")
        (fault,) = document["faults"]
        self.assertEqual(fault["fault"], "blackout (both)")
        self.assertGreater(fault["summary"]["simulated_time"], 2.5)

    def test_study_trial(self):
        path = self.out / "trial.json"
        self.assertEqual(run("study", SMALL_STUDY, "--trial", "1",
                             "--json", str(path)), 0)
        document = check_result(path, "study")
        self.assertEqual(document["trial"]["index"], 1)
        self.assertIsNone(document["trial"]["error"])
        self.assertEqual(set(document["trial"]["values"]),
                         {"operator.stature", "operator.peak_hand_speed",
                          "avoidance.rho"})
        self.assertAlmostEqual(document["summary"]["simulated_time"], 4.0)

    def test_stopping(self):
        path = self.out / "stopping.json"
        self.assertEqual(run("stopping", "--json", str(path)), 0)
        self.assertGreater(len(check_result(path, "stopping")["rows"]),
                           0)

    def test_the_schema_refuses_a_drifted_document(self):
        path = self.out / "drift.json"
        self.assertEqual(run("simulate", RESPONSIVE, "--duration", "1",
                             "--json", str(path)), 0)
        good = check_result(path, "simulate")
        for change in (
                lambda d: d["summary"].pop("min_clearance"),
                lambda d: d["summary"].update(protective_stops=0),
                lambda d: d["summary"].update(extra_figure=1.0),
                lambda d: d.update(schema={"name": SCHEMA_NAME,
                                           "version": 0}),
                lambda d: d.pop("summary")):
            bad = copy.deepcopy(good)
            change(bad)
            with self.assertRaises(jsonschema.ValidationError):
                jsonschema.validate(bad, load_schema())


if __name__ == "__main__":
    unittest.main()
