"""Skeleton values: the Kinect v2 joint set and tracking states, the 15-joint
optimized (fused) skeleton, and the immutable values that flow on the
diagram's abstract ports."""

import dataclasses
import enum

import numpy as np


class JointType(enum.IntEnum):
    """Kinect v2 SDK `JointType` (indices 0-24)."""

    SpineBase = 0
    SpineMid = 1
    Neck = 2
    Head = 3
    ShoulderLeft = 4
    ElbowLeft = 5
    WristLeft = 6
    HandLeft = 7
    ShoulderRight = 8
    ElbowRight = 9
    WristRight = 10
    HandRight = 11
    HipLeft = 12
    KneeLeft = 13
    AnkleLeft = 14
    FootLeft = 15
    HipRight = 16
    KneeRight = 17
    AnkleRight = 18
    FootRight = 19
    SpineShoulder = 20
    HandTipLeft = 21
    ThumbLeft = 22
    HandTipRight = 23
    ThumbRight = 24


class TrackingState(enum.IntEnum):
    """Kinect v2 SDK `TrackingState`."""

    NotTracked = 0
    Inferred = 1
    Tracked = 2


# The tracking states as plain ints, for the per-frame code: an enum
# member's attribute lookup costs about a microsecond on Python 3.11, and
# comparing an int8 array with an IntEnum member 3-4 us (numpy converts
# the member every time).
NOT_TRACKED, INFERRED, TRACKED = (int(state) for state in TrackingState)

J = JointType
NUM_KINECT_JOINTS = len(JointType)
# The Kinect v2 body's bones (parent, child), as the SDK samples draw them.
BONES = (
    (J.SpineBase, J.SpineMid), (J.SpineMid, J.SpineShoulder),
    (J.SpineShoulder, J.Neck), (J.Neck, J.Head),
    (J.SpineShoulder, J.ShoulderLeft), (J.ShoulderLeft, J.ElbowLeft),
    (J.ElbowLeft, J.WristLeft), (J.WristLeft, J.HandLeft),
    (J.HandLeft, J.HandTipLeft), (J.WristLeft, J.ThumbLeft),
    (J.SpineShoulder, J.ShoulderRight), (J.ShoulderRight, J.ElbowRight),
    (J.ElbowRight, J.WristRight), (J.WristRight, J.HandRight),
    (J.HandRight, J.HandTipRight), (J.WristRight, J.ThumbRight),
    (J.SpineBase, J.HipLeft), (J.HipLeft, J.KneeLeft),
    (J.KneeLeft, J.AnkleLeft), (J.AnkleLeft, J.FootLeft),
    (J.SpineBase, J.HipRight), (J.HipRight, J.KneeRight),
    (J.KneeRight, J.AnkleRight), (J.AnkleRight, J.FootRight),
)
# The optimized skeleton of the paper: 15 upper-body joints
# (docs/architecture.md).
UPPER_BODY = (
    J.SpineBase, J.SpineMid, J.SpineShoulder, J.Neck, J.Head,
    J.ShoulderLeft, J.ElbowLeft, J.WristLeft, J.HandLeft, J.HandTipLeft,
    J.ShoulderRight, J.ElbowRight, J.WristRight, J.HandRight, J.HandTipRight,
)
UPPER_BODY_INDICES = np.array([int(j) for j in UPPER_BODY])
# Bones of the optimized skeleton, as index pairs into UPPER_BODY (14).
UPPER_BODY_BONES = tuple(
    (UPPER_BODY.index(a), UPPER_BODY.index(b)) for a, b in BONES
    if a in UPPER_BODY and b in UPPER_BODY)
HAND_JOINTS_UPPER = tuple(UPPER_BODY.index(j) for j in (
    J.HandLeft, J.HandTipLeft, J.HandRight, J.HandTipRight))


def _frozen_array(values, dtype=float, shape=None):
    array = np.array(values, dtype=dtype)
    if shape is not None and array.shape != shape:
        raise ValueError(f"expected shape {shape}, got {array.shape}")
    array.setflags(write=False)
    return array


class ImmutableValue:
    """Base of the values on abstract ports and in abstract states: they
    are never changed after construction, so Drake's copies of them (every
    unrestricted update copies its system's abstract state twice) can share
    the object."""

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self


@dataclasses.dataclass(frozen=True, eq=False)
class Skeleton(ImmutableValue):
    """A ground-truth body: 25 Kinect joints in the world frame [m]."""

    positions: np.ndarray
    time: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "positions", _frozen_array(
            self.positions, shape=(NUM_KINECT_JOINTS, 3)))

    def joint(self, joint_type):
        return self.positions[int(joint_type)]


@dataclasses.dataclass(frozen=True, eq=False)
class BodyFrame(ImmutableValue):
    """One Kinect body-tracking frame, in that sensor's camera frame.

    positions: (25, 3) [m], +z out of the lens, +y up, +x to the sensor's
        left. tracking: (25,) TrackingState values.
    sample_time: when the sensor sampled the body [s]; trigger_time: the
    master's request it answered; body_tracked: False when the SDK reports
    no body (then every joint is NotTracked); body_id: the SDK's tracking
    id of the body (a new one each time the tracker finds it again);
    delivery_time: when the frame reached the fusion PC [s] (-inf: not
    yet delivered), the time a log records it at (so it is not part of
    the message schema: a log's message time is its delivery time).
    """

    sensor: str
    positions: np.ndarray
    tracking: np.ndarray
    sample_time: float
    trigger_time: float
    body_tracked: bool
    body_id: int = 0
    delivery_time: float = -np.inf

    def __post_init__(self):
        object.__setattr__(self, "positions", _frozen_array(
            self.positions, shape=(NUM_KINECT_JOINTS, 3)))
        object.__setattr__(self, "tracking", _frozen_array(
            self.tracking, dtype=np.int8, shape=(NUM_KINECT_JOINTS,)))

    @staticmethod
    def empty(sensor):
        """The frame a sensor holds before its first sample: no body."""
        return BodyFrame(sensor, np.zeros((NUM_KINECT_JOINTS, 3)),
                         np.zeros(NUM_KINECT_JOINTS), -np.inf, -np.inf, False)

    def to_dict(self):
        """Plain lists for logs (the documented MCAP/JSON schema)."""
        return {"sensor": self.sensor,
                "positions": self.positions.tolist(),
                "tracking": self.tracking.tolist(),
                "sample_time": float(self.sample_time),
                "trigger_time": float(self.trigger_time),
                "body_tracked": bool(self.body_tracked),
                "body_id": int(self.body_id)}

    @staticmethod
    def from_dict(data):
        """A frame from the documented schema; raises ValueError saying
        what is wrong (a missing field, a wrong shape, an unknown tracking
        state, a non-finite time). Non-finite joint positions are kept:
        the fusion rejects and counts them."""
        if not isinstance(data, dict):
            raise ValueError(f"a body frame is a mapping, not "
                             f"{type(data).__name__}")
        missing = [k for k in ("sensor", "positions", "tracking",
                               "sample_time", "trigger_time", "body_tracked")
                   if k not in data]
        if missing:
            raise ValueError(f"missing fields {missing}")
        try:
            positions = np.array(data["positions"], dtype=float)
            tracking = np.array(data["tracking"], dtype=float)
            times = [float(data["sample_time"]), float(data["trigger_time"])]
        except (TypeError, ValueError) as e:
            raise ValueError(f"not numbers: {e}") from None
        if positions.shape != (NUM_KINECT_JOINTS, 3):
            raise ValueError(f"positions have shape {positions.shape}, not "
                             f"({NUM_KINECT_JOINTS}, 3)")
        if tracking.shape != (NUM_KINECT_JOINTS,) or not np.all(
                np.isin(tracking, [int(s) for s in TrackingState])):
            raise ValueError(f"tracking must be {NUM_KINECT_JOINTS} of the "
                             f"states {[int(s) for s in TrackingState]}")
        # -inf (null in a log) is the frame of a sensor with no sample yet.
        if np.isnan(times).any() or max(times) == np.inf:
            raise ValueError(f"sample_time and trigger_time must be numbers "
                             f"or null, not {times}")
        if not isinstance(data["body_tracked"], bool):
            raise ValueError("body_tracked must be true or false")
        body_id = data.get("body_id", 0)
        if isinstance(body_id, bool) or not isinstance(body_id, int):
            raise ValueError(f"body_id must be an integer, not {body_id!r}")
        return BodyFrame(str(data["sensor"]), positions, tracking, *times,
                         data["body_tracked"], body_id)


@dataclasses.dataclass(frozen=True, eq=False)
class FusedSkeleton(ImmutableValue):
    """The optimized skeleton: 15 upper-body joints (UPPER_BODY order) in
    the world frame, with a per-joint confidence in [0, 1].

    stamp: sample time of the newest sensor data used [s];
    valid: False when no sensor has fresh data (the controller stops);
    sources: how many sensors contributed; rejected_nonfinite and
    rejected_outliers: how many non-finite joints, and joints two sensors
    placed too far apart, the fusion has thrown away so far; uncertainty:
    each joint's position error, one standard deviation per axis [m]; a
    joint no sensor sees has confidence 0, its last estimate as position
    and an uncertainty that grows at the human's top speed. ages: how old
    each sensor's frame was at the fusion instant [s] (inf: no frame);
    swapped: how many sensor frames had their left and right swapped back
    so far (a tracker's left/right confusion); rejected_early: how many
    sensor frames were not used because they were stamped younger than
    their sensor's latency allows (its clock ahead). tracked: the joints
    some sensor Tracked in this frame (an Inferred joint is the sensor's
    guess; None: every joint with a confidence).
    """

    positions: np.ndarray
    confidence: np.ndarray
    stamp: float
    valid: bool
    sources: int = 0
    rejected_nonfinite: int = 0
    uncertainty: np.ndarray = None
    rejected_outliers: int = 0
    ages: tuple = ()
    swapped: int = 0
    rejected_early: int = 0
    tracked: np.ndarray = None

    def __post_init__(self):
        n = len(UPPER_BODY)
        object.__setattr__(self, "positions", _frozen_array(
            self.positions, shape=(n, 3)))
        object.__setattr__(self, "confidence", _frozen_array(
            self.confidence, shape=(n,)))
        object.__setattr__(self, "tracked", _frozen_array(
            np.asarray(self.confidence) > 0 if self.tracked is None
            else self.tracked, dtype=bool, shape=(n,)))
        object.__setattr__(self, "uncertainty", _frozen_array(
            np.zeros(n) if self.uncertainty is None else self.uncertainty,
            shape=(n,)))

    @staticmethod
    def invalid(stamp=-np.inf, rejected_nonfinite=0, rejected_outliers=0,
                ages=(), swapped=0, rejected_early=0):
        n = len(UPPER_BODY)
        return FusedSkeleton(np.zeros((n, 3)), np.zeros(n), stamp, False, 0,
                             rejected_nonfinite, None, rejected_outliers,
                             ages, swapped, rejected_early)

    def age(self, time):
        """How old the newest data is at `time` [s]."""
        return time - self.stamp

    def to_dict(self):
        return {"positions": self.positions.tolist(),
                "confidence": self.confidence.tolist(),
                "stamp": float(self.stamp), "valid": bool(self.valid),
                "sources": int(self.sources),
                "rejected_nonfinite": int(self.rejected_nonfinite),
                "uncertainty": self.uncertainty.tolist(),
                "rejected_outliers": int(self.rejected_outliers),
                "ages": [float(a) for a in self.ages],
                "swapped": int(self.swapped),
                "rejected_early": int(self.rejected_early),
                "tracked": self.tracked.tolist()}

    @staticmethod
    def from_dict(data):
        return FusedSkeleton(data["positions"], data["confidence"],
                             data["stamp"], data["valid"], data["sources"],
                             data["rejected_nonfinite"],
                             data.get("uncertainty"),
                             data.get("rejected_outliers", 0),
                             tuple(data.get("ages", ())),
                             data.get("swapped", 0),
                             data.get("rejected_early", 0),
                             data.get("tracked"))


@dataclasses.dataclass(frozen=True, eq=False)
class Capsules(ImmutableValue):
    """Capsules (segment start, end and radius) in the world frame: the
    operator's body or the robot's links."""

    starts: np.ndarray
    ends: np.ndarray
    radii: np.ndarray
    names: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "starts", _frozen_array(self.starts))
        object.__setattr__(self, "ends", _frozen_array(self.ends))
        object.__setattr__(self, "radii", _frozen_array(self.radii))

    @staticmethod
    def none():
        return Capsules(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))


# The operator's body as capsules between skeleton joints, with radii of
# an adult (torso half-depth/width, head, arm and hand thickness) [m].
BODY_CAPSULES = (
    ("torso", J.SpineBase, J.SpineShoulder, 0.14),
    ("head", J.Neck, J.Head, 0.10),
    ("upper_arm_left", J.ShoulderLeft, J.ElbowLeft, 0.05),
    ("forearm_left", J.ElbowLeft, J.WristLeft, 0.04),
    ("hand_left", J.WristLeft, J.HandTipLeft, 0.045),
    ("upper_arm_right", J.ShoulderRight, J.ElbowRight, 0.05),
    ("forearm_right", J.ElbowRight, J.WristRight, 0.04),
    ("hand_right", J.WristRight, J.HandTipRight, 0.045),
)
_BODY_STARTS = np.array([int(c[1]) for c in BODY_CAPSULES])
_BODY_ENDS = np.array([int(c[2]) for c in BODY_CAPSULES])
_BODY_RADII = np.array([c[3] for c in BODY_CAPSULES])
_BODY_NAMES = tuple(c[0] for c in BODY_CAPSULES)


def body_capsules(positions):
    """The operator's body capsules for 25 joint positions (25, 3)."""
    return Capsules(positions[_BODY_STARTS], positions[_BODY_ENDS],
                    _BODY_RADII, _BODY_NAMES)
