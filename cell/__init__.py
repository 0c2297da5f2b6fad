"""hrc-cell: a Drake simulator and controller for a safe, responsive
human-robot collaborative assembly cell (Scimmi et al. 2021)."""

import pathlib

from cell.core.kernel_cache import use_kernel_cache

__version__ = "0.1.0"

use_kernel_cache(pathlib.Path(__file__).parent)
