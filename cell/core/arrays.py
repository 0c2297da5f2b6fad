"""The array arguments of the compiled kernels in one form.

numba compiles a kernel once for each combination of its arguments' types,
and a read-only array (the cell's values on its ports are frozen) is
another type than a writable one, C order another than Fortran's: every
combination a caller brings costs seconds of compilation on a fresh
install, for the same machine code. The kernels' Python wrappers pass the
arrays they only read through `read_only`, so that the cell, the tests
and the benchmarks meet one compiled kernel."""

import numpy as np


def read_only(array, dtype=float):
    """`array` as a read-only, C-ordered array of `dtype`: the array itself
    when it is one already, else a read-only view of it (of a C-ordered
    copy when it is not C-ordered or not of that dtype)."""
    array = np.ascontiguousarray(array, dtype=dtype)
    if array.flags.writeable:
        array = array.view()
        array.flags.writeable = False
    return array
