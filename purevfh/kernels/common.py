"""What every kernel module shares: the jit decorator, constants and the scalar helpers that
mirror a NumPy expression bit for bit (``np.mod``, ``np.clip``, ``geometry.length``)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Every kernel: compiled once and cached on disk, GIL released, IEEE division (x/0 = inf).
jit = njit(cache=True, nogil=True, error_model="numpy")
#: A stage's dispatch (one per stage with an algorithm choice: it branches on the lane's
#: variant code and calls that variant's stage functions): inlined into the caller at numba IR
#: level, so the time loop's compiled code calls the hot stage functions itself, as if the
#: branch were written in the loop (a composing wrapper that is not inlined cost ~5-10 %).
stage = njit(cache=True, nogil=True, error_model="numpy")

PI = math.pi
TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
INF = math.inf


@jit
def npmod(x, y):
    """``np.mod(x, y)`` for float64 and ``y > 0`` (fmod plus NumPy's sign fix-up)."""
    if 0.0 < x < y:
        return x
    r = np.fmod(x, y)
    if r != 0.0:
        if r < 0.0:
            r += y
    else:
        r = 0.0
    return r


@jit
def clip(x, lo, hi):
    """np.clip for non-NaN scalars: minimum(maximum(x, lo), hi)."""
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@jit
def length(dx, dy):
    """purevfh.sim.geometry.length: sqrt(dx^2 + dy^2)."""
    return math.sqrt(dx * dx + dy * dy)

