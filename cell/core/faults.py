"""Sensor faults as a scenario feature (the `faults:` list): what a Kinect
or its PC does wrong, injected into the simulated sensors at a given time
for a given duration, so that a fault campaign (`hrc-cell faults`) and
studies can show what the cell does about each one."""

import dataclasses
import math

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw

from cell.core.skeleton import JointType

# Each fault kind and what it does to the sensor's stream.
FAULT_KINDS = {
    "sensor_dead": "the sensor's PC stops sending: no new frame, the last "
                   "one ages",
    "frame_burst": "a burst of lost frames (the last one held)",
    "blackout": "the sensor sees no body",
    "frozen_frames": "the same body repeated with fresh timestamps",
    "latency_spike": "frames delivered `delay` seconds late",
    "nan_joints": "NaN positions on `joint`",
    "infinite_joints": "infinite positions on `joint`",
    "outlier_joint": "`joint` jumps by `offset` (W) [m]",
    "extrinsic_drift": "the sensor is bumped by `offset` [m] and `angle` "
                       "[deg] about its vertical; its calibration is not",
    "clock_skew": "the sensor's timestamps run `skew` seconds ahead",
    "body_swap": "the sensor reports another person: every joint `offset` "
                 "(W) away [m]",
    "operator_leaves": "the operator walks `offset` (W) away [m] and back, "
                       "at walking speed (sensor: both)",
    "controller_overrun": "the controller misses its deadlines: no update, "
                          "the last command held (sensor: both)",
    "command_loss": "the speedj commands stop reaching the robot "
                    "(sensor: both)",
    "joint_limit": "the safety limits of `robot_joint` close in to `angle` "
                   "[deg] either side of where it is (a joint near its "
                   "limit; sensor: both)",
    "wrist_singularity": "the task's tool orientation turns about the "
                         "wrist 2 axis by `angle` [deg] over the fault's "
                         "first half and back over its second (90: wrist "
                         "1 and wrist 3 in line, the UR's wrist "
                         "singularity; sensor: both)",
}
# How fast an operator_leaves operator walks at the most [m/s]: ISO
# 13855's walking speed, the body speed S_p assumes (an operator who ran
# back faster would beat any separation distance the standard sizes).
WALKING_SPEED = 1.6
# Faults of the cell rather than of one Kinect.
CELL_FAULTS = ("operator_leaves", "controller_overrun", "command_loss",
               "joint_limit", "wrist_singularity")
SENSORS = ("master", "slave", "both")


@dataclasses.dataclass
class Fault:
    """One fault (an entry of the scenario's `faults:` list)."""

    kind: str = "sensor_dead"
    # Which Kinect (by name: the scenario's master, slave, or both).
    sensor: str = "master"
    # When it starts and how long it lasts [s].
    time: float = 15.0
    duration: float = 2.0
    # nan_joints, infinite_joints, outlier_joint: the joint (JointType name).
    joint: str = "HandRight"
    # outlier_joint: the jump in W; extrinsic_drift: the sensor's shift in
    # its own camera frame [m].
    offset: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 1.0])
    # extrinsic_drift: rotation about the camera's vertical [deg];
    # joint_limit: the limits' distance either side of the joint [deg];
    # wrist_singularity: the largest turn of the tool [deg].
    angle: float = 5.0
    # joint_limit: the UR3 joint (its name in the model).
    robot_joint: str = "elbow_joint"
    # latency_spike: extra delivery delay [s].
    delay: float = 0.5
    # clock_skew [s].
    skew: float = 0.1

    def active(self, time):
        return self.time <= time < self.time + self.duration


def validate_faults(faults, sensor_names, fail, robot_joints=()):
    """Checks the faults block; `fail(field, problem)` raises."""
    for i, fault in enumerate(faults):
        where = f"faults[{i}]"
        if fault.kind not in FAULT_KINDS:
            fail(f"{where}.kind", f"must be one of {tuple(FAULT_KINDS)}, "
                 f"not {fault.kind!r}")
        if fault.kind in CELL_FAULTS and fault.sensor != "both":
            fail(f"{where}.sensor", f"{fault.kind} is not a fault of one "
                 "sensor: sensor: both")
        if fault.sensor not in (*sensor_names, "both"):
            fail(f"{where}.sensor", f"must be one of "
                 f"{(*sensor_names, 'both')}, not {fault.sensor!r}")
        if fault.joint not in JointType.__members__:
            fail(f"{where}.joint", f"must be a Kinect joint name, not "
                 f"{fault.joint!r}")
        if len(fault.offset) != 3:
            fail(f"{where}.offset", "needs 3 numbers")
        if robot_joints and fault.robot_joint not in robot_joints:
            fail(f"{where}.robot_joint", f"must be one of {robot_joints}, "
                 f"not {fault.robot_joint!r}")
        if fault.kind in ("joint_limit", "wrist_singularity") and \
                not 0 < fault.angle <= 180:
            fail(f"{where}.angle", "must be in (0, 180] degrees")
        if not fault.time >= 0:
            fail(f"{where}.time", "must be zero or positive")
        for field in ("duration", "delay"):
            if not getattr(fault, field) > 0:
                fail(f"{where}.{field}", "must be positive")
        if not 0 < fault.delay <= 2.0:
            fail(f"{where}.delay", "must be in (0, 2] s")
        if fault.kind == "operator_leaves" and \
                fault.duration < 2 * walk_time(fault):
            fail(f"{where}.duration", f"must be at least "
                 f"{2 * walk_time(fault):.2f} s: the walk of "
                 f"{np.linalg.norm(fault.offset):.2f} m out and back at "
                 f"{WALKING_SPEED} m/s")


def walk_time(fault):
    """How long an operator_leaves fault's walk takes each way [s]: a
    minimum-jerk walk of |offset| whose peak speed is WALKING_SPEED."""
    return 1.875 * float(np.linalg.norm(fault.offset)) / WALKING_SPEED


def walk_away(faults, time):
    """Where the operator is moved to at `time` by operator_leaves faults
    [m, W]: out along `offset` with a minimum-jerk walk at walking speed
    (walk_time), held, and back by the fault's end."""
    shift = np.zeros(3)
    for fault in faults:
        if fault.kind != "operator_leaves" or not fault.active(time):
            continue
        walk = walk_time(fault)
        if walk == 0:
            continue
        tau = time - fault.time
        s = min(tau, fault.duration - tau, walk) / walk
        shift += np.asarray(fault.offset, float) * (
            s ** 3 * (10 - 15 * s + 6 * s * s))
    return shift


def wrist_tilt(faults, time):
    """How far wrist_singularity faults turn the tool at `time` [rad]: up
    to `angle` at the fault's middle and back, at a constant rate."""
    tilt = 0.0
    for fault in faults:
        if fault.kind == "wrist_singularity" and fault.active(time):
            half = fault.duration / 2
            tau = time - fault.time
            tilt += math.radians(fault.angle) * min(tau, 2 * half - tau) / \
                half
    return tilt


class SensorFaults:
    """The faults of one sensor, applied by its KinectSensor."""

    def __init__(self, faults, sensor_name, period):
        self._faults = [f for f in faults
                        if f.sensor in (sensor_name, "both")]
        self._period = period
        # How many frames the delivery may lag beyond the latency.
        self.extra_frames = max(
            [int(math.ceil(f.delay / period - 1e-9)) for f in self._faults
             if f.kind == "latency_spike"], default=0)

    def __bool__(self):
        return bool(self._faults)

    def _active(self, kind, time):
        return [f for f in self._faults if f.kind == kind and f.active(time)]

    def silent(self, time):
        """No new frame at `time` (dead sensor, lost frames)."""
        return bool(self._active("sensor_dead", time) or
                    self._active("frame_burst", time))

    def blind(self, time):
        return bool(self._active("blackout", time))

    def frozen(self, time):
        return bool(self._active("frozen_frames", time))

    def lag_frames(self, time):
        """Extra frames of delivery delay at `time`."""
        return max([int(math.ceil(f.delay / self._period - 1e-9))
                    for f in self._active("latency_spike", time)],
                   default=0)

    def sample_time_offset(self, time):
        return sum(f.skew for f in self._active("clock_skew", time))

    def distort(self, p_W, X_WC, time):
        """The true joints as the faulty sensor reports them, in its camera
        frame: p_C (25, 3) from p_W (25, 3)."""
        p_W = np.array(p_W, dtype=float)
        for fault in self._active("outlier_joint", time):
            p_W[JointType[fault.joint]] += fault.offset
        for fault in self._active("body_swap", time):
            p_W += fault.offset
        X_WC_actual = X_WC
        for fault in self._active("extrinsic_drift", time):
            X_WC_actual = X_WC_actual @ RigidTransform(
                RollPitchYaw(0.0, math.radians(fault.angle), 0.0),
                fault.offset)
        return X_WC_actual.inverse().multiply(p_W.T).T

    def corrupt(self, measured, time):
        """The delivered positions (25, 3) with the non-finite values of a
        broken driver or bridge (the joint's tracking state unchanged)."""
        for kind, value in (("nan_joints", np.nan),
                            ("infinite_joints", np.inf)):
            for fault in self._active(kind, time):
                measured[JointType[fault.joint]] = value
        return measured
