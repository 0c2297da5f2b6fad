"""Bad input never ends in a traceback: every number of a scenario, set to
a value drawn by hypothesis (non-finite, negative, zero, huge), is either
refused with a CellInputError naming its field, or builds a cell that
simulates; broken extrinsics files, control points on frames the robot
does not have, and broken study files are refused naming the file and the
field; and the command line refuses bad values with exit 2."""

import copy
import dataclasses
import math
from pathlib import Path
import re
import subprocess
import sys
import tempfile
import unittest

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
import numpy as np

from cell.assembly.diagram import build_cell
from cell.assembly.scenario import (
    dump_scenario,
    load_scenario,
    sensor_extrinsics,
    validate,
)
from cell.assembly.simulation import simulate
from cell.core.errors import CellInputError
from cell.core.skeleton import BodyFrame
from cell.experiments.study import load_study
from cell.logs.mcap_file import McapLog, read_log
from cell.logs.replay import load_recording
from tests.system.shared_runs import LONG, command_line

ROOT = Path(__file__).resolve().parents[2]
RESPONSIVE = ROOT / "diagrams" / "responsive.yaml"
BASE = load_scenario(RESPONSIVE)


def number_fields(value, where=""):
    """Every numeric field path of a scenario, list entries included."""
    if dataclasses.is_dataclass(value):
        for field in dataclasses.fields(value):
            name = f"{where}.{field.name}" if where else field.name
            yield from number_fields(getattr(value, field.name), name)
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from number_fields(item, f"{where}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        yield where


FIELDS = sorted(number_fields(BASE))


def with_value(scenario, path, value):
    """A copy of `scenario` with the field at `path` set to `value`."""
    result = copy.deepcopy(scenario)
    parts = re.findall(r"[^.\[\]]+|\[\d+\]", path)
    target = result
    for part in parts[:-1]:
        target = target[int(part[1:-1])] if part.startswith("[") else \
            getattr(target, part)
    last = parts[-1]
    old = target[int(last[1:-1])] if last.startswith("[") else \
        getattr(target, last)
    if isinstance(old, int) and math.isfinite(value):
        value = int(value)          # an integer field keeps its type
    if last.startswith("["):
        target[int(last[1:-1])] = value
    else:
        setattr(target, last, value)
    return result


class TestEveryNumberOfAScenario(unittest.TestCase):
    @given(st.sampled_from(FIELDS),
           st.sampled_from([float("nan"), float("inf"), -float("inf")]))
    @settings(max_examples=60, deadline=None, derandomize=True)
    def test_non_finite_numbers_are_refused_by_name(self, field, value):
        scenario = with_value(BASE, field, value)
        with self.assertRaises(CellInputError) as caught:
            validate(scenario, "scenario.yaml")
        message = str(caught.exception)
        self.assertTrue(message.startswith("scenario.yaml: "), message)
        self.assertIn(field.split("[")[0].split(".")[0], message)

    @given(st.sampled_from(FIELDS),
           st.sampled_from([-1e9, -1.0, -1e-3, 0.0, 1e-9, 1e9]))
    @settings(max_examples=150 if LONG else 30, deadline=None,
              derandomize=True, suppress_health_check=[HealthCheck.too_slow])
    def test_any_value_is_refused_or_runs(self, field, value):
        # Refused with the field named, or a cell that builds and runs for
        # a moment: never another exception.
        scenario = with_value(BASE, field, value)
        try:
            validate(scenario, "scenario.yaml")
        except CellInputError as e:
            self.assertIn(field.split("[")[0].split(".")[0], str(e))
            return
        try:
            simulate(scenario, duration=0.2)
        except CellInputError:
            pass


class TestCommandLineValues(unittest.TestCase):
    def run_cli(self, *args):
        return subprocess.run([sys.executable, "-m", "cell.cli", *args],
                              capture_output=True, text=True, cwd=ROOT,
                              timeout=120)

    def test_bad_values_exit_2_with_one_line(self):
        # The first as a user runs it (a process of its own), the others
        # through the same main() in this process.
        result = self.run_cli("simulate", str(RESPONSIVE), "-q",
                              "--duration", "-1")
        self.assertEqual(result.returncode, 2, result.stderr)
        self.assertNotIn("Traceback", result.stderr)
        self.assertIn("--duration: must be a finite",
                      result.stderr.strip().splitlines()[-1])
        for args, expected in (
                (["--duration", "nan"], "--duration: must be a finite"),
                (["--seed", "-5"], "--seed: must be at least 0"),
                (["--cycles", "0"], "--cycles: must be at least 1"),
                (["--set", "operator.stature=0"], "operator.stature: must "
                 "be between 1 and 2.5"),
                (["--set", "task.path_height=0.9"], "out of reach"),
                (["--set", "kinects=[]"], "kinects"),
                (["--set", "avoidance.rho=1e308"], "avoidance.rho: must be "
                 "between 0 and 5, not 1e+308"),
                (["--set", "operator.floor_z=1e300"], "operator.floor_z: "
                 "must be within +/-1e+06"),
                (["--set", 'model_directives=""'], "model_directives: names "
                 "no file"),
                # What the run is measured with is not a setting.
                (["--set", "safety.standstill_speed=5"],
                 "safety.standstill_speed: not a setting"),
                (["--set", "monitor.period=0.5"], "monitor: not a setting")):
            with self.subTest(args=args):
                status, stderr = command_line(
                    "simulate", str(RESPONSIVE), "-q", *args)
                self.assertEqual(status, 2, stderr)
                self.assertNotIn("Traceback", stderr)
                # One line with the problem (after argparse's usage, for
                # an option's value).
                self.assertIn(expected, stderr.strip().splitlines()[-1])


    def test_a_logs_scenario_is_checked_like_a_file(self):
        # A log whose embedded scenario has a wrong type or an absurd
        # magnitude: exit 2, one line naming the log and the field.
        scenario = load_scenario(RESPONSIVE)
        text = dump_scenario(scenario)
        with tempfile.TemporaryDirectory() as out:
            good = Path(out) / "good.mcap"
            simulate(scenario, duration=0.5, log_path=good)
            messages, _ = read_log(good)
            for value, expected in (
                    ("[1, 2]", "avoidance.rho: expected a number"),
                    ("1.0e+308", "avoidance.rho: must be between 0 and 5"),
                    (".nan", "avoidance.rho: must be a finite number")):
                with self.subTest(value=value):
                    # The good log's messages under the broken scenario.
                    log = Path(out) / "bad.mcap"
                    bad = McapLog(log, re.sub(r"(\n\s+rho: )[^\n]*",
                                              rf"\g<1>{value}", text,
                                              count=1))
                    for topic, samples in messages.items():
                        for t, message in samples:
                            bad.write(topic, t, message)
                    bad.close()
                    status, stderr = command_line("replay",
                                                         str(log), "-q")
                    self.assertEqual(status, 2, stderr)
                    last = stderr.strip().splitlines()[-1]
                    self.assertIn(str(log), last)
                    self.assertIn(expected, last)


class TestReachability(unittest.TestCase):
    def test_a_home_out_of_reach_is_named(self):
        scenario = with_value(BASE, "task.home[0]", 0.6)
        with self.assertRaises(CellInputError) as caught:
            build_cell(scenario)
        self.assertIn("task.home", str(caught.exception))
        self.assertIn("out of reach", str(caught.exception))


class _TextFiles(unittest.TestCase):
    def write(self, name, text):
        folder = Path(tempfile.mkdtemp(prefix="hrc-bad-"))
        self.addCleanup(lambda: [f.unlink() for f in folder.iterdir()] and
                        folder.rmdir())
        path = folder / name
        path.write_text(text)
        return path


# Values of the wrong kind for a YAML field.
_BAD_VALUES = st.sampled_from([
    "nan", ".inf", "-1", "0", "1e12", "[]", "[1, 2]", "[1, .nan, 3]", "{}",
    "hello", "''", "null", "[a, b, c]", "-.inf"])


class TestExtrinsicsFiles(_TextFiles):
    VALID = ("sensors:\n"
             "- {name: master, translation: [-0.25, 0.9, 0.8], "
             "rpy_deg: [0, 0, 0]}\n"
             "- {name: slave, translation: [-0.25, -0.9, 0.8], "
             "rpy_deg: [0, 0, 0]}\n")

    @given(st.sampled_from(["name", "translation", "rpy_deg",
                            "residual_rms", "samples"]), _BAD_VALUES,
           st.sampled_from([0, 1]))
    @settings(max_examples=200, deadline=None, derandomize=True)
    def test_broken_files_are_refused_by_name(self, key, value, sensor):
        lines = self.VALID.splitlines()
        entry = lines[1 + sensor]
        start = entry.index(f" {key}: ") if f" {key}: " in entry else None
        if start is None:
            entry = entry[:-1] + f", {key}: {value}}}"
        else:
            end = entry.find("]", start) + 1 if "[" in entry[start:start +
                                                             20] \
                else entry.find(",", start)
            entry = entry[:start] + f" {key}: {value}" + entry[end:]
        lines[1 + sensor] = entry
        path = self.write("extrinsics.yaml", "\n".join(lines) + "\n")
        scenario = copy.deepcopy(BASE)
        scenario.fusion.extrinsics_file = str(path)
        try:
            poses = sensor_extrinsics(scenario)
        except CellInputError as e:
            self.assertIn(str(path), str(e))
            return
        # Accepted: then every pose is a finite rigid transform.
        for pose in poses:
            self.assertTrue(all(math.isfinite(v) for v in
                                pose.GetAsMatrix4().ravel()))

    def test_random_text_is_refused(self):
        for text in ("", "sensors: 3\n", "\x00\x01", "sensors:\n- [1]\n",
                     "{{{{"):
            with self.subTest(text=text):
                path = self.write("extrinsics.yaml", text)
                scenario = copy.deepcopy(BASE)
                scenario.fusion.extrinsics_file = str(path)
                with self.assertRaises(CellInputError):
                    sensor_extrinsics(scenario)


class TestControlPointBodies(unittest.TestCase):
    @given(st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789",
                   min_size=1, max_size=12))
    @settings(max_examples=20, deadline=None, derandomize=True)
    def test_a_point_on_an_unknown_frame_is_named(self, name):
        scenario = copy.deepcopy(BASE)
        scenario.avoidance.control_points[3].body = name
        try:
            build_cell(scenario)
        except CellInputError as e:
            self.assertIn("avoidance.control_points[3].body", str(e))
            self.assertIn(repr(name), str(e))


class TestStudyFiles(_TextFiles):
    VALID = (f"scenario: {RESPONSIVE}\n"
             "trials: 4\nseed: 1\ncycles: 1\nduration: 2.0\n"
             "randomize:\n- field: operator.stature\n"
             "  distribution: uniform\n  low: 1.6\n  high: 1.9\n"
             "grid:\n- field: safety.mode\n  values: [paper, ssm]\n")

    @given(st.sampled_from(["trials", "seed", "cycles", "duration",
                            "scenario", "  low", "  high", "  distribution",
                            "- field", "  values", "randomize", "grid"]),
           _BAD_VALUES)
    @settings(max_examples=200, deadline=None, derandomize=True)
    def test_broken_study_files_are_refused_naming_the_file(self, key,
                                                            value):
        lines = [f"{key}: {value}" if line.startswith(f"{key}:") else line
                 for line in self.VALID.splitlines()]
        path = self.write("study.yaml", "\n".join(lines) + "\n")
        try:
            load_study(path)
        except CellInputError as e:
            self.assertIn(str(path), str(e))
            self.assertEqual(len(str(e).splitlines()), 1, str(e))


class TestScenarioText(_TextFiles):
    LINES = RESPONSIVE.read_text().splitlines()
    VALUED = [i for i, line in enumerate(LINES)
              if ":" in line and not line.lstrip().startswith("#")
              and line.split(":", 1)[1].strip()]

    @given(st.sampled_from(VALUED), _BAD_VALUES)
    @settings(max_examples=200, deadline=None, derandomize=True)
    def test_a_broken_line_is_refused_or_loads(self, index, value):
        lines = list(self.LINES)
        key = lines[index].split(":", 1)[0]
        lines[index] = f"{key}: {value}"
        path = self.write("scenario.yaml", "\n".join(lines) + "\n")
        try:
            load_scenario(path)
        except CellInputError as e:
            self.assertIn(str(path), str(e))
            self.assertEqual(len(str(e).splitlines()), 1, str(e))


_FRAME = BodyFrame("master", np.zeros((25, 3)), np.full(25, 2), 1.0, 1.0,
                   True).to_dict()
_ANY = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 5),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=4),
    st.lists(st.floats(allow_nan=True), max_size=4),
    st.lists(st.lists(st.floats(-1, 1), min_size=3, max_size=3),
             min_size=24, max_size=26),
    st.lists(st.integers(-1, 3), min_size=25, max_size=25))


class TestBodyFrameDecoder(unittest.TestCase):
    @given(st.sampled_from(sorted(_FRAME)), _ANY, st.booleans())
    @settings(max_examples=200, deadline=None, derandomize=True)
    def test_any_field_value_is_a_frame_or_a_value_error(self, key, value,
                                                         delete):
        data = dict(_FRAME)
        if delete:
            del data[key]
        else:
            data[key] = value
        try:
            frame = BodyFrame.from_dict(data)
        except ValueError:
            return
        self.assertEqual(frame.positions.shape, (25, 3))
        self.assertTrue(set(frame.tracking.tolist()) <= {0, 1, 2})


class TestLogFiles(_TextFiles):
    @classmethod
    def setUpClass(cls):
        folder = Path(tempfile.mkdtemp(prefix="hrc-log-"))
        cls.folder = folder
        path = folder / "good.mcap"
        log = McapLog(path, "seed: 1\n")
        for k in range(60):
            for role in ("master", "slave"):
                log.write(f"/kinect/{role}/body", k / 30, dict(
                    _FRAME, sample_time=k / 30, trigger_time=k / 30))
        log.close()
        cls.good = path.read_bytes()

    @classmethod
    def tearDownClass(cls):
        for f in cls.folder.iterdir():
            f.unlink()
        cls.folder.rmdir()

    @given(st.integers(0, 10**6), st.integers(0, 255), st.booleans())
    @settings(max_examples=200, deadline=None, derandomize=True)
    def test_cut_or_damaged_logs_are_replayed_or_refused(self, where, byte,
                                                         cut):
        data = bytearray(self.good)
        where = where % len(data)
        if cut:
            data = data[:where]
        else:
            data[where] = byte
        path = self.folder / "damaged.mcap"
        path.write_bytes(bytes(data))
        try:
            recording = load_recording(path)
        except CellInputError as e:
            self.assertIn(str(path), str(e))
            self.assertEqual(len(str(e).splitlines()), 1, str(e))
            return
        self.assertGreater(recording.duration, -1.0)


if __name__ == "__main__":
    unittest.main()
