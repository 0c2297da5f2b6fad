"""The skeleton values: Kinect v2 indices, the optimized skeleton's joints
and bones, immutability and the plain-array form for logs."""

import unittest

import numpy as np

from cell.core.skeleton import (
    BONES,
    NUM_KINECT_JOINTS,
    UPPER_BODY,
    UPPER_BODY_BONES,
    BodyFrame,
    FusedSkeleton,
    JointType,
    Skeleton,
    TrackingState,
    body_capsules,
)


class TestSkeletonValues(unittest.TestCase):
    def test_kinect_sdk_indices(self):
        self.assertEqual(NUM_KINECT_JOINTS, 25)
        self.assertEqual(JointType.SpineBase, 0)
        self.assertEqual(JointType.HandRight, 11)
        self.assertEqual(JointType.SpineShoulder, 20)
        self.assertEqual(JointType.ThumbRight, 24)
        self.assertEqual([int(s) for s in TrackingState], [0, 1, 2])
        # The Kinect body is a tree: 24 bones over 25 joints.
        self.assertEqual(len(BONES), 24)
        self.assertEqual({j for bone in BONES for j in bone},
                         set(JointType))

    def test_optimized_skeleton_is_the_upper_body(self):
        self.assertEqual(len(UPPER_BODY), 15)
        self.assertEqual(len(UPPER_BODY_BONES), 14)   # a tree over 15

    def test_values_are_immutable(self):
        skeleton = Skeleton(np.zeros((25, 3)), 1.0)
        with self.assertRaises(ValueError):
            skeleton.positions[0, 0] = 1.0
        with self.assertRaises(ValueError):
            Skeleton(np.zeros((24, 3)))
        # The constructor copied its input.
        source = np.zeros((25, 3))
        frame = BodyFrame("m", source, np.zeros(25), 0.0, 0.0, True)
        source[0, 0] = 5.0
        self.assertEqual(frame.positions[0, 0], 0.0)

    def test_round_trip_through_plain_arrays(self):
        rng = np.random.default_rng(0)
        frame = BodyFrame("slave", rng.normal(size=(25, 3)),
                          rng.integers(0, 3, 25), 1.25, 1.2, True)
        again = BodyFrame.from_dict(frame.to_dict())
        np.testing.assert_array_equal(again.positions, frame.positions)
        np.testing.assert_array_equal(again.tracking, frame.tracking)
        self.assertEqual(again.sample_time, 1.25)
        fused = FusedSkeleton(rng.normal(size=(15, 3)), rng.uniform(size=15),
                              2.0, True, 2, 3)
        again = FusedSkeleton.from_dict(fused.to_dict())
        np.testing.assert_array_equal(again.positions, fused.positions)
        self.assertEqual((again.sources, again.rejected_nonfinite), (2, 3))

    def test_body_capsules_follow_the_joints(self):
        p = np.random.default_rng(1).normal(size=(25, 3))
        capsules = body_capsules(p)
        i = capsules.names.index("forearm_right")
        np.testing.assert_array_equal(capsules.starts[i],
                                      p[JointType.ElbowRight])
        np.testing.assert_array_equal(capsules.ends[i],
                                      p[JointType.WristRight])


if __name__ == "__main__":
    unittest.main()
