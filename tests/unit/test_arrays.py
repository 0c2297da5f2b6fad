"""read_only: one array type for the compiled kernels, whatever the caller
holds, so that a writable or Fortran-ordered argument does not compile a
kernel again."""

import unittest

import numpy as np

from cell.core.arrays import read_only
from cell.core.geometry import _blocked, sight_blocked
from cell.core.skeleton import Capsules


class TestReadOnly(unittest.TestCase):
    def test_a_read_only_c_array_is_passed_through(self):
        array = np.arange(6.0).reshape(2, 3)
        array.flags.writeable = False
        self.assertIs(read_only(array), array)

    def test_a_writable_array_becomes_a_read_only_view(self):
        array = np.arange(6.0).reshape(2, 3)
        view = read_only(array)
        self.assertFalse(view.flags.writeable)
        self.assertTrue(np.shares_memory(view, array))
        self.assertTrue(array.flags.writeable)   # the caller's is untouched

    def test_fortran_order_lists_and_ints_become_c_ordered_floats(self):
        for value in (np.asfortranarray(np.arange(6.0).reshape(2, 3)),
                      [[0, 1, 2], [3, 4, 5]], np.arange(6).reshape(2, 3)):
            array = read_only(value)
            self.assertTrue(array.flags.c_contiguous)
            self.assertEqual(array.dtype, np.float64)
            np.testing.assert_array_equal(array, np.arange(6.0).reshape(2, 3))

    def test_a_kernel_is_compiled_once_for_every_kind_of_caller(self):
        capsules = Capsules([[0.5, -0.1, 0.0]], [[0.5, 0.1, 0.0]], [0.05])
        targets = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
        frozen = targets.copy()
        frozen.flags.writeable = False
        np.testing.assert_array_equal(
            sight_blocked(np.zeros(3), targets, capsules), [True, False])
        compiled = len(_blocked.signatures)
        for eye, points in (([0.0, 0.0, 0.0], frozen),
                            (np.zeros(3), np.asfortranarray(targets))):
            np.testing.assert_array_equal(
                sight_blocked(eye, points, capsules), [True, False])
        self.assertEqual(len(_blocked.signatures), compiled)

if __name__ == "__main__":
    unittest.main()
