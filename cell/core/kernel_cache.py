"""Where numba keeps the cell's compiled kernels: a folder named by a
digest of the package's sources.

numba checks a cached kernel only against the file that defines it, so a
kernel whose callee in another module changed (the separation monitor's
pair loop and the geometry it calls) would load its old machine code. A
folder per version of the sources cannot hold a stale kernel: a changed
file anywhere in the package is a new folder, compiled afresh. The
folders of versions no longer in use are removed, but for the last few
used (a checkout that goes back and forth between branches keeps
them)."""

import hashlib
import os
import pathlib
import shutil
import sys

# Kernel folders kept beside the one in use: the most recently used.
KEPT_VERSIONS = 2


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


def prune_kernel_caches(directory, keep=KEPT_VERSIONS):
    """Marks the kernel folder `directory` as just used and removes the
    other kernels-* folders beside it but for the `keep` last used (6-14
    MB each; a working tree makes one per change of its sources). Another
    process may be removing the same ones: what is gone already is not an
    error."""
    directory = pathlib.Path(directory)
    if directory.exists():
        os.utime(directory)
    if not directory.parent.is_dir():
        return
    others = []
    for path in directory.parent.glob("kernels-*"):
        try:
            if path != directory and path.is_dir():
                others.append((path.stat().st_mtime, path))
        except FileNotFoundError:
            continue
    others.sort(reverse=True)
    for _, path in others[keep:]:
        shutil.rmtree(path, ignore_errors=True)


def use_kernel_cache(package_root):
    """Points numba's cache at kernel_cache_dir (before the first kernel
    is declared, numba imported or not; the environment's NUMBA_CACHE_DIR
    too, so that the processes a run starts share it), and prunes the
    folders of old versions (prune_kernel_caches)."""
    directory = kernel_cache_dir(package_root)
    prune_kernel_caches(directory)
    os.environ["NUMBA_CACHE_DIR"] = directory
    numba = sys.modules.get("numba")
    if numba is not None:
        numba.config.CACHE_DIR = directory
    return directory
