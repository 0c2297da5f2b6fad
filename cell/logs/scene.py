"""The cell's 3-D scene as Foxglove's SceneUpdate: the true and the fused
skeleton, the robot's capsules and the repulsive velocity at the TCP."""

import math

import numpy as np

from cell.core.skeleton import (
    BONES,
    UPPER_BODY_BONES,
)


def stamp(time):
    sec = math.floor(time)
    return {"sec": int(sec), "nsec": int(round((time - sec) * 1e9))}


def xyz(p):
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


IDENTITY = {"position": xyz([0, 0, 0]),
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def color(r, g, b, a=1.0):
    return {"r": r, "g": g, "b": b, "a": a}


def entity(time, entity_id, spheres=(), lines=(), arrows=()):
    return {"timestamp": stamp(time), "frame_id": "world", "id": entity_id,
            "lifetime": stamp(0.0), "frame_locked": False, "metadata": [],
            "spheres": list(spheres), "lines": list(lines),
            "arrows": list(arrows), "cubes": [], "cylinders": [],
            "triangles": [], "texts": [], "models": []}


def spheres(points, diameter, color):
    return [{"pose": {"position": xyz(p),
                      "orientation": IDENTITY["orientation"]},
             "size": xyz([diameter] * 3), "color": color} for p in points]


def line_list(starts, ends, thickness, color):
    points = []
    for a, b in zip(starts, ends):
        points += [xyz(a), xyz(b)]
    return {"type": 2, "pose": IDENTITY, "thickness": thickness,
            "scale_invariant": False, "points": points, "color": color,
            "colors": [], "indices": []}


def arrow(start, vector, color):
    length = float(np.linalg.norm(vector))
    direction = np.asarray(vector) / max(length, 1e-12)
    # The quaternion that turns +x onto the direction.
    axis = np.cross([1.0, 0.0, 0.0], direction)
    w = 1.0 + direction[0]
    if w < 1e-9:
        quaternion = {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}
    else:
        q = np.array([*axis, w]) / np.linalg.norm([*axis, w])
        quaternion = {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}
    return {"pose": {"position": xyz(start), "orientation": quaternion},
            "shaft_length": 0.8 * length, "shaft_diameter": 0.006,
            "head_length": 0.2 * length, "head_diameter": 0.015,
            "color": color}


def cell_scene(t, truth, fused, robot, tcp, repulsive):
    """The /scene message at time t: the true skeleton `truth` (25, 3), the
    fused one (when valid), the robot's capsules and the repulsive
    velocity at the TCP, as a foxglove.SceneUpdate."""
    bones = np.array([[int(a), int(b)] for a, b in BONES])
    entities = [entity(t, "operator", spheres=spheres(
        truth, 0.03, color(0.9, 0.3, 0.2)), lines=[line_list(
            truth[bones[:, 0]], truth[bones[:, 1]], 0.01,
            color(0.9, 0.3, 0.2))])]
    if fused.valid:
        fb = np.array(UPPER_BODY_BONES)
        entities.append(entity(t, "fused", spheres=spheres(
            fused.positions, 0.04, color(0.2, 0.4, 0.9, 0.7)),
            lines=[line_list(fused.positions[fb[:, 0]],
                             fused.positions[fb[:, 1]], 0.006,
                             color(0.2, 0.4, 0.9, 0.7))]))
    entities.append(entity(t, "robot", lines=[
        line_list(robot.starts, robot.ends, 0.05,
                  color(0.6, 0.7, 0.8, 0.8))]))
    arrows = [arrow(tcp, repulsive, color(1.0, 0.8, 0.0))] \
        if np.linalg.norm(repulsive) > 1e-3 else []
    entities.append(entity(t, "repulsive", arrows=arrows))
    return {"deletions": [], "entities": entities}
