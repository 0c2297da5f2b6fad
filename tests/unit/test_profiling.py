"""The per-system profile of `hrc-cell bench --profile`: exclusive times
with nested callbacks (a fake clock), and a real cell's profile whose
call rates are the systems' declared rates."""

import unittest

from pydrake.systems.framework import LeafSystem

from cell.core.rates import CONTROL_PERIOD
from cell.experiments.profiling import SystemProfile, profiled_systems


class FakeClock:
    """A clock that advances only when told to."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class TestSystemProfile(unittest.TestCase):
    def test_nested_callbacks_count_once(self):
        clock = FakeClock()
        profile = SystemProfile(clock)

        class Outer:
            pass

        class Inner:
            pass

        def inner():
            clock.now += 2.0

        timed_inner = profile.wrap(Inner, inner)

        def outer():
            clock.now += 1.0
            timed_inner()          # an input Eval that computes upstream
            clock.now += 3.0

        profile.wrap(Outer, outer)()
        self.assertEqual(profile.seconds["Outer"], 4.0)
        self.assertEqual(profile.seconds["Inner"], 2.0)
        rows = {row[0]: row for row in profile.table(10.0, 5.0)}
        self.assertAlmostEqual(rows["Outer"][1], 0.4)
        self.assertAlmostEqual(rows["Outer"][2], 4.0 / 5.0 * 1e6)
        self.assertAlmostEqual(rows["Outer"][3], 1.0 / 5.0)
        # The rest of the wall time is Drake's.
        self.assertAlmostEqual(
            rows["Drake (C++ stepping and dispatch)"][1], 0.4)

    def test_classes_are_restored(self):
        from cell.control.controller import PotentialFieldController
        original = PotentialFieldController._Update
        with profiled_systems(SystemProfile()):
            self.assertIsNot(PotentialFieldController._Update, original)
        self.assertIs(PotentialFieldController._Update, original)
        self.assertTrue(issubclass(PotentialFieldController, LeafSystem))


class TestCellProfile(unittest.TestCase):
    def test_call_rates_are_the_declared_rates(self):
        from pathlib import Path

        from cell.assembly.scenario import load_scenario
        from cell.experiments.bench import profile_cell
        root = Path(__file__).resolve().parents[2]
        scenario = load_scenario(root / "diagrams" / "responsive.yaml")
        rows = {row[0]: row for row in profile_cell(scenario, 2.0)}
        self.assertAlmostEqual(sum(row[1] for row in rows.values()), 1.0,
                               places=9)
        # 62.5 Hz controller updates over 2 s (126 with the one at t = 0);
        # the speedj guard: its update, its decision and the contact
        # force's pass-through once per command period (the ramp is C++).
        self.assertAlmostEqual(rows["PotentialFieldController"][3],
                               126 / 2.0, delta=0.6)
        self.assertAlmostEqual(rows["SpeedjGuard"][3],
                               3 / CONTROL_PERIOD, delta=1.5)
        for row in rows.values():
            self.assertGreaterEqual(row[1], 0.0)


if __name__ == "__main__":
    unittest.main()
