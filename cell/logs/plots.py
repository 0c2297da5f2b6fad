"""The paper's figures from MCAP logs (PNG and SVG): Figure 7 (the
repulsive speed law), Figure 10 (planned and actual TCP path in the
collaborative zone with the repulsive vectors), Figure 11 (both agents'
workflow as a Gantt chart, with the waits), and the distances over time
(the controller's, S and S_p, the true clearance). Each `*_data` function
returns what its figure draws, so the figures can be checked against the
logs."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cell.control.equations import repulsive_speed  # noqa: E402
from cell.core.geometry import segment_distances  # noqa: E402

_ROBOT_COLORS = {"pick": "#4c78a8", "place": "#f58518", "home": "#9d9d9d"}
_OPERATOR_COLOR = "#54a24b"


def readable(name):
    """A phase or operation as a reader says it: "place_a_A" -> "place a
    at A", "check_deliver" -> "check and deliver", "take_B" -> "take B"."""
    parts = name.split("_")
    if parts[0] == "place" and len(parts) == 3:
        return f"place {parts[1]} at {parts[2]}"
    return " and ".join(parts) if name == "check_deliver" else \
        " ".join(parts)


def _save(figure, out_dir, name):
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix in ("png", "svg"):
        path = out_dir / f"{name}.{suffix}"
        figure.savefig(path, dpi=120, bbox_inches="tight")
        paths.append(path)
    plt.close(figure)
    return paths


def repulsive_speed_data(avoidance):
    """Figure 7: distances [m] and V [m/s] of eq. (1)."""
    d = np.linspace(0.0, 2.0 * avoidance.rho, 200)
    return d, repulsive_speed(d, avoidance.v_max, avoidance.rho,
                              avoidance.alpha)


def plot_repulsive_speed(avoidance, out_dir):
    d, v = repulsive_speed_data(avoidance)
    figure, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(d, v, color="#e45756")
    ax.axvline(avoidance.rho, color="grey", ls="--", lw=0.8)
    ax.axvline(avoidance.rho_min, color="black", ls=":", lw=0.8)
    ax.text(avoidance.rho, avoidance.v_max * 0.9, " ρ", color="grey")
    ax.text(avoidance.rho_min, avoidance.v_max * 0.9, " ρ_min")
    ax.set_xlabel("human-robot distance |d| [m]")
    ax.set_ylabel("V [m/s]")
    ax.set_title(f"Eq. (1): V_MAX {avoidance.v_max} m/s, ρ {avoidance.rho}"
                 f" m, α {avoidance.alpha}")
    ax.grid(alpha=0.3)
    return _save(figure, out_dir, "fig7_repulsive_speed")


def tcp_path_data(messages, operation="place_a_A", run=0):
    """Figure 10: the TCP samples of one operation on its planar path in
    the collaborative zone (run 0: the first pass into the zone, run 1 the
    way back, then the next cycle's): time (n,), actual (n, 3), planned
    (n, 3), deviation from the planned segment (n,), repulsive TCP
    velocity (n, 3)."""
    tcp = messages["/robot/tcp"]
    avoidance = {round(t, 4): m for t, m in messages["/avoidance"]}
    runs, current = [], []
    for t, m in tcp:
        inside = (m["operation"] == operation and m["in_zone"] and
                  m["path_start"][2] == m["path_end"][2])
        if inside:
            current.append((t, m))
        elif current:
            runs.append(current)
            current = []
    if current:
        runs.append(current)
    if len(runs) <= run:
        raise ValueError(f"the log has no pass {run + 1} of {operation!r}")
    samples = runs[run]
    time = np.array([t for t, _ in samples])
    actual = np.array([m["actual"] for _, m in samples])
    planned = np.array([m["planned"] for _, m in samples])
    starts = np.array([m["path_start"] for _, m in samples])
    ends = np.array([m["path_end"] for _, m in samples])
    deviation = segment_distances(starts, ends, actual, actual)
    repulsive = np.array([
        avoidance[round(t, 4)]["repulsive"][4]
        if round(t, 4) in avoidance else [0.0, 0.0, 0.0] for t in time])
    return time, actual, planned, deviation, repulsive


def plot_tcp_path(messages, out_dir, operation="place_a_A"):
    time, actual, planned, deviation, repulsive = tcp_path_data(
        messages, operation)
    figure, (top, side) = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (i, j), labels in ((top, (1, 0), ("y [m]", "x [m]")),
                               (side, (1, 2), ("y [m]", "z [m]"))):
        ax.plot(planned[:, i], planned[:, j], "--", color="grey",
                label="planned")
        ax.plot(actual[:, i], actual[:, j], color="#4c78a8", label="actual")
        strong = np.flatnonzero(np.linalg.norm(repulsive, axis=1) > 0.01)
        step = max(1, len(strong) // 25)
        chosen = strong[::step]
        ax.quiver(actual[chosen, i], actual[chosen, j], repulsive[chosen, i],
                  repulsive[chosen, j], color="#e45756", angles="xy",
                  scale_units="xy", scale=2.0, width=0.004,
                  label="repulsive (0.5 s)")
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    peak = int(np.argmax(deviation))
    top.plot(actual[peak, 1], actual[peak, 0], "o", color="#e45756",
             label=f"largest deviation {deviation[peak] * 1000:.0f} mm")
    top.legend(fontsize=8)
    top.set_title(f"{operation}: top view")
    side.set_title("side view")
    return _save(figure, out_dir, "fig10_tcp_path")


def workflow_data(messages):
    """Figure 11: per agent, the (name, start, end, waiting) intervals of
    the first complete cycle, from the /events channel."""
    events = [m for _, m in messages["/events"]]
    result = {}
    for agent in ("human", "robot"):
        mine = [e for e in events if e["agent"] == agent]
        intervals = []
        for a, b in zip(mine[:-1], mine[1:]):
            intervals.append((a["name"], a["time"], b["time"],
                              a["kind"] == "wait", a["cycle"]))
        result[agent] = intervals
    # The human's first cycle, and the robot's matching one; the cycle is
    # complete once the operator has started the next one.
    human = [i for i in result["human"] if i[4] == 0 and i[0] != "idle"]
    robot = [i for i in result["robot"] if i[4] == 1 and i[0] != "idle"]
    complete = any(e["cycle"] >= 1 for e in events if e["agent"] == "human")
    logged = max((samples[-1][0] for samples in messages.values()
                  if samples), default=0.0)
    return {"human": human, "robot": robot, "complete": complete,
            "logged": logged}


def plot_workflow(logs, out_dir):
    """logs: {label: messages}, e.g. responsive and sequential."""
    from matplotlib.patches import Patch
    figure, axes = plt.subplots(len(logs), 1, figsize=(10, 1.9 * len(logs)
                                                       + 0.6),
                                squeeze=False, sharex=True)
    longest = 1.0
    for ax, (label, messages) in zip(axes[:, 0], logs.items()):
        data = workflow_data(messages)
        start = data["human"][0][1] if data["human"] else 0.0
        for row, agent in enumerate(("robot", "human")):
            for name, a, b, waiting, _ in data[agent]:
                color = "white" if waiting else (
                    _ROBOT_COLORS[name.split("_")[0]] if agent == "robot"
                    else _OPERATOR_COLOR)
                ax.barh(row, b - a, left=a - start, color=color,
                        edgecolor="black", hatch="//" if waiting else None,
                        lw=0.5)
                if b - a > 4:
                    ax.text((a + b) / 2 - start, row,
                            ("wait: " if waiting else "") + readable(name),
                            ha="center", va="center", fontsize=6)
        ax.set_yticks([0, 1], ["robot", "operator"])
        end = max(i[2] for i in data["human"] + data["robot"]) - start \
            if data["human"] else 0.0
        ax.set_title(f"{label}: cycle {end:.1f} s" if data["complete"] else
                     f"{label}: no cycle completed in the "
                     f"{data['logged']:.1f} s logged", fontsize=9)
        longest = max(longest, end)
    # One time axis for every panel, so that the cycles compare.
    axes[-1, 0].set_xlim(0, longest)
    axes[-1, 0].set_xlabel("time from the operator's take A [s]")
    legend = [Patch(facecolor=_ROBOT_COLORS[k], edgecolor="black",
                    label=f"robot: {k}") for k in ("pick", "place", "home")]
    legend += [Patch(facecolor=_OPERATOR_COLOR, edgecolor="black",
                     label="operator: work"),
               Patch(facecolor="white", edgecolor="black", hatch="//",
                     label="waiting")]
    figure.legend(handles=legend, loc="lower center", ncol=5, fontsize=7,
                  frameon=False)
    figure.tight_layout(rect=(0, 0.08, 1, 1))
    return _save(figure, out_dir, "fig11_workflow")


def distance_data(messages):
    """Time, minimum control-point distance and true clearance [m]."""
    samples = messages["/avoidance"]
    time = np.array([t for t, _ in samples])

    def value(m, key):
        return np.nan if m[key] is None else m[key]
    distance = np.array([value(m, "min_distance") for _, m in samples])
    clearance = np.array([value(m, "clearance") for _, m in samples])
    stopped = np.array([m["stopped"] for _, m in samples])
    return time, distance, clearance, stopped


def separation_data(messages):
    """Time, the separation S the controller saw and its protective
    separation distance S_p [m] (NaN where there was none: no skeleton)."""
    samples = messages.get("/safety", [])
    time = np.array([t for t, _ in samples])

    def value(m, key):
        return np.nan if m[key] is None else m[key]
    return (time, np.array([value(m, "separation") for _, m in samples]),
            np.array([value(m, "protective_distance") for _, m in samples]))


def plot_distances(messages, avoidance, out_dir):
    """The distances over time (docs/safety.md, "The three distances"):
    the controller's control-point distance with ρ and ρ_min, the
    separation S with its S_p, the true clearance with the contact line
    at 0 m, and the stops."""
    time, distance, clearance, stopped = distance_data(messages)
    safety_time, separation, protective = separation_data(messages)
    figure, ax = plt.subplots(figsize=(10, 3.6))
    ax.plot(time, distance, lw=0.8,
            label="control-point distance |d| (eq. 1)")
    ax.plot(safety_time, separation, lw=0.8,
            label="separation S (controller)")
    ax.plot(safety_time, protective, lw=0.8, color="#b279a2",
            label="protective separation S_p")
    ax.plot(time, clearance, lw=0.8, color="#54a24b",
            label="true clearance (body to robot)")
    ax.axhline(avoidance.rho, color="grey", ls="--", lw=0.8, label="ρ")
    ax.axhline(avoidance.rho_min, color="black", ls=":", lw=0.8,
               label="ρ_min")
    ax.axhline(0.0, color="#e45756", lw=0.8, label="contact (0 m)")
    ax.fill_between(time, 0, 1, where=stopped, color="#e45756", alpha=0.15,
                    transform=ax.get_xaxis_transform(), label="stopped")
    ax.set_ylim(bottom=min(-0.02, np.nanmin(clearance)))
    ax.set_xlabel("simulated time [s]")
    ax.set_ylabel("distance [m]")
    ax.legend(fontsize=7, ncol=4, loc="upper right")
    ax.grid(alpha=0.3)
    return _save(figure, out_dir, "distance_clearance")
