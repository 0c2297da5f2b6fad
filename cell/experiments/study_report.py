"""A study's report: a table per grid cell (cycle time, contacts while
moving and S_p violations, each with the share of trials that had one and
a 95 % upper bound on that rate, stops), the safety evidence per cell
(contacts beyond Annex A's limits and with the head, S_p violations
against the true body, motion without an estimate, how much the arm
moved and how far the task got), the contacts by class, every contact
listed in contacts.csv, and
figures beside the results (cycle-time distributions, clearance and
separation histograms, the Pareto front of cycle time against safety
margin across the grid)."""

import csv
from pathlib import Path

import numpy as np

from cell.experiments.study import CONTACT_FIELDS
from cell.experiments.study_runner import clopper_pearson_upper


def _objects(values):
    """A 1-D object array of `values` (numpy would make a list of equal
    lists, such as the trials' contacts, a 2-D array)."""
    column = np.empty(len(values), dtype=object)
    for i, value in enumerate(values):
        column[i] = value
    return column


def _groups(table, loaded):
    """(label, rows as a dict of numpy columns) per grid cell."""
    data = {name: _objects(table.column(name).to_pylist())
            for name in table.column_names}
    grid = [axis.field for axis in loaded.study.grid]
    if not grid:
        return [("all", data)]
    keys = list(zip(*(data[g] for g in grid)))
    groups = []
    for cell in loaded.cells():
        values = tuple(v for _, v in cell)
        mask = np.array([k == values for k in keys], dtype=bool)
        label = ", ".join(f"{f}={v}" for f, v in cell)
        groups.append((label, {n: c[mask] for n, c in data.items()}))
    return groups


def _ran(rows):
    """The mask of a group's trials that ran (no error)."""
    return np.array([e is None for e in rows["error"]], dtype=bool)


def _finite_values(rows, name):
    """The finite values of one column over the trials that ran."""
    ok = _ran(rows)
    values = np.array(rows[name][ok], dtype=float)
    return values[np.isfinite(values)]


def group_figures(rows):
    """The figures of one group: trials, failed, the trials with a cycle
    time (they finished a cycle) and its mean and 5-95 % range, contacts
    while moving and S_p violations (events, trials with one, the 95 %
    upper bound on the per-trial rate), protective stops, and the 5th
    percentile of the minimum clearance."""
    ok = _ran(rows)
    n = int(ok.sum())
    cycle = _finite_values(rows, "mean_cycle_time")
    contacts = np.array(rows["contacts_while_moving"][ok], dtype=int)
    with_contact = int(np.count_nonzero(contacts))
    violations = np.array(rows["ssm_violations"][ok], dtype=int)
    with_violation = int(np.count_nonzero(violations))
    clearance = np.array(rows["min_clearance"][ok], dtype=float)
    return {
        "trials": n, "failed": int((~ok).sum()), "timed": len(cycle),
        "cycle_mean": float(cycle.mean()) if len(cycle) else np.nan,
        "cycle_p5": float(np.percentile(cycle, 5)) if len(cycle) else np.nan,
        "cycle_p95": float(np.percentile(cycle, 95)) if len(cycle)
        else np.nan,
        "contacts": int(contacts.sum()), "trials_with_contact": with_contact,
        "contact_rate_upper95": clopper_pearson_upper(with_contact, n),
        "violations": int(violations.sum()),
        "trials_with_violation": with_violation,
        "violation_rate_upper95": clopper_pearson_upper(with_violation, n),
        "stops": int(np.array(rows["protective_stops"][ok], dtype=int)
                     .sum()),
        "clearance_p5": float(np.percentile(clearance, 5)) if n else np.nan,
    }


def format_report(table, loaded):
    """The printed summary, one line per grid cell. "timed" is the trials
    that finished a cycle, whose cycle times the next columns sum up;
    "contacts" and "S_p viol." are events; "in" is the trials with at
    least one; "rate<=" is the 95 % upper bound on the share of trials
    with one."""
    groups = _groups(table, loaded)
    width = max(len("cell"), *(len(label) for label, _ in groups))
    lines = [f"{'cell':{width}s} {'trials':>6s} {'failed':>6s} "
             f"{'timed':>6s} {'cycle mean [5-95 %] s':>24s} "
             f"{'contacts':>8s} {'in':>5s} {'rate<=':>6s} "
             f"{'S_p viol.':>9s} {'in':>5s} {'rate<=':>6s} "
             f"{'stops':>6s} {'clear. p5':>9s}"]
    for label, rows in groups:
        f = group_figures(rows)
        lines.append(
            f"{label:{width}s} {f['trials']:6d} {f['failed']:6d} "
            f"{f['timed']:6d} "
            + (f"{f['cycle_mean']:8.1f} [{f['cycle_p5']:6.1f}-"
               f"{f['cycle_p95']:6.1f}]" if f["timed"] else
               f"{'no cycle finished':>23s}")
            + f"   {f['contacts']:8d} "
            f"{f['trials_with_contact']:5d} "
            f"{f['contact_rate_upper95']:6.3f} {f['violations']:9d} "
            f"{f['trials_with_violation']:5d} "
            f"{f['violation_rate_upper95']:6.3f} "
            f"{f['stops']:6d} {f['clearance_p5']:9.3f}")
    return "\n".join(lines + [""] + _format_evidence(groups, width) + [""]
                     + _format_contacts(groups, width))


# The evidence columns of a trial (study.METRICS), absent from the rows of
# a study run before they were recorded.
COUNTED_EVIDENCE = ("contacts_above_limits", "relative_speed_above_limits",
                    "head_contacts", "true_ssm_violations",
                    "unknown_while_moving")
EVIDENCE = COUNTED_EVIDENCE + ("moving_share", "task_progress")


def evidence_figures(rows):
    """A group's safety evidence: contacts the robot drove beyond Annex
    A's limits (at its own speed, and at the relative speed) and into the
    head, S_p violations against the true body,
    moving samples without an estimate (events, trials with one, the 95 %
    upper bound on that share of trials), the mean share of the run the
    arm moved and the mean robot operations finished."""
    ok = _ran(rows)
    n = int(ok.sum())
    figures = {}
    for name in COUNTED_EVIDENCE:
        events = np.array(rows[name][ok], dtype=int)
        with_one = int(np.count_nonzero(events))
        figures[name] = (int(events.sum()), with_one,
                         clopper_pearson_upper(with_one, n))
    for name in EVIDENCE[len(COUNTED_EVIDENCE):]:
        values = np.array(rows[name][ok], dtype=float)
        figures[name] = float(values.mean()) if n else np.nan
    return figures


def _format_evidence(groups, width):
    """The evidence block of the report: per cell, each count as events /
    trials with one / the 95 % upper bound of that share."""
    if not all(name in rows for _, rows in groups for name in EVIDENCE):
        return ["evidence: not recorded (rows of a study run before the "
                "true-body and Annex A columns)"]
    lines = [f"{'evidence':{width}s} {'beyond Annex A':>18s} "
             f"{'... at rel. speed':>18s} "
             f"{'head':>18s} {'true S_p viol.':>18s} "
             f"{'moving, unknown':>18s} {'moving':>7s} {'ops done':>8s}",
             f"{'':{width}s}" + f" {'events/in/rate<=':>18s}" *
             len(COUNTED_EVIDENCE)]
    for label, rows in groups:
        f = evidence_figures(rows)
        cells = "".join(f" {f'{e}/{w}/{r:.3f}':>18s}"
                        for e, w, r in (f[n] for n in COUNTED_EVIDENCE))
        lines.append(f"{label:{width}s}{cells}"
                     f" {100 * f['moving_share']:6.0f}% "
                     f"{f['task_progress']:8.1f}")
    return lines


CONTACT_CLASSES = ("transient", "clamping")


def contact_figures(rows):
    """A group's contacts by class (CONTACT_CLASSES): those the robot
    drove, those of them beyond Annex A's limits at its own speed and at
    the relative speed; the contacts it did not move into; and how many of
    the trials that ran list their contacts (a study run before the list
    has none)."""
    ok = _ran(rows)
    listed = [c for c in rows.get("contacts", _objects([None] * len(ok)))[ok]
              if c is not None]
    contacts = [c for trial in listed for c in trial]
    figures = {"listed": len(listed), "trials": int(ok.sum()),
               "not_driven": sum(1 for c in contacts
                                 if not c["robot_driven"])}
    for name in CONTACT_CLASSES:
        driven = [c for c in contacts
                  if c["robot_driven"] and c["class"] == name]
        figures[name] = (
            len(driven), sum(1 for c in driven if not c["within_limits"]),
            sum(1 for c in driven if not c["relative_within_limits"]))
    return figures


def _format_contacts(groups, width):
    """The contacts block of the report: per cell and class, the contacts
    the robot drove / beyond the limits / beyond at the relative speed."""
    lines = [f"{'contacts':{width}s} {'transient':>18s} {'clamping':>18s} "
             f"{'not driven':>10s} {'listed in':>22s}",
             f"{'':{width}s}" + f" {'driven/beyond/rel.':>18s}" * 2]
    for label, rows in groups:
        f = contact_figures(rows)
        cells = "".join(f" {f'{d}/{b}/{r}':>18s}"
                        for d, b, r in (f[n] for n in CONTACT_CLASSES))
        listed = f"{f['listed']} of {f['trials']} trials"
        lines.append(f"{label:{width}s}{cells} {f['not_driven']:10d} "
                     f"{listed:>22s}")
    return lines


def write_contacts(table, loaded, out):
    """Every listed contact of the study, one line each, to
    out/contacts.csv: the trial, its grid cell, then the contact's
    fields (study.CONTACT_FIELDS). Returns the path."""
    path = Path(out) / "contacts.csv"
    grid = [axis.field for axis in loaded.study.grid]
    data = table.to_pylist()
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["trial", *grid, *CONTACT_FIELDS])
        for row in data:
            for contact in row.get("contacts") or ():
                writer.writerow([row["trial"], *(row[g] for g in grid),
                                 *(contact[n] for n in CONTACT_FIELDS)])
    return path


def pareto_front(points):
    """The points (cycle time, safety margin, label) that no other point
    beats in both: none is as fast and at least as safe, with one of the
    two strictly better. Sorted by cycle time."""
    def beaten(p):
        return any(q[0] <= p[0] and q[1] >= p[1] and q[:2] != p[:2]
                   for q in points)
    return sorted(p for p in points if not beaten(p))


# The figures' histograms: column, title, axis label.
_HISTOGRAMS = (
    ("mean_cycle_time", "cycle time per trial", "mean cycle time [s]",
     "finished a cycle"),
    ("min_clearance", "minimum true clearance per trial",
     "minimum true clearance, body to robot [m]", "had a true body"),
    ("min_separation", "minimum separation S per trial",
     "minimum separation S seen by the controller [m]", "saw the operator"))


def figure_omissions(groups, name, what):
    """The notes on what a figure of column `name` leaves out: "ssm: 0 of
    500 trials finished a cycle, not shown", and the trials that failed."""
    notes = []
    for label, rows in groups:
        ok = int(sum(e is None for e in rows["error"]))
        shown = len(_finite_values(rows, name))
        failed = len(rows["error"]) - ok
        if shown < ok:
            notes.append(f"{label}: {shown} of {ok} trials {what}"
                         + (", not shown" if shown == 0 else ""))
        if failed:
            notes.append(f"{label}: {failed} trials failed, not shown")
    return notes


def _note(figure, notes):
    """Writes the omission notes under a figure's axes."""
    if notes:
        figure.text(0.01, 0.01, "\n".join(notes), fontsize=7,
                    va="bottom", ha="left", color="#555555")


def write_figures(table, loaded, out):
    """Cycle-time distributions, clearance and separation histograms and
    the Pareto front, as PNG and SVG in `out`; returns the paths. Each
    figure says which trials it leaves out (no cycle finished, failed)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator
    out = Path(out)
    groups = _groups(table, loaded)
    written = []

    def save(figure, name, notes):
        _note(figure, notes)
        figure.tight_layout(rect=(0, 0.03 * (len(notes) + 1) if notes else 0,
                                  1, 1))
        for suffix in (".png", ".svg"):
            path = out / f"{name}{suffix}"
            figure.savefig(path, dpi=120)
            written.append(path)
        plt.close(figure)

    for name, title, axis_label, what in _HISTOGRAMS:
        figure, axes = plt.subplots(figsize=(7, 4.2))
        shown = [(label, _finite_values(rows, name)) for label, rows in groups]
        shown = [(label, values) for label, values in shown if len(values)]
        # One set of bins for every cell, so that the bars compare.
        bins = np.histogram_bin_edges(
            np.concatenate([values for _, values in shown]), bins=30) \
            if shown else 30
        # Outlines where many cells would hide each other's bars.
        style = dict(histtype="step", linewidth=1.5) if len(shown) > 2 \
            else dict(alpha=0.6)
        for label, values in shown:
            axes.hist(values, bins=bins, label=f"{label} ({len(values)} "
                                               "trials)", **style)
        if name == "min_clearance":
            axes.axvline(0.0, color="#e45756", lw=1.0,
                         label="contact (0 m)")
        axes.yaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_xlabel(axis_label)
        axes.set_ylabel("trials")
        axes.set_title(title)
        if axes.get_legend_handles_labels()[0]:
            axes.legend(fontsize=7)
        save(figure, name, figure_omissions(groups, name, what))
    figure, axes = plt.subplots(figsize=(6.5, 5.2))
    points = []
    for label, rows in groups:
        cycle = _finite_values(rows, "mean_cycle_time")
        clearance = _finite_values(rows, "min_clearance")
        if len(cycle) and len(clearance):
            points.append((float(cycle.mean()),
                           float(np.percentile(clearance, 5)), label))
    front = pareto_front(points)
    others = [p for p in points if p not in front]
    if others:
        axes.plot([p[0] for p in others], [p[1] for p in others], "o",
                  color="tab:gray", label="beaten by a cell of the front")
    if front:
        axes.plot([p[0] for p in front], [p[1] for p in front], "o-",
                  color="tab:red", label=f"Pareto front ({len(front)} of "
                                         f"{len(points)} cells)")
    for x, y, label in points:
        axes.annotate(label, (x, y), fontsize=6, xytext=(3, 3),
                      textcoords="offset points")
    axes.axhline(0.0, color="#e45756", lw=0.8, ls=":",
                 label="contact (0 m)")
    axes.set_xlabel("mean cycle time of the trials that finished one [s]")
    axes.set_ylabel("5th percentile of the minimum true clearance [m]")
    axes.set_title("cycle time against safety margin, per grid cell")
    axes.legend(fontsize=7)
    save(figure, "pareto", figure_omissions(groups, "mean_cycle_time",
                                            "finished a cycle"))
    return written
