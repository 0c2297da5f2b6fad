"""Studies: the study file and its errors, trials as pure functions of
(study, trial number), the same results on a LocalCluster of 2 workers
and on a `dask scheduler` + `dask worker` started as separate processes,
resume without rerun, one trial rerun alone, a failing trial recorded,
the result schema, and the report's confidence bound."""

import dataclasses
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time
import unittest

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cell.assembly.scenario import load_scenario
from cell.core.errors import CellInputError
from cell.experiments.study import (
    CONTACT_FIELDS,
    METRICS,
    GridAxis,
    load_study,
    run_trial,
    trial_metrics,
    trial_scenario,
    trial_values,
)
from cell.experiments.study_report import (
    contact_figures,
    figure_omissions,
    format_report,
    group_figures,
    pareto_front,
    write_contacts,
)
from cell.experiments.study_runner import (
    clopper_pearson_upper,
    read_results,
    result_schema,
    row_differences,
    run_study,
)
from tests.system.shared_runs import window

ROOT = Path(__file__).resolve().parents[2]
SMALL = ROOT / "tests" / "system" / "data" / "small_study.yaml"
# Each Drake flavour runs the suite at the same time: its own port.
PORT = 18700 + 10 * sys.version_info.minor


def same(a, b):
    """Equal, NaN equal to NaN."""
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def rows(table):
    return table.to_pylist()


class TestStudyFile(unittest.TestCase):
    def write(self, text):
        folder = Path(tempfile.mkdtemp(prefix="hrc-study-"))
        self.addCleanup(shutil.rmtree, folder, True)
        path = folder / "study.yaml"
        path.write_text(f"scenario: {ROOT / 'diagrams' / 'responsive.yaml'}"
                        f"\n{text}")
        return path

    def test_errors_name_the_file_and_the_field(self):
        cases = {
            "trials: 0\n": "trials",
            "randomize:\n- field: operator.stature\n  distribution: "
            "gamma\n": "randomize[0].distribution",
            "randomize:\n- field: operator.stature\n  distribution: "
            "uniform\n  low: 2\n  high: 1\n": "randomize[0]",
            "randomize:\n- field: operator.height\n  distribution: "
            "uniform\n  low: 1\n  high: 2\n": "operator.height",
            "grid:\n- field: safety.mode\n  values: []\n": "grid[0].values",
            "grid:\n- field: safety.mode\n  values: [paper]\n  implies:\n"
            "    ssm: [robot.speedj_acceleration=6]\n": "grid[0].implies",
            "grid:\n- field: safety.mode\n  values: [pfl]\n  implies:\n"
            "    pfl: [robot.brakes=6]\n": "grid[0].implies",
            "colour: red\n": "colour",
        }
        for text, field in cases.items():
            with self.subTest(field=field):
                path = self.write(text)
                with self.assertRaises(CellInputError) as caught:
                    load_study(path)
                self.assertIn(str(path), str(caught.exception))
                self.assertIn(field, str(caught.exception))

    def test_the_committed_studies_load(self):
        # Each committed study, with its first trial's values applied to
        # its scenario (load_study checks that).
        # (layout-*.yaml are layout searches: test_layout.py loads them.)
        studies = sorted(p for p in (ROOT / "studies").glob("*.yaml")
                         if not p.name.startswith("layout-"))
        self.assertGreaterEqual(len(studies), 2)
        for path in studies:
            with self.subTest(study=path.name):
                loaded = load_study(path)
                self.assertGreaterEqual(loaded.study.trials, 80)
                _, values = trial_values(loaded, 0)
                self.assertEqual(set(values), {
                    *(r.field for r in loaded.study.randomize),
                    *(g.field for g in loaded.study.grid)})

    def test_a_grid_value_brings_what_it_implies(self):
        # The committed study's pfl cell runs the shield as
        # diagrams/pfl.yaml sets it; the other cells keep the base
        # scenario's braking, stop delay, speed policy, the human's
        # acceleration bounds, look-ahead, force limit and gaze.
        loaded = load_study(ROOT / "studies" / "paper.yaml")

        def settings(scenario):
            safety = scenario.safety
            return (scenario.robot.speedj_acceleration, safety.stop_delay,
                    safety.speed_policy, safety.max_acceleration,
                    safety.trunk_acceleration, safety.lookahead_periods,
                    scenario.robot.force_limit,
                    [list(k.look_at) for k in scenario.kinects])
        modes = {}
        for trial in range(3):
            scenario = trial_scenario(loaded, trial)
            modes[scenario.safety.mode] = settings(scenario)
        paper = settings(load_scenario(ROOT / "diagrams" / "responsive.yaml"))
        self.assertEqual(modes, {
            "paper": paper, "ssm": paper,
            "pfl": settings(load_scenario(ROOT / "diagrams" / "pfl.yaml"))})
        self.assertNotEqual(modes["pfl"], paper)

    def test_trials_are_pure_functions_of_the_study_and_their_number(self):
        loaded = load_study(SMALL)
        self.assertEqual(trial_values(loaded, 3), trial_values(loaded, 3))
        self.assertNotEqual(trial_values(loaded, 3)[0],
                            trial_values(loaded, 4)[0])
        draws = [trial_values(loaded, k)[1] for k in range(2000)]
        stature = np.array([d["operator.stature"] for d in draws])
        speed = np.array([d["operator.peak_hand_speed"] for d in draws])
        # The normal within its bounds; the uniform over [1, 2].
        self.assertTrue(np.all((stature >= 1.6) & (stature <= 1.9)))
        self.assertAlmostEqual(float(np.mean(stature)), 1.75, delta=0.01)
        self.assertTrue(np.all((speed >= 1.0) & (speed <= 2.0)))
        self.assertAlmostEqual(float(np.mean(speed)), 1.5, delta=0.02)
        # The grid's cells in turn.
        self.assertEqual([d["avoidance.rho"] for d in draws[:4]],
                         ["0.4", "0.3", "0.4", "0.3"])

    def test_upper_bound_of_a_rate(self):
        # No event in n trials: the exact bound is 1 - 0.05^(1/n)
        # (about 3/n, the rule of three).
        for n in (10, 100, 1000):
            self.assertAlmostEqual(clopper_pearson_upper(0, n),
                                   1 - 0.05 ** (1 / n), places=9)
        self.assertEqual(clopper_pearson_upper(5, 5), 1.0)
        self.assertGreater(clopper_pearson_upper(3, 100), 0.03)

    def test_pareto_front(self):
        # (cycle time, margin): b is slower than a and no safer, c is
        # slower and safer, d ties a exactly, e is beaten by c.
        points = [(110.0, 0.05, "a"), (115.0, 0.05, "b"),
                  (120.0, 0.09, "c"), (110.0, 0.05, "d"),
                  (125.0, 0.08, "e")]
        self.assertEqual([p[2] for p in pareto_front(points)],
                         ["a", "d", "c"])

    def test_report_names_every_cell_in_full(self):
        # Two axes with long names: each cell's line carries its whole
        # label and its own counts.
        import pyarrow as pa
        loaded = load_study(SMALL)
        loaded = dataclasses.replace(loaded, study=dataclasses.replace(
            loaded.study, randomize=[], grid=[
                GridAxis("avoidance.rho", ["0.5"]),
                GridAxis("avoidance.v_max", ["0.3", "0.6"])]))
        table = pa.table({
            "avoidance.rho": ["0.5", "0.5", "0.5"],
            "avoidance.v_max": ["0.3", "0.6", "0.6"],
            "error": pa.array([None, None, None], pa.string()),
            "mean_cycle_time": [150.0, 160.0, 170.0],
            "contacts_while_moving": [0, 2, 0],
            "ssm_violations": [4, 0, 0],
            "protective_stops": [0, 0, 0],
            "min_clearance": [0.1, -0.01, 0.05]})
        lines = format_report(table, loaded).splitlines()
        # The cycle block, then the evidence block: a study run before the
        # evidence columns says they were not recorded; then the contacts
        # by class, none listed.
        self.assertEqual(len(lines), 10)
        self.assertTrue(lines[4].startswith("evidence: not recorded"))
        self.assertEqual(lines[8].split()[-4:], ["0", "of", "1", "trials"])
        self.assertEqual(lines[9].split()[-4:], ["0", "of", "2", "trials"])
        self.assertTrue(lines[1].startswith(
            "avoidance.rho=0.5, avoidance.v_max=0.3 "))
        self.assertTrue(lines[2].startswith(
            "avoidance.rho=0.5, avoidance.v_max=0.6 "))
        # Trials, failed, timed, then the cycle mean of each cell.
        self.assertEqual(lines[1].split()[2:6], ["1", "0", "1", "150.0"])
        self.assertEqual(lines[2].split()[2:6], ["2", "0", "2", "165.0"])
        # With them: events / trials with one / the 95 % bound per cell,
        # the mean moving share and operations done.
        evidence = {"contacts_above_limits": [0, 1, 0],
                    "relative_speed_above_limits": [1, 1, 0],
                    "head_contacts": [0, 0, 0],
                    "true_ssm_violations": [2, 0, 0],
                    "unknown_while_moving": [0, 3, 1],
                    "moving_share": [0.5, 0.6, 0.7],
                    "task_progress": [3, 6, 9]}
        for name, values in evidence.items():
            table = table.append_column(name, pa.array(values))
        lines = format_report(table, loaded).splitlines()
        self.assertEqual(len(lines), 13)
        one = lines[6][len("avoidance.rho=0.5, avoidance.v_max=0.3"):]
        two = lines[7][len("avoidance.rho=0.5, avoidance.v_max=0.6"):]
        self.assertEqual(one.split()[:5], ["0/0/0.950", "1/1/1.000",
                                           "0/0/0.950", "2/1/1.000",
                                           "0/0/0.950"])
        self.assertEqual(one.split()[5:], ["50%", "3.0"])
        self.assertEqual(two.split()[:5], ["1/1/0.975", "1/1/0.975",
                                           "0/0/0.776", "0/0/0.776",
                                           "4/2/1.000"])
        self.assertEqual(two.split()[5:], ["65%", "7.5"])

    def test_group_figures_count_trials_with_events(self):
        # Five trials, one failed: contacts in two of the four that ran,
        # S_p violations in none. With 0 of 4 the bound is 1 - 0.05^(1/4);
        # with 2 of 4 the bound p solves P(X <= 2 | 4, p) = 0.05, the
        # binomial sum written out.
        nan = float("nan")
        rows = {name: np.array(values, dtype=object) for name, values in {
            "error": [None, None, "boom", None, None],
            "mean_cycle_time": [110.0, 120.0, nan, nan, 130.0],
            "contacts_while_moving": [0, 3, 0, 1, 0],
            "ssm_violations": [0, 0, 7, 0, 0],
            "protective_stops": [1, 0, 0, 2, 0],
            "min_clearance": [0.1, -0.02, nan, 0.05, 0.2],
        }.items()}
        f = group_figures(rows)
        self.assertEqual((f["trials"], f["failed"], f["timed"]), (4, 1, 3))
        self.assertEqual((f["contacts"], f["trials_with_contact"]), (4, 2))
        self.assertEqual((f["violations"], f["trials_with_violation"]),
                         (0, 0))
        self.assertAlmostEqual(f["violation_rate_upper95"],
                               1 - 0.05 ** 0.25, places=9)
        p = f["contact_rate_upper95"]
        at_most_two = sum(math.comb(4, k) * p**k * (1 - p)**(4 - k)
                          for k in range(3))
        self.assertAlmostEqual(at_most_two, 0.05, places=9)
        self.assertEqual(f["stops"], 3)
        self.assertAlmostEqual(f["cycle_mean"], 120.0)


    def test_figures_say_what_they_leave_out(self):
        # The SSM cell of the 1000-trial run: no trial finished a cycle.
        nan = float("nan")

        def rows(errors, cycles):
            return {"error": np.array(errors, dtype=object),
                    "mean_cycle_time": np.array(cycles, dtype=object)}
        groups = [("safety.mode=paper", rows([None, None, "boom"],
                                             [110.0, nan, nan])),
                  ("safety.mode=ssm", rows([None, None], [nan, nan]))]
        self.assertEqual(
            figure_omissions(groups, "mean_cycle_time", "finished a cycle"),
            ["safety.mode=paper: 1 of 2 trials finished a cycle",
             "safety.mode=paper: 1 trials failed, not shown",
             "safety.mode=ssm: 0 of 2 trials finished a cycle, not shown"])


class TestContactsListed(unittest.TestCase):
    """Every contact of a trial in its row, with its class, in the report
    and in contacts.csv."""

    def test_a_trials_contacts_go_through_its_row_to_the_csv(self):
        # The intruding operator's hand meets the moving arm (paper mode):
        # its row, stored and read back as a study stores it, lists the
        # summary's contacts field by field.
        summary, _ = window("intrusions.yaml", 16.0)
        self.assertGreaterEqual(len(summary.contacts), 1)
        loaded = load_study(SMALL)
        row = {"trial": 0, "seed": 1, "avoidance.rho": "0.4",
               "error": None, **trial_metrics(summary)}
        folder = Path(tempfile.mkdtemp(prefix="hrc-study-"))
        self.addCleanup(shutil.rmtree, folder, True)
        (folder / "trials").mkdir()
        pq.write_table(pa.Table.from_pylist([row], result_schema(loaded)),
                       folder / "trials" / "trial-000000.parquet")
        table = read_results(folder)
        stored = table.column("contacts").to_pylist()[0]
        self.assertEqual(len(stored), len(summary.contacts))
        for mine, theirs in zip(stored, summary.contacts):
            for name in CONTACT_FIELDS:
                self.assertTrue(same(mine[name], theirs[name]), name)
            self.assertIn(mine["class"], ("transient", "clamping"))
        # The report's classes add up to the summary's own counts.
        groups = {"error": np.array([None], dtype=object),
                  "contacts": np.empty(1, dtype=object)}
        groups["contacts"][0] = stored
        f = contact_figures(groups)
        driven = sum(1 for c in summary.contacts if c["robot_driven"])
        self.assertEqual(f["transient"][0] + f["clamping"][0], driven)
        self.assertEqual(f["transient"][1] + f["clamping"][1],
                         summary.contacts_above_limits["count"])
        self.assertEqual(f["transient"][2] + f["clamping"][2],
                         summary.relative_speed_above_limits["count"])
        self.assertEqual(f["not_driven"], len(summary.contacts) - driven)
        self.assertEqual((f["listed"], f["trials"]), (1, 1))
        # One line per contact in contacts.csv, its time and class.
        import csv
        with open(write_contacts(table, loaded, folder)) as text:
            lines = list(csv.DictReader(text))
        self.assertEqual(len(lines), len(summary.contacts))
        for line, contact in zip(lines, summary.contacts):
            self.assertEqual(line["trial"], "0")
            self.assertEqual(line["avoidance.rho"], "0.4")
            self.assertEqual(line["class"], contact["class"])
            self.assertAlmostEqual(float(line["time"]), contact["time"])
        # A resumed study compares the lists, NaN equal to NaN.
        again = dict(row, contacts=[dict(c, energy_limit=math.nan)
                                    for c in row["contacts"]])
        self.assertEqual(row_differences(again, dict(again)), {})
        moved = dict(again, contacts=[dict(again["contacts"][0],
                                           time=-1.0)])
        self.assertEqual(list(row_differences(again, moved)), ["contacts"])

    def test_the_report_counts_contacts_by_class(self):
        # Cell rho=0.4: a driven transient contact within the limits, a
        # driven clamping one beyond them (and beyond at the relative
        # speed), one the robot did not move into; cell rho=0.3: one trial
        # from before the list (null) and one with no contact.
        def contact(kind, driven, within):
            return {"class": kind, "robot_driven": driven,
                    "within_limits": within if driven else None,
                    "relative_within_limits": within if driven else None}
        table = pa.table({
            "avoidance.rho": ["0.4", "0.4", "0.3", "0.3"],
            "error": pa.array([None] * 4, pa.string()),
            "mean_cycle_time": [120.0, 130.0, 125.0, 128.0],
            "contacts_while_moving": [1, 1, 0, 0],
            "ssm_violations": [0, 0, 0, 0],
            "protective_stops": [0, 0, 0, 0],
            "min_clearance": [-0.01, -0.02, 0.1, 0.1],
            "contacts": [[contact("transient", True, True),
                          contact("transient", False, None)],
                         [contact("clamping", True, False)], None, []]})
        lines = format_report(table, load_study(SMALL)).splitlines()
        block = lines[lines.index(next(
            line for line in lines if line.startswith("contacts "))):]
        self.assertEqual(block[2].split()[1:], [
            "1/0/0", "1/1/1", "1", "2", "of", "2", "trials"])
        self.assertEqual(block[3].split()[1:], [
            "0/0/0", "0/0/0", "0", "1", "of", "2", "trials"])


class TestStudyOnDask(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.loaded = load_study(SMALL)
        cls.out = Path(tempfile.mkdtemp(prefix="hrc-study-"))
        cls.addClassCleanup(shutil.rmtree, cls.out, True)
        cls.local, cls.local_ran, _ = run_study(
            cls.loaded, cls.out / "local", workers=2)
        cls.local_table = cls.local.table()
        # A `dask scheduler` and one `dask worker`, each a process of its
        # own as on a cluster, shared by the tests that run a study again
        # (starting a cluster costs more than their trials).
        dask = str(Path(sys.executable).parent / "dask")
        cls.remote = f"tcp://127.0.0.1:{PORT}"
        for command in (["scheduler", "--host", "127.0.0.1", "--port",
                         str(PORT)],
                        ["worker", cls.remote, "--nworkers", "1",
                         "--nthreads", "1"]):
            process = subprocess.Popen(
                [dask, *command, "--no-dashboard"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            cls.addClassCleanup(cls._stop, process)
        cls._wait_for_worker(cls.remote)

    def test_result_schema(self):
        table = self.local_table
        self.assertEqual(table.num_rows, 4)
        self.assertEqual(table.column_names, [
            "trial", "seed", "operator.stature", "operator.peak_hand_speed",
            "avoidance.rho", *METRICS, "contacts"])
        types = {f.name: str(f.type) for f in table.schema}
        for name in ("trial", "seed", "cycles_completed",
                     "contacts_while_moving", "ssm_violations",
                     "protective_stops"):
            self.assertEqual(types[name], "int64", name)
        self.assertEqual(types["operator.stature"], "double")
        self.assertEqual(types["avoidance.rho"], "string")
        self.assertEqual(table.column("trial").to_pylist(), [0, 1, 2, 3])
        self.assertTrue(all(e is None for e in
                            table.column("error").to_pylist()))
        # Each trial ran its 4 s and measured a real clearance.
        clearance = np.array(table.column("min_clearance").to_pylist())
        self.assertTrue(np.all((clearance > 0) & (clearance < 1.0)))
        # No body touched the robot, so no trial lists a contact.
        self.assertEqual(table.column("contacts").to_pylist(), [[]] * 4)
        report = format_report(table, self.loaded)
        self.assertIn("avoidance.rho=0.4", report)
        # Each trial's 4 s saw both hands from both sensors in most steps.
        shares = np.array(table.column("hands_tracked_share").to_pylist())
        self.assertTrue(np.all((shares > 0.5) & (shares <= 1.0)), shares)

    def test_rows_from_before_a_new_metric_read_as_null(self):
        folder = self.out / "older"
        (folder / "trials").mkdir(parents=True)
        for k, row in enumerate(rows(self.local_table)[:2]):
            table = pa.Table.from_pylist([row])
            if k == 0:        # as an earlier version stored it
                table = table.drop_columns(["hands_tracked_share"])
            pq.write_table(table, folder / "trials" /
                           f"trial-{k:06d}.parquet")
        shares = read_results(folder).column("hands_tracked_share")
        self.assertIsNone(shares[0].as_py())
        self.assertEqual(shares[1].as_py(),
                         rows(self.local_table)[1]["hands_tracked_share"])

    def test_separate_scheduler_and_worker_give_the_same_results(self):
        store, ran, _ = run_study(self.loaded, self.out / "remote",
                                  scheduler=self.remote)
        self.assertEqual(ran, 4)
        remote = rows(store.table())
        for a, b in zip(rows(self.local_table), remote):
            for key in a:
                if key != "wall_time":
                    self.assertTrue(same(a[key], b[key]), (key, a, b))
        # A trial that raises is recorded, and the study goes on: a grid
        # value the scenario refuses.
        broken = dataclasses.replace(
            self.loaded, fingerprint="broken", study=dataclasses.replace(
                self.loaded.study, trials=2, grid=[GridAxis(
                    "avoidance.rho", ["0.4"]), GridAxis(
                    "operator.stature_jitter", ["0.0", "1.5"])]))
        store, ran, _ = run_study(broken, self.out / "broken",
                                  scheduler=self.remote)
        result = rows(store.table())
        self.assertIsNone(result[0]["error"])
        self.assertIn("operator.stature_jitter", result[1]["error"])
        self.assertEqual(result[1]["contacts_while_moving"], 0)
        self.assertTrue(math.isnan(result[1]["min_clearance"]))

    @staticmethod
    def _stop(process):
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()

    @staticmethod
    def _wait_for_worker(address):
        from distributed import Client
        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(address, timeout=10) as client:
                    client.wait_for_workers(1, timeout=60)
                    return
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)

    def test_rerun_skips_finished_trials_and_refuses_a_changed_study(self):
        files = sorted((self.out / "local" / "trials").glob("*.parquet"))
        stamps = [os.stat(f).st_mtime_ns for f in files]
        store, ran, _ = run_study(self.loaded, self.out / "local",
                                  scheduler=self.remote)
        self.assertEqual(ran, 0)
        self.assertEqual([os.stat(f).st_mtime_ns for f in files], stamps)
        # Another seed changes every trial: another study.
        changed = dataclasses.replace(
            self.loaded, fingerprint="other",
            study=dataclasses.replace(self.loaded.study, seed=6))
        with self.assertRaises(CellInputError) as caught:
            run_study(changed, self.out / "local", scheduler=self.remote)
        self.assertIn("--force", str(caught.exception))
        # A partial file (a kill mid-write) is not a result.
        (self.out / "local" / "trials" / "trial-000009.partial").write_text(
            "x")
        self.assertEqual(read_results(self.out / "local").num_rows, 4)

    def test_a_resumed_study_checks_the_code_still_gives_its_rows(self):
        out = self.out / "resumed"
        shutil.copytree(self.out / "local", out)
        (out / "trials" / "trial-000003.parquet").unlink()
        store, ran, _ = run_study(self.loaded, out, scheduler=self.remote)
        self.assertEqual(ran, 1)
        # The first stored trial of each grid cell, re-run and unchanged.
        self.assertEqual(store.checked, [0, 1])
        # A stored row that no longer matches what the code measures (as
        # if trial 0 had been made by other code): refused, nothing new
        # written.
        path = out / "trials" / "trial-000000.parquet"
        table = pq.read_table(path)
        row = table.to_pylist()[0]
        row["min_clearance"] += 0.001
        pq.write_table(pa.Table.from_pylist([row], schema=table.schema),
                       path)
        (out / "trials" / "trial-000003.parquet").unlink()
        with self.assertRaises(CellInputError) as caught:
            run_study(self.loaded, out, scheduler=self.remote)
        self.assertIn("trial 0 re-run gives another row", str(caught.exception))
        self.assertIn("min_clearance", str(caught.exception))
        self.assertFalse((out / "trials" / "trial-000003.parquet").exists())

    def test_a_changed_grid_cell_runs_again_alone(self):
        out = self.out / "one-cell"
        shutil.copytree(self.out / "local", out)
        files = sorted((out / "trials").glob("*.parquet"))
        stamps = [os.stat(f).st_mtime_ns for f in files]
        # The rho = 0.3 cell (trials 1 and 3) now brings another v_max.
        changed = dataclasses.replace(
            self.loaded, fingerprint="other",
            study=dataclasses.replace(self.loaded.study, grid=[GridAxis(
                "avoidance.rho", ["0.4", "0.3"],
                {"0.3": ["avoidance.v_max=0.2"]})]))
        with self.assertLogs("cell.experiments.study_runner", "WARNING"):
            store, ran, _ = run_study(changed, out, scheduler=self.remote)
        self.assertEqual((store.dropped, ran, store.checked), ({1: 2}, 2,
                                                                 [0]))
        now = [os.stat(f).st_mtime_ns for f in files]
        self.assertEqual([now[0], now[2]], [stamps[0], stamps[2]])
        self.assertNotEqual([now[1], now[3]], [stamps[1], stamps[3]])
        self.assertEqual(store.table().num_rows, 4)

    def test_one_grid_cell_runs_alone(self):
        out = self.out / "cell"
        store, ran, _ = run_study(self.loaded, out, scheduler=self.remote,
                                  cells=["avoidance.rho=0.3"])
        self.assertEqual((ran, sorted(store.finished())), (2, [1, 3]))
        for i, row in enumerate(rows(store.table())):
            self.assertEqual(row["avoidance.rho"], "0.3")
            for key, value in row.items():
                if key != "wall_time":
                    self.assertTrue(same(value, rows(self.local_table)[
                        2 * i + 1][key]), key)
        for bad, problem in (("avoidance.v_max=0.3", "not a grid field"),
                             ("avoidance.rho=0.5", "not one of")):
            with self.assertRaises(CellInputError) as caught:
                run_study(self.loaded, out, scheduler=self.remote,
                          cells=[bad])
            self.assertIn(problem, str(caught.exception))

    def test_the_bench_measures_the_study_throughput(self):
        from cell.experiments.bench import study_rows
        rows = study_rows(self.loaded, 4, workers=2)
        cells = [r for r in rows if r["name"].startswith("study trial")]
        self.assertEqual([r["name"] for r in cells],
                         ["study trial (lean), avoidance.rho=0.4",
                          "study trial (lean), avoidance.rho=0.3"])
        rate = rows[-1]["ratio"]
        # Two workers cannot finish more than two trials at a time, and
        # the whole run took at least its slowest trial.
        fastest = min(r["median_us"] for r in cells) * 1e-6
        slowest = max(r["p99_us"] for r in cells) * 1e-6
        self.assertLessEqual(rate, 2 * 3600 / fastest)
        self.assertLessEqual(rate, 4 * 3600 / slowest)
        self.assertGreater(rate, 0)

    def test_command_line_reports_a_finished_study(self):
        # Nothing left to run: the command prints the report from the
        # dataset and writes it and the figures beside the results.
        out = self.out / "local"
        result = subprocess.run(
            [sys.executable, "-m", "cell.cli", "study", str(SMALL),
             "--out", str(out)], cwd=ROOT, capture_output=True, text=True,
            timeout=300)
        self.assertEqual(result.returncode, 0, result.stderr)
        self.assertIn("0 trials run now", result.stdout)
        report = (out / "report.txt").read_text()
        self.assertIn(report.strip(), result.stdout)
        self.assertEqual(report, format_report(self.local_table,
                                               self.loaded) + "\n")
        for name in ("mean_cycle_time", "min_clearance", "min_separation",
                     "pareto"):
            self.assertEqual((out / f"{name}.png").read_bytes()[:8],
                             b"\x89PNG\r\n\x1a\n", name)
            self.assertIn("<svg", (out / f"{name}.svg").read_text())

    def test_one_trial_alone_equals_its_row(self):
        log = self.out / "trial2.mcap"
        row = run_trial(self.loaded, 2, log_path=log)
        expected = rows(self.local_table)[2]
        for key in expected:
            if key != "wall_time":
                self.assertTrue(same(row[key], expected[key]), key)
        self.assertGreater(log.stat().st_size, 10000)
        figures = group_figures({k: np.array(v, dtype=object) for k, v in
                                 self.local_table.to_pydict().items()})
        self.assertEqual(figures["trials"], 4)


if __name__ == "__main__":
    unittest.main()
