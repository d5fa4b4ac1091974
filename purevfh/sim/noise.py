"""Counter-based (stateless) random numbers for batched simulation.

Why: a batch mixes lanes from many run configurations, and a lane must produce exactly the same
trajectory whether it is simulated alone, in a batch of 4000, or in the compiled fast path. A
stateful generator shared by the batch cannot guarantee that (its draws depend on how many other
lanes consumed numbers before). Here every random number is a pure function of the key

    (lane seed, step, index, stream)

so it is **deterministic** and **batch-independent**: the value for lane ``i`` depends only on
``seed[i]`` and never on which other lanes are in the batch, their order, or the batch size.

Algorithm (the compiled kernels in ``purevfh.kernels`` reproduce it bit for bit). All arithmetic
is on uint64 with wraparound (mod 2**64); ``mix`` is the splitmix64 finaliser::

    mix(z):  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9
             z = (z ^ (z >> 27)) * 0x94D049BB133111EB
             return z ^ (z >> 31)

    G   = 0x9E3779B97F4A7C15                      # splitmix64 increment (golden ratio)
    key = (stream << 2) | sub                     # sub = 0 for uniform01, 1 and 2 for normal
    h   = mix(seed + (key   + 1) * G)
    h   = mix(h    + (step  + 1) * G)
    h   = mix(h    + (index + 1) * G)
    u   = (h >> 11) * 2**-53                      # top 53 bits -> float64 in [0, 1)

Each stage is "the k-th output of a splitmix64 generator whose state is the previous hash".
Integers (``step``, ``index``, ``stream``) are reinterpreted as uint64 (two's complement), so
negative values are allowed but map to large counters. ``stream`` must be below ``2**62``.

Normal deviates use Box-Muller on two uniforms from sub-streams 1 and 2 of the same stream::

    z = sqrt(-2 ln(1 - u1)) * cos(2 pi u2)

(``1 - u1`` lies in ``(0, 1]``, so the logarithm is finite).
"""

from __future__ import annotations

import numpy as np

__all__ = ["normal", "uniform01"]

_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_MASK64 = (1 << 64) - 1
_TWO_POW_M53 = 2.0**-53


def _mix(z: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser on a uint64 array (wraparound arithmetic)."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _as_u64_scalar(v: int) -> np.uint64:
    return np.uint64(int(v) & _MASK64)


def _hash(seed, step: int, index, key: int) -> np.ndarray:
    seed = np.asarray(seed, dtype=np.uint64)
    index = np.asarray(index)
    if not np.issubdtype(index.dtype, np.integer):
        raise TypeError(f"index must be an integer array, got dtype {index.dtype}")
    idx = index.astype(np.int64).view(np.uint64) if index.dtype.kind == "i" else index
    idx = idx.astype(np.uint64)
    with np.errstate(over="ignore"):
        h = _mix(seed + (_as_u64_scalar(key) + np.uint64(1)) * _GAMMA)
        h = _mix(h + (_as_u64_scalar(step) + np.uint64(1)) * _GAMMA)
        h = h.reshape(h.shape + (1,) * idx.ndim)
        h = _mix(h + (idx + np.uint64(1)) * _GAMMA)
    return h


def _to_unit(h: np.ndarray) -> np.ndarray:
    return (h >> np.uint64(11)).astype(np.float64) * _TWO_POW_M53


def uniform01(seed, step: int, index, stream: int) -> np.ndarray:
    """Uniform float64 numbers in ``[0, 1)`` keyed by (seed, step, index, stream).

    ``seed``: uint64 array (N,); ``step``, ``stream``: ints; ``index``: int array (B,).
    Returns shape ``seed.shape + index.shape``, i.e. (N, B).
    """
    return _to_unit(_hash(seed, step, index, int(stream) << 2))


def normal(seed, step: int, index, stream: int) -> np.ndarray:
    """Standard normal float64 numbers keyed by (seed, step, index, stream); see ``uniform01``.

    Box-Muller on sub-streams 1 and 2 of ``stream`` (independent of ``uniform01(..., stream)``).
    """
    u1 = _to_unit(_hash(seed, step, index, (int(stream) << 2) | 1))
    u2 = _to_unit(_hash(seed, step, index, (int(stream) << 2) | 2))
    return np.sqrt(-2.0 * np.log1p(-u1)) * np.cos(2.0 * np.pi * u2)
