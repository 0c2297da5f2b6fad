"""Where numba keeps the cell's compiled kernels: a folder named by a
digest of the package's sources.

numba checks a cached kernel only against the file that defines it, so a
kernel whose callee in another module changed (the separation monitor's
pair loop and the geometry it calls) would load its old machine code. A
folder per version of the sources cannot hold a stale kernel: a changed
file anywhere in the package is a new folder, compiled afresh."""

import hashlib
import os
import pathlib
import sys


def source_digest(package_root):
    """A short digest of every Python source under `package_root`, their
    paths and contents."""
    root = pathlib.Path(package_root)
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def kernel_cache_dir(package_root):
    """The cache folder for the sources under `package_root`: in the
    package's own __pycache__ (where numba keeps them by default), or in
    the user's cache folder where the package cannot be written to."""
    name = f"kernels-{source_digest(package_root)}"
    pycache = pathlib.Path(package_root) / "__pycache__"
    if os.access(pycache if pycache.exists() else package_root, os.W_OK):
        return str(pycache / name)
    user = os.environ.get("XDG_CACHE_HOME") or os.path.join(
        os.path.expanduser("~"), ".cache")
    return os.path.join(user, "hrc-cell", name)


def use_kernel_cache(package_root):
    """Points numba's cache at kernel_cache_dir (before the first kernel
    is declared, numba imported or not; the environment's NUMBA_CACHE_DIR
    too, so that the processes a run starts share it)."""
    directory = kernel_cache_dir(package_root)
    os.environ["NUMBA_CACHE_DIR"] = directory
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.config.CACHE_DIR = directory
    return directory
