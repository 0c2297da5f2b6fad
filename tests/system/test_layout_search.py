"""The layout search end to end on 2 local Dask workers: the base layout
evaluated first, an infeasible candidate never simulated (counted by the
engine), a rerun that resumes without re-evaluating, a killed search's
candidate finished on resume, a changed layout file refused, the
results' files, the front's scenarios that simulate, and the command's
JSON against the result schema."""

import json
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
import unittest
import urllib.request

import pyarrow.parquet as pq

from cell.assembly.scenario import load_scenario
from cell.assembly.simulation import simulate
from cell.core.errors import CellInputError
from cell.experiments.layout import load_layout
from cell.experiments.layout_search import (
    format_validation,
    open_search,
    run_search,
    run_validation,
    search_space,
    write_results,
)
from tests.system.results_schema import check_result

ROOT = Path(__file__).resolve().parents[2]
LAYOUT = textwrap.dedent(f"""\
    scenario: {ROOT / "diagrams" / "responsive.yaml"}
    candidates: 4
    seed: 3
    variables:
    - {{name: station_A.x, low: 0.26, high: 0.46}}
    - {{name: operator.x, low: 0.75, high: 0.95}}
    objectives:
    - metric: mean_cycle_time
    - metric: clearance_p5
    operators:
      trials: 2
      seed: 5
      duration: 2.0
      randomize:
      - {{field: operator.stature, distribution: uniform, low: 1.55,
          high: 1.95}}
    """)
# Each Drake flavour runs the suite at the same time: its own port.
DASHBOARD_PORT = 18800 + 10 * sys.version_info.minor
# Beyond the UR3's reach with the tool down (unit test_layout).
UNREACHABLE = {"station_A.x": 0.45, "operator.x": 0.82}


class TestLayoutSearch(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.folder = tempfile.TemporaryDirectory()
        cls.file = Path(cls.folder.name) / "layout.yaml"
        cls.file.write_text(LAYOUT)
        cls.out = Path(cls.folder.name) / "out"
        cls.loaded = load_layout(cls.file)
        _, study = open_search(cls.loaded, cls.out)
        study.ask(search_space(cls.loaded.search))   # the base layout
        study.enqueue_trial(UNREACHABLE)
        # a candidate asked and never told: a search killed in flight.
        cls.killed = study.trials[0].number
        cls.reports = []

        def progress(total, done, infeasible):
            def report(*state):
                cls.reports.append(state)
            report.close = lambda: None
            return report
        cls.store, cls.study, cls.search_run = run_search(
            cls.loaded, cls.out, workers=2, progress=progress)
        cls.paths = write_results(cls.loaded, cls.store, cls.study)

    @classmethod
    def tearDownClass(cls):
        cls.folder.cleanup()

    def table(self):
        return pq.read_table(self.out / "candidates.parquet").to_pylist()

    def test_every_candidate_decided(self):
        rows = self.table()
        self.assertEqual(len(rows), 4)
        self.assertEqual({r["state"] for r in rows}, {"complete", "fail"})

    def test_the_base_layout_first_and_finished_after_the_kill(self):
        base = self.table()[0]
        self.assertTrue(base["base"])
        self.assertEqual(base["candidate"], self.killed)
        self.assertEqual(base["station_A.x"], 0.3)
        self.assertEqual(base["state"], "complete")
        self.assertEqual(self.search_run.submitted[self.killed], 2)
        # 2 s of a cell whose operator works at the table: the hands stay
        # beyond the arm, so a clearance was measured.
        self.assertGreater(base["clearance_p5"], 0.0)
        self.assertEqual(base["mean_cycle_time"], 2.0)  # none finished

    def test_an_infeasible_candidate_is_never_simulated(self):
        rows = {r["candidate"]: r for r in self.table()}
        queued = rows[self.killed + 1]
        self.assertEqual(queued["station_A.x"], UNREACHABLE["station_A.x"])
        self.assertFalse(queued["feasible"])
        self.assertIn("the UR3 cannot put its TCP", queued["reason"])
        for row in rows.values():
            submitted = self.search_run.submitted[row["candidate"]]
            self.assertEqual(submitted, 2 if row["feasible"] else 0)
            self.assertEqual(row["trials"], submitted)

    def test_a_rerun_resumes_without_re_evaluating(self):
        out = Path(self.folder.name) / "resumed"
        shutil.copytree(self.out, out)
        store, study, run = run_search(self.loaded, out, candidates=5,
                                       workers=1)
        self.assertEqual(len(study.trials), 5)
        new = study.trials[-1].number
        self.assertEqual(set(run.submitted) - {new}, set())
        self.assertEqual(run.evaluated + run.infeasible, 1)

    def test_the_progress_hears_of_every_operator_trial(self):
        # Not only of each decided candidate: a candidate's trials take
        # minutes in a real search.
        run = self.search_run
        trials = [r[2] for r in self.reports]
        self.assertEqual(run.trials, sum(run.submitted.values()))
        self.assertGreater(run.trials, 2)
        self.assertEqual(sorted(set(trials) - {0}),
                         list(range(1, run.trials + 1)))
        self.assertEqual(trials, sorted(trials))

    def test_a_changed_layout_file_is_refused(self):
        changed = Path(self.folder.name) / "changed.yaml"
        changed.write_text(LAYOUT.replace("seed: 5", "seed: 6"))
        with self.assertRaises(CellInputError) as caught:
            open_search(load_layout(changed), self.out)
        self.assertIn("use another --out", str(caught.exception))

    def test_the_front_simulates(self):
        front = sorted((self.out / "front").glob("layout-*.yaml"))
        front = [p for p in front if not p.name.endswith(".dmd.yaml")]
        on_front = [r for r in self.table() if r["on_front"]]
        self.assertEqual(len(front), len(on_front))
        self.assertGreater(len(front), 0)
        for path in front:
            scenario = load_scenario(path)
            summary = simulate(scenario, duration=0.5).summary
            self.assertAlmostEqual(summary.simulated_time, 0.5)
        report = (self.out / "report.txt").read_text()
        infeasible = sum(not r["feasible"] for r in self.table())
        self.assertIn(f"4 candidates, {infeasible} infeasible", report)

    def test_the_command_and_its_json(self):
        path = Path(self.folder.name) / "layout.json"
        done = subprocess.run(
            [sys.executable, "-m", "cell.cli", "layout", str(self.file),
             "--out", str(self.out), "--candidates", "4", "--json",
             str(path), "-q"], capture_output=True, text=True, timeout=300)
        self.assertEqual(done.returncode, 0, done.stderr)
        self.assertIn("0 candidates evaluated", done.stdout)
        document = check_result(path, "layout")
        self.assertEqual(len(document["candidates"]), 4)


    def test_validation_uses_new_operators_with_bounds(self):
        out = Path(self.folder.name) / "validated"
        shutil.copytree(self.out, out)
        store, study = open_search(self.loaded, out)
        results = run_validation(self.loaded, store, study, 2, workers=2)
        front = {t.number for t in study.best_trials}
        self.assertEqual(set(results), front | {self.killed})
        for number, rows in results.items():
            # The operators after the search's own two.
            self.assertEqual([r["trial"] for r in rows], [2, 3])
            searched = store.rows(number)
            self.assertNotEqual(rows[0]["operator.stature"],
                                searched[0]["operator.stature"])
        text = format_validation(self.loaded, study, results)
        # No contact in 2 trials: the 95 % bound is 1 - 0.05^(1/2).
        self.assertIn(f"({1 - 0.05 ** 0.5:.3f})", text)

    def test_the_dashboard_serves_the_search(self):
        host = "127.0.0.4"
        server = subprocess.Popen(
            [sys.executable, "-m", "cell.cli", "layout", str(self.file),
             "--out", str(self.out), "--dashboard", "--host", host,
             "--port", str(DASHBOARD_PORT)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.addCleanup(server.wait, 10)
        self.addCleanup(server.terminate)
        url = f"http://{host}:{DASHBOARD_PORT}"
        studies = None
        for _ in range(120):
            try:
                with urllib.request.urlopen(f"{url}/api/studies",
                                            timeout=2) as answer:
                    studies = json.load(answer)
                break
            except OSError:
                time.sleep(0.25)
        self.assertIsNotNone(studies, "the dashboard did not answer")
        self.assertEqual([s["study_name"] for s in
                          studies["study_summaries"]], ["layout"])
        browser = shutil.which("chromium")
        if not browser:
            self.skipTest("Debian's chromium is not installed (tools/test "
                          "installs it where it can)")
        page = subprocess.run(
            [browser, "--headless=new", "--no-sandbox", "--disable-gpu",
             "--virtual-time-budget=5000", "--dump-dom",
             f"{url}/dashboard"], capture_output=True, text=True,
            timeout=120).stdout
        # The page's script ran and listed the study by name.
        self.assertIn("layout", page)
        self.assertIn("minimize", page.lower())


if __name__ == "__main__":
    unittest.main()
