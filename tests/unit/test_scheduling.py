"""Real-time scheduling (cell/core/scheduling.py), asked for in a child
process so that the suite itself keeps its own policy: either the OS
grants SCHED_FIFO and the process then runs under it at the priority
asked, or the refusal is returned as a sentence and the policy is
unchanged; never a silent half-way."""

import subprocess
import sys
import unittest

from cell.core.scheduling import request_real_time

_CHILD = """
import json, sys
from cell.core.scheduling import request_real_time, scheduling_policy
before = scheduling_policy()
refused = request_real_time(int(sys.argv[1]))
print(json.dumps({"before": before, "refused": refused,
                  "after": scheduling_policy()}))
"""


class TestRequestRealTime(unittest.TestCase):
    def test_granted_or_refused_in_words(self):
        import json
        done = subprocess.run([sys.executable, "-c", _CHILD, "7"],
                              capture_output=True, text=True, timeout=60)
        self.assertEqual(done.returncode, 0, done.stderr)
        result = json.loads(done.stdout)
        self.assertEqual(result["before"], "SCHED_OTHER")
        fifo_refused = [s for s in result["refused"]
                        if s.startswith("SCHED_FIFO")]
        if fifo_refused:
            self.assertEqual(result["after"], "SCHED_OTHER")
            self.assertIn("CAP_SYS_NICE", fifo_refused[0])
        else:
            self.assertEqual(result["after"], "SCHED_FIFO 7")
        for sentence in result["refused"]:
            self.assertIn(sentence.split(":")[0],
                          ("SCHED_FIFO 7", "mlockall"))

    def test_a_priority_outside_1_to_99_is_refused(self):
        for priority in (0, 100):
            with self.assertRaises(ValueError):
                request_real_time(priority)


if __name__ == "__main__":
    unittest.main()
