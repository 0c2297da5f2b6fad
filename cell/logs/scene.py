"""The cell's 3-D scene as Foxglove's SceneUpdate: the true and the fused
skeleton, the robot's capsules and the repulsive velocity at the TCP."""

import math

import numpy as np

from cell.core.skeleton import (
    BONES,
    UPPER_BODY_BONES,
)


def _stamp(time):
    sec = math.floor(time)
    return {"sec": int(sec), "nsec": int(round((time - sec) * 1e9))}


def _xyz(p):
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


_IDENTITY = {"position": _xyz([0, 0, 0]),
             "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _color(r, g, b, a=1.0):
    return {"r": r, "g": g, "b": b, "a": a}


def _entity(time, entity_id, spheres=(), lines=(), arrows=()):
    return {"timestamp": _stamp(time), "frame_id": "world", "id": entity_id,
            "lifetime": _stamp(0.0), "frame_locked": False, "metadata": [],
            "spheres": list(spheres), "lines": list(lines),
            "arrows": list(arrows), "cubes": [], "cylinders": [],
            "triangles": [], "texts": [], "models": []}


def _spheres(points, diameter, color):
    return [{"pose": {"position": _xyz(p),
                      "orientation": _IDENTITY["orientation"]},
             "size": _xyz([diameter] * 3), "color": color} for p in points]


def _line_list(starts, ends, thickness, color):
    points = []
    for a, b in zip(starts, ends):
        points += [_xyz(a), _xyz(b)]
    return {"type": 2, "pose": _IDENTITY, "thickness": thickness,
            "scale_invariant": False, "points": points, "color": color,
            "colors": [], "indices": []}


def _arrow(start, vector, color):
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
    return {"pose": {"position": _xyz(start), "orientation": quaternion},
            "shaft_length": 0.8 * length, "shaft_diameter": 0.006,
            "head_length": 0.2 * length, "head_diameter": 0.015,
            "color": color}


def cell_scene(t, truth, fused, robot, tcp, repulsive):
    """The /scene message at time t: the true skeleton `truth` (25, 3), the
    fused one (when valid), the robot's capsules and the repulsive
    velocity at the TCP, as a foxglove.SceneUpdate."""
    bones = np.array([[int(a), int(b)] for a, b in BONES])
    entities = [_entity(t, "operator", spheres=_spheres(
        truth, 0.03, _color(0.9, 0.3, 0.2)), lines=[_line_list(
            truth[bones[:, 0]], truth[bones[:, 1]], 0.01,
            _color(0.9, 0.3, 0.2))])]
    if fused.valid:
        fb = np.array(UPPER_BODY_BONES)
        entities.append(_entity(t, "fused", spheres=_spheres(
            fused.positions, 0.04, _color(0.2, 0.4, 0.9, 0.7)),
            lines=[_line_list(fused.positions[fb[:, 0]],
                             fused.positions[fb[:, 1]], 0.006,
                             _color(0.2, 0.4, 0.9, 0.7))]))
    entities.append(_entity(t, "robot", lines=[
        _line_list(robot.starts, robot.ends, 0.05,
                  _color(0.6, 0.7, 0.8, 0.8))]))
    arrows = [_arrow(tcp, repulsive, _color(1.0, 0.8, 0.0))] \
        if np.linalg.norm(repulsive) > 1e-3 else []
    entities.append(_entity(t, "repulsive", arrows=arrows))
    return {"deletions": [], "entities": entities}
