"""The layout search's figures: the front of the first two objectives
with the base layout marked (pareto.png and .svg), and a top view of the
front's layouts beside the base one (layouts.png): the table, the
stations, the robot's base and reach, the operator and the Kinects'
fields of view, in the table's frame."""

import math
from pathlib import Path

import numpy as np

from cell.experiments.layout import OBJECTIVES, candidate_on_disk
from cell.experiments.layout_feasibility import (
    cell_plant,
    footprint_corners,
    table_and_stations,
)

# The UR3's reach from its shoulder axis [m] (Universal Robots' data
# sheet: 500 mm).
UR3_REACH = 0.5
# How much of a Kinect's field of view the top view draws [m].
FRUSTUM_LENGTH = 1.2
# Layouts of the front drawn beside the base one, at most.
MAX_LAYOUTS = 5


def _label(metric):
    """An axis label, its unit included."""
    return OBJECTIVES[metric][2]


def _is_share(metric):
    """Whether a metric is a share of trials or of time (0 to 1)."""
    return metric.endswith(("_rate", "_share"))


def _matplotlib():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def write_pareto(loaded, rows, out):
    """pareto.png and .svg: every evaluated candidate on the first two
    objectives (the first against the candidate number when there is one
    objective), the front drawn through its points, the base layout
    marked; returns the paths."""
    plt = _matplotlib()
    metrics = [o.metric for o in loaded.search.objectives]
    done = [r for r in rows if r["state"] == "complete"]
    figure, axes = plt.subplots(figsize=(6.5, 5.0))

    def xy(selection):
        if len(metrics) == 1:
            return [r["candidate"] for r in selection], \
                [r[metrics[0]] for r in selection]
        return [r[metrics[0]] for r in selection], \
            [r[metrics[1]] for r in selection]
    front = sorted((r for r in done if r["on_front"]),
                   key=lambda r: xy([r])[0][0])
    axes.plot(*xy([r for r in done if not r["on_front"]]), "o",
              color="tab:gray", label="beaten")
    axes.plot(*xy(front), "o-", color="tab:red",
              label=f"Pareto front ({len(front)} of {len(done)})")
    base = [r for r in done if r["base"]]
    axes.plot(*xy(base), "*", color="black", markersize=14,
              label="base layout (the scenario's own)")
    axes.set_xlabel("candidate" if len(metrics) == 1 else _label(metrics[0]))
    y_metric = metrics[min(1, len(metrics) - 1)]
    axes.set_ylabel(_label(y_metric))
    if _is_share(y_metric):
        top = max([r[y_metric] for r in done] + [0.1])
        axes.set_ylim(-0.02 * top, 1.05 * top)
    if len(metrics) > 1 and _is_share(metrics[0]):
        axes.set_xlim(left=-0.02)
    axes.set_title(f"layout search {Path(loaded.path).name}: "
                   f"{len(done)} candidates evaluated")
    axes.legend(fontsize=7)
    infeasible = sum(not r["feasible"] for r in rows)
    failed = len(rows) - len(done) - infeasible
    notes = [f"{infeasible} infeasible candidates (never simulated) and "
             f"{failed} failed or unfinished, not shown"]
    figure.text(0.01, 0.01, "\n".join(notes), fontsize=7, color="#555555")
    figure.tight_layout(rect=(0, 0.04, 1, 1))
    paths = []
    for suffix in (".png", ".svg"):
        path = Path(out) / f"pareto{suffix}"
        figure.savefig(path, dpi=120)
        paths.append(path)
    plt.close(figure)
    return paths


def _draw_layout(axes, loaded, values, title):
    """One layout's top view in the table's frame T."""
    from matplotlib.patches import Circle, Polygon
    base = np.array([values.get("robot.x", 0.0), values.get("robot.y", 0.0)])
    yaw = math.radians(values.get("robot.yaw", 0.0))
    R_TW = np.array([[math.cos(yaw), -math.sin(yaw)],
                     [math.sin(yaw), math.cos(yaw)]])

    def in_table(points_W):
        return np.asarray(points_W)[..., :2] @ R_TW.T + base
    with candidate_on_disk(loaded, values) as scenario:
        table, stations = table_and_stations(
            *cell_plant(scenario.model_directives))
    axes.add_patch(Polygon(in_table(footprint_corners(table)),
                           color="#dddddd", label="table"))
    for name, footprint in stations.items():
        collaborative = name in "ABC"
        axes.add_patch(Polygon(in_table(footprint_corners(footprint)),
                               color="tab:orange" if collaborative
                               else "tab:brown"))
        axes.annotate(name, in_table(footprint[0]), fontsize=7,
                      ha="center", va="center")
    axes.add_patch(Circle(base, 0.06, color="tab:blue", label="UR3 base"))
    axes.add_patch(Circle(base, UR3_REACH, fill=False, color="tab:blue",
                          ls="--", lw=0.8, label="UR3 reach 0.5 m"))
    # The base's +x: which way the robot is turned on the table.
    axes.plot(*np.array([base, base + 0.15 * R_TW[:, 0]]).T,
              color="tab:blue", lw=1.5)
    axes.add_patch(Circle(in_table(scenario.operator.position), 0.12,
                          color="tab:green", label="operator"))
    for k, kinect in enumerate(scenario.kinects):
        eye = in_table(kinect.position)
        gaze = in_table(kinect.look_at) - eye
        heading = math.atan2(gaze[1], gaze[0])
        half = math.radians(kinect.horizontal_fov_deg) / 2
        edges = [eye + FRUSTUM_LENGTH * np.array([math.cos(heading + s),
                                                  math.sin(heading + s)])
                 for s in (-half, half)]
        axes.fill(*np.array([eye, *edges]).T, color="tab:purple",
                  alpha=0.15, label="Kinect view" if k == 0 else None)
        axes.plot(*eye, "s", color="tab:purple")
    axes.set_title(title, fontsize=8)
    axes.set_aspect("equal")
    axes.set_xlim(-0.8, 1.4)
    axes.set_ylim(-1.1, 1.1)
    axes.set_xlabel("x on the table [m]", fontsize=7)
    axes.set_ylabel("y on the table [m]", fontsize=7)
    axes.tick_params(labelsize=6)


def write_layouts(loaded, rows, out):
    """layouts.png: the base layout and up to MAX_LAYOUTS of the front's,
    from above; returns its path."""
    plt = _matplotlib()
    metrics = [o.metric for o in loaded.search.objectives]
    names = [v.name for v in loaded.search.variables]
    shown = [r for r in rows if r["base"]] + \
        [r for r in rows if r["on_front"] and not r["base"]][:MAX_LAYOUTS]
    figure, panels = plt.subplots(1, len(shown), squeeze=False,
                                  figsize=(3.4 * len(shown), 3.9))
    for axes, r in zip(panels[0], shown):
        values = {n: r[n] for n in names if math.isfinite(r[n])}
        figures = ", ".join(f"{m} {r[m]:.3g}" for m in metrics)
        name = "base" if r["base"] else f"candidate {r['candidate']}"
        _draw_layout(axes, loaded, values, f"{name}\n{figures}")
    panels[0][0].legend(fontsize=6, loc="lower left")
    figure.tight_layout()
    path = Path(out) / "layouts.png"
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
