"""Runs the unittest suite (tests/) and ends with the ten slowest tests
(every test's time in build/test-times-VENV[-PART].txt), the five slowest
modules (their shared set-up included; the default suite has a 10-minute
budget on 2 cores; HRC_CELL_LONG=1 adds the long tier) and one summary
line, 'N passed, N failed, N skipped'; exits 1 on any failure, 5 when
no test ran.

--part real-time runs only the modules that run programs against the wall
clock (REAL_TIME_MODULES: they mostly wait), --part simulated the others;
tools/test runs the two side by side, so that the waiting overlaps the
simulating."""

import argparse
from pathlib import Path
import sys
import time
import unittest

ROOT = Path(__file__).resolve().parents[1]
# The modules whose tests run at the wall clock's pace (the UR emulator,
# the run loop, the Kinect nodes, the live view): little CPU, much waiting.
REAL_TIME_MODULES = ("tests.system.test_ur_emulator",
                     "tests.system.test_live_view",
                     "tests.unit.test_body_stream")
PARTS = ("all", "simulated", "real-time")


class TimedResult(unittest.TextTestResult):
    """A text result that also keeps each test's wall time [s], and each
    module's (the time since the previous test ended: its class set-ups
    included)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.times = {}
        self.module_times = {}
        self._started = None
        self._last_stop = time.monotonic()

    def startTest(self, test):
        self._started = time.monotonic()
        super().startTest(test)

    def stopTest(self, test):
        # A skipped test may stop without having started (Python 3.12).
        if self._started is not None:
            self.times[test.id()] = time.monotonic() - self._started
        self._started = None
        now = time.monotonic()
        module = test.id().rsplit(".", 2)[0]
        self.module_times[module] = self.module_times.get(module, 0.0) + \
            now - self._last_stop
        self._last_stop = now
        super().stopTest(test)


def tests_of(suite):
    """The test cases of a (nested) suite, in order."""
    for item in suite:
        if isinstance(item, unittest.TestSuite):
            yield from tests_of(item)
        else:
            yield item


def part_of(test):
    """The part a test belongs to: real-time or simulated."""
    return "real-time" if test.id().rsplit(".", 2)[0] in \
        REAL_TIME_MODULES else "simulated"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pattern", nargs="?", default="test_*.py",
                        help="test file name pattern (default test_*.py)")
    parser.add_argument("--part", choices=PARTS, default="all",
                        help="the real-time modules, the others, or all "
                        "(default)")
    args = parser.parse_args()
    suite = unittest.defaultTestLoader.discover(
        str(ROOT / "tests"), pattern=args.pattern, top_level_dir=str(ROOT))
    if args.part != "all":
        # Import errors surface as tests of their own: kept in every part.
        suite = unittest.TestSuite(
            t for t in tests_of(suite) if part_of(t) == args.part or
            t.id().startswith("unittest.loader"))
    start = time.monotonic()
    result = unittest.TextTestRunner(verbosity=2, stream=sys.stdout,
                                     resultclass=TimedResult).run(suite)
    print("slowest tests:")
    for name, seconds in sorted(result.times.items(),
                                key=lambda item: -item[1])[:10]:
        print(f"  {seconds:6.1f} s  {name}")
    # Every test's time, for finding where the suite's budget goes.
    part = "" if args.part == "all" else f"-{args.part}"
    times = ROOT / "build" / f"test-times-{Path(sys.prefix).name}{part}.txt"
    times.parent.mkdir(exist_ok=True)
    times.write_text("".join(
        f"{seconds:7.2f} {name}\n" for name, seconds in sorted(
            result.times.items(), key=lambda item: -item[1])))
    print("slowest modules (with their set-up):")
    for name, seconds in sorted(result.module_times.items(),
                                key=lambda item: -item[1])[:5]:
        print(f"  {seconds:6.1f} s  {name}")
    failed = len(result.failures) + len(result.errors) + len(
        result.unexpectedSuccesses)
    skipped = len(result.skipped)
    passed = result.testsRun - failed - skipped
    print(f"suite took {time.monotonic() - start:.0f} s")
    print(f"{passed} passed, {failed} failed, {skipped} skipped")
    # No test ran: 5 (as pytest's 'no tests collected'), for tools/test
    # to tell a part with nothing to do from a pattern that matches none.
    sys.exit(1 if failed else 5 if result.testsRun == 0 else 0)


if __name__ == "__main__":
    main()
