"""The compiled kernels' cache folder follows the package's sources."""

import os
import pathlib
import tempfile
import unittest

import numba

import cell
from cell.core.kernel_cache import kernel_cache_dir, source_digest


class TestKernelCache(unittest.TestCase):
    def test_a_changed_callee_is_a_new_folder(self):
        # numba checks a kernel only against its own file: a change to a
        # function it calls from another module must change the folder.
        with tempfile.TemporaryDirectory() as folder:
            root = pathlib.Path(folder)
            (root / "core").mkdir()
            (root / "control.py").write_text("from core.geometry import f\n")
            (root / "core" / "geometry.py").write_text("def f(): return 1\n")
            before = source_digest(root)
            self.assertEqual(source_digest(root), before)
            (root / "core" / "geometry.py").write_text("def f(): return 2\n")
            changed = source_digest(root)
            self.assertNotEqual(changed, before)
            # A file renamed, same text: another version of the sources.
            (root / "core" / "geometry.py").rename(root / "core" / "shapes.py")
            self.assertNotIn(source_digest(root), (before, changed))
            self.assertEqual(pathlib.Path(kernel_cache_dir(root)).name,
                             f"kernels-{source_digest(root)}")

    def test_the_cell_points_numba_there(self):
        root = pathlib.Path(cell.__file__).parent
        self.assertEqual(numba.config.CACHE_DIR, kernel_cache_dir(root))
        self.assertEqual(os.environ["NUMBA_CACHE_DIR"], kernel_cache_dir(root))


if __name__ == "__main__":
    unittest.main()
