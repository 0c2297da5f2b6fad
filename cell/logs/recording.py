"""MCAP logs of a run for Foxglove: every channel a JSON message with its
JSON Schema, the 3-D scene as foxglove.SceneUpdate, written in small
chunks and flushed as it goes so that a crash leaves a file readable up to
its last chunk. The schema is documented in README.md ("Log schema") so
that recordings from a real body tracker can be replayed."""

import json
import logging
import math

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from cell.control.controller import ControllerDiagnostics
from cell.control.safety import BODY_REGIONS, TERMS
from cell.core.errors import CellInputError
from cell.core.rates import CONTROL_PERIOD
from cell.core.skeleton import (
    BONES,
    NUM_KINECT_JOINTS,
    UPPER_BODY_BONES,
    BodyFrame,
    Capsules,
    FusedSkeleton,
    JointType,
    Skeleton,
)
from cell.human.operator import HUMAN_PHASES
from cell.robot.kinematics import JOINT_NAMES
from cell.task.sequencer import ROBOT_OPERATIONS

_log = logging.getLogger(__name__)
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
        "rejected_early": {"type": "integer"}},
        "The optimized 15-joint skeleton in W, with each joint's "
        "uncertainty (one standard deviation per axis, m) and each "
        "sensor's frame age at the fusion instant (s; null: no frame)."),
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
        "speed_scale": {"type": "number"}, "violation": {"type": "boolean"}},
        "Speed and separation monitoring at a control instant: S, S_p of "
        "the critical body/robot capsule pair with its terms "
        "(S_h + S_r + S_s + C + Z_d + Z_r), T_r, T_s, v_h, v_r and the "
        "speed scale (ISO/TS 15066 5.5.4)."),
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


class TeeLog:
    """Writes each message to several logs (a file and a live view)."""

    def __init__(self, *logs):
        self.logs = [log for log in logs if log is not None]

    def write(self, topic, time, message):
        for log in self.logs:
            log.write(topic, time, message)

    def flush(self):
        for log in self.logs:
            log.flush()


class McapLog:
    """Writes the channels of TOPICS to an MCAP file."""

    def __init__(self, path, scenario_yaml=""):
        self.path = str(path)
        self._stream = open(self.path, "wb")
        # Small chunks, flushed to the file as soon as they are complete.
        self._writer = Writer(self._stream, chunk_size=256 * 1024)
        self._writer.start(profile="", library="hrc-cell")
        self._channels = {}
        schema_ids = {}
        for name, data in SCHEMAS.items():
            schema_ids[name] = self._writer.register_schema(
                name=name, encoding="jsonschema",
                data=json.dumps(data).encode())
        for topic, (schema, _) in TOPICS.items():
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding="json",
                schema_id=schema_ids[schema])
        if scenario_yaml:
            self._writer.add_metadata("scenario", {"yaml": scenario_yaml})
        self._sequence = 0
        self.closed = False

    def write(self, topic, time, message):
        """One message (see encode_message)."""
        self._sequence += 1
        nanoseconds = log_time(time)
        self._writer.add_message(
            channel_id=self._channels[topic], log_time=nanoseconds,
            publish_time=nanoseconds, sequence=self._sequence,
            data=encode_message(message))

    def flush(self):
        self._stream.flush()

    def close(self):
        if not self.closed:
            self._writer.finish()
            self._stream.close()
            self.closed = True


class McapRecorder(LeafSystem):
    """Records the cell into an McapLog (publish events: just after each
    step of the fusion, whose instants `fusion_clock` gives, and at the
    62.5 Hz control instants, where the cycle monitor samples too). Each
    Kinect frame is recorded once, at its delivery time; the truth and the
    scene at the master frame's."""

    def __init__(self, log, plan, *, fusion_clock, safety_mode,
                 robot_parts):
        super().__init__()
        self._log = log
        self._safety_mode = safety_mode
        self._robot_parts = tuple(robot_parts)
        self._plan = plan
        self._fusion_clock = fusion_clock

        def abstract(name, model):
            return self.DeclareAbstractInputPort(name,
                                                 AbstractValue.Make(model))
        zeros = np.zeros((NUM_KINECT_JOINTS, 3))
        self._skeleton = abstract("skeleton", Skeleton(zeros))
        self._frames = [abstract("body_frame_master", BodyFrame.empty("")),
                        abstract("body_frame_slave", BodyFrame.empty(""))]
        self._fused = abstract("fused", FusedSkeleton.invalid())
        self._diagnostics = abstract("diagnostics",
                                     ControllerDiagnostics.empty(9))
        self._tcp = abstract("tcp_pose", RigidTransform())
        self._robot_geometry = abstract("robot_geometry", Capsules.none())
        self._clearance = self.DeclareVectorInputPort("clearance", 7)
        self._q = self.DeclareVectorInputPort("q", 6)
        self._qdot = self.DeclareVectorInputPort("qdot", 6)
        self._command = self.DeclareVectorInputPort("qdot_command", 6)
        self._gripper = self.DeclareVectorInputPort("gripper_opening", 1)
        self._reference = self.DeclareVectorInputPort("reference", 13)
        self._human = self.DeclareVectorInputPort("human_phase", 4)
        self._robot = self.DeclareVectorInputPort("robot_status", 7)
        self._last = {}
        margin = 0.0005
        self.DeclarePeriodicPublishEvent(
            period_sec=fusion_clock.period,
            offset_sec=fusion_clock.phase + margin,
            publish=self._RecordPerception)
        self.DeclarePeriodicPublishEvent(
            period_sec=CONTROL_PERIOD, offset_sec=0.0,
            publish=self._RecordControl)

    def _RecordPerception(self, context):
        log = self._log
        frames = [port.Eval(context) for port in self._frames]
        tick = frames[0].delivery_time
        if tick == -np.inf:
            return            # no frame yet (a sensor stream not started)
        skeleton = self._skeleton.Eval(context)
        log.write("/operator/skeleton", tick, {
            "time": skeleton.time,
            "joint_names": [j.name for j in JointType],
            "positions": skeleton.positions.tolist()})
        for topic, frame in zip(("/kinect/master/body", "/kinect/slave/body"),
                                frames):
            if frame.delivery_time > self._last.get(topic, -np.inf):
                self._last[topic] = frame.delivery_time
                log.write(topic, frame.delivery_time, frame.to_dict())
        fused = self._fused.Eval(context)
        log.write("/fusion/skeleton",
                  self._fusion_clock.tick(context.get_time()),
                  fused.to_dict())
        log.write("/scene", tick, self._scene(context, skeleton, fused))
        log.flush()

    def _scene(self, context, skeleton, fused):
        t = context.get_time()
        truth = skeleton.positions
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
        robot = self._robot_geometry.Eval(context)
        entities.append(_entity(t, "robot", lines=[
            _line_list(robot.starts, robot.ends, 0.05,
                       _color(0.6, 0.7, 0.8, 0.8))]))
        diagnostics = self._diagnostics.Eval(context)
        tcp = self._tcp.Eval(context).translation()
        repulsive = diagnostics.repulsive[4]
        arrows = [_arrow(tcp, repulsive, _color(1.0, 0.8, 0.0))] \
            if np.linalg.norm(repulsive) > 1e-3 else []
        entities.append(_entity(t, "repulsive", arrows=arrows))
        return {"deletions": [], "entities": entities}

    def _RecordControl(self, context):
        log = self._log
        t = context.get_time()
        diagnostics = self._diagnostics.Eval(context)
        log.write("/robot/joints", t, {
            "names": list(JOINT_NAMES),
            "position": self._q.Eval(context).tolist(),
            "velocity": self._qdot.Eval(context).tolist(),
            "command": self._command.Eval(context).tolist(),
            "gripper_opening": float(self._gripper.Eval(context)[0])})
        robot = self._robot.Eval(context)
        op, segment = int(robot[1]), int(robot[2])
        path = self._plan[op][segment] if op >= 0 else self._plan[-1][-1]
        reference = self._reference.Eval(context)
        log.write("/robot/tcp", t, {
            "actual": self._tcp.Eval(context).translation().tolist(),
            "planned": reference[:3].tolist(),
            "task_velocity": reference[7:10].tolist(),
            "operation": ROBOT_OPERATIONS[op] if op >= 0 else "idle",
            "segment": segment, "in_zone": bool(robot[5]),
            "path_start": path.start.tolist(),
            "path_end": path.end.tolist()})
        clearance = self._clearance.Eval(context)[0]
        log.write("/avoidance", t, {
            "points": diagnostics.points.tolist(),
            "point_distances": diagnostics.point_distances.tolist(),
            "nearest_joint": diagnostics.nearest_joint.tolist(),
            "cluster_distances": diagnostics.cluster_distances.tolist(),
            "repulsive": diagnostics.repulsive.tolist(),
            "tcp_resultant": diagnostics.tcp_resultant.tolist(),
            "stopped": bool(diagnostics.stopped),
            "reason": int(diagnostics.reason),
            "min_distance": float(diagnostics.min_distance),
            "clearance": float(clearance)})
        ssm = diagnostics.ssm.to_dict()
        body, robot_part = ssm.pop("body_part"), ssm.pop("robot_part")
        log.write("/safety", t, {
            "mode": self._safety_mode, **ssm,
            "body_part": BODY_REGIONS[body] if body >= 0 else "",
            "robot_part": self._robot_parts[robot_part]
            if robot_part >= 0 else ""})
        self._events(t, context, robot, diagnostics)

    def _events(self, t, context, robot, diagnostics):
        human = self._human.Eval(context)
        states = {
            "human": (int(human[0]), int(human[1]), int(human[3])),
            "robot": (int(robot[0]), int(robot[1]), int(robot[3])),
            "stop": (int(diagnostics.stopped), int(diagnostics.reason)),
        }
        for agent, state in states.items():
            if self._last.get(agent) == state:
                continue
            self._last[agent] = state
            if agent == "stop":
                kind = "stop" if state[0] else "resume"
                name = f"reason {state[1]}"
                cycle = -1
            else:
                cycle, index, waiting = state
                names = HUMAN_PHASES if agent == "human" else \
                    ROBOT_OPERATIONS
                name = names[index] if index >= 0 else "idle"
                kind = "wait" if waiting else "phase"
            event_time = human[2] if agent == "human" else t
            self._log.write("/events", t, {
                "time": float(event_time), "agent": agent, "kind": kind,
                "name": name, "cycle": cycle})


def read_log(path):
    """All messages of an MCAP log as {topic: [(log_time_s, message)]},
    and its metadata {name: {key: value}}. A file cut off mid-write is
    read up to its last complete record; a damaged message is dropped,
    counted and logged."""
    channels = {}
    messages = {topic: [] for topic in TOPICS}
    metadata = {}
    damaged = 0
    with open(path, "rb") as stream:
        records = StreamReader(stream).records
        while True:
            try:
                record = next(records)
            except (StopIteration, EndOfFile):
                break
            except Exception as e:
                # A chunk cut in the middle does not decompress.
                if stream.tell() >= _size(stream):
                    break
                raise CellInputError(path, f"not a readable MCAP log: {e}") \
                    from None
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, Message):
                try:
                    messages.setdefault(channels[record.channel_id],
                                        []).append((record.log_time * 1e-9,
                                                    json.loads(record.data)))
                except (KeyError, ValueError):
                    # A damaged record (a flipped bit, a bad disk): its
                    # channel unknown or its JSON broken. Dropped.
                    damaged += 1
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    if damaged:
        _log.warning("%s: %d damaged messages dropped", path, damaged)
    return messages, metadata


# Every complete MCAP file ends with its magic bytes (after the footer).
_MCAP_MAGIC = b"\x89MCAP0\r\n"


def log_is_complete(path):
    """Whether an MCAP file was closed properly (it ends with the footer
    and the magic); a log cut by a crash or a full disk does not."""
    with open(path, "rb") as stream:
        if _size(stream) < 2 * len(_MCAP_MAGIC):
            return False
        stream.seek(-len(_MCAP_MAGIC), 2)
        return stream.read() == _MCAP_MAGIC


def _size(stream):
    position = stream.tell()
    stream.seek(0, 2)
    size = stream.tell()
    stream.seek(position)
    return size
