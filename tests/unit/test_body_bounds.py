"""The bound on where each joint of the operator is, by hand: a joint
never tracked placed at its neighbour with the neighbour's Z_d plus the
longest its bone can be, along a chain too, and a joint briefly untracked
on its own estimate grown at the hand speed."""

import unittest

import numpy as np

from cell.control.body_bounds import joint_uncertainty, longest_bones
from cell.core.skeleton import UPPER_BODY, UPPER_BODY_BONES, JointType

J = JointType
U = {joint: i for i, joint in enumerate(UPPER_BODY)}


class TestJointUncertainty(unittest.TestCase):
    def test_the_bones_bound_a_joint_never_tracked(self):
        # A skeleton 0.3 m per joint along z (in UPPER_BODY order), every
        # joint at sigma 0.01 and tracked but the spine base, never
        # tracked (the forearms hide it): it is placed at the spine mid,
        # with the spine mid's Z_d plus the longest the bone between them
        # can be, by hand.
        n = len(UPPER_BODY)
        positions = np.zeros((n, 3))
        positions[:, 2] = 0.3 * np.arange(n)
        sigma = np.full(n, 0.01)
        untracked = np.zeros(n)
        untracked[U[J.SpineBase]] = np.inf
        bones = np.array(UPPER_BODY_BONES)
        longest = longest_bones(2.0)

        def bound():
            return joint_uncertainty(positions, sigma, untracked, bones,
                                     longest, 3.4, 2.0)
        centres, z = bound()
        spine = UPPER_BODY_BONES.index((U[J.SpineBase], U[J.SpineMid]))
        self.assertAlmostEqual(longest[spine], 0.144 * 2.0 * 1.1)
        self.assertAlmostEqual(z[U[J.SpineBase]], 3.4 * 0.01 + longest[spine])
        np.testing.assert_array_equal(centres[U[J.SpineBase]],
                                      positions[U[J.SpineMid]])
        self.assertAlmostEqual(z[U[J.SpineMid]], 3.4 * 0.01)
        np.testing.assert_array_equal(centres[U[J.SpineMid]],
                                      positions[U[J.SpineMid]])
        # Briefly untracked: its own estimate, grown at 2 m/s.
        untracked[U[J.SpineBase]] = 0.05
        centres, z = bound()
        self.assertAlmostEqual(z[U[J.SpineBase]], 3.4 * 0.01 + 0.1)
        np.testing.assert_array_equal(centres[U[J.SpineBase]],
                                      positions[U[J.SpineBase]])
        # Two in a row never tracked: the bound passes along the chain.
        untracked[[U[J.HandRight], U[J.HandTipRight]]] = np.inf
        centres, z = bound()
        hand = UPPER_BODY_BONES.index((U[J.WristRight], U[J.HandRight]))
        tip = UPPER_BODY_BONES.index((U[J.HandRight], U[J.HandTipRight]))
        self.assertAlmostEqual(z[U[J.HandRight]],
                               3.4 * 0.01 + longest[hand])
        self.assertAlmostEqual(z[U[J.HandTipRight]],
                               z[U[J.HandRight]] + longest[tip])
        for joint in (J.HandRight, J.HandTipRight):
            np.testing.assert_array_equal(centres[U[joint]],
                                          positions[U[J.WristRight]])


if __name__ == "__main__":
    unittest.main()
