"""Discrete state in Drake's own C++ for the station's per-step parts: a
state that takes its input every period and has a default, so that a
stateless SymbolicVectorSystem computing the next value from it runs as
a discrete system without Python (a SymbolicVectorSystem's own state
starts at zero, and an arm's reference at zero would drive the arm
there)."""

import numpy as np
from pydrake.systems.primitives import AffineSystem


def discrete_hold(period, initial, name):
    """A discrete AffineSystem x <- u every `period` [s], y = x, at
    `initial` by default (its arithmetic passes u through unchanged)."""
    initial = np.asarray(initial, dtype=float)
    size = initial.size
    hold = AffineSystem(A=np.zeros((size, size)), B=np.eye(size),
                        f0=np.zeros(size), C=np.eye(size),
                        D=np.zeros((size, size)), y0=np.zeros(size),
                        time_period=period)
    hold.configure_default_state(initial)
    hold.set_name(name)
    return hold
