"""hrc-cell: a Drake simulator and controller for a safe, responsive
human-robot collaborative assembly cell (Scimmi et al. 2021)."""

__version__ = "0.1.0"
