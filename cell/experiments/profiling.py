"""Where a full-cell tick goes: the wall time of each Python system's
callbacks (its own time, without the upstream systems its input Evals
compute), and the rest, which is Drake's own stepping (the plant, the
scene graph, the C++ primitives and the bindings' dispatch)."""

import collections
import contextlib
import functools
import time

from pydrake.systems.framework import LeafSystem

# The callbacks our systems declare (update events, output ports, publish
# events) follow Drake's naming: _Update, _Calc..., _Record..., _Draw.
_CALLBACK_PREFIXES = ("_Update", "_Calc", "_Record", "_Draw")


class SystemProfile:
    """Accumulates exclusive callback time per system class; `clock` is
    time.perf_counter (replaceable for tests)."""

    def __init__(self, clock=time.perf_counter):
        self._clock = clock
        self.seconds = collections.Counter()
        self.calls = collections.Counter()
        self._stack = []

    def wrap(self, owner, function):
        """`function` (a method of class `owner`) timed into this profile."""
        name = owner.__name__

        @functools.wraps(function)
        def timed(*args, **kwargs):
            start = self._clock()
            self._stack.append(0.0)
            try:
                return function(*args, **kwargs)
            finally:
                elapsed = self._clock() - start
                nested = self._stack.pop()
                self.seconds[name] += elapsed - nested
                self.calls[name] += 1
                if self._stack:
                    self._stack[-1] += elapsed
        return timed

    def table(self, wall_seconds, simulated_seconds):
        """Rows (system, share of the wall time, us per simulated second,
        calls per simulated second), the largest first, with Drake's share
        (the remainder) as the row "Drake (C++ stepping and dispatch)"."""
        rows = [(name, seconds / wall_seconds,
                 seconds / simulated_seconds * 1e6,
                 self.calls[name] / simulated_seconds)
                for name, seconds in self.seconds.items()]
        python = sum(self.seconds.values())
        rows.append(("Drake (C++ stepping and dispatch)",
                     (wall_seconds - python) / wall_seconds,
                     (wall_seconds - python) / simulated_seconds * 1e6,
                     float("nan")))
        return sorted(rows, key=lambda row: -row[1])


def _system_classes(root=LeafSystem):
    """Every LeafSystem subclass defined in this package."""
    found = []
    for cls in root.__subclasses__():
        if cls.__module__.startswith("cell."):
            found.append(cls)
        found += _system_classes(cls)
    return found


@contextlib.contextmanager
def profiled_systems(profile):
    """Within the block, systems constructed from this package's classes
    time their callbacks into `profile` (the classes are restored on
    exit; systems built inside keep their timers)."""
    import cell.assembly.diagram  # noqa: F401  (imports every system class)
    saved = []
    for cls in _system_classes():
        for attribute, value in list(vars(cls).items()):
            if attribute.startswith(_CALLBACK_PREFIXES) and callable(value):
                saved.append((cls, attribute, value))
                setattr(cls, attribute, profile.wrap(cls, value))
    try:
        yield profile
    finally:
        for cls, attribute, value in saved:
            setattr(cls, attribute, value)


def format_profile(rows):
    """The profile rows as a text table."""
    lines = [f"{'system':40s} {'share':>7s} {'us per sim s':>13s} "
             f"{'calls/s':>8s}"]
    for name, share, us, calls in rows:
        calls_text = f"{calls:8.1f}" if calls == calls else " " * 8
        lines.append(f"{name:40s} {share * 100:6.1f}% {us:13.0f} "
                     f"{calls_text}")
    return "\n".join(lines)
