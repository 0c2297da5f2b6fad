"""The benchmark's timing helpers."""

import unittest

from cell.experiments.bench import _time_in_turns


class TestTimeInTurns(unittest.TestCase):
    def test_calls_alternate(self):
        # Call i of every function before call i + 1 of any (after one
        # untimed call each), so that a busy moment of the machine falls
        # on all of them alike.
        calls = []
        functions = [lambda i, k=k: calls.append((k, i)) for k in range(3)]
        timings = _time_in_turns(functions, 4)
        self.assertEqual(calls[:3], [(0, 0), (1, 0), (2, 0)])
        self.assertEqual(calls[3:], [(k, i) for i in range(4)
                                     for k in range(3)])
        self.assertEqual(len(timings), 3)
        for median, p99 in timings:
            self.assertGreaterEqual(p99, median)
            self.assertGreater(median, 0.0)


if __name__ == "__main__":
    unittest.main()
