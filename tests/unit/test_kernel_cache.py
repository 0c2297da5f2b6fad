"""The compiled kernels' cache folder follows the package's sources."""

import os
import pathlib
import tempfile
import unittest

import numba

import cell
from cell.core.kernel_cache import (
    kernel_cache_dir,
    prune_kernel_caches,
    source_digest,
)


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

    def test_old_versions_are_removed_but_the_last_used(self):
        # Five old versions, used one a minute, and the one in use, made
        # first: it stays (and is marked used now), with the two used
        # last; anything else in the folder is left alone.
        with tempfile.TemporaryDirectory() as folder:
            root = pathlib.Path(folder)
            current = root / "kernels-current"
            current.mkdir()
            os.utime(current, (1000.0, 1000.0))
            for k in range(5):
                old = root / f"kernels-old{k}"
                (old / "control").mkdir(parents=True)
                (old / "control" / "safety.nbi").write_bytes(b"x")
                os.utime(old, (2000.0 + 60 * k, 2000.0 + 60 * k))
            (root / "geometry.cpython-311.pyc").write_bytes(b"x")
            prune_kernel_caches(current, keep=2)
            self.assertEqual(
                sorted(p.name for p in root.iterdir()),
                ["geometry.cpython-311.pyc", "kernels-current",
                 "kernels-old3", "kernels-old4"])
            self.assertGreater(current.stat().st_mtime, 1e9)
            # A folder not made yet (the first run of a version): the one
            # used last is kept beside it. A missing parent is no error.
            prune_kernel_caches(root / "kernels-new", keep=1)
            self.assertEqual(sorted(p.name for p in root.iterdir()),
                             ["geometry.cpython-311.pyc", "kernels-current"])
            prune_kernel_caches(root / "missing" / "kernels-x")

    def test_the_cell_points_numba_there(self):
        root = pathlib.Path(cell.__file__).parent
        self.assertEqual(numba.config.CACHE_DIR, kernel_cache_dir(root))
        self.assertEqual(os.environ["NUMBA_CACHE_DIR"], kernel_cache_dir(root))


if __name__ == "__main__":
    unittest.main()
