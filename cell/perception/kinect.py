"""A simulated Kinect v2 body tracker at 30 Hz: its own free-running
frame clock, field of view and range, occlusion by the robot and by the
operator's own body, the tracker's errors (kinect_errors.py), whole-frame
latency, frame drops, and the master PC's request for the slave's newest
frame."""

import dataclasses
import math

import numba
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from cell.core.arrays import read_only
from cell.core.faults import SensorFaults
from cell.core.geometry import (
    point_capsule_distances,
    point_segment_distance,
    sight_blocked,
    sight_hits,
)
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import (
    BODY_CAPSULES,
    INFERRED,
    NOT_TRACKED,
    NUM_KINECT_JOINTS,
    TRACKED,
    BodyFrame,
    Capsules,
    Skeleton,
)
from cell.perception.kinect_errors import TrackerErrors, TrackerMemory

SYNC_MODES = ("free_running", "triggered")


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
    # Timing. "free_running": the sensor's own 30 Hz clock (a Kinect v2
    # has no sync input; the paper's master PC asks the slave PC for its
    # newest frame): the first frame at `phase` [s, 0 <= phase < 1/30;
    # negative: drawn from the seed], the clock fast by clock_drift_ppm
    # (a quartz clock's tolerance is of the order of 10-100 ppm).
    # "triggered" (slave only): hardware-synchronized sampling,
    # trigger_delay after the master (an Azure Kinect's sync cable).
    sync: str = "free_running"
    phase: float = -1.0
    clock_drift_ppm: float = 0.0
    # Error of the sample time the PC stamps on a frame (its arrival time
    # less the nominal latency; the PCs' clocks synchronized over the LAN)
    # [s, one standard deviation].
    stamp_jitter: float = 0.001
    # Random noise per axis [m] on Tracked joints at noise_reference_depth,
    # by group: a few mm on the torso to a few cm on the hands (Wang et
    # al. 2015; Otte et al. 2016). It grows as
    # (depth / reference)^noise_depth_exponent: the Kinect v2's depth
    # noise grows about quadratically with distance (Fankhauser et al.
    # 2015).
    noise_torso: float = 0.008
    noise_limbs: float = 0.015
    noise_hands: float = 0.03
    noise_reference_depth: float = 1.5
    noise_depth_exponent: float = 2.0
    # The noise is correlated from frame to frame (an AR(1) with this
    # time constant [s]; 0: white): the tracker's per-frame body fit
    # wanders rather than flickers (the SDK's smoothing white paper, Azimi
    # 2012, separates jitter from slower drift).
    jitter_correlation_time: float = 0.1
    # Systematic offset of each joint from its true centre, drawn once
    # per sensor in the body's frame, one standard deviation per axis [m]
    # by group: Kinect v2 joint centres are offset by several cm from
    # optical-mocap joint centres, largely systematically (Wang et al.
    # 2015; Xu & McGorry 2015). bias_view_gain: how much they grow from a
    # frontal view to a side or back view (Wang et al. 2015: accuracy
    # drops for non-frontal views). With them the SSM layer's margins keep
    # the robot stopped in the paper's layout (diagrams/ssm.yaml); it works
    # with the operator 0.2 m back (diagrams/ssm-spaced.yaml;
    # docs/perception.md).
    bias_torso: float = 0.015
    bias_limbs: float = 0.02
    bias_hands: float = 0.025
    bias_view_gain: float = 1.0
    # Inferred joints (hidden): the SDK guesses. Weights of its guesses
    # (kinect_errors.GUESSES): near the truth with noise_inferred [m],
    # held where last seen, snapped onto the parent joint (a hand onto
    # its wrist), or mirrored from the other side of the body (facts 4.3:
    # "often snapped to the body or held").
    noise_inferred: float = 0.08
    inferred_guesses: list[float] = dataclasses.field(
        default_factory=lambda: [0.4, 0.3, 0.2, 0.1])
    # Left/right confusions: episodes per second for a body seen from the
    # side (scaled by sin^2 of the view angle; none when it faces the
    # sensor), each confusion_duration long [s].
    confusion_rate: float = 0.05
    confusion_duration: float = 0.3
    # The body lost and found again under a new tracking id: times per
    # second, and how long it stays lost [s].
    reacquire_rate: float = 0.005
    reacquire_time: float = 0.3
    # Whole frames between sampling and delivery (2 frames = 67 ms, within
    # the 50-100 ms measured end to end).
    latency_frames: int = 2
    # Probability that a frame is lost (the last one is held).
    drop_probability: float = 0.02
    # Slave only: the master PC's request over Ethernet [s]. A triggered
    # slave samples this long after the master's trigger; a free-running
    # one answers with the newest frame it had delivered by then.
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


@dataclasses.dataclass(frozen=True)
class FrameClock:
    """A sensor's frame instants in world time: phase + k period."""

    period: float
    phase: float

    @staticmethod
    def of(config, index, seed):
        """The free-running clock of a sensor (the phase drawn from the
        seed when the config's is negative)."""
        phase = config.phase
        if phase < 0:
            phase = float(np.random.default_rng([seed, 320, index])
                          .uniform(0.0, KINECT_PERIOD))
        return FrameClock(KINECT_PERIOD / (1.0 + 1e-6 *
                                           config.clock_drift_ppm), phase)

    def tick(self, time):
        """The latest frame instant at or before `time`."""
        return self.phase + self.frame_number(time) * self.period

    def frame_number(self, time):
        return math.floor((time - self.phase) / self.period + 1e-9)


def slave_handover_delay(config):
    """When, after the master's trigger, the slave's frame is available
    to the master PC's fusion [s]: a triggered slave's after its sample,
    a free-running slave's (an older frame) at once."""
    return config.trigger_delay if config.sync == "triggered" else 0.0


# For each joint, the body capsules that end at it (they cannot hide it).
_OWN_CAPSULES = np.zeros((NUM_KINECT_JOINTS, len(BODY_CAPSULES)), dtype=bool)
for _k, (_name, _a, _b, _r) in enumerate(BODY_CAPSULES):
    _OWN_CAPSULES[int(_a), _k] = _OWN_CAPSULES[int(_b), _k] = True
# A body capsule whose surface is this close to a joint [m] is on it (it
# cannot hide it either).
_ON_CAPSULE = 0.02


@numba.njit(cache=True)
def _camera_view(p_W, R_CW, p_CW, eye, tan_h, tan_v, min_range, max_range,
                 robot_starts, robot_ends, robot_radii, body_starts,
                 body_ends, body_radii):
    """The joints p_W (n, 3) in the camera frame and their tracking states,
    compiled: one pass per joint over the view test and the lines of
    sight through the robot's capsules, then through the body capsules
    the joint is not on."""
    n = p_W.shape[0]
    p_C = np.empty((n, 3))
    for i in range(n):
        for k in range(3):
            p_C[i, k] = R_CW[k, 0] * p_W[i, 0] + R_CW[k, 1] * p_W[i, 1] + \
                R_CW[k, 2] * p_W[i, 2] + p_CW[k]
    states = np.empty(n, dtype=np.int8)
    skip_robot = np.zeros(robot_starts.shape[0], dtype=np.bool_)
    skip_body = np.zeros(body_starts.shape[0], dtype=np.bool_)
    for i in range(n):
        depth = p_C[i, 2]
        safe_depth = depth if depth > 1e-6 else 1.0
        if not (min_range <= depth <= max_range and
                abs(p_C[i, 0]) <= tan_h * safe_depth and
                abs(p_C[i, 1]) <= tan_v * safe_depth):
            states[i] = NOT_TRACKED
            continue
        for k in range(body_starts.shape[0]):
            skip_body[k] = _OWN_CAPSULES[i, k] or point_segment_distance(
                p_W[i], body_starts[k], body_ends[k]) - body_radii[k] < \
                _ON_CAPSULE
        hidden = sight_hits(eye, p_W[i], robot_starts, robot_ends,
                            robot_radii, skip_robot) or \
            sight_hits(eye, p_W[i], body_starts, body_ends, body_radii,
                       skip_body)
        states[i] = INFERRED if hidden else TRACKED
    return p_C, states


class KinectSensor(LeafSystem):
    """A Kinect v2 body tracker and the PC it is plugged into (LeafSystem,
    30 Hz on its own clock).

    Inputs: skeleton (the true Skeleton), body (the operator's Capsules),
    robot_geometry (the robot's Capsules), and, for a slave, trigger (1):
    the time of the master PC's latest request.
    Outputs: body_frame (BodyFrame, in the camera frame, as delivered after
    the latency; a slave's is the frame it had delivered when the master's
    request came), and, for the master, trigger (1).

    A master samples on its own clock; so does a free-running slave, which
    answers the master's request with its newest frame (0-33 ms old on
    top of the latency). A triggered slave samples when the master's
    trigger reaches it, trigger_delay later (`master_clock` needed). Noise
    and drops are drawn from (seed, sensor index, frame number), so a run
    repeats exactly for a seed.
    """

    def __init__(self, config, index, seed=0, master=True, faults=(),
                 master_clock=None):
        super().__init__()
        self._faults = SensorFaults(faults, config.name, KINECT_PERIOD)
        self._config = config
        self._index = int(index)
        self._seed = int(seed)
        self._master = master
        self.X_WC = config.pose()
        self._X_CW = self.X_WC.inverse()
        self._R_CW = self._X_CW.rotation().matrix()
        self._p_CW = self._X_CW.translation()
        self._eye = self.X_WC.translation()
        self._tan_h = math.tan(math.radians(config.horizontal_fov_deg) / 2)
        self._tan_v = math.tan(math.radians(config.vertical_fov_deg) / 2)
        if config.latency_frames < 0:
            raise ValueError(f"{config.name}: latency_frames must be >= 0")
        if config.sync not in SYNC_MODES:
            raise ValueError(f"{config.name}: sync must be one of "
                             f"{SYNC_MODES}, not {config.sync!r}")
        self._triggered = not master and config.sync == "triggered"
        if self._triggered:
            if master_clock is None:
                raise ValueError(f"{config.name}: a triggered slave needs "
                                 "the master's clock")
            if config.trigger_delay < 0:
                raise ValueError(f"{config.name}: trigger_delay must be >= 0")
            self.clock = FrameClock(master_clock.period,
                                    master_clock.phase + config.trigger_delay)
        else:
            self.clock = FrameClock.of(config, index, seed)
        self._errors = TrackerErrors(config, seed, index, self.clock.period)
        self._handover_delay = slave_handover_delay(config)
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
        # hold back), then the frame delivered before the newest one, and
        # the newest delivered frame.
        history = config.latency_frames + self._faults.extra_frames
        self._frames = self.DeclareAbstractState(AbstractValue.Make(
            (empty,) * (history + 2)))
        self._memory = self.DeclareAbstractState(AbstractValue.Make(
            TrackerMemory.initial()))
        frames_ticket = {self.abstract_state_ticket(self._frames)}
        if master:
            self.DeclareVectorOutputPort(
                "trigger", 1, self._CalcTrigger,
                prerequisites_of_calc={self.time_ticket()})
        else:
            self._trigger = self.DeclareVectorInputPort("trigger", 1)
        if master or self._triggered:
            self.DeclareAbstractOutputPort(
                "body_frame", lambda: AbstractValue.Make(empty),
                self._CalcDelivered, prerequisites_of_calc=frames_ticket)
        else:
            self.DeclareAbstractOutputPort(
                "body_frame", lambda: AbstractValue.Make(empty),
                self._CalcHandedOver, prerequisites_of_calc=frames_ticket |
                {self._trigger.ticket()})
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=self.clock.period, offset_sec=self.clock.phase,
            update=self._Update)

    @property
    def config(self):
        return self._config

    def _CalcTrigger(self, context, output):
        output.SetAtIndex(0, self.clock.tick(context.get_time()))

    def _CalcDelivered(self, context, output):
        output.set_value(context.get_abstract_state(self._frames)
                         .get_value()[-1])

    def _CalcHandedOver(self, context, output):
        """The frame the slave had delivered when the request came (the
        newest one, unless it was delivered after the request)."""
        frames = context.get_abstract_state(self._frames).get_value()
        request = self._trigger.Eval(context)[0]
        newest = self.clock.tick(context.get_time())
        answered = request + self._config.trigger_delay
        frame = frames[-1] if newest <= answered + 1e-9 else frames[-2]
        output.set_value(dataclasses.replace(
            frame, trigger_time=request,
            delivery_time=request + self._handover_delay))

    def _Update(self, context, state):
        t = context.get_time()
        trigger = self._trigger.Eval(context)[0] if self._triggered else t
        frame_number = max(self.clock.frame_number(t), 0)
        rng = np.random.default_rng([self._seed, 300, self._index,
                                     frame_number])
        frames = context.get_abstract_state(self._frames).get_value()
        history = frames[:-2]
        newest = history[-1] if history else frames[-1]
        memory = context.get_abstract_state(self._memory).get_value()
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
            sampled, memory = self.measure(
                self._skeleton.Eval(context).positions,
                self._body.Eval(context), self._robot.Eval(context), rng, t,
                trigger, memory)
            state.get_mutable_abstract_state(self._memory).set_value(memory)
        # The pipeline moves one frame: the sample latency_frames old (more
        # during a latency spike) is delivered.
        samples = history + (sampled,)
        delivered = dataclasses.replace(
            samples[-1 - self._config.latency_frames - faults.lag_frames(t)],
            delivery_time=self.clock.tick(t))
        state.get_mutable_abstract_state(self._frames).set_value(
            samples[1:] + (frames[-1], delivered) if history
            else (frames[-1], delivered))

    def camera_view(self, p_W, body, robot):
        """(the joints p_W (25, 3) in the camera frame, the tracking state
        of each: NotTracked outside the field of view or range, Inferred
        when the robot or the body hides it)."""
        config = self._config
        return _camera_view(
            read_only(p_W), self._R_CW, self._p_CW, self._eye,
            self._tan_h, self._tan_v, config.min_range, config.max_range,
            robot.starts, robot.ends, robot.radii, body.starts, body.ends,
            body.radii)

    def observe_marker(self, p_W, robot, rng, sigma, samples):
        """A calibration marker at p_W (3,) located in the depth image,
        averaged over `samples` frames of noise `sigma` per axis at
        noise_reference_depth (growing with depth like the joints'); None
        when it is out of view or a robot capsule it is not on hides it."""
        p_C = self._X_CW.multiply(p_W)
        depth = p_C[2]
        if not (self._config.min_range <= depth <= self._config.max_range
                and abs(p_C[0]) <= self._tan_h * depth
                and abs(p_C[1]) <= self._tan_v * depth):
            return None
        on = point_capsule_distances(p_W[None], robot)[0] < 0.0
        if sight_blocked(self._eye, p_W[None], robot, skip=on[None])[0]:
            return None
        scale = (depth / self._config.noise_reference_depth) ** \
            self._config.noise_depth_exponent
        return p_C + rng.standard_normal(3) * sigma * scale / \
            np.sqrt(samples)

    def measure(self, p_W, body, robot, rng, time, trigger, memory=None):
        """One frame of the true joints p_W (25, 3), with the tracker's
        errors drawn from rng; returns (BodyFrame, TrackerMemory)."""
        config = self._config
        faults = self._faults
        memory = memory or TrackerMemory.initial()
        p_W = read_only(p_W)
        p_C, tracking = self.camera_view(p_W, body, robot)
        if faults:
            # A lying sensor reports its joints as tracked where it sees
            # them truly; it is the positions that are wrong.
            p_C = faults.distort(p_W, self.X_WC, time)
        if any(a <= time < b for a, b in config.blackouts) or \
                faults.blind(time):
            tracking[:] = NOT_TRACKED
        positions, tracking, body_tracked, memory = self._errors.apply(
            p_C, p_W, tracking, self._eye, self._R_CW, rng, time, memory)
        if faults:
            positions = faults.corrupt(positions, time)
        if not body_tracked:
            tracking = np.full_like(tracking, NOT_TRACKED)
        stamp = time + faults.sample_time_offset(time) + \
            config.stamp_jitter * rng.standard_normal()
        return BodyFrame(config.name, positions, tracking, stamp, trigger,
                         body_tracked, memory.body_id), memory
