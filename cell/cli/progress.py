"""The one progress bar of every long command (simulate, compare, replay,
faults, study): tqdm's bar in place on a terminal; on a log (stderr not a
terminal) the same line at the start, every 10 s of wall time and at the
end. Each line shows what is done of what was asked, the elapsed and the
remaining wall time."""

import sys
import time

# What is counted: simulated seconds of a run, or finished items.
SIMULATED = ("{desc} [{bar:20}] {n:.1f}/{total:.0f} s simulated, "
             "{elapsed} elapsed, {remaining} remaining{postfix}")
ITEMS = ("{desc} [{bar:20}] {n:.0f}/{total:.0f} {unit}, {elapsed} elapsed, "
         "{remaining} remaining{postfix}")
LOG_INTERVAL = 10.0         # [s] between a log's lines


class Bar:
    """A bar of `total` (grows when the work outgrows its estimate) in
    `bar_format` (SIMULATED or ITEMS, counting `unit`)."""

    def __init__(self, label, total, bar_format, unit="", quiet=False,
                 stream=None):
        from tqdm import tqdm
        self._stream = stream or sys.stderr
        self._quiet = quiet
        self._tty = self._stream.isatty()
        self._format, self._unit, self._label = bar_format, unit, label
        self._total = total
        self._bar = tqdm(total=total, desc=label, file=self._stream,
                         bar_format=bar_format, unit=unit, ascii=" #",
                         disable=quiet or not self._tty)
        self._start = time.perf_counter()
        self._last = None
        self._line = None

    def show(self, done, postfix=""):
        """`done` of the total so far, and a note after the times."""
        if self._quiet:
            return
        self._total = max(self._total, done)
        if self._tty:
            self._bar.total = self._total
            self._bar.n = done
            self._bar.set_postfix_str(postfix, refresh=False)
            self._bar.refresh()
            return
        from tqdm import tqdm
        wall = time.perf_counter() - self._start
        self._line = tqdm.format_meter(
            done, self._total, wall, prefix=self._label,
            bar_format=self._format, unit=self._unit, ascii=" #",
            postfix=postfix)
        if self._last is None or wall - self._last >= LOG_INTERVAL:
            self._last = wall
            self._stream.write(self._line + "\n")
            self._stream.flush()

    def close(self):
        """Ends the bar (a log gets its last line)."""
        if self._tty:
            self._bar.close()
        elif not self._quiet and self._line is not None:
            self._stream.write(self._line + "\n")
            self._stream.flush()


class RunProgress(Bar):
    """simulate()'s progress(sim_time, cycles_done, cycles_wanted) against
    the requested span [simulated s]; with count_cycles False (a run cut
    at a duration) only how many cycles finished."""

    def __init__(self, label, span, quiet=False, stream=None,
                 count_cycles=True):
        super().__init__(label, span, SIMULATED, quiet=quiet, stream=stream)
        self._count_cycles = count_cycles

    def __call__(self, sim_time, done, wanted):
        self.show(sim_time, f"cycle {done}/{wanted}" if self._count_cycles
                  else f"{done} cycles done")


class StudyProgress(Bar):
    """run_study()'s progress(row): trials done, failed, and the rate."""

    def __init__(self, total, quiet=False, stream=None, label="study"):
        super().__init__(label, total, ITEMS, "trials", quiet, stream)
        self._done = self._failed = 0

    def __call__(self, row):
        self._done += 1
        self._failed += row["error"] is not None
        rate = self._done / max(time.perf_counter() - self._start, 1e-9)
        self.show(self._done, f"{self._failed} failed, "
                  f"{rate * 3600:.0f} trials/h")
