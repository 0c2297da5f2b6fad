"""Bad input never ends in a traceback: every number of a scenario, set to
a value drawn by hypothesis (non-finite, negative, zero, huge), is either
refused with a CellInputError naming its field, or builds a cell that
simulates; and the command line refuses bad values with exit 2."""

import copy
import dataclasses
import math
from pathlib import Path
import re
import subprocess
import sys
import unittest

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cell.core.errors import CellInputError
from cell.runs.diagram import build_cell
from cell.runs.scenario import load_scenario, validate
from cell.runs.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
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
    @settings(max_examples=150, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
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
        for args, expected in (
                (["--duration", "-1"], "--duration: must be a finite"),
                (["--duration", "nan"], "--duration: must be a finite"),
                (["--seed", "-5"], "--seed: must be at least 0"),
                (["--cycles", "0"], "--cycles: must be at least 1"),
                (["--set", "operator.stature=0"], "operator.stature: must "
                 "be between 1 and 2.5"),
                (["--set", "task.path_height=0.9"], "out of reach"),
                (["--set", "kinects=[]"], "kinects")):
            with self.subTest(args=args):
                result = self.run_cli("simulate", str(RESPONSIVE), "-q",
                                      *args)
                self.assertEqual(result.returncode, 2, result.stderr)
                self.assertNotIn("Traceback", result.stderr)
                # One line with the problem (after argparse's usage, for
                # an option's value).
                self.assertIn(expected,
                              result.stderr.strip().splitlines()[-1])


class TestReachability(unittest.TestCase):
    def test_a_home_out_of_reach_is_named(self):
        scenario = with_value(BASE, "task.home[0]", 0.6)
        with self.assertRaises(CellInputError) as caught:
            build_cell(scenario)
        self.assertIn("task.home", str(caught.exception))
        self.assertIn("out of reach", str(caught.exception))


if __name__ == "__main__":
    unittest.main()
