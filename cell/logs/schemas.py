"""The log schema: every channel's topic and JSON Schema (the 3-D scene as
Foxglove's SceneUpdate), and how a message is encoded (strict JSON, with
non-finite numbers as null). docs/log-schema.md documents it, so that
recordings from a real body tracker can be replayed."""

import json
import math

import numpy as np

from cell.control.safety import LIMITING_CLASSES, TERMS

_VEC3 = {"type": "array", "items": {"type": "number"}, "minItems": 3,
         "maxItems": 3}
_JOINTS = {"type": "array", "items": _VEC3}
_NUMBERS = {"type": "array", "items": {"type": "number"}}


def _object(title, properties, description=""):
    return {"title": title, "description": description, "type": "object",
            "properties": properties, "required": sorted(properties)}


# Our messages (hrc_cell.*): positions in metres in the world frame W
# unless the field says camera frame; times in seconds of simulated time.
SCHEMAS = {
    "hrc_cell.Skeleton": _object("hrc_cell.Skeleton", {
        "time": {"type": "number"},
        "joint_names": {"type": "array", "items": {"type": "string"}},
        "positions": _JOINTS},
        "Ground-truth body: 25 Kinect v2 joints (SDK order) in W."),
    "hrc_cell.BodyFrame": _object("hrc_cell.BodyFrame", {
        "sensor": {"type": "string"},
        "positions": _JOINTS,
        "tracking": {"type": "array", "items": {"type": "integer",
                                                 "minimum": 0,
                                                 "maximum": 2}},
        "sample_time": {"type": "number"},
        "trigger_time": {"type": "number"},
        "body_tracked": {"type": "boolean"},
        "body_id": {"type": "integer"}},
        "One body-tracker frame in the sensor's camera frame (+z out of "
        "the lens, +y up): 25 joints in Kinect v2 JointType order, "
        "TrackingState 0 NotTracked, 1 Inferred, 2 Tracked; the slave's "
        "as handed over at the master's request (trigger_time)."),
    "hrc_cell.FusedSkeleton": _object("hrc_cell.FusedSkeleton", {
        "positions": _JOINTS, "confidence": _NUMBERS,
        "stamp": {"type": "number"}, "valid": {"type": "boolean"},
        "sources": {"type": "integer"},
        "rejected_nonfinite": {"type": "integer"},
        "uncertainty": _NUMBERS, "rejected_outliers": {"type": "integer"},
        "ages": {"type": "array", "items": {"type": ["number", "null"]}},
        "swapped": {"type": "integer"},
        "rejected_early": {"type": "integer"},
        "tracked": {"type": "array", "items": {"type": "boolean"}}},
        "The optimized 15-joint skeleton in W, with each joint's "
        "uncertainty (one standard deviation per axis, m), whether some "
        "sensor tracked it (not only inferred) and each sensor's frame "
        "age at the fusion instant (s; null: no frame)."),
    "hrc_cell.RobotJoints": _object("hrc_cell.RobotJoints", {
        "names": {"type": "array", "items": {"type": "string"}},
        "position": _NUMBERS, "velocity": _NUMBERS, "command": _NUMBERS,
        "gripper_opening": {"type": "number"}},
        "UR3 joint positions [rad], velocities and speedj commands "
        "[rad/s], gripper opening [m]."),
    "hrc_cell.Tcp": _object("hrc_cell.Tcp", {
        "actual": _VEC3, "planned": _VEC3, "task_velocity": _VEC3,
        "operation": {"type": "string"}, "segment": {"type": "integer"},
        "in_zone": {"type": "boolean"},
        "path_start": _VEC3, "path_end": _VEC3},
        "TCP actual and planned position, and the planned segment."),
    "hrc_cell.Avoidance": _object("hrc_cell.Avoidance", {
        "points": _JOINTS, "point_distances": _NUMBERS,
        "nearest_joint": {"type": "array", "items": {"type": "integer"}},
        "cluster_distances": _NUMBERS, "repulsive": _JOINTS,
        "tcp_resultant": _NUMBERS, "stopped": {"type": "boolean"},
        "reason": {"type": "integer"}, "min_distance": {"type": "number"},
        "clearance": {"type": "number"}},
        "The controller's update: control points, distances, repulsive "
        "velocities per cluster, and the true body-robot clearance."),
    "hrc_cell.Safety": _object("hrc_cell.Safety", {
        "mode": {"type": "string"}, "separation": {"type": "number"},
        "protective_distance": {"type": "number"},
        "terms": _object("terms", {k: {"type": "number"} for k in TERMS}),
        "body_part": {"type": "string"}, "robot_part": {"type": "string"},
        "reaction_time": {"type": "number"},
        "stopping_time": {"type": "number"},
        "human_speed": {"type": "number"}, "robot_speed": {"type": "number"},
        "speed_scale": {"type": "number"}, "violation": {"type": "boolean"},
        "limiting_body": {"type": "string"},
        "limiting_robot": {"type": "string"},
        "limiting_class": {"enum": list(LIMITING_CLASSES)},
        "permissible_speed": {"type": "number"}},
        "Speed and separation monitoring at a control instant: S, S_p of "
        "the critical body/robot capsule pair with its terms "
        "(S_h + S_r + S_s + C + Z_d + Z_r), T_r, T_s, v_h, v_r and the "
        "speed scale (ISO/TS 15066 5.5.4); the pair that limits the "
        "scale, whether by S_p (ssm) or by a transient or clamping "
        "contact at its permissible speed [m/s] (pfl mode, ISO/TS 15066 "
        "5.5.5)."),
    "hrc_cell.Event": _object("hrc_cell.Event", {
        "time": {"type": "number"}, "agent": {"type": "string"},
        "kind": {"type": "string"}, "name": {"type": "string"},
        "cycle": {"type": "integer"}},
        "A phase change of the operator or the robot, or a protective "
        "stop starting or ending."),
}
# foxglove.SceneUpdate, as much of Foxglove's published schema as we use.
_TIME = _object("time", {"sec": {"type": "integer"},
                         "nsec": {"type": "integer"}})
_XYZ = _object("foxglove.Vector3", {k: {"type": "number"} for k in "xyz"})
_POSE = _object("foxglove.Pose", {
    "position": _XYZ, "orientation": _object(
        "foxglove.Quaternion", {k: {"type": "number"} for k in "xyzw"})})
_COLOR = _object("foxglove.Color", {k: {"type": "number"} for k in "rgba"})
SCHEMAS["foxglove.SceneUpdate"] = _object("foxglove.SceneUpdate", {
    "deletions": {"type": "array", "items": {"type": "object"}},
    "entities": {"type": "array", "items": _object("foxglove.SceneEntity", {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "id": {"type": "string"}, "lifetime": _TIME,
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array", "items": {"type": "object"}},
        "spheres": {"type": "array", "items": _object(
            "foxglove.SpherePrimitive", {"pose": _POSE, "size": _XYZ,
                                         "color": _COLOR})},
        "lines": {"type": "array", "items": _object(
            "foxglove.LinePrimitive", {
                "type": {"type": "integer"}, "pose": _POSE,
                "thickness": {"type": "number"},
                "scale_invariant": {"type": "boolean"},
                "points": {"type": "array", "items": _XYZ},
                "color": _COLOR,
                "colors": {"type": "array", "items": _COLOR},
                "indices": {"type": "array",
                            "items": {"type": "integer"}}})},
        "arrows": {"type": "array", "items": _object(
            "foxglove.ArrowPrimitive", {
                "pose": _POSE, "shaft_length": {"type": "number"},
                "shaft_diameter": {"type": "number"},
                "head_length": {"type": "number"},
                "head_diameter": {"type": "number"}, "color": _COLOR})},
        "cubes": {"type": "array", "items": {"type": "object"}},
        "cylinders": {"type": "array", "items": {"type": "object"}},
        "triangles": {"type": "array", "items": {"type": "object"}},
        "texts": {"type": "array", "items": {"type": "object"}},
        "models": {"type": "array", "items": {"type": "object"}}})}},
    "An update to the entities displayed in a 3D scene")

# Topic -> (schema, rate [Hz] or None for events).
TOPICS = {
    "/operator/skeleton": ("hrc_cell.Skeleton", 30.0),
    "/kinect/master/body": ("hrc_cell.BodyFrame", 30.0),
    "/kinect/slave/body": ("hrc_cell.BodyFrame", 30.0),
    "/fusion/skeleton": ("hrc_cell.FusedSkeleton", 30.0),
    "/robot/joints": ("hrc_cell.RobotJoints", 62.5),
    "/robot/tcp": ("hrc_cell.Tcp", 62.5),
    "/avoidance": ("hrc_cell.Avoidance", 62.5),
    "/safety": ("hrc_cell.Safety", 62.5),
    "/events": ("hrc_cell.Event", None),
    "/scene": ("foxglove.SceneUpdate", 30.0),
}


def finite_json(value):
    """A JSON-ready copy of value: NumPy scalars as Python numbers and
    non-finite numbers as None."""
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [finite_json(v) for v in value]
    return value


def encode_message(message):
    """A message as JSON bytes; non-finite numbers (no data yet, no
    distance) become null, as JSON has no NaN or infinity."""
    try:
        data = json.dumps(message, allow_nan=False)
    except ValueError:
        data = json.dumps(finite_json(message), allow_nan=False)
    return data.encode()


def log_time(time):
    """A message's log time [ns] from the cell's time [s]."""
    return int(round(max(time, 0.0) * 1e9))
