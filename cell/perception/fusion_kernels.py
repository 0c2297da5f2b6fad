"""The fusion's arithmetic, compiled with numba: a sensor's body into the world
frame and its view weights, the learnt bone lengths, the velocity
smoothing, the left/right swap and misplacement tests, and the
Gauss-Newton solve of the fusion cost (fusion.py has the system)."""

import math

import numba
import numpy as np

from cell.core.skeleton import (
    INFERRED,
    NOT_TRACKED,
    TRACKED,
    UPPER_BODY,
    UPPER_BODY_BONES,
    UPPER_BODY_INDICES,
    JointType,
)
from cell.perception.kinect_errors import MIRROR

# Fused joint velocities used for the time alignment are capped here [m/s]
# (a hand's peak speed in reaching is about 2 m/s).
MAX_SPEED = 3.0
_N = len(UPPER_BODY)
BONES = np.array(UPPER_BODY_BONES)
_SHOULDER_LEFT = UPPER_BODY.index(JointType.ShoulderLeft)
_SHOULDER_RIGHT = UPPER_BODY.index(JointType.ShoulderRight)
_SPINE_BASE = UPPER_BODY.index(JointType.SpineBase)
_SPINE_SHOULDER = UPPER_BODY.index(JointType.SpineShoulder)
# Each upper-body joint's left/right counterpart (UPPER_BODY indices).
MIRROR_UPPER = np.array([UPPER_BODY.index(JointType(int(MIRROR[j])))
                         for j in UPPER_BODY])


@numba.njit(cache=True)
def learnt_bones(sums, counts):
    """The bones whose length has been learnt (index pairs) and their
    mean lengths [m]."""
    known = counts > 0
    return BONES[known], sums[known] / counts[known]


@numba.njit(cache=True)
def smoothed_velocities(velocities, x, previous, dt, beta, seen):
    """SkeletonFusion._update_velocities's arithmetic, compiled: each
    joint's velocity smoothed toward (x - previous) / dt with weight beta,
    capped at MAX_SPEED, zero where `seen` is False."""
    new = np.zeros_like(velocities)
    for j in range(velocities.shape[0]):
        if not seen[j]:
            continue
        v = (1 - beta) * velocities[j] + beta * (x[j] - previous[j]) / dt
        speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        new[j] = v * min(1.0, MAX_SPEED / max(speed, 1e-9))
    return new


@numba.njit(cache=True)
def sensor_body(positions, tracking, R, p):
    """One sensor's upper body from its frame (25 joints, camera frame):
    (p_W (15, 3) in W, tracking (15,), the number of non-finite joints),
    each non-finite joint NotTracked, at the camera."""
    p_W = np.empty((_N, 3))
    states = np.empty(_N, dtype=np.int8)
    nonfinite = 0
    for i in range(_N):
        j = UPPER_BODY_INDICES[i]
        c = positions[j]
        states[i] = tracking[j]
        if not (np.isfinite(c[0]) and np.isfinite(c[1]) and
                np.isfinite(c[2])):
            c = np.zeros(3)
            states[i] = NOT_TRACKED
            nonfinite += 1
        for k in range(3):
            p_W[i, k] = R[k, 0] * c[0] + R[k, 1] * c[1] + R[k, 2] * c[2] + \
                p[k]
    return p_W, states, nonfinite


@numba.njit(cache=True)
def view_weights(tracking, sigma_tracked, weight_tracked, weight_inferred,
                  sigma_inferred):
    """Each joint's weight and standard deviation in one sensor's view by
    its tracking state (NotTracked: no weight, infinite sigma)."""
    weight = np.zeros(_N)
    sigma = np.full(_N, np.inf)
    for j in range(_N):
        if tracking[j] == TRACKED:
            weight[j], sigma[j] = weight_tracked, sigma_tracked[j]
        elif tracking[j] == INFERRED:
            weight[j], sigma[j] = weight_inferred, sigma_inferred
    return weight, sigma


@numba.njit(cache=True)
def repeats(a, b):
    """Whether two frames' joint positions are the same numbers, NaN where
    NaN (np.array_equal with equal_nan, compiled)."""
    for j in range(a.shape[0]):
        for k in range(a.shape[1]):
            if a[j, k] != b[j, k] and not (np.isnan(a[j, k]) and
                                           np.isnan(b[j, k])):
                return False
    return True


@numba.njit(cache=True)
def gauss_newton(mean, data, bones, lengths, lam, iterations, tolerance):
    """Minimizes sum_j data_j |x_j - mean_j|^2 + lam sum_b (|x_a - x_b| -
    L_b)^2 over x (n, 3) by Gauss-Newton steps from the mean, until a step
    moves no joint by more than `tolerance` or after `iterations` steps.
    The normal equations are assembled bone by bone (each bone's residual
    depends only on its two joints)."""
    n = mean.shape[0]
    x = mean.copy()
    for _ in range(iterations):
        H = np.zeros((3 * n, 3 * n))
        gradient = np.zeros(3 * n)
        for j in range(n):
            for k in range(3):
                H[3 * j + k, 3 * j + k] = data[j]
                gradient[3 * j + k] = data[j] * (x[j, k] - mean[j, k])
        for i in range(bones.shape[0]):
            a, b = bones[i, 0], bones[i, 1]
            delta = x[a] - x[b]
            length = math.sqrt(np.sum(delta * delta))
            u = delta / max(length, 1e-9)
            residual = length - lengths[i]
            for k in range(3):
                gradient[3 * a + k] += lam * u[k] * residual
                gradient[3 * b + k] -= lam * u[k] * residual
                for m in range(3):
                    block = lam * u[k] * u[m]
                    H[3 * a + k, 3 * a + m] += block
                    H[3 * b + k, 3 * b + m] += block
                    H[3 * a + k, 3 * b + m] -= block
                    H[3 * b + k, 3 * a + m] -= block
        step = np.linalg.solve(H, gradient).reshape(n, 3)
        x = x - step
        if np.max(np.abs(step)) <= tolerance:
            break
    return x


@numba.njit(cache=True)
def combine(positions, weights, sigmas, lags, velocities, eyes, prior_valid,
             prior, bone_sums, bone_counts, disagreement, alignment_sigma,
             outlier_gate, min_view_weight, smoothing):
    """The fusion's array work over the used sensors' frames in W,
    positions (s, n, 3) with their weights and sigmas (s, n) (inf: not
    seen), lagging the newest frame by lags (s,) [s]:

    - time alignment: each frame predicted over its lag with the fused
      velocities; its per-axis sigma grown by alignment_sigma x lag and
      its weight scaled by the variance ratio;
    - outlier gate: where two sensors see a joint more than outlier_gate
      apart, the one farther from the prior fused joint gets no weight;
    - view weights: cos of the angle between the chest's normal (from the
      weighted shoulders and spine) and the direction to each sensor,
      floored at min_view_weight;
    - the weighted mean of each joint (the prior, else the mean of the raw
      guesses, where no sensor sees it);
    - the bones' running length sums over frames where both of a bone's
      joints are well seen (total weight >= 0.5);
    - each joint's per-axis uncertainty: the larger of the sensors'
      combined sigma and what their running disagreement implies (0 where
      no sensor sees it).

    Returns (aligned positions, weights, grown sigmas, joints dropped by
    the gate, mean, total weight, seen, bone sums, bone counts,
    disagreement, uncertainty)."""
    count, n = positions.shape[0], positions.shape[1]
    aligned = positions.copy()
    weights = weights.copy()
    grown = np.empty_like(sigmas)
    for s in range(count):
        for j in range(n):
            grown[s, j] = math.sqrt(sigmas[s, j] ** 2 +
                                    (lags[s] * alignment_sigma) ** 2)
            weights[s, j] *= (sigmas[s, j] / grown[s, j]) ** 2 \
                if np.isfinite(sigmas[s, j]) else 0.0
            aligned[s, j] += lags[s] * velocities[j]
    dropped = 0
    if count >= 2 and prior_valid:
        for j in range(n):
            if weights[0, j] > 0 and weights[1, j] > 0 and np.linalg.norm(
                    aligned[0, j] - aligned[1, j]) > outlier_gate:
                jumps = np.array([np.linalg.norm(aligned[s, j] - prior[j])
                                  for s in range(count)])
                weights[np.argmax(jumps), j] = 0.0
                dropped += 1
    total = weights.sum(axis=0)
    key = np.array([_SHOULDER_LEFT, _SHOULDER_RIGHT, _SPINE_BASE,
                    _SPINE_SHOULDER])
    if np.all(total[key] > 0):
        landmarks = np.zeros((4, 3))
        for i in range(4):
            for s in range(count):
                landmarks[i] += weights[s, key[i]] * aligned[s, key[i]]
            landmarks[i] /= total[key[i]]
        across = landmarks[0] - landmarks[1]       # right -> left shoulder
        up = landmarks[3] - landmarks[2]
        normal = np.array([                        # the chest faces this way
            across[1] * up[2] - across[2] * up[1],
            across[2] * up[0] - across[0] * up[2],
            across[0] * up[1] - across[1] * up[0]])
        normal /= max(np.linalg.norm(normal), 1e-9)
        for s in range(count):
            to_sensor = eyes[s] - landmarks[3]
            to_sensor /= np.linalg.norm(to_sensor)
            weights[s] *= max(min_view_weight, np.sum(normal * to_sensor))
        total = weights.sum(axis=0)
    seen = total > 0
    mean = np.zeros((n, 3))
    for j in range(n):
        if seen[j]:
            for s in range(count):
                mean[j] += weights[s, j] * aligned[s, j]
            mean[j] /= total[j]
        elif prior_valid:
            mean[j] = prior[j]
        else:
            for s in range(count):
                mean[j] += aligned[s, j]
            mean[j] /= count
    bone_sums, bone_counts = bone_sums.copy(), bone_counts.copy()
    for i in range(BONES.shape[0]):
        a, b = BONES[i, 0], BONES[i, 1]
        if total[a] >= 0.5 and total[b] >= 0.5:
            bone_sums[i] += np.linalg.norm(mean[a] - mean[b])
            bone_counts[i] += 1
    disagreement = disagreement.copy()
    uncertainty = np.zeros(n)
    for j in range(n):
        observed, precision = 0, 0.0
        for s in range(count):
            if np.isfinite(grown[s, j]):
                observed += 1
                precision += 1.0 / grown[s, j] ** 2
        if count >= 2 and observed >= 2:
            gap = aligned[0, j] - aligned[1, j]
            disagreement[j] = (1 - smoothing) * disagreement[j] + \
                smoothing * np.sum(gap * gap) / 12.0
        if seen[j]:
            uncertainty[j] = math.sqrt(max(
                1.0 / max(precision, 1e-30),
                disagreement[j] * 2.0 / max(observed, 1)))
    return aligned, weights, grown, dropped, mean, total, seen, bone_sums, \
        bone_counts, disagreement, uncertainty


@numba.njit(cache=True)
def swapped(p_W, tracking, prior, swap_distance, swap_ratio):
    """SkeletonFusion._confused against the prior fused joints: on the
    joints tracked on both sides (at least 4), the mean distance to the
    prior is at least swap_distance and with left and right swapped it
    is below swap_ratio times that."""
    straight = crossed = 0.0
    count = 0
    for j in range(p_W.shape[0]):
        if tracking[j] == TRACKED and tracking[MIRROR_UPPER[j]] == TRACKED:
            straight += np.linalg.norm(p_W[j] - prior[j])
            crossed += np.linalg.norm(p_W[MIRROR_UPPER[j]] - prior[j])
            count += 1
    if count < 4:
        return False
    return straight / count >= swap_distance and \
        crossed / count < swap_ratio * straight / count


@numba.njit(cache=True)
def misplaced(p_W, tracking, bones, lengths, gate, prior):
    """SkeletonFusion._gate_bones's joints, compiled: prior is the last
    fused estimate (None: no tie-break by jump)."""
    n = p_W.shape[0]
    bad = np.zeros(bones.shape[0], dtype=np.bool_)
    for i in range(bones.shape[0]):
        a, b = bones[i, 0], bones[i, 1]
        bad[i] = tracking[a] == TRACKED and tracking[b] == TRACKED and \
            abs(np.linalg.norm(p_W[a] - p_W[b]) - lengths[i]) > gate
    jump = np.zeros(n)
    if prior is not None:
        for j in range(n):
            jump[j] = np.linalg.norm(p_W[j] - prior[j])
    dropped = []
    while bad.any():
        votes = np.zeros(n, dtype=np.int64)
        for i in range(bones.shape[0]):
            if bad[i]:
                votes[bones[i, 0]] += 1
                votes[bones[i, 1]] += 1
        most = votes.max()
        joint = -1
        for j in range(n):
            if votes[j] == most and (joint < 0 or jump[j] > jump[joint]):
                joint = j
        dropped.append(joint)
        for i in range(bones.shape[0]):
            if bones[i, 0] == joint or bones[i, 1] == joint:
                bad[i] = False
    return np.array(dropped, dtype=np.int64)
