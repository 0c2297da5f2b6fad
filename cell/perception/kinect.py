"""A simulated Kinect v2 body tracker at 30 Hz: field of view and range,
occlusion by the robot and by the operator's own body, per-joint noise,
whole-frame latency, frame drops, and the master-slave trigger."""

import dataclasses
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from cell.core.faults import SensorFaults
from cell.core.geometry import point_capsule_distances, sight_blocked
from cell.core.skeleton import (
    BODY_CAPSULES,
    NUM_KINECT_JOINTS,
    BodyFrame,
    Capsules,
    JointType,
    Skeleton,
    TrackingState,
)

J = JointType
KINECT_PERIOD = 1.0 / 30.0
# Joint groups for the noise model: the SDK is steadiest on the torso and
# noisiest on the extremities (Wang et al. 2015; Otte et al. 2016).
_HANDS = [J.WristLeft, J.HandLeft, J.HandTipLeft, J.ThumbLeft, J.WristRight,
          J.HandRight, J.HandTipRight, J.ThumbRight]
_LIMBS = [J.ElbowLeft, J.ElbowRight, J.KneeLeft, J.KneeRight, J.AnkleLeft,
          J.AnkleRight, J.FootLeft, J.FootRight]


@dataclasses.dataclass
class KinectConfig:
    """One Kinect v2 (an entry of the scenario's `kinects:` list)."""

    name: str = "master"
    # Where the sensor is and the point it looks at, W [m].
    position: list[float] = dataclasses.field(
        default_factory=lambda: [0.0, 0.0, 1.0])
    look_at: list[float] = dataclasses.field(
        default_factory=lambda: [1.0, 0.0, 0.3])
    # Depth field of view [deg] and range [m] (Kinect v2 data sheet).
    horizontal_fov_deg: float = 70.6
    vertical_fov_deg: float = 60.0
    min_range: float = 0.5
    max_range: float = 4.5
    # White noise per axis [m] on Tracked joints, by group.
    noise_torso: float = 0.008
    noise_limbs: float = 0.015
    noise_hands: float = 0.03
    # Inferred joints (occluded): the SDK guesses; this is their error [m].
    noise_inferred: float = 0.08
    # Whole frames between sampling and delivery (2 frames = 67 ms, within
    # the 50-100 ms measured end to end).
    latency_frames: int = 2
    # Probability that a frame is lost (the last one is held).
    drop_probability: float = 0.02
    # Slave only: delay between the master's trigger and the sample [s].
    trigger_delay: float = 0.0
    # Fewer Tracked upper-body joints than this: the SDK drops the body.
    min_tracked_joints: int = 4
    # Time windows [[start, end], ...] in which the sensor sees no body
    # (a person walking past, a cable pulled): fault injection.
    blackouts: list[list[float]] = dataclasses.field(default_factory=list)

    def pose(self):
        """X_WC: +z toward look_at, +y up, +x to the sensor's left."""
        position = np.array(self.position, dtype=float)
        z = np.array(self.look_at, dtype=float) - position
        z /= np.linalg.norm(z)
        x = np.cross([0.0, 0.0, 1.0], z)
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return RigidTransform(
            RotationMatrix(np.column_stack([x, y, z])), position)


def _noise_scale(config):
    sigma = np.full(NUM_KINECT_JOINTS, config.noise_torso)
    sigma[[int(j) for j in _LIMBS]] = config.noise_limbs
    sigma[[int(j) for j in _HANDS]] = config.noise_hands
    return sigma


# For each joint, the body capsules that end at it (they cannot hide it).
_OWN_CAPSULES = np.zeros((NUM_KINECT_JOINTS, len(BODY_CAPSULES)), dtype=bool)
for _k, (_name, _a, _b, _r) in enumerate(BODY_CAPSULES):
    _OWN_CAPSULES[int(_a), _k] = _OWN_CAPSULES[int(_b), _k] = True


class KinectSensor(LeafSystem):
    """A Kinect v2 body tracker (LeafSystem, 30 Hz).

    Inputs: skeleton (the true Skeleton), body (the operator's Capsules),
    robot_geometry (the robot's Capsules), and, for a slave, trigger (1):
    the time of the master's latest trigger.
    Outputs: body_frame (BodyFrame, in the camera frame, as delivered after
    the latency), and, for the master, trigger (1).

    A master samples on its own 30 Hz clock; a slave samples when the
    master's trigger reaches it, trigger_delay later. Noise and drops are
    drawn from (seed, sensor index, frame number), so a run repeats
    exactly for a seed.
    """

    def __init__(self, config, index, seed=0, master=True, faults=()):
        super().__init__()
        self._faults = SensorFaults(faults, config.name, KINECT_PERIOD)
        self._config = config
        self._index = int(index)
        self._seed = int(seed)
        self._master = master
        self.X_WC = config.pose()
        self._X_CW = self.X_WC.inverse()
        self._eye = self.X_WC.translation()
        self._sigma = _noise_scale(config)
        self._tan_h = math.tan(math.radians(config.horizontal_fov_deg) / 2)
        self._tan_v = math.tan(math.radians(config.vertical_fov_deg) / 2)
        if config.latency_frames < 0:
            raise ValueError(f"{config.name}: latency_frames must be >= 0")
        if not master and config.trigger_delay < 0:
            raise ValueError(f"{config.name}: trigger_delay must be >= 0")
        self._skeleton = self.DeclareAbstractInputPort(
            "skeleton", AbstractValue.Make(
                Skeleton(np.zeros((NUM_KINECT_JOINTS, 3)))))
        self._body = self.DeclareAbstractInputPort(
            "body", AbstractValue.Make(Capsules.none()))
        self._robot = self.DeclareAbstractInputPort(
            "robot_geometry", AbstractValue.Make(Capsules.none()))
        empty = BodyFrame.empty(config.name)
        # State: the latest samples, oldest first (the latency_frames not
        # yet delivered, and as many more as a latency-spike fault may
        # hold back), then the delivered frame.
        history = config.latency_frames + self._faults.extra_frames
        self._frames = self.DeclareAbstractState(AbstractValue.Make(
            (empty,) * (history + 1)))
        self.DeclareAbstractOutputPort(
            "body_frame", lambda: AbstractValue.Make(empty),
            self._CalcDelivered,
            prerequisites_of_calc={self.abstract_state_ticket(self._frames)})
        if master:
            self.DeclareVectorOutputPort(
                "trigger", 1, self._CalcTrigger,
                prerequisites_of_calc={self.time_ticket()})
            offset = 0.0
        else:
            self._trigger = self.DeclareVectorInputPort("trigger", 1)
            offset = config.trigger_delay
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=KINECT_PERIOD, offset_sec=offset, update=self._Update)

    @property
    def config(self):
        return self._config

    @staticmethod
    def trigger_time(time):
        """The master's latest trigger at `time`: its 30 Hz tick."""
        return math.floor(time / KINECT_PERIOD + 1e-9) * KINECT_PERIOD

    def _CalcTrigger(self, context, output):
        output.SetAtIndex(0, self.trigger_time(context.get_time()))

    def _CalcDelivered(self, context, output):
        output.set_value(context.get_abstract_state(self._frames)
                         .get_value()[-1])

    def _Update(self, context, state):
        t = context.get_time()
        trigger = t if self._master else self._trigger.Eval(context)[0]
        frame_number = int(round(trigger / KINECT_PERIOD))
        rng = np.random.default_rng([self._seed, 300, self._index,
                                     frame_number])
        frames = context.get_abstract_state(self._frames).get_value()
        history = frames[:-1]
        newest = history[-1] if history else frames[-1]
        faults = self._faults
        lost = rng.uniform() < self._config.drop_probability
        if lost or faults.silent(t):
            # A lost frame (or a dead sensor): the newest sample is
            # repeated down the line, and ages.
            sampled = newest
        elif faults.frozen(t) and newest.body_tracked:
            # A frozen stream: the same body with a fresh timestamp.
            sampled = dataclasses.replace(
                newest, sample_time=t + faults.sample_time_offset(t),
                trigger_time=trigger)
        else:
            sampled = self.measure(
                self._skeleton.Eval(context).positions,
                self._body.Eval(context), self._robot.Eval(context), rng, t,
                trigger)
        # The pipeline moves one frame: the sample latency_frames old (more
        # during a latency spike) is delivered.
        samples = history + (sampled,)
        delivered = samples[-1 - self._config.latency_frames -
                            faults.lag_frames(t)]
        state.get_mutable_abstract_state(self._frames).set_value(
            samples[1:] + (delivered,) if history else (delivered,))

    def tracking_states(self, p_C, p_W, body, robot):
        """TrackingState of each joint: NotTracked outside the field of view
        or range, Inferred when the robot or the body hides it."""
        depth = p_C[:, 2]
        safe_depth = np.where(depth > 1e-6, depth, 1.0)
        visible = ((depth >= self._config.min_range) &
                   (depth <= self._config.max_range) &
                   (np.abs(p_C[:, 0]) <= self._tan_h * safe_depth) &
                   (np.abs(p_C[:, 1]) <= self._tan_v * safe_depth))
        # A body capsule hides a joint only if the joint is not on it; the
        # robot's and the body's capsules are tested in one go.
        own = _OWN_CAPSULES | (point_capsule_distances(p_W, body) < 0.02)
        skip = np.hstack([np.zeros((len(p_W), len(robot.radii)), bool), own])
        blockers = Capsules(np.vstack([robot.starts, body.starts]),
                            np.vstack([robot.ends, body.ends]),
                            np.concatenate([robot.radii, body.radii]))
        hidden = sight_blocked(self._eye, p_W, blockers, skip=skip)
        return np.where(visible, np.where(hidden, TrackingState.Inferred,
                                          TrackingState.Tracked),
                        TrackingState.NotTracked).astype(np.int8)

    def measure(self, p_W, body, robot, rng, time, trigger):
        """One frame of the true joints p_W (25, 3), with noise from rng."""
        config = self._config
        faults = self._faults
        p_C = self._X_CW.multiply(p_W.T).T
        tracking = self.tracking_states(p_C, p_W, body, robot)
        if faults:
            # A lying sensor reports its joints as tracked where it sees
            # them truly; it is the positions that are wrong.
            p_C = faults.distort(p_W, self.X_WC, time)
        if any(a <= time < b for a, b in config.blackouts) or \
                faults.blind(time):
            tracking[:] = TrackingState.NotTracked
        noise = rng.standard_normal((NUM_KINECT_JOINTS, 3))
        sigma = np.where(tracking == TrackingState.Tracked, self._sigma,
                         config.noise_inferred)
        measured = p_C + noise * sigma[:, None]
        if faults:
            measured = faults.corrupt(measured, time)
        upper_tracked = np.count_nonzero(
            tracking[:21] == TrackingState.Tracked)
        body_tracked = upper_tracked >= config.min_tracked_joints
        if not body_tracked:
            tracking[:] = TrackingState.NotTracked
        return BodyFrame(config.name, measured, tracking,
                         time + faults.sample_time_offset(time), trigger,
                         body_tracked)
