"""Skeleton fusion: the two Kinect skeletons mapped into the world frame,
aligned in time, and combined by an optimization into the paper's
15-joint optimized skeleton.

The sensors sample on their own clocks, so each frame is first predicted
to the newest frame's sample instant with the fused skeleton's velocity
(its uncertainty grown by how far it was predicted). The cost, after
Yeung, Kwok & Wang 2013 (duplex Kinects), is
    sum_s sum_j w_sj |x_j - p_sj|^2 + lambda sum_b (|x_a - x_b| - L_b)^2
with weights w_sj from the tracking state, the frame's age and how
squarely the operator faces sensor s, and bone lengths L_b learnt from
well-tracked frames; it is solved by Gauss-Newton steps from the weighted
mean until a step moves no joint by more than the tolerance.
"""

import dataclasses
import logging

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from cell.core.arrays import read_only
from cell.core.rates import KINECT_PERIOD
from cell.core.skeleton import (
    NOT_TRACKED,
    TRACKED,
    UPPER_BODY,
    BodyFrame,
    FusedSkeleton,
    ImmutableValue,
    JointType,
)
from cell.perception.fusion_kernels import (
    BONES,
    MIRROR_UPPER,
    combine,
    gauss_newton,
    learnt_bones,
    misplaced,
    repeats,
    sensor_body,
    smoothed_velocities,
    swapped,
    view_weights,
)

_log = logging.getLogger(__name__)
# The data weight that holds an unseen joint in the bone-length solve.
_PINNED = 1e3
_N = len(UPPER_BODY)
_ELBOWS = [UPPER_BODY.index(j) for j in (JointType.ElbowLeft,
                                         JointType.ElbowRight)]
# The hands, as a sensor's frame indexes its joints.
_HAND_JOINTS = np.array([JointType.HandLeft, JointType.HandRight])
_HANDS = [UPPER_BODY.index(j) for j in (
    JointType.WristLeft, JointType.HandLeft, JointType.HandTipLeft,
    JointType.WristRight, JointType.HandRight, JointType.HandTipRight)]


@dataclasses.dataclass
class FusionConfig:
    """The fusion (the `fusion:` block of a scenario)."""

    # Data older than this is stale [s]: 6 frames, so two lost frames on
    # top of the 2-frame latency still count as fresh.
    max_age: float = 0.2
    # Weights by tracking state (NotTracked joints are never used).
    weight_tracked: float = 1.0
    weight_inferred: float = 0.1
    # Floor of the viewing-angle weight (a sensor seeing the operator from
    # the side still counts a little).
    min_view_weight: float = 0.2
    # lambda of the bone-length term (relative to a Tracked joint).
    bone_weight: float = 4.0
    # Gauss-Newton: at most this many steps per frame, stopping once a
    # step moves no joint by more than tolerance [m].
    iterations: int = 10
    tolerance: float = 1e-4
    # Time alignment: a frame sampled dt before the newest one is moved
    # by the fused velocity times dt, and its per-axis uncertainty grows
    # by alignment_speed_sigma x dt (the velocity estimate's error) [m/s];
    # its weight falls with the variance. velocity_smoothing: the weight
    # of the newest finite difference in the fused velocity.
    alignment_speed_sigma: float = 0.5
    velocity_smoothing: float = 0.5
    # A joint no sensor sees keeps its last estimate, and its uncertainty
    # grows at this speed [m/s] (ISO 13855's hand speed) until it is seen.
    unseen_speed: float = 2.0
    # What the fusion believes of each sensor's error, one standard
    # deviation per axis [m]: Tracked joints by group (torso, elbows,
    # wrists and hands) and Inferred joints (the defaults of the Kinect
    # model, after Wang et al. 2015 and Otte et al. 2016). The reported
    # uncertainty is the larger of what these predict and what the two
    # sensors' disagreement measures.
    sigma_torso: float = 0.008
    sigma_limbs: float = 0.015
    sigma_hands: float = 0.03
    sigma_inferred: float = 0.08
    # Two sensors placing a joint farther apart than this [m] disagree
    # beyond any noise (a Kinect's hand error is a few cm, an Inferred
    # joint's about 8 cm): the one farther from the last estimate is
    # dropped for that frame.
    outlier_gate: float = 0.3
    # A bone between two Tracked joints of one sensor longer or shorter
    # than its learnt length by more than this [m] has a joint that is not
    # where that sensor says (a bridge's bug, a body part mistaken for
    # another): it is dropped for that frame (see _gate_bones), even when
    # no other sensor sees it to compare with. Tracked joints' noise
    # changes a bone by a few cm; the largest change in the paper's cycle
    # is in docs/perception.md.
    bone_gate: float = 0.25
    # A frame cannot reach the fusion sooner than its sensor's latency
    # after its sample: one stamped younger than that by more than this
    # [s] (5 sigmas of the stamps' jitter) was stamped by a clock running
    # ahead of the master's, so its age means nothing; it is not used.
    clock_tolerance: float = 0.005
    # A sensor's body whose left and right fit the last fused skeleton
    # better swapped (mean joint distance below this fraction of the
    # unswapped one, which is at least swap_distance [m]) is a tracker's
    # left/right confusion: it is swapped back.
    swap_ratio: float = 0.5
    swap_distance: float = 0.08
    # Weight of a new frame in the running mean of the disagreement.
    disagreement_smoothing: float = 0.1
    # Fusion runs this long after the master's trigger [s], once the
    # slave's frame has reached the master PC.
    processing_delay: float = 0.004
    # Calibrated extrinsics (written by `hrc-cell calibrate`); empty: the
    # sensors' nominal poses.
    extrinsics_file: str = ""


@dataclasses.dataclass(frozen=True, eq=False)
class FusionState(ImmutableValue):
    """What the fusion remembers between frames."""

    fused: FusedSkeleton
    bone_sums: np.ndarray
    bone_counts: np.ndarray
    last_samples: tuple     # sample time of each sensor's last frame used
    # Running mean of |p_master - p_slave|^2 / 12 per joint [m^2]: the
    # per-axis variance of a two-sensor mean that the sensors' measured
    # disagreement implies.
    disagreement: np.ndarray = None
    # Each sensor's last new positions; whether its newest frame repeated
    # them exactly (a frozen stream: real noise never repeats) and whether
    # it was stamped in the future (its clock ahead). Both: not used.
    last_positions: tuple = ()
    frozen: tuple = ()
    clock_ahead: tuple = ()
    # The fused joints' velocity (15, 3) [m/s] for the time alignment, and
    # each sensor's last body id.
    velocities: np.ndarray = None
    body_ids: tuple = ()
    # (fusion steps so far, those in which every sensor's frame tracked
    # both hands): how often the layout lets both sensors see the hands.
    hand_views: tuple = (0, 0)


class SkeletonFusion(LeafSystem):
    """Fuses N Kinect BodyFrames (LeafSystem, 30 Hz).

    Inputs: body_frame_0 ... body_frame_{N-1} (BodyFrame).
    Output: fused (FusedSkeleton in W). It is invalid when no sensor has
    fresh data (both lost, or older than max_age); with one sensor it is
    that sensor alone, with a lower confidence. It runs every `period`
    [s] (the master's frame clock), `offset` after its ticks.
    """

    def __init__(self, config, extrinsics, offset=None, period=None,
                 latencies=None):
        super().__init__()
        self._config = config
        self._extrinsics = list(extrinsics)
        self._latencies = np.zeros(len(self._extrinsics)) \
            if latencies is None else np.asarray(latencies, dtype=float)
        self._R = [X.rotation().matrix() for X in self._extrinsics]
        self._p = [X.translation() for X in self._extrinsics]
        self._eyes = np.array(self._p)
        self._inputs = [
            self.DeclareAbstractInputPort(
                f"body_frame_{i}", AbstractValue.Make(BodyFrame.empty("")))
            for i in range(len(self._extrinsics))]
        initial = FusionState(FusedSkeleton.invalid(),
                              np.zeros(len(BONES)), np.zeros(len(BONES)),
                              (-np.inf,) * len(self._extrinsics),
                              np.zeros(_N))
        self._sigma_tracked = np.full(_N, config.sigma_torso)
        self._sigma_tracked[_ELBOWS] = config.sigma_limbs
        self._sigma_tracked[_HANDS] = config.sigma_hands
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclareAbstractOutputPort(
            "fused", lambda: AbstractValue.Make(FusedSkeleton.invalid()),
            self._CalcFused,
            prerequisites_of_calc={self.abstract_state_ticket(self._state)})
        if offset is None:
            offset = config.processing_delay
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period_sec=period or KINECT_PERIOD, offset_sec=offset,
            update=self._Update)

    def _CalcFused(self, context, output):
        output.set_value(context.get_abstract_state(self._state)
                         .get_value().fused)

    def hands_tracked_share(self, context):
        """The share of this system's fusion steps so far in which every
        sensor's newest frame had both hands Tracked (not Inferred, not
        lost, not stale); nan before the first step."""
        steps, both = context.get_abstract_state(self._state).get_value() \
            .hand_views
        return both / steps if steps else float("nan")

    def _Update(self, context, state):
        previous = context.get_abstract_state(self._state).get_value()
        frames = [port.Eval(context) for port in self._inputs]
        time = context.get_time()
        if self._nothing_new(previous, frames, time):
            return
        state.get_mutable_abstract_state(self._state).set_value(
            self.fuse(previous, frames, time))

    def _nothing_new(self, previous, frames, time):
        """No sensor has a frame newer than the last fused ones, and the
        fused skeleton is still fresh: it stands (fusing the same frames
        again would only reset the velocity, dt being zero). Happens when
        the fusion runs faster than the sensors (a networked run), or when
        both drop the same frame."""
        return (previous.fused.valid and
                time - previous.fused.stamp <= self._config.max_age and
                all(f.sample_time <= last for f, last in
                    zip(frames, previous.last_samples)))

    def fuse(self, previous, frames, time):
        """One fusion step: the new FusionState from the sensors' frames."""
        config = self._config
        rejected = previous.fused.rejected_nonfinite
        early = previous.fused.rejected_early
        bone_outliers = 0
        positions, weights, stamps, used, sigmas = [], [], [], [], []
        trackings = []
        n = len(frames)
        last_samples = list(previous.last_samples)
        last_positions = list(previous.last_positions or (None,) * n)
        frozen = list(previous.frozen or (False,) * n)
        ahead = list(previous.clock_ahead or (False,) * n)
        body_ids = list(previous.body_ids or (None,) * n)
        swapped = previous.fused.swapped
        ages = tuple(float(time - f.sample_time) for f in frames)
        steps, both = previous.hand_views
        hand_views = (steps + 1, both + all(
            f.body_tracked and age <= config.max_age and
            np.all(f.tracking[_HAND_JOINTS] == TRACKED)
            for f, age in zip(frames, ages)))
        learnt = learnt_bones(previous.bone_sums, previous.bone_counts)
        for s, frame in enumerate(frames):
            age = ages[s]
            if not frame.body_tracked or age > config.max_age:
                continue
            # Younger than its sensor's latency allows: the sensor's clock
            # is ahead of the master's. Not used; counted, and logged when
            # it starts.
            was_ahead = ahead[s]
            ahead[s] = age < self._latencies[s] - config.clock_tolerance
            if ahead[s]:
                early += 1
                if not was_ahead:
                    _log.warning("fusion: %s frame %.3f s old at t = %.3f "
                                 "s, less than its %.3f s latency: its "
                                 "clock is ahead; not used", frame.sensor,
                                 age, time, self._latencies[s])
                continue
            if body_ids[s] is not None and frame.body_id != body_ids[s]:
                _log.info("fusion: %s tracks a new body id %d (was %d) at "
                          "t = %.3f s", frame.sensor, frame.body_id,
                          body_ids[s], time)
            body_ids[s] = frame.body_id
            p_W, tracking, nonfinite = sensor_body(
                frame.positions, frame.tracking, self._R[s], self._p[s])
            if frame.sample_time > last_samples[s]:
                rejected += nonfinite
                last_samples[s] = frame.sample_time
                same = last_positions[s] is not None and repeats(
                    frame.positions, last_positions[s])
                if same and not frozen[s]:
                    _log.warning("fusion: %s repeats its last body exactly "
                                 "with a new timestamp (t = %.3f s): frozen "
                                 "stream, not used", frame.sensor, time)
                frozen[s] = same
                last_positions[s] = frame.positions
            if frozen[s]:
                continue
            if self._confused(previous.fused, p_W, tracking):
                p_W, tracking = p_W[MIRROR_UPPER], tracking[MIRROR_UPPER]
                swapped += 1
            misplaced = self._gate_bones(previous, learnt, p_W, tracking)
            tracking[misplaced] = NOT_TRACKED
            bone_outliers += len(misplaced)
            positions.append(p_W)
            weight, sigma = view_weights(
                tracking, self._sigma_tracked, config.weight_tracked,
                config.weight_inferred, config.sigma_inferred)
            weights.append(weight)
            sigmas.append(sigma)
            trackings.append(tracking)
            stamps.append(frame.sample_time)
            used.append(s)
        memory = (tuple(last_samples), tuple(last_positions), tuple(frozen),
                  tuple(ahead), tuple(body_ids))
        # (The weights are never negative: some joint has a weight if any
        # entry is nonzero.)
        if not positions or not any(w.any() for w in weights):
            return FusionState(
                FusedSkeleton.invalid(previous.fused.stamp, rejected,
                                      previous.fused.rejected_outliers +
                                      bone_outliers, ages, swapped, early),
                previous.bone_sums, previous.bone_counts, memory[0],
                previous.disagreement, *memory[1:4], previous.velocities,
                memory[4], hand_views)
        stamp = max(stamps)
        velocities = self._velocities(previous, stamp)
        prior = previous.fused
        positions, weights, sigmas, dropped, mean, total, seen, bone_sums, \
            bone_counts, disagreement, uncertainty = combine(
                np.array(positions), np.array(weights), np.array(sigmas),
                stamp - np.array(stamps), velocities, self._eyes[used],
                prior.valid, read_only(prior.positions if prior.valid
                                       else np.zeros((_N, 3))),
                previous.bone_sums, previous.bone_counts,
                previous.disagreement, config.alignment_speed_sigma,
                config.outlier_gate, config.min_view_weight,
                config.disagreement_smoothing)
        outliers = prior.rejected_outliers + bone_outliers + dropped
        x = self._optimize(mean, total, bone_sums, bone_counts)
        confidence = total / (total + 0.5)
        uncertainty = np.where(seen, uncertainty,
                               self._unseen_uncertainty(previous.fused,
                                                        stamp))
        # Tracked by some sensor whose data survived the gates: only these
        # joints reset the safety layer's clock of how long a joint has
        # gone without a sensor tracking it (an Inferred joint is a guess).
        tracked = np.any((np.array(trackings) == TRACKED) & (weights > 0),
                         axis=0)
        fused = FusedSkeleton(x, confidence, stamp, True, len(used),
                              rejected, uncertainty, outliers, ages, swapped,
                              early, tracked)
        return FusionState(fused, bone_sums, bone_counts, memory[0],
                           disagreement, *memory[1:4],
                           self._update_velocities(previous, velocities, x,
                                                   seen, stamp), memory[4],
                           hand_views)

    def _confused(self, previous, p_W, tracking):
        """Whether a sensor's body has its left and right swapped, judged
        against the last fused skeleton on the joints it tracks."""
        if not previous.valid:
            return False
        return swapped(p_W, tracking, previous.positions,
                        self._config.swap_distance, self._config.swap_ratio)

    def _velocities(self, previous, stamp):
        """The fused joints' velocity to align frames with (zero without a
        recent fused skeleton)."""
        recent = previous.fused.valid and \
            0.0 <= stamp - previous.fused.stamp <= self._config.max_age
        if previous.velocities is None or not recent:
            return np.zeros((_N, 3))
        return previous.velocities

    def _update_velocities(self, previous, velocities, x, seen, stamp):
        """The smoothed finite difference of the fused joints (zero for a
        joint no sensor sees: it is held), at most MAX_SPEED."""
        dt = stamp - previous.fused.stamp
        if not previous.fused.valid or not 0.0 < dt <= self._config.max_age:
            return np.zeros((_N, 3))
        return smoothed_velocities(velocities, x, previous.fused.positions,
                                    dt, self._config.velocity_smoothing,
                                    seen)

    def _unseen_uncertainty(self, previous, stamp):
        """Where no sensor sees a joint: the uncertainty it had, grown at
        unseen_speed since the last fused skeleton (at least an Inferred
        joint's)."""
        config = self._config
        if not previous.valid:
            return np.full(_N, config.sigma_inferred)
        grown = previous.uncertainty + config.unseen_speed * max(
            stamp - previous.stamp, 0.0)
        return np.maximum(grown, config.sigma_inferred)

    def _gate_bones(self, previous, learnt, p_W, tracking):
        """The Tracked joints of one sensor's body (W) that the learnt bone
        lengths (`learnt`: learnt_bones of the previous state) say are
        misplaced: while some bone between two Tracked joints is off its
        learnt length by more than bone_gate, the joint with the most such
        bones is dropped (ties: the one farther from the last fused
        estimate). Returns their indices (an int array)."""
        bones, lengths = learnt
        if not len(bones):
            return np.zeros(0, dtype=np.int64)
        prior = previous.fused
        return misplaced(p_W, tracking, bones, lengths,
                          self._config.bone_gate,
                          prior.positions if prior.valid else None)

    def _optimize(self, mean, total, bone_sums, bone_counts):
        """Gauss-Newton on the fusion cost from the weighted mean."""
        bones, lengths = learnt_bones(bone_sums, bone_counts)
        if not len(bones):
            return mean
        # A joint no sensor sees is held where it was: pinned, so that the
        # bone terms alone cannot slide it around.
        data = np.where(total > 0, total, _PINNED) + 1e-6
        return gauss_newton(mean, data, bones, lengths,
                             self._config.bone_weight,
                             self._config.iterations, self._config.tolerance)


