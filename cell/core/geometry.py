"""Segment and capsule distances: the true human-robot clearance, the
separation the safety layer monitors and the Kinects' lines of sight.

The per-pair work is compiled with numba (one scalar routine, after
Ericson, Real-Time Collision Detection §5.1.9, looped over the pairs): in
numpy each of its few dozen operations on arrays of 10 to 200 elements
costs about a microsecond, and the cell runs them every control period
(`hrc-cell bench`)."""

import math

import numba
import numpy as np

from cell.core.arrays import read_only

_EPS = 1e-12
# tapered_closest_pair: a distance whose least value along the segment is
# below this (over the segment's length) is taken to reach 0 there, a
# kink (the segments meet).
_KINK = 1e-6


@numba.njit(cache=True, inline="always")
def _clip(x):
    return min(max(x, 0.0), 1.0)


@numba.njit(cache=True)
def closest_pair(p1, q1, p2, q2):
    """(distance, s, t) between the segments [p1, q1] and [p2, q2] (3-vector
    arrays), the closest points being p1 + s (q1 - p1) and p2 + t (q2 -
    p2), s and t in [0, 1]; degenerate (point) segments handled."""
    a = e = f = c = b = 0.0
    for k in range(3):
        d1, d2, r = q1[k] - p1[k], q2[k] - p2[k], p1[k] - p2[k]
        a += d1 * d1
        e += d2 * d2
        f += d2 * r
        c += d1 * r
        b += d1 * d2
    if a <= _EPS and e <= _EPS:
        s = t = 0.0
    elif a <= _EPS:
        s, t = 0.0, _clip(f / e)
    elif e <= _EPS:
        s, t = _clip(-c / a), 0.0
    else:
        denom = a * e - b * b
        s = 0.0 if denom <= _EPS * max(a * e, _EPS) else \
            _clip((b * f - c * e) / denom)
        t = (b * s + f) / e
        if t < 0.0:
            s, t = _clip(-c / a), 0.0
        elif t > 1.0:
            s, t = _clip((b - c) / a), 1.0
    gap = 0.0
    for k in range(3):
        g = (p1[k] + s * (q1[k] - p1[k])) - (p2[k] + t * (q2[k] - p2[k]))
        gap += g * g
    return math.sqrt(gap), s, t


@numba.njit(cache=True)
def _point_segment_distance(p, a, b):
    """The distance from the point p to the segment [a, b]."""
    ab = ap = 0.0
    for k in range(3):
        ab += (b[k] - a[k]) ** 2
        ap += (p[k] - a[k]) * (b[k] - a[k])
    t = _clip(ap / ab) if ab > _EPS else 0.0
    gap = 0.0
    for k in range(3):
        gap += (p[k] - a[k] - t * (b[k] - a[k])) ** 2
    return math.sqrt(gap)


@numba.njit(cache=True, inline="always")
def _less_margin(p1, q1, z1, w1, p2, q2, s, point):
    """distance - margin at the point s of the tapered segment."""
    for k in range(3):
        point[k] = p1[k] + s * (q1[k] - p1[k])
    return _point_segment_distance(point, p2, q2) - ((1.0 - s) * z1 +
                                                     s * w1)


@numba.njit(cache=True, inline="always")
def _add_stationary(candidates, count, alpha, beta, gamma, slope):
    """Adds to candidates[count:] the point s in (0, 1), if any, where
    sqrt(alpha s^2 + beta s + gamma) (a distance along the first segment)
    has the derivative `slope`; returns the new count. With u = s - s0
    (s0 the quadratic's least point) the distance is sqrt(alpha)
    sqrt(u^2 + delta^2), whose derivative is slope at u = slope delta /
    sqrt(alpha - slope^2) (u = 0 at a kink, delta = 0; none where alpha
    <= slope^2: there the distance less the margin is monotone)."""
    if alpha <= slope * slope or alpha <= _EPS:
        return count
    s0 = -beta / (2.0 * alpha)
    delta = math.sqrt(max(gamma / alpha - s0 * s0, 0.0))
    s = s0 + slope * delta / math.sqrt(alpha - slope * slope)
    if 0.0 < s < 1.0:
        candidates[count] = s
        count += 1
    # Where the segments meet, delta is 0 less its rounding (delta^2 is a
    # difference of near-equal terms): the kink itself too.
    if delta < _KINK and 0.0 < s0 < 1.0:
        candidates[count] = s0
        count += 1
    return count


@numba.njit(cache=True)
def tapered_closest_pair(p1, q1, z1, w1, p2, q2):
    """The segment [p1, q1] grown by a margin that varies linearly from z1
    at p1 to w1 at q1, against the segment [p2, q2]: (distance, s, t,
    margin) at the point s of the first segment where distance - margin
    is least (distance to the second segment's nearest point t; margin =
    (1 - s) z1 + s w1). Equal margins: closest_pair's points.

    In closed form: along the first segment the distance to the second is
    piecewise the distance to its line or to one of its ends, each the
    square root of a quadratic in s, and distance - margin is convex, so
    its least point is where one piece's derivative equals the margin's
    slope (or a kink), a point where the nearest point on the second
    segment passes one of its ends, or an end of the first: those (at
    most 10) candidates are evaluated and the least taken."""
    if abs(z1 - w1) <= 1e-9:
        distance, s, t = closest_pair(p1, q1, p2, q2)
        return distance, s, t, z1
    a = b = c = e = f = rr = c2 = rr2 = 0.0
    for k in range(3):
        d1, d2, r = q1[k] - p1[k], q2[k] - p2[k], p1[k] - p2[k]
        r2 = p1[k] - q2[k]
        a += d1 * d1
        b += d1 * d2
        c += d1 * r
        e += d2 * d2
        f += d2 * r
        rr += r * r
        c2 += d1 * r2
        rr2 += r2 * r2
    slope = w1 - z1
    candidates = np.empty(10)
    candidates[0], candidates[1] = 0.0, 1.0
    count = 2
    if e <= _EPS:
        # The second segment is a point: the distance to it alone.
        count = _add_stationary(candidates, count, a, 2.0 * c, rr, slope)
    else:
        # The nearest point on the second segment's line, t(s) = (f + b s)
        # / e, runs from t0 to t1: the distance is to its end p2 where t
        # < 0, to its end q2 where t > 1, to the line between, and the
        # pieces meet where t passes 0 and 1.
        t0, t1 = f / e, (f + b) / e
        if min(t0, t1) < 0.0:
            count = _add_stationary(candidates, count, a, 2.0 * c, rr, slope)
        if max(t0, t1) > 1.0:
            count = _add_stationary(candidates, count, a, 2.0 * c2, rr2,
                                    slope)
        if max(t0, t1) > 0.0 and min(t0, t1) < 1.0:
            count = _add_stationary(candidates, count, a - b * b / e,
                                    2.0 * (c - b * f / e), rr - f * f / e,
                                    slope)
        if abs(b) > _EPS:
            for cut in (-f / b, (e - f) / b):
                if 0.0 < cut < 1.0:
                    candidates[count] = cut
                    count += 1
    point = np.empty(3)
    best_s, best = 0.0, np.inf
    for i in range(count):
        s = candidates[i]
        value = _less_margin(p1, q1, z1, w1, p2, q2, s, point)
        if value < best:
            best_s, best = s, value
    for k in range(3):
        point[k] = p1[k] + best_s * (q1[k] - p1[k])
    distance, _, t = closest_pair(point, point, p2, q2)
    return distance, best_s, t, (1.0 - best_s) * z1 + best_s * w1


@numba.njit(cache=True)
def _closest_flat(p1, q1, p2, q2):
    n = p1.shape[0]
    distance, s, t = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        distance[i], s[i], t[i] = closest_pair(p1[i], q1[i], p2[i], q2[i])
    return distance, s, t


@numba.njit(cache=True)
def segment_grid(a0, a1, b0, b1):
    """closest_points of every segment [a0[i], a1[i]] (n, 3) against every
    [b0[j], b1[j]] (m, 3): (distance, s, t), each (n, m)."""
    n, m = a0.shape[0], b0.shape[0]
    distance, s, t = np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
    for i in range(n):
        for j in range(m):
            distance[i, j], s[i, j], t[i, j] = closest_pair(
                a0[i], a1[i], b0[j], b1[j])
    return distance, s, t


def segment_distances(p1, q1, p2, q2):
    """Distances between segments [p1, q1] and [p2, q2] (arrays (..., 3),
    broadcast against each other)."""
    return closest_points(p1, q1, p2, q2)[0]


def closest_points(p1, q1, p2, q2):
    """segment_distances with the closest points' parameters: (distance,
    s, t), the closest points being p1 + s (q1 - p1) and p2 + t (q2 - p2),
    s and t in [0, 1] (closest_pair over the broadcast pairs)."""
    arrays = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                   for x in (p1, q1, p2, q2)))
    shape = arrays[0].shape[:-1]
    flat = (np.ascontiguousarray(x).reshape(-1, 3) for x in arrays)
    return tuple(x.reshape(shape) for x in _closest_flat(*flat))


@numba.njit(cache=True)
def _witness(a0, a1, ra, b0, b1, rb):
    best, best_i, best_j, best_s, best_t = np.inf, 0, 0, 0.0, 0.0
    for i in range(a0.shape[0]):
        for j in range(b0.shape[0]):
            distance, s, t = closest_pair(a0[i], a1[i], b0[j], b1[j])
            clearance = distance - ra[i] - rb[j]
            if clearance < best:
                best, best_i, best_j, best_s, best_t = clearance, i, j, s, t
    gap = (b0[best_j] + best_t * (b1[best_j] - b0[best_j])) - \
        (a0[best_i] + best_s * (a1[best_i] - a0[best_i]))
    normal = gap / max(math.sqrt(np.sum(gap * gap)), 1e-12)
    return best, best_i, best_j, best_t, normal


def capsule_clearance(capsules_a, capsules_b):
    """The smallest surface distance between two sets of capsules (negative
    when they overlap), and the index pair (i, j) where it occurs."""
    clearance, pair, _, _ = capsule_witness(capsules_a, capsules_b)
    return clearance, pair


def capsule_witness(capsules_a, capsules_b):
    """capsule_clearance with where it occurs: (clearance, (i, j), t, n):
    t in [0, 1] along capsule j of b, n the unit direction from a to b
    between the closest points of the two segments."""
    if len(capsules_a.radii) == 0 or len(capsules_b.radii) == 0:
        return np.inf, (-1, -1), 0.0, np.zeros(3)
    clearance, i, j, t, normal = _witness(
        capsules_a.starts, capsules_a.ends, capsules_a.radii,
        capsules_b.starts, capsules_b.ends, capsules_b.radii)
    return clearance, (i, j), t, normal


def capsule_separations(capsules_a, capsules_b):
    """The surface distance of every pair (i, j) of two sets of capsules,
    (len a, len b), negative where they overlap."""
    distance = segment_grid(capsules_a.starts, capsules_a.ends,
                            capsules_b.starts, capsules_b.ends)[0]
    return distance - capsules_a.radii[:, None] - capsules_b.radii[None, :]


@numba.njit(cache=True, inline="always")
def _point_box_distance(p, q, s, R, center, half):
    """The distance from the point s along [p, q] to a box."""
    gap = 0.0
    for k in range(3):
        local = 0.0
        for i in range(3):
            local += R[i, k] * (p[i] + s * (q[i] - p[i]) - center[i])
        excess = abs(local) - half[k]
        if excess > 0.0:
            gap += excess * excess
    return math.sqrt(gap)


@numba.njit(cache=True, inline="always")
def _box_coordinate(R, k, point, origin):
    """Coordinate k, in a box's frame (rotation R_WB), of point - origin."""
    return R[0, k] * (point[0] - origin[0]) + R[1, k] * (
        point[1] - origin[1]) + R[2, k] * (point[2] - origin[2])


@numba.njit(cache=True, inline="always")
def _excess_slope(s, start, step, half):
    """Half the derivative in s of the squared distance from the point s
    of a segment to a box, in the box's frame (start + s step, 3-tuples):
    each coordinate's excess beyond the half extent times its rate."""
    slope = 0.0
    for k in range(3):
        x = start[k] + s * step[k]
        if x > half[k]:
            slope += step[k] * (x - half[k])
        elif x < -half[k]:
            slope += step[k] * (x + half[k])
    return slope


@numba.njit(cache=True)
def segment_box_distance(p, q, R, center, half):
    """The distance from the segment [p, q] to a box (rotation R_WB,
    centre, half extents), 0 where they meet, in closed form. In the
    box's frame each coordinate of the point s along the segment is linear
    in s, and the squared distance, the sum of the coordinates' squared
    excesses beyond the half extents, is convex with a derivative that is
    linear between the points where a coordinate crosses a face's plane:
    its least point lies between the last such cut (or 0) where the
    derivative is not positive and the first (or 1) where it is, where
    the derivative's line crosses 0."""
    start = (_box_coordinate(R, 0, p, center),
             _box_coordinate(R, 1, p, center),
             _box_coordinate(R, 2, p, center))
    step = (_box_coordinate(R, 0, q, p), _box_coordinate(R, 1, q, p),
            _box_coordinate(R, 2, q, p))
    low, high = 0.0, 1.0
    low_slope = _excess_slope(0.0, start, step, half)
    high_slope = _excess_slope(1.0, start, step, half)
    if low_slope >= 0.0:
        s = 0.0
    elif high_slope <= 0.0:
        s = 1.0
    else:
        for k in range(3):
            if abs(step[k]) <= _EPS:
                continue
            for face in (-half[k], half[k]):
                cut = (face - start[k]) / step[k]
                if low < cut < high:
                    slope = _excess_slope(cut, start, step, half)
                    if slope <= 0.0:
                        low, low_slope = cut, slope
                    else:
                        high, high_slope = cut, slope
        s = low - low_slope * (high - low) / (high_slope - low_slope)
        s = min(max(s, low), high)
    return _point_box_distance(p, q, s, R, center, half)


@numba.njit(cache=True)
def segments_box_distances(starts, ends, R, center, half):
    """segment_box_distance of each segment [starts[j], ends[j]] (m, 3)."""
    m = starts.shape[0]
    distances = np.empty(m)
    for j in range(m):
        distances[j] = segment_box_distance(starts[j], ends[j], R, center,
                                            half)
    return distances


@numba.njit(cache=True)
def capsule_box_gaps(ends, rotations, centers, halves, radii):
    """Each capsule's (ends (m, 2, 3), radii (m,)) surface gap [m] to the
    nearest of the boxes (rotations (n, 3, 3), centers and half sizes
    (n, 3))."""
    gaps = np.full(ends.shape[0], np.inf)
    for b in range(rotations.shape[0]):
        distances = segments_box_distances(ends[:, 0], ends[:, 1],
                                           rotations[b], centers[b],
                                           halves[b])
        for j in range(ends.shape[0]):
            gaps[j] = min(gaps[j], distances[j] - radii[j])
    return gaps


@numba.njit(cache=True)
def sight_hits(eye, target, starts, ends, radii, skip):
    """Whether the segment from `eye` to `target` passes through one of the
    capsules (starts, ends, radii) not marked in `skip` (m,) bool."""
    for j in range(starts.shape[0]):
        if not skip[j] and closest_pair(
                eye, target, starts[j], ends[j])[0] < radii[j]:
            return True
    return False


@numba.njit(cache=True)
def _blocked(eye, targets, starts, ends, radii, skip):
    hit = np.zeros(targets.shape[0], dtype=np.bool_)
    for i in range(targets.shape[0]):
        hit[i] = sight_hits(eye, targets[i], starts, ends, radii, skip[i])
    return hit


def sight_blocked(eye, targets, capsules, skip=None):
    """For each target point (n, 3), whether the line of sight from `eye`
    passes through a capsule. `skip` (n, m) bool marks target-capsule pairs
    to ignore (a joint is never hidden by the limb it belongs to)."""
    if skip is None:
        skip = np.zeros((len(targets), len(capsules.radii)), dtype=bool)
    return _blocked(read_only(eye), read_only(targets), capsules.starts,
                    capsules.ends, capsules.radii, skip)


@numba.njit(cache=True)
def point_segment_distance(point, start, end):
    """Distance from a point to the segment [start, end] (3-vectors)."""
    ax, ay, az = end[0] - start[0], end[1] - start[1], end[2] - start[2]
    length = max(ax * ax + ay * ay + az * az, _EPS)
    ox, oy, oz = point[0] - start[0], point[1] - start[1], \
        point[2] - start[2]
    t = _clip((ox * ax + oy * ay + oz * az) / length)
    gx, gy, gz = ox - t * ax, oy - t * ay, oz - t * az
    return math.sqrt(gx * gx + gy * gy + gz * gz)


@numba.njit(cache=True)
def _point_distances(points, starts, ends, radii):
    distances = np.empty((points.shape[0], starts.shape[0]))
    for j in range(starts.shape[0]):
        for i in range(points.shape[0]):
            distances[i, j] = point_segment_distance(
                points[i], starts[j], ends[j]) - radii[j]
    return distances


def point_capsule_distances(points, capsules):
    """Surface distance (n, m) from each point to each capsule (the point
    projected onto each capsule's segment)."""
    return _point_distances(read_only(points), capsules.starts,
                            capsules.ends, capsules.radii)
