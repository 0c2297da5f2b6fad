"""Segment and capsule distances against closed forms and brute force."""

import unittest

import numpy as np

from cell.core.geometry import (
    capsule_clearance,
    point_capsule_distances,
    segment_box_distance,
    segment_distances,
    sight_blocked,
    tapered_closest_pair,
)
from cell.core.skeleton import Capsules


def _fine_minimum(function, grid, values):
    """The least value of a convex function of s in [0, 1]: its best sample
    (values at grid) refined by a ternary search between the samples on
    either side (60 steps, to 1e-14 of the interval)."""
    k = int(np.argmin(values))
    low, high = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    for _ in range(60):
        left, right = low + (high - low) / 3, high - (high - low) / 3
        if function(left) <= function(right):
            high = right
        else:
            low = left
    return min(values[k], function(0.5 * (low + high)))


class TestTaperedSegment(unittest.TestCase):
    def test_least_distance_less_margin_against_sampling(self):
        # The body segment's margin (its Z_d) runs linearly from z at p1
        # to w at q1: the point where distance - margin is least, against
        # 20001 samples along the segment.
        rng = np.random.default_rng(3)
        s_grid = np.linspace(0.0, 1.0, 20001)[:, None]
        for _ in range(100):
            p1, q1, p2, q2 = rng.uniform(-1, 1, (4, 3))
            z, w = rng.uniform(0.0, 0.8, 2)
            distance, s, t, margin = tapered_closest_pair(p1, q1, z, w, p2,
                                                          q2)
            points = p1 + s_grid * (q1 - p1)
            sampled = segment_distances(points, points, p2, q2) - \
                ((1 - s_grid[:, 0]) * z + s_grid[:, 0] * w)
            self.assertAlmostEqual(distance - margin, sampled.min(),
                                   delta=1e-4)
            self.assertAlmostEqual(margin, (1 - s) * z + s * w)
            # distance is from the point s to the point t of the other.
            gap = (p1 + s * (q1 - p1)) - (p2 + t * (q2 - p2))
            self.assertAlmostEqual(distance, np.linalg.norm(gap), places=9)

    def test_closed_form_against_a_fine_search(self):
        # The closed form's least distance - margin against the best of
        # 2001 samples refined by a ternary search, on random pairs and on
        # the cases its pieces single out: parallel segments, segments
        # that cross (the distance's kink at 0) and a point for the
        # second segment.
        rng = np.random.default_rng(4)
        grid = np.linspace(0.0, 1.0, 2001)
        for case in range(120):
            p1, q1, p2, q2 = rng.uniform(-1, 1, (4, 3))
            if case % 4 == 1:
                q2 = p2 + rng.uniform(-1, 1) * (q1 - p1)
            elif case % 4 == 2:
                p2 = p1 + rng.uniform(0, 1) * (q1 - p1)
                q2 = p2 + rng.uniform(-1, 1, 3)
            elif case % 4 == 3:
                q2 = p2.copy()
            z, w = rng.uniform(0.0, 0.8, 2)

            def less_margin(s):
                point = p1 + s * (q1 - p1)
                return float(segment_distances(point, point, p2, q2)) - \
                    ((1 - s) * z + s * w)
            points = p1 + grid[:, None] * (q1 - p1)
            values = segment_distances(points, points, p2, q2) - \
                ((1 - grid) * z + grid * w)
            fine = _fine_minimum(less_margin, grid, values)
            distance, s, t, margin = tapered_closest_pair(p1, q1, z, w, p2,
                                                          q2)
            self.assertAlmostEqual(distance - margin, fine, delta=1e-12)
            self.assertAlmostEqual(distance - margin, less_margin(s),
                                   delta=1e-12)

        # Equal margins: the plain closest pair.
        distance, s, t, margin = tapered_closest_pair(
            np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), 0.2, 0.2,
            np.array([0.5, 0.4, 0]), np.array([0.5, 0.4, 1.0]))
        self.assertAlmostEqual(distance, 0.4)
        self.assertAlmostEqual(s, 0.5)
        self.assertEqual(margin, 0.2)


class TestSegmentBox(unittest.TestCase):
    """segment_box_distance's closed form."""

    def test_closed_forms(self):
        R, centre, half = np.eye(3), np.zeros(3), np.array([0.5, 0.3, 0.1])
        # Above the top face, level: the height over it.
        self.assertAlmostEqual(segment_box_distance(
            np.array([-1.0, 0, 0.4]), np.array([1.0, 0, 0.4]), R, centre,
            half), 0.3)
        # Through the box: 0.
        self.assertEqual(segment_box_distance(
            np.array([0.0, 0, -1]), np.array([0.0, 0, 1]), R, centre, half),
            0.0)
        # Past a corner, the segment's nearest point inside it: a
        # segment from (1, 1, 0) to (1, -1, 0) passes the edge x = 0.5,
        # y in [-0.3, 0.3] at 0.5.
        self.assertAlmostEqual(segment_box_distance(
            np.array([1.0, 1, 0]), np.array([1.0, -1, 0]), R, centre, half),
            0.5)
        # Beyond a corner: the point (1, 1, 1) and the corner (0.5, 0.3,
        # 0.1).
        self.assertAlmostEqual(segment_box_distance(
            np.ones(3), np.ones(3) * 2, R, centre, half),
            np.linalg.norm([0.5, 0.7, 0.9]))

    def test_rotated_boxes_against_a_fine_search(self):
        # Against the best of 2001 samples refined by a ternary search (the
        # distance to a convex set is convex along a line).
        rng = np.random.default_rng(5)
        grid = np.linspace(0.0, 1.0, 2001)
        for case in range(120):
            angle = rng.uniform(0, 2 * np.pi)
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]],
                          [-axis[1], axis[0], 0]])
            R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
            centre = rng.uniform(-0.5, 0.5, 3)
            half = rng.uniform(0.01, 0.6, 3)
            p, q = rng.uniform(-1.5, 1.5, (2, 3))
            if case % 5 == 0:
                q = p + rng.uniform(-0.05, 0.05, 3)

            def distance(s):
                local = (p + s * (q - p) - centre) @ R
                return float(np.linalg.norm(np.maximum(
                    np.abs(local) - half, 0.0)))
            local = (p + grid[:, None] * (q - p) - centre) @ R
            values = np.linalg.norm(np.maximum(np.abs(local) - half, 0.0),
                                    axis=1)
            fine = _fine_minimum(distance, grid, values)
            self.assertAlmostEqual(segment_box_distance(p, q, R, centre, half),
                                   fine, delta=1e-12)


class TestSegmentDistances(unittest.TestCase):
    def test_closed_forms(self):
        # Crossing at right angles, 0.5 apart in z.
        self.assertAlmostEqual(float(segment_distances(
            np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]),
            np.array([0, -1.0, 0.5]), np.array([0, 1.0, 0.5]))), 0.5)
        # Parallel, overlapping: the gap between the lines.
        self.assertAlmostEqual(float(segment_distances(
            np.array([0.0, 0, 0]), np.array([2.0, 0, 0]),
            np.array([1.0, 0.3, 0]), np.array([3.0, 0.3, 0]))), 0.3)
        # Collinear, disjoint: end to end.
        self.assertAlmostEqual(float(segment_distances(
            np.array([0.0, 0, 0]), np.array([1.0, 0, 0]),
            np.array([1.5, 0, 0]), np.array([2.0, 0, 0]))), 0.5)
        # A point and a segment: the perpendicular.
        self.assertAlmostEqual(float(segment_distances(
            np.array([0.5, 0.4, 0]), np.array([0.5, 0.4, 0]),
            np.array([0.0, 0, 0]), np.array([1.0, 0, 0]))), 0.4)
        # Two points.
        self.assertAlmostEqual(float(segment_distances(
            np.zeros(3), np.zeros(3), np.ones(3), np.ones(3))), np.sqrt(3))

    def test_random_segments_against_sampling(self):
        rng = np.random.default_rng(0)
        for _ in range(100):
            p1, q1, p2, q2 = rng.normal(size=(4, 3))
            exact = float(segment_distances(p1, q1, p2, q2))
            s = np.linspace(0, 1, 401)[:, None]
            a = p1 + s * (q1 - p1)
            b = p2 + s * (q2 - p2)
            sampled = np.min(np.linalg.norm(a[:, None] - b[None], axis=2))
            self.assertLessEqual(exact, sampled + 1e-12)
            self.assertLess(sampled - exact, 1e-2)

    def test_broadcasts(self):
        p = np.zeros((4, 1, 3))
        q = np.ones((4, 1, 3))
        d = segment_distances(p, q, np.zeros((1, 5, 3)) + 2,
                              np.zeros((1, 5, 3)) + 3)
        self.assertEqual(d.shape, (4, 5))


class TestCapsules(unittest.TestCase):
    def test_clearance_of_two_capsules(self):
        a = Capsules(np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]),
                     np.array([0.1]))
        b = Capsules(np.array([[0.5, 1.0, 0]]), np.array([[0.5, 2.0, 0]]),
                     np.array([0.2]))
        clearance, pair = capsule_clearance(a, b)
        self.assertAlmostEqual(clearance, 1.0 - 0.1 - 0.2)
        self.assertEqual(pair, (0, 0))
        self.assertEqual(capsule_clearance(a, Capsules.none())[0], np.inf)

    def test_sight_lines(self):
        wall = Capsules(np.array([[1.0, -1, 0]]), np.array([[1.0, 1, 0]]),
                        np.array([0.05]))
        eye = np.zeros(3)
        targets = np.array([[2.0, 0, 0], [2.0, 0, 1.0], [0.5, 0, 0]])
        np.testing.assert_array_equal(sight_blocked(eye, targets, wall),
                                      [True, False, False])
        skip = np.array([[True], [False], [False]])
        np.testing.assert_array_equal(
            sight_blocked(eye, targets, wall, skip), [False, False, False])

    def test_point_capsule_distances(self):
        c = Capsules(np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 1]]),
                     np.array([0.1]))
        d = point_capsule_distances(np.array([[0.3, 0, 0.5], [0, 0, 1.5]]), c)
        np.testing.assert_allclose(d[:, 0], [0.2, 0.4])


if __name__ == "__main__":
    unittest.main()
