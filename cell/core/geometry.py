"""Vectorized segment and capsule distances: the true human-robot clearance
and the Kinects' lines of sight."""

import numpy as np

_EPS = 1e-12


def _unit_clip(x):
    return np.minimum(np.maximum(x, 0.0), 1.0)


def segment_distances(p1, q1, p2, q2):
    """Distances between segments [p1, q1] and [p2, q2] (arrays (..., 3),
    broadcast against each other), after Ericson, Real-Time Collision
    Detection §5.1.9, with the degenerate (point) cases handled."""
    return closest_points(p1, q1, p2, q2)[0]


def closest_points(p1, q1, p2, q2):
    """segment_distances with the closest points' parameters: (distance,
    s, t), the closest points being p1 + s (q1 - p1) and p2 + t (q2 - p2),
    s and t in [0, 1]."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...k,...k->...", d1, d1)
    e = np.einsum("...k,...k->...", d2, d2)
    f = np.einsum("...k,...k->...", d2, r)
    c = np.einsum("...k,...k->...", d1, r)
    b = np.einsum("...k,...k->...", d1, d2)
    a_safe = np.where(a > _EPS, a, 1.0)
    e_safe = np.where(e > _EPS, e, 1.0)
    denom = a * e - b * b
    parallel = denom <= _EPS * np.maximum(a * e, _EPS)
    s = np.where(parallel, 0.0,
                 _unit_clip((b * f - c * e) / np.where(parallel, 1.0, denom)))
    t = (b * s + f) / e_safe
    s = np.where(t < 0.0, _unit_clip(-c / a_safe),
                 np.where(t > 1.0, _unit_clip((b - c) / a_safe), s))
    t = _unit_clip(t)
    # Degenerate segments (points).
    first_point = a <= _EPS
    second_point = e <= _EPS
    s = np.where(first_point, 0.0,
                 np.where(second_point, _unit_clip(-c / a_safe), s))
    t = np.where(second_point, 0.0,
                 np.where(first_point, _unit_clip(f / e_safe), t))
    gap = (p1 + d1 * s[..., None]) - (p2 + d2 * t[..., None])
    return np.sqrt(np.einsum("...k,...k->...", gap, gap)), s, t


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
    a0, a1 = capsules_a.starts[:, None], capsules_a.ends[:, None]
    b0, b1 = capsules_b.starts[None], capsules_b.ends[None]
    distance, s, t = closest_points(a0, a1, b0, b1)
    d = distance - capsules_a.radii[:, None] - capsules_b.radii[None]
    i, j = np.unravel_index(np.argmin(d), d.shape)
    gap = (b0[0, j] + t[i, j] * (b1[0, j] - b0[0, j])) - \
        (a0[i, 0] + s[i, j] * (a1[i, 0] - a0[i, 0]))
    normal = gap / max(float(np.linalg.norm(gap)), 1e-12)
    return float(d[i, j]), (int(i), int(j)), float(t[i, j]), normal


def sight_blocked(eye, targets, capsules, skip=None):
    """For each target point (n, 3), whether the line of sight from `eye`
    passes through a capsule. `skip` (n, m) bool marks target-capsule pairs
    to ignore (a joint is never hidden by the limb it belongs to)."""
    if len(capsules.radii) == 0:
        return np.zeros(len(targets), dtype=bool)
    eye = np.broadcast_to(eye, targets.shape)
    d = segment_distances(eye[:, None], targets[:, None],
                          capsules.starts[None], capsules.ends[None])
    hit = d < capsules.radii[None]
    if skip is not None:
        hit &= ~skip
    return np.any(hit, axis=1)


def point_capsule_distances(points, capsules):
    """Surface distance (n, m) from each point to each capsule (the point
    projected onto each capsule's segment)."""
    starts, axes = capsules.starts[None], (capsules.ends - capsules.starts)[
        None]
    offsets = points[:, None] - starts
    lengths = np.einsum("...k,...k->...", axes, axes)
    t = _unit_clip(np.einsum("...k,...k->...", offsets, axes) /
                   np.maximum(lengths, _EPS))
    gap = offsets - t[..., None] * axes
    return np.sqrt(np.einsum("...k,...k->...", gap, gap)) - \
        capsules.radii[None]
