"""Runs the unittest suite (tests/) and ends with the ten slowest tests
(every test's time in build/test-times-VENV.txt), the five slowest
modules (their shared set-up included; the default suite has a 10-minute
budget on 2 cores; HRC_CELL_LONG=1 adds the long tier) and one summary
line, 'N passed, N failed, N skipped'; exits non-zero on any failure or
when no test ran."""

from pathlib import Path
import sys
import time
import unittest

ROOT = Path(__file__).resolve().parents[1]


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


def main():
    pattern = sys.argv[1] if len(sys.argv) > 1 else "test_*.py"
    suite = unittest.defaultTestLoader.discover(
        str(ROOT / "tests"), pattern=pattern, top_level_dir=str(ROOT))
    start = time.monotonic()
    result = unittest.TextTestRunner(verbosity=2, stream=sys.stdout,
                                     resultclass=TimedResult).run(suite)
    print("slowest tests:")
    for name, seconds in sorted(result.times.items(),
                                key=lambda item: -item[1])[:10]:
        print(f"  {seconds:6.1f} s  {name}")
    # Every test's time, for finding where the suite's budget goes.
    times = ROOT / "build" / f"test-times-{Path(sys.prefix).name}.txt"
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
    sys.exit(1 if failed or result.testsRun == 0 else 0)


if __name__ == "__main__":
    main()
