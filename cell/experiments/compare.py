"""The paper's comparison of the collaboration modes (its section 4): the
responsive cell under each safety mode beside the sequential one, with
the mean cycle times, the saving and the safety figures, next to the
paper's 112 s, 138 s and 18 %."""

import copy

from cell.control.safety import SAFETY_MODES
from cell.core.errors import CellInputError

PAPER = {"responsive": 112.0, "sequential": 138.0, "saving": 18.0}


def compare_modes(responsive, sequential, run):
    """Runs the `responsive` and `sequential` scenarios, and the responsive
    one again under each other safety mode; run(scenario, duration=None)
    returns a RunSummary. Returns [(scenario, summary)]: responsive
    (paper), responsive (ssm), responsive (pfl), sequential. Under ssm
    the cell may not finish a cycle at all (docs/safety.md): the other
    modes' runs end after the time the others were allowed, and their
    finished cycles (maybe none) are reported."""
    if (responsive.collaboration, sequential.collaboration) != (
            "responsive", "sequential"):
        raise CellInputError(sequential.source or "<scenario>",
                             "compare needs one responsive and one "
                             "sequential scenario")
    runs = [(s, run(s)) for s in (responsive, sequential)]
    allowed = responsive.operator.start_delay + responsive.cycles * \
        responsive.max_cycle_time
    for mode in SAFETY_MODES:
        if mode != responsive.safety.mode:
            other = copy.deepcopy(responsive)
            other.safety.mode = mode
            runs.append((other, run(other, duration=allowed)))
    runs.sort(key=lambda r: (r[0].collaboration,
                             SAFETY_MODES.index(r[0].safety.mode)))
    return runs


def run_label(scenario):
    """A comparison column's name, e.g. "responsive (ssm)"."""
    return f"{scenario.collaboration} ({scenario.safety.mode})"


def format_comparison(runs):
    """The comparison table of compare_modes' runs, beside the paper."""
    sequential = runs[-1][1].mean_cycle_time
    summaries = [summary for _, summary in runs]
    rows = [("mean cycle [s]", [r.mean_cycle_time for r in summaries],
             "{:.1f}", (PAPER["responsive"], PAPER["sequential"])),
            ("saving vs sequential [%]",
             [100.0 * (sequential - r.mean_cycle_time) / sequential
              for r in summaries], "{:.1f}", (PAPER["saving"],)),
            ("S_p violations", [r.ssm_violations["count"] for r in summaries],
             "{:d}", ()),
            ("  seconds", [r.ssm_violations["seconds"] for r in summaries],
             "{:.2f}", ()),
            ("  against the true body",
             [r.true_ssm_violations["count"] for r in summaries], "{:d}",
             ()),
            ("contacts while moving",
             [r.contacts_while_moving["count"] for r in summaries], "{:d}",
             ()),
            ("  beyond Annex A",
             [r.contacts_above_limits["count"] for r in summaries], "{:d}",
             ()),
            ("  with the head",
             [r.head_contacts["count"] for r in summaries], "{:d}", ()),
            ("arm moving [%]", [100 * r.moving_share for r in summaries],
             "{:.0f}", ()),
            ("min true clearance [m]", [r.min_clearance for r in summaries],
             "{:.3f}", ()),
            ("stops (rho_min + SSM)",
             [r.protective_stops["count"] + r.ssm_stops["count"]
              for r in summaries], "{:d}",
             ())]
    lines = [f"{'':26s}" + "".join(f"{run_label(s):>22s}" for s, _ in runs)
             + f"{'paper':>16s}"]
    for label, values, fmt, paper in rows:
        cells = "".join(f"{fmt.format(v) if v == v else 'no cycle':>22s}"
                        for v in values)
        lines.append(f"{label:26s}{cells}" + (
            f"{('/'.join(f'{p:g}' for p in paper) if paper else '-'):>16s}"))
    waits = summaries[-1].cycles[0]["human_waits"] if summaries[-1].cycles \
        else {}
    for phase, seconds in waits.items():
        lines.append(f"{'sequential wait, ' + phase:26s}"
                     f"{seconds:>{22 * len(runs)}.1f}")
    return "\n".join(lines)
