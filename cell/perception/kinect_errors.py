"""How a Kinect v2's body tracker errs, beyond white noise: per-joint
systematic offsets that grow when the body is seen from the side, random
noise that grows with depth and is correlated from frame to frame, the
SDK's guesses for hidden joints, left/right confusions, and losing the
body and finding it again under a new tracking id.

Each default is in KinectConfig, with its source; the draws come from the
sensor's seeded generators, so a run repeats exactly for a seed.
"""

import dataclasses
import math

import numba
import numpy as np

from cell.core.skeleton import (
    BONES,
    INFERRED,
    NOT_TRACKED,
    NUM_KINECT_JOINTS,
    TRACKED,
    ImmutableValue,
    JointType,
)

J = JointType
# Joint groups: the SDK is steadiest on the torso and noisiest on the
# extremities (Wang et al. 2015; Otte et al. 2016).
HANDS = (J.WristLeft, J.HandLeft, J.HandTipLeft, J.ThumbLeft, J.WristRight,
         J.HandRight, J.HandTipRight, J.ThumbRight)
LIMBS = (J.ElbowLeft, J.ElbowRight, J.KneeLeft, J.KneeRight, J.AnkleLeft,
         J.AnkleRight, J.FootLeft, J.FootRight)
# Each joint's left/right counterpart (itself on the spine).
MIRROR = np.arange(NUM_KINECT_JOINTS)
for _joint in JointType:
    if _joint.name.endswith("Left"):
        _other = J[_joint.name[:-4] + "Right"]
        MIRROR[int(_joint)], MIRROR[int(_other)] = int(_other), int(_joint)
# Each joint's parent in the SDK's bone tree (the spine base is its own).
PARENT = np.arange(NUM_KINECT_JOINTS)
for _parent, _child in BONES:
    PARENT[int(_child)] = int(_parent)
# The joints, parents before children (BONES runs down the tree).
_TREE_ORDER = np.array([int(child) for _, child in BONES])
# Joints whose hidden position the SDK may hold, snap or mirror (the
# limbs'; a hidden torso joint is guessed from the body's shape).
_GUESSABLE = np.zeros(NUM_KINECT_JOINTS, dtype=bool)
_GUESSABLE[[int(j) for j in HANDS + LIMBS]] = True
# The SDK's guesses for a hidden joint, in KinectConfig.inferred_guesses.
GUESSES = ("near", "hold", "snap", "mirror")
_NEAR, _HOLD, _SNAP, _MIRROR_GUESS = (GUESSES.index(g) for g in GUESSES)


def group_values(torso, limbs, hands):
    """A (25,) array of one value per joint group."""
    values = np.full(NUM_KINECT_JOINTS, float(torso))
    values[[int(j) for j in LIMBS]] = limbs
    values[[int(j) for j in HANDS]] = hands
    return values


_SHOULDER_LEFT, _SHOULDER_RIGHT, _SPINE_SHOULDER, _SPINE_BASE, _SPINE_MID = (
    int(j) for j in (J.ShoulderLeft, J.ShoulderRight, J.SpineShoulder,
                     J.SpineBase, J.SpineMid))


@numba.njit(cache=True)
def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@numba.njit(cache=True)
def body_axes(p_W):
    """The body's frame in W from its true joints: columns forward (where
    the chest faces), left and up."""
    left = p_W[_SHOULDER_LEFT] - p_W[_SHOULDER_RIGHT]
    up = p_W[_SPINE_SHOULDER] - p_W[_SPINE_BASE]
    forward = _cross(left, up)
    forward /= max(np.linalg.norm(forward), 1e-9)
    up = up / max(np.linalg.norm(up), 1e-9)
    left = _cross(up, forward)
    axes = np.empty((3, 3))
    axes[:, 0], axes[:, 1], axes[:, 2] = forward, left, up
    return axes


@numba.njit(cache=True)
def _frame_errors(p_C, p_W, tracking, eye, R_CW, bias_B, view_gain, sigma,
                  reference_depth, depth_exponent, keep, last_jitter,
                  z_jitter, u_guess, guess_cdf, last_tracking, last_guess,
                  z_near, noise_inferred, last_reported):
    """TrackerErrors.apply's array work, compiled, from its random draws
    (z_jitter and z_near standard normal (25, 3), u_guess uniform (25,)):
    returns (positions before any left/right swap, guess, jitter,
    facing)."""
    n = p_C.shape[0]
    axes = body_axes(p_W)
    to_eye = eye - p_W[_SPINE_SHOULDER]
    facing = (axes[0, 0] * to_eye[0] + axes[1, 0] * to_eye[1] +
              axes[2, 0] * to_eye[2]) / max(np.linalg.norm(to_eye), 1e-9)
    # Systematic offsets: body frame -> W -> camera, grown from a frontal
    # view to a view from the side or the back.
    scale = 1.0 + view_gain * (1.0 - max(facing, 0.0))
    R_CB = R_CW @ axes
    truth = p_C + (bias_B @ R_CB.T) * scale
    # Correlated jitter: an AR(1) of unit variance, scaled by depth.
    jitter = keep * last_jitter + math.sqrt(1.0 - keep ** 2) * z_jitter
    measured = truth.copy()
    for j in range(n):
        factor = min(max(max(p_C[j, 2], 0.1) / reference_depth, 0.5),
                     4.0) ** depth_exponent
        measured[j] += jitter[j] * sigma[j] * factor
    near = truth + z_near * noise_inferred
    # Held where last reported (near the truth before the first report).
    held = np.where(np.isnan(last_reported), near, last_reported)
    # Hidden joints: the SDK's guesses, one per hiding episode.
    guess = np.zeros(n, dtype=np.int8)
    positions = measured.copy()
    for j in range(n):
        if tracking[j] != INFERRED:
            continue
        # A hidden torso joint is guessed near the truth (from the body's
        # shape); a limb's guess is drawn when its hiding starts.
        if _GUESSABLE[j]:
            guess[j] = np.searchsorted(guess_cdf, u_guess[j]) \
                if last_tracking[j] != INFERRED else last_guess[j]
        if guess[j] == _NEAR:
            positions[j] = near[j]
        elif guess[j] == _HOLD:
            positions[j] = held[j]
        elif guess[j] == _MIRROR_GUESS:
            # The counterpart reflected through the sagittal plane (the
            # SDK puts a hidden arm where the other is).
            left_C = R_CB[:, 1]
            other = measured[MIRROR[j]]
            distance = np.sum((other - measured[_SPINE_MID]) * left_C)
            positions[j] = other - 2.0 * distance * left_C
    # Snapped onto the parent as reported (itself perhaps a guess).
    for joint in _TREE_ORDER:
        if tracking[joint] == INFERRED and guess[joint] == _SNAP:
            positions[joint] = positions[PARENT[joint]]
    # Joints outside the view: the last reported position, held.
    for j in range(n):
        if tracking[j] == NOT_TRACKED:
            positions[j] = held[j]
    return positions, guess, jitter, facing


@dataclasses.dataclass(frozen=True, eq=False)
class TrackerMemory(ImmutableValue):
    """What a sensor's tracker carries from frame to frame.

    jitter (25, 3): the unit-variance correlated noise of the last frame;
    reported (25, 3): the positions last reported, before any left/right
    swap (camera frame; NaN before the first frame);
    tracking (25,): the last tracking states; guess (25,): the index into
    GUESSES of each hidden joint's guess; confused_until and lost_until:
    when a left/right confusion and a lost body end [s]; body_id: the
    tracking id of the body (a new one after each loss).
    """

    jitter: np.ndarray
    reported: np.ndarray
    tracking: np.ndarray
    guess: np.ndarray
    confused_until: float = -math.inf
    lost_until: float = -math.inf
    body_id: int = 1

    @staticmethod
    def initial():
        return TrackerMemory(np.zeros((NUM_KINECT_JOINTS, 3)),
                             np.full((NUM_KINECT_JOINTS, 3), np.nan),
                             np.zeros(NUM_KINECT_JOINTS, dtype=np.int8),
                             np.zeros(NUM_KINECT_JOINTS, dtype=np.int8))


class TrackerErrors:
    """One sensor's error model (built from its KinectConfig)."""

    def __init__(self, config, seed, index, period):
        self._config = config
        self._period = period
        self._sigma = group_values(config.noise_torso, config.noise_limbs,
                                   config.noise_hands)
        # Each joint's systematic offset in the body frame, drawn once per
        # sensor: the body model's joint centres are not the anatomical
        # ones, and each sensor sees a different side of the body.
        bias = group_values(config.bias_torso, config.bias_limbs,
                            config.bias_hands)
        self._bias_B = np.random.default_rng([seed, 310, index]) \
            .standard_normal((NUM_KINECT_JOINTS, 3)) * bias[:, None]
        tau = config.jitter_correlation_time
        self._keep = math.exp(-period / tau) if tau > 0 else 0.0
        weights = np.array(config.inferred_guesses, dtype=float)
        self._guess_cdf = np.cumsum(weights / weights.sum())

    def apply(self, p_C, p_W, tracking, eye, R_CW, rng, time, memory):
        """The reported positions and tracking states of one frame and the
        new TrackerMemory: p_C (25, 3) the true joints in the camera frame,
        tracking the visibility states (NotTracked outside the view,
        Inferred when hidden). Returns (positions, tracking, tracked body,
        memory).

        Per joint: the systematic offset, grown by bias_view_gain from a
        frontal view to a view from the side or the back; the correlated
        jitter scaled by the depth; for a hidden joint the SDK's guess
        (drawn once per hiding episode: near the truth, held where last
        reported, snapped onto its parent or mirrored); a joint outside
        the view held where last reported (near the truth before the
        first report)."""
        config = self._config
        z_jitter = rng.standard_normal((NUM_KINECT_JOINTS, 3))
        u_guess = rng.uniform(size=NUM_KINECT_JOINTS)
        z_near = rng.standard_normal((NUM_KINECT_JOINTS, 3))
        positions, guess, jitter, facing = _frame_errors(
            p_C, p_W, tracking, eye, R_CW, self._bias_B,
            config.bias_view_gain, self._sigma, config.noise_reference_depth,
            config.noise_depth_exponent, self._keep, memory.jitter,
            z_jitter, u_guess, self._guess_cdf, memory.tracking, memory.guess,
            z_near, config.noise_inferred, memory.reported)
        reported = positions
        confused_until, lost_until, body_id = (
            memory.confused_until, memory.lost_until, memory.body_id)
        # A body seen from the side or the back: now and then its left and
        # right are swapped (the tracker assumes a person facing it).
        side = 1.0 - max(facing, 0.0) ** 2
        if time >= confused_until and rng.uniform() < \
                config.confusion_rate * side * self._period:
            confused_until = time + config.confusion_duration
        memory_tracking = tracking
        if time < confused_until:
            positions = positions[MIRROR]
            tracking = tracking[MIRROR]
        # Now and then the body is lost and found again with a new id.
        if time >= lost_until and rng.uniform() < \
                config.reacquire_rate * self._period:
            lost_until = time + config.reacquire_time
            body_id += 1
        upper_tracked = np.count_nonzero(
            tracking[:21] == TRACKED)
        body_tracked = time >= lost_until and \
            upper_tracked >= config.min_tracked_joints
        memory = TrackerMemory(jitter, reported, memory_tracking, guess,
                               confused_until, lost_until, body_id)
        return positions, tracking, body_tracked, memory
