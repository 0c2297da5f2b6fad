"""Runs the unittest suite (tests/) and ends with the ten slowest tests
(every test's time in build/test-times-VENV.txt), the five slowest
modules (their shared set-up included; the default suite has a 10-minute
budget on 2 cores; HRC_CELL_LONG=1 adds the long tier) and one summary
line, 'N passed, N failed, N skipped'; exits non-zero on any failure or
when no test ran.

The modules in WALL_CLOCK_BOUND wait on the wall clock (a real-time cell
against the UR emulator), not on the processor: they run in a child
process beside the others, so that their minutes overlap the suite's
instead of adding to them. Their output follows the rest's."""

import json
from pathlib import Path
import subprocess
import sys
import tempfile
import time
import unittest

ROOT = Path(__file__).resolve().parents[1]
WALL_CLOCK_BOUND = ("tests.system.test_ur_emulator",)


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


def run(suite):
    """Runs `suite` verbosely on stdout; returns its counts and times."""
    result = unittest.TextTestRunner(verbosity=2, stream=sys.stdout,
                                     resultclass=TimedResult).run(suite)
    failed = len(result.failures) + len(result.errors) + len(
        result.unexpectedSuccesses)
    return {"run": result.testsRun, "failed": failed,
            "skipped": len(result.skipped), "times": result.times,
            "module_times": result.module_times}


def start_child(names, folder):
    """The wall-clock-bound tests `names` in a child process; returns
    (process, where its output and its counts go)."""
    output, counts = Path(folder) / "output.txt", Path(folder) / "counts.json"
    child = subprocess.Popen(
        [sys.executable, __file__, "--child", str(counts), *names],
        cwd=ROOT, stdout=output.open("w"), stderr=subprocess.STDOUT)
    return child, output, counts


def child_main(counts, names):
    """A child's run: `names` (test ids), counts written to `counts`."""
    sys.path.insert(0, str(ROOT))
    suite = unittest.defaultTestLoader.loadTestsFromNames(names)
    Path(counts).write_text(json.dumps(run(suite)))


def merged(parent, child_counts):
    """The parent's counts with the child's added."""
    for key in ("run", "failed", "skipped"):
        parent[key] += child_counts[key]
    parent["times"].update(child_counts["times"])
    parent["module_times"].update(child_counts["module_times"])
    return parent


def main():
    if sys.argv[1:2] == ["--child"]:
        child_main(sys.argv[2], sys.argv[3:])
        return
    pattern = sys.argv[1] if len(sys.argv) > 1 else "test_*.py"
    suite = unittest.defaultTestLoader.discover(
        str(ROOT / "tests"), pattern=pattern, top_level_dir=str(ROOT))
    tests = list(tests_of(suite))
    wall = [t.id() for t in tests
            if t.id().rsplit(".", 2)[0] in WALL_CLOCK_BOUND]
    rest = unittest.TestSuite(t for t in tests if t.id() not in set(wall))
    start = time.monotonic()
    with tempfile.TemporaryDirectory() as folder:
        child = None
        if wall and rest.countTestCases():
            child, output, counts_path = start_child(wall, folder)
        else:
            rest = unittest.TestSuite(tests)
        counts = run(rest)
        if child is not None:
            child.wait()
            print(f"\n{len(wall)} wall-clock-bound tests, run beside the "
                  "others:", flush=True)
            sys.stdout.write(output.read_text())
            if counts_path.is_file():
                counts = merged(counts, json.loads(counts_path.read_text()))
            else:
                print("the wall-clock-bound tests' process ended without "
                      f"its counts (exit {child.returncode})")
                counts["failed"] += len(wall)
    print("slowest tests:")
    times = counts["times"]
    for name, seconds in sorted(times.items(), key=lambda i: -i[1])[:10]:
        print(f"  {seconds:6.1f} s  {name}")
    # Every test's time, for finding where the suite's budget goes.
    path = ROOT / "build" / f"test-times-{Path(sys.prefix).name}.txt"
    path.parent.mkdir(exist_ok=True)
    path.write_text("".join(
        f"{seconds:7.2f} {name}\n" for name, seconds in sorted(
            times.items(), key=lambda i: -i[1])))
    print("slowest modules (with their set-up):")
    for name, seconds in sorted(counts["module_times"].items(),
                                key=lambda i: -i[1])[:5]:
        print(f"  {seconds:6.1f} s  {name}")
    failed, skipped = counts["failed"], counts["skipped"]
    passed = counts["run"] - failed - skipped
    print(f"suite took {time.monotonic() - start:.0f} s")
    print(f"{passed} passed, {failed} failed, {skipped} skipped")
    sys.exit(1 if failed or counts["run"] == 0 else 0)


if __name__ == "__main__":
    main()
