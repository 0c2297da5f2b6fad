"""The layout search file, its candidates and their feasibility: errors
that name the field, a candidate's stations, operator and sensors where
its values put them (read back from the built models), each feasibility
check failing for the reason it names, the operator's reach against a
closed-form case, and the objectives against hand computation."""

import math
from pathlib import Path
import tempfile
import textwrap
import unittest

import numpy as np

from cell.assembly.scenario import load_scenario
from cell.core.errors import CellInputError
from cell.experiments.layout import (
    candidate_layout,
    load_layout,
    write_candidate,
)
from cell.experiments.layout_feasibility import infeasibility
from cell.experiments.layout_search import (
    candidate_infeasibility,
    objective_values,
)
from cell.human.body import Body, reachable
from cell.robot.models import station_layout
from cell.robot.ur3_station import make_control_plant

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "diagrams" / "responsive.yaml"


def layout_text(variables, objectives="- metric: mean_cycle_time"):
    return textwrap.dedent(f"""\
        scenario: {SCENARIO}
        candidates: 4
        variables:
        {textwrap.indent(variables, "        ").strip()}
        objectives:
        {textwrap.indent(objectives, "        ").strip()}
        operators: {{trials: 2, duration: 3}}
        """)


VARIABLES = """\
- {name: station_A.x, low: 0.2, high: 0.45}
- {name: station_A.y, low: -0.3, high: 0.7}
- {name: operator.x, low: 0.7, high: 1.6}
- {name: robot.x, low: -0.1, high: 0.1}
- {name: robot.y, low: -0.1, high: 0.1}
- {name: kinect.master.x, low: -0.5, high: 0.5}
- {name: kinect.master.y, low: 0.1, high: 1.2}
- {name: kinect.master.z, low: 0.2, high: 1.2}"""


class LayoutCase(unittest.TestCase):
    def setUp(self):
        self.folder = tempfile.TemporaryDirectory()
        self.addCleanup(self.folder.cleanup)

    def load(self, text):
        path = Path(self.folder.name) / "layout.yaml"
        path.write_text(text)
        return load_layout(path)

    def candidate(self, loaded, values):
        """(scenario, its StationLayout read from the built plant, the
        directives' path)."""
        scenario, directives = candidate_layout(loaded, values)
        path = Path(tempfile.mkdtemp(dir=self.folder.name)) / "c.dmd.yaml"
        path.write_text(directives)
        scenario.model_directives = str(path)
        return scenario, station_layout(make_control_plant(str(path))), \
            str(path)


class TestLayoutFile(LayoutCase):
    def assert_refused(self, text, *parts):
        with self.assertRaises(CellInputError) as caught:
            self.load(text)
        for part in parts:
            self.assertIn(part, str(caught.exception))

    def test_the_papers_layout_is_the_base(self):
        loaded = self.load(layout_text(VARIABLES))
        self.assertEqual(loaded.base_values["station_A.x"], 0.3)
        self.assertEqual(loaded.base_values["operator.x"], 0.82)
        self.assertEqual(loaded.base_values["kinect.slave.y"], -0.9)
        self.assertEqual(loaded.directions(), ["minimize"])

    def test_unknown_variable_names_the_field_and_the_nearest(self):
        self.assert_refused(
            layout_text("- {name: station_A.xx, low: 0.2, high: 0.4}"),
            "variables[0].name", "did you mean 'station_A.x'")

    def test_bounds_must_hold_the_base_layout(self):
        self.assert_refused(
            layout_text("- {name: station_A.x, low: 0.32, high: 0.4}"),
            "variables[0]", "0.300", "outside")

    def test_unknown_objective_is_refused(self):
        self.assert_refused(
            layout_text(VARIABLES, "- metric: mean_cycle"),
            "objectives[0].metric", "did you mean 'mean_cycle_time'")

    def test_the_committed_searches_load_and_start_feasible(self):
        searches = sorted((ROOT / "studies").glob("layout-*.yaml"))
        self.assertEqual([p.name for p in searches],
                         ["layout-pfl.yaml", "layout-ssm.yaml",
                          "layout-yaw.yaml"])
        for path in searches:
            with self.subTest(search=path.name):
                loaded = load_layout(path)
                self.assertGreaterEqual(loaded.search.operators.trials, 6)
                self.assertIsNone(candidate_infeasibility(loaded, {}))

    def test_the_fingerprint_is_the_files_not_where_they_are(self):
        # The committed search copied into two folders: one fingerprint
        # (a search resumes from another checkout); a changed value of
        # its scenario, another.
        def copy(folder, edit=lambda text: text):
            root = Path(self.folder.name) / folder
            (root / "studies").mkdir(parents=True)
            (root / "diagrams").mkdir()
            for name in ("studies/layout-pfl.yaml", "diagrams/pfl.yaml"):
                (root / name).write_text(edit((ROOT / name).read_text()))
            return load_layout(root / "studies" / "layout-pfl.yaml")
        first, second = copy("one"), copy("two")
        self.assertEqual(first.fingerprint, second.fingerprint)
        changed = copy("three", lambda text: text.replace(
            "force_limit: 50.0", "force_limit: 60.0"))
        self.assertNotEqual(changed.fingerprint, first.fingerprint)

    def test_missing_file(self):
        with self.assertRaises(CellInputError):
            load_layout(Path(self.folder.name) / "absent.yaml")


def in_w_rows(points, R, base=(0.04, 0.0, 0.0)):
    """Points (..., 3) of T in W for a base at `base` turned by R^T."""
    return (np.asarray(points) - base) @ R.T


class TestCandidate(LayoutCase):
    def setUp(self):
        super().setUp()
        self.loaded = self.load(layout_text(VARIABLES))
        _, self.base, _ = self.candidate(self.loaded, {})

    def test_a_station_moves_alone(self):
        _, moved, _ = self.candidate(self.loaded, {"station_A.x": 0.27,
                                                   "station_A.y": 0.15})
        np.testing.assert_allclose(moved.slots["A"] - self.base.slots["A"],
                                   [-0.03, 0.03, 0.0], atol=1e-12)
        for s in "abcBC":
            np.testing.assert_allclose(moved.slots[s], self.base.slots[s])

    def test_moving_the_robot_moves_the_rest_the_other_way(self):
        scenario, moved, _ = self.candidate(
            self.loaded, {"robot.x": 0.05, "robot.y": -0.02})
        for s in "abcABC":
            np.testing.assert_allclose(
                moved.slots[s] - self.base.slots[s], [-0.05, 0.02, 0.0],
                atol=1e-12)
        np.testing.assert_allclose(scenario.operator.position,
                                   [0.82 - 0.05, 0.02])
        np.testing.assert_allclose(scenario.kinects[1].position,
                                   [-0.3, -0.88, 0.8])

    def test_turning_the_robot_turns_the_rest_the_other_way(self):
        from tests.unit.test_operator import run_operator
        loaded = self.load(layout_text(
            VARIABLES + "\n- {name: robot.yaw, low: -30, high: 30}"))
        values = {"robot.x": 0.04, "robot.yaw": 25.0}
        scenario, turned, path = self.candidate(loaded, values)
        base_scenario, _, _ = self.candidate(loaded, {})
        c, s = math.cos(math.radians(-25)), math.sin(math.radians(-25))
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

        def in_w(p):
            return R @ (np.asarray(p) - [0.04, 0.0, 0.0])
        for station in "abcABC":
            np.testing.assert_allclose(turned.slots[station],
                                       in_w(self.base.slots[station]),
                                       atol=1e-12)
        # Read back from the built plant: the table is turned, the plates
        # square to the robot.
        plant = make_control_plant(path)
        context = plant.CreateDefaultContext()
        table = plant.GetFrameByName("top", plant.GetModelInstanceByName(
            "table")).CalcPoseInWorld(context)
        np.testing.assert_allclose(table.rotation().matrix(), R, atol=1e-12)
        plate = plant.GetFrameByName("slot", plant.GetModelInstanceByName(
            "station_A")).CalcPoseInWorld(context)
        np.testing.assert_allclose(plate.rotation().matrix(), np.eye(3),
                                   atol=1e-12)
        np.testing.assert_allclose(
            scenario.kinects[0].look_at,
            in_w(base_scenario.kinects[0].look_at), atol=1e-12)
        # The operator of the turned cell is the base's, turned: their
        # body through a take, in W.
        bodies = [np.array([row[2] for row in run_operator(
            config, 8.0, step=0.25, layout=layout)])
            for config, layout in ((base_scenario.operator, self.base),
                                   (scenario.operator, turned))]
        self.assertEqual(scenario.operator.heading_deg, -25.0)
        np.testing.assert_allclose(bodies[1], in_w_rows(bodies[0], R),
                                   atol=1e-9)

    def test_a_turned_candidate_written_reads_back_with_its_units(self):
        loaded = self.load(layout_text(
            VARIABLES + "\n- {name: robot.yaw, low: -30, high: 30}"))
        with tempfile.TemporaryDirectory() as folder:
            path = write_candidate(loaded, {"robot.x": 0.04,
                                            "robot.yaw": 25.0},
                                   folder, "layout-0001")
            written = load_scenario(path)
        self.assertEqual(written.operator.heading_deg, -25.0)
        self.assertIn("robot.x = 0.040 m", written.description)
        self.assertIn("robot.yaw = 25.000 deg", written.description)

    def test_a_yaw_beyond_a_quarter_turn_is_refused(self):
        with self.assertRaises(CellInputError) as caught:
            self.load(layout_text("- {name: robot.yaw, low: -120, high: 30}"))
        self.assertIn("[-90, 90] deg", str(caught.exception))

    def test_a_kinects_aim_is_a_variable(self):
        loaded = self.load(layout_text(
            VARIABLES + "\n- {name: kinect.master.look_z, low: 0.0, high: 1}"))
        self.assertEqual(loaded.base_values["kinect.master.look_z"], 0.2)
        scenario, _, _ = self.candidate(loaded, {"kinect.master.look_z": 0.6,
                                                 "operator.x": 0.9})
        # The base aims at (0.55, 0, 0.2) from (-0.25, 0.9, 0.8); the aim
        # moves 0.08 m with the operator and rises to 0.6 m.
        X_WC = scenario.kinects[0].pose()
        gaze = np.array([0.55 + 0.08, 0.0, 0.6]) - [-0.25, 0.9, 0.8]
        np.testing.assert_allclose(X_WC.rotation().matrix()[:, 2],
                                   gaze / np.linalg.norm(gaze), atol=1e-12)
        np.testing.assert_allclose(X_WC.translation(), [-0.25, 0.9, 0.8])

    def test_the_operator_takes_their_work_and_the_sensors_gaze(self):
        scenario, _, _ = self.candidate(self.loaded, {"operator.x": 0.9})
        np.testing.assert_allclose(scenario.operator.work_right,
                                   [0.68, 0.12, 0.1])
        np.testing.assert_allclose(scenario.kinects[0].look_at,
                                   [0.63, 0.0, 0.2])


class TestFeasibility(LayoutCase):
    def setUp(self):
        super().setUp()
        self.loaded = self.load(layout_text(VARIABLES))

    def reason(self, values):
        scenario, _, path = self.candidate(self.loaded, values)
        return infeasibility(scenario, path, 0.1)

    def test_the_papers_layout_is_feasible(self):
        self.assertIsNone(self.reason({}))

    def test_overlapping_stations(self):
        # A's plate (8 cm) 5 cm from B's.
        self.assertIn("stations A and B overlap",
                      self.reason({"station_A.y": 0.05}))

    def test_a_station_off_the_table(self):
        # The table top ends at y = 0.6 m; A's plate is 8 cm wide.
        self.assertIn("station A at [0.3, 0.58] is off the table",
                      self.reason({"station_A.y": 0.58}))

    def test_a_station_beyond_the_arm(self):
        self.assertIn("the UR3 cannot put its TCP",
                      self.reason({"station_A.x": 0.45}))

    def test_an_operator_too_far_away(self):
        self.assertIn("cannot reach station A",
                      self.reason({"operator.x": 1.6}))

    def test_a_kinect_too_close_to_see(self):
        # 0.3 m above the bench, within the sensor's 0.5 m minimum range.
        self.assertIn("Kinect master does not see",
                      self.reason({"kinect.master.x": 0.3,
                                   "kinect.master.y": 0.12,
                                   "kinect.master.z": 0.35}))


class TestOperatorReach(unittest.TestCase):
    def test_the_farthest_reach_leans_45_degrees(self):
        """A target on the 45-degree ray from the pelvis through the
        right shoulder's line: at rise + 92 % of arm reach it is reached,
        beyond it no lean reaches it (the shoulder moves on a circle of
        radius rise around the pelvis)."""
        H, position, floor = 1.6, [0.8, 0.0], -0.9
        body = Body(H)
        pelvis = np.array([0.8, 0.0, floor + body.pelvis_height])
        rise = body.trunk - body.shoulder_drop
        reach = 0.92 * (body.upper_arm + body.forearm + body.wrist_to_hand)
        ray = np.array([-math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])
        shoulder = np.array([0.0, body.shoulder_half_width, 0.0])
        for extra, expected in ((-0.002, True), (0.002, False)):
            target = pelvis + shoulder + (rise + reach + extra) * ray
            self.assertEqual(reachable(H, position, floor, target), expected)

    def test_nothing_behind_the_operator(self):
        self.assertFalse(reachable(1.75, [0.8, 0.0], -0.9,
                                   [0.85, 0.0, 0.1]))


class TestObjectives(unittest.TestCase):
    def rows(self, cycles, finished, above, head, clearance, moving):
        return [{"cycles_completed": int(f), "mean_cycle_time": c,
                 "contacts_above_limits": a, "head_contacts": h,
                 "min_clearance": d, "moving_share": m}
                for c, f, a, h, d, m in zip(cycles, finished, above, head,
                                            clearance, moving)]

    def test_against_hand_computation(self):
        n = 21
        cycles = [110.0 + k for k in range(n)]
        finished = [k != 3 for k in range(n)]
        above = [2 if k in (1, 5) else 0 for k in range(n)]
        head = [1 if k == 7 else 0 for k in range(n)]
        clearance = [0.01 * k for k in range(n)][::-1]
        moving = [0.5] * (n - 1) + [0.9]
        values = objective_values(
            self.rows(cycles, finished, above, head, clearance, moving),
            duration=150.0)
        # The unfinished trial counts as the 150 s duration.
        self.assertAlmostEqual(values["mean_cycle_time"],
                               (sum(cycles) - 113.0 + 150.0) / n)
        self.assertAlmostEqual(values["contacts_above_limits_rate"], 2 / n)
        self.assertAlmostEqual(values["head_contact_rate"], 1 / n)
        # 21 values: the 5th percentile is the second smallest.
        self.assertAlmostEqual(values["clearance_p5"], 0.01)
        self.assertAlmostEqual(values["unfinished_share"], 1 / n)
        self.assertAlmostEqual(values["moving_share"], (0.5 * 20 + 0.9) / n)
        # Rows without the hands' share (an earlier version's) give none.
        self.assertTrue(math.isnan(values["hands_tracked_share"]))
        rows = self.rows(cycles, finished, above, head, clearance, moving)
        for k, row in enumerate(rows):
            row["hands_tracked_share"] = 0.9 if k < 7 else 0.6
        self.assertAlmostEqual(objective_values(rows, 150.0)[
            "hands_tracked_share"], (7 * 0.9 + 14 * 0.6) / n)


if __name__ == "__main__":
    unittest.main()
