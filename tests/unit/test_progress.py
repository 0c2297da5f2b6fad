"""The progress bar of the long commands (cell/cli/progress.py) as a log
sees it: a line at the start, one every 10 s of wall time, the last one at
the end, each with the done/total and the remaining time."""

import io
import unittest
from unittest import mock

from cell.cli import progress
from cell.cli.progress import ITEMS, Bar, RunProgress, StudyProgress
from tests.unit.test_profiling import FakeClock


class TestProgressInALog(unittest.TestCase):
    def setUp(self):
        self.clock = FakeClock()
        patcher = mock.patch.object(progress.time, "perf_counter",
                                    self.clock)
        patcher.start()
        self.addCleanup(patcher.stop)
        self.log = io.StringIO()

    def lines(self):
        return self.log.getvalue().splitlines()

    def test_a_line_at_the_start_every_10_s_and_at_the_end(self):
        bar = Bar("faults", 4, ITEMS, "faults", stream=self.log)
        bar.show(0, "now blackout (both)")
        self.clock.now += 5.0
        bar.show(1, "now nan_joints (master)")      # 5 s: no line
        self.assertEqual(len(self.lines()), 1)
        self.clock.now += 6.0
        bar.show(2, "now command_loss (both)")      # 11 s: a line
        self.assertEqual(len(self.lines()), 2)
        # Two of four in 11 s: 11 s remaining.
        self.assertIn("2/4 faults", self.lines()[1])
        self.assertIn("00:11 elapsed, 00:11 remaining", self.lines()[1])
        bar.show(4)
        bar.close()
        self.assertEqual(len(self.lines()), 3)
        self.assertIn("4/4 faults", self.lines()[2])

    def test_a_run_counts_simulated_seconds_and_its_cycles(self):
        run = RunProgress("responsive", 20.0, stream=self.log)
        self.clock.now += 10.0
        run(5.0, 0, 1)
        line = self.lines()[0]
        # A quarter of the span in 10 s: 30 s remaining.
        self.assertIn("5.0/20 s simulated", line)
        self.assertIn("00:10 elapsed, 00:30 remaining", line)
        self.assertTrue(line.endswith("cycle 0/1"), line)

    def test_a_study_counts_its_failures_and_rate(self):
        study = StudyProgress(3, stream=self.log)
        self.clock.now += 36.0
        study({"error": None})
        study({"error": "RunTimeout: stuck"})
        study.close()
        last = self.lines()[-1]
        self.assertRegex(last, r"2/3 trials, 00:36 elapsed, 00:18 remaining")
        self.assertIn("1 failed, 200 trials/h", last)

    def test_quiet_writes_nothing(self):
        bar = Bar("faults", 2, ITEMS, "faults", quiet=True, stream=self.log)
        bar.show(1)
        bar.close()
        self.assertEqual(self.log.getvalue(), "")


if __name__ == "__main__":
    unittest.main()
