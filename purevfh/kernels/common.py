"""What every kernel module shares: the jit decorator, constants and the scalar helpers that
mirror a NumPy expression bit for bit (``np.mod``, ``np.clip``, ``geometry.length``)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Every kernel: compiled once and cached on disk, GIL released, IEEE division (x/0 = inf).
jit = njit(cache=True, nogil=True, error_model="numpy")
#: A stage's dispatch (one per stage with an algorithm choice: it branches on the lane's
#: variant code and calls that variant's stage functions): compiled without numba's reference
#: counting (``_nrt=False``), so it borrows the loop's arrays. A jitted function increfs every
#: array argument on entry and decrefs it on exit; the avoidance dispatch's ~30 array arguments
#: cost ~56 atomic operations per step, ~20 % of the loop's speed (measured on ``purevfh
#: bench``; inlining at numba IR level, ``inline="always"``, costs the same in copies). Such a
#: function cannot allocate (numba refuses ``np.zeros`` in it when compiling): a variant
#: allocates its buffers once per lane (e.g. kernels.avoid.avoidance.lane_buffers).
stage = njit(cache=True, nogil=True, error_model="numpy", _nrt=False)
#: A hot kernel the loop calls every step with its scratch arrays (the ray casts and the
#: clearance of kernels.geometry): compiled like :data:`stage`, without reference counting, so
#: a call and the views it slices (``c[lo:]`` per circle) cost no atomic increments; ~5-8 % of
#: the standard scenario's loop, measured side by side. It cannot allocate either.
borrow = njit(cache=True, nogil=True, error_model="numpy", _nrt=False)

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

