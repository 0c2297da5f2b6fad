"""Scenario files: the committed ones load, and a broken file gets one
clear error that names the file and the field."""

from pathlib import Path
import tempfile
import unittest

from cell.assembly.scenario import (
    apply_override,
    load_scenario,
    sensor_extrinsics,
)
from cell.core.errors import CellInputError

ROOT = Path(__file__).resolve().parents[2]
RESPONSIVE = ROOT / "diagrams" / "responsive.yaml"


def write(text):
    f = tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False)
    f.write(text)
    f.close()
    return f.name


class TestScenarioFiles(unittest.TestCase):
    def test_committed_scenarios_load_with_the_paper_values(self):
        for name, mode in (("responsive", "responsive"),
                           ("sequential", "sequential")):
            scenario = load_scenario(ROOT / "diagrams" / f"{name}.yaml")
            self.assertEqual(scenario.collaboration, mode)
            self.assertEqual((scenario.avoidance.v_max, scenario.avoidance.rho,
                              scenario.avoidance.alpha), (0.3, 0.4, 5.0))
            self.assertEqual(scenario.task.path_height, 0.3)
            self.assertEqual(len(scenario.kinects), 2)
            for kinect in scenario.kinects:
                chest = [*scenario.operator.position, 0.25]
                distance = sum((a - b) ** 2 for a, b in
                               zip(kinect.position, chest)) ** 0.5
                self.assertAlmostEqual(distance, 1.5, delta=0.01)

    def test_the_two_files_differ_only_in_the_mode(self):
        a = (ROOT / "diagrams" / "responsive.yaml").read_text().splitlines()
        b = (ROOT / "diagrams" / "sequential.yaml").read_text().splitlines()
        changed = [y for x, y in zip(a, b) if x != y]
        self.assertTrue(all(not line.startswith(
            ("robot", "operator", "kinects", "fusion", "avoidance", "task",
             "  ", "- ")) for line in changed), changed)

    def test_the_safety_scenarios_are_the_paper_cell(self):
        # ssm.yaml is responsive.yaml with the safety block; intrusions.yaml
        # adds the intruding operator to it and keeps the paper mode.
        paper = load_scenario(RESPONSIVE)
        ssm = load_scenario(ROOT / "diagrams" / "ssm.yaml")
        intrusions = load_scenario(ROOT / "diagrams" / "intrusions.yaml")
        self.assertEqual((ssm.safety.mode, ssm.safety.speed_policy),
                         ("ssm", "iso"))
        self.assertEqual(intrusions.safety.mode, "paper")
        self.assertGreaterEqual(len(intrusions.operator.intrusions), 4)
        self.assertEqual(max(i.peak_hand_speed for i in
                             intrusions.operator.intrusions), 2.0)
        for other in (ssm, intrusions):
            for block in ("robot", "kinects", "fusion", "avoidance", "task"):
                self.assertEqual(getattr(paper, block),
                                 getattr(other, block), block)
        # ssm-spaced.yaml is ssm.yaml with the operator's work area 0.2 m
        # farther from the robot, on the deeper table.
        spaced = load_scenario(ROOT / "diagrams" / "ssm-spaced.yaml")
        self.assertAlmostEqual(spaced.operator.position[0] -
                               ssm.operator.position[0], 0.18)
        for field in ("work_right", "work_left"):
            self.assertAlmostEqual(getattr(spaced.operator, field)[0] -
                                   getattr(ssm.operator, field)[0], 0.2)
        spaced.operator = ssm.operator
        spaced.model_directives = ssm.model_directives
        spaced.name, spaced.description, spaced.source = (
            ssm.name, ssm.description, ssm.source)
        self.assertEqual(spaced, ssm)
        ssm.safety = paper.safety
        ssm.name, ssm.description, ssm.source = (paper.name,
                                                 paper.description,
                                                 paper.source)
        self.assertEqual(ssm, paper)

    def test_unknown_field_names_file_and_field(self):
        path = write("name: x\navoidance:\n  rhoo: 0.4\n")
        with self.assertRaises(CellInputError) as caught:
            load_scenario(path)
        self.assertIn(path, str(caught.exception))
        self.assertIn("rhoo", str(caught.exception))

    def test_wrong_type_and_bad_values(self):
        cases = {
            "avoidance:\n  rho: far\n": "rho",
            "collaboration: parallel\n": "collaboration",
            "kinects:\n- name: only\n": "kinects",
            "avoidance:\n  rho_min: 0.5\n": "rho_min",
            "operator:\n  durations:\n    glue_A: -1\n": "glue_A",
            "task:\n  zone_speed: 0.1\n": "zone_speed",
            "robot: [1, 2\n": "",
            "safety:\n  mode: fast\n": "safety.mode",
            "safety:\n  speed_policy: guess\n": "safety.speed_policy",
            "safety:\n  hand_speed: -2\n": "safety.hand_speed",
            "safety:\n  min_speed_scale: 0\n": "safety.min_speed_scale",
            "operator:\n  intrusions:\n  - {kind: punch}\n":
                "intrusions[0].kind",
            "operator:\n  random_intrusions:\n    hold: [2, 1]\n":
                "random_intrusions.hold",
        }
        for text, field in cases.items():
            path = write(text)
            with self.assertRaises(CellInputError, msg=text) as caught:
                load_scenario(path)
            self.assertIn(path, str(caught.exception))
            self.assertIn(field, str(caught.exception))

    def test_the_force_limit_takes_both_ends_of_urs_range(self):
        for value, accepted in ((49.9, False), (50, True), (250, True),
                                (250.1, False)):
            with self.subTest(value=value):
                path = write(f"robot:\n  force_limit: {value}\n")
                if accepted:
                    self.assertEqual(load_scenario(path).robot.force_limit,
                                     value)
                    continue
                with self.assertRaises(CellInputError) as caught:
                    load_scenario(path)
                self.assertIn("robot.force_limit: must be between 50 and "
                              "250", str(caught.exception))

    def test_missing_file(self):
        with self.assertRaises(CellInputError) as caught:
            load_scenario("/no/such/scenario.yaml")
        self.assertIn("not found", str(caught.exception))

    def test_overrides(self):
        scenario = load_scenario(RESPONSIVE, ["avoidance.rho_min=0.12",
                                              "seed=7",
                                              "operator.position=[0.9, 0]"])
        self.assertEqual(scenario.avoidance.rho_min, 0.12)
        self.assertEqual(scenario.seed, 7)
        self.assertEqual(scenario.operator.position, [0.9, 0.0])
        self.assertEqual(scenario.avoidance.rho, 0.4)     # untouched
        with self.assertRaises(CellInputError):
            apply_override(scenario, "no equals sign")
        # A number indexes a list: the one Kinect's gaze changes, the
        # other Kinect and the rest of the first stay as they were.
        raised = apply_override(scenario, "kinects.0.look_at=[0.5, 0, 0.4]")
        self.assertEqual(raised.kinects[0].look_at, [0.5, 0.0, 0.4])
        self.assertEqual(raised.kinects[0].position,
                         scenario.kinects[0].position)
        self.assertEqual(raised.kinects[1], scenario.kinects[1])
        with self.assertRaises(CellInputError) as caught:
            apply_override(scenario, "kinects.5.look_at=[0, 0, 0]")
        self.assertIn("kinects has no element 5", str(caught.exception))
        # A wrong override names the field and what is wrong with it.
        for override, message in (
                ("avoidance.nothing=1", "unknown field 'avoidance.nothing'"),
                ("operator.intrusions.time=3",
                 "operator.intrusions: expected a list"),
                ("operator.stature=tall",
                 "operator.stature: expected a number, got 'tall'")):
            with self.assertRaises(CellInputError) as caught:
                apply_override(scenario, override)
            self.assertIn(message, str(caught.exception))

    def test_extrinsics_file_errors(self):
        scenario = load_scenario(RESPONSIVE, [
            "fusion.extrinsics_file=/no/such/extrinsics.yaml"])
        with self.assertRaises(CellInputError) as caught:
            sensor_extrinsics(scenario)
        self.assertIn("hrc-cell calibrate", str(caught.exception))
        path = write("sensors:\n- name: master\n  translation: [0, 0, 1]\n")
        scenario = load_scenario(RESPONSIVE, [
            f"fusion.extrinsics_file={path}"])
        with self.assertRaises(CellInputError) as caught:
            sensor_extrinsics(scenario)
        self.assertIn("slave", str(caught.exception))


if __name__ == "__main__":
    unittest.main()
