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

(``1 - u1`` lies in ``(0, 1]``, so the logarithm is finite). ``normal`` serves the few draws per
step of the pose noise (:mod:`purevfh.sim.localization`).

The scan's range noise draws one normal per beam; :func:`paired_normal` makes those cheap in the
compiled kernel (one pair of uniforms, one logarithm and one square root per two beams, no libm
call, no branch, so the kernel's loop over beams vectorises) and is still exact Box-Muller.
Index ``i`` takes its pair of 64-bit hashes from index ``j = i >> 1`` (sub-streams 1 and 2)::

    k  = (h1 >> 11) + 1                           # u = k 2**-53 in (0, 1], uniform
    w  = h2 >> 9                                  # theta = 2 pi w 2**-55 in [0, 2 pi)
    r  = sqrt(-2 ln u)
    z  = r cos(theta)  for even i,   r sin(theta) = r cos(theta - pi/2)  for odd i

so beams ``2j`` and ``2j + 1`` get both (independent) outputs of one Box-Muller pair. The
logarithm and the cosine are evaluated with integer and IEEE float64 operations only, in a
fixed order that the kernel repeats, so both engines give the same bits:

* ``ln u``: ``k`` is shifted left until its top bit is bit 53 (a branch-free binary search of
  6 steps, ``sh`` bits in all), so ``m = k' 2**-53`` is in ``[1, 2)`` exactly and
  ``u = m 2**-sh``; with ``m > sqrt 2`` halved (``e = 1 - sh``, else ``e = -sh``),
  ``ln u = e ln 2 + 2 atanh(s)``, ``s = (m - 1) / (m + 1)``, ``|s| <= 0.1716``, and
  ``atanh(s) = s (1 + s^2/3 + ... + s^20/21)`` (the first omitted term is below 1e-18
  relative).
* ``cos(theta - q pi/2)`` (``q`` = 0 or 1, the index's parity): ``v = w + 2**52``, quadrant
  ``n = ((v >> 53) - q) & 3`` and ``phi = ((v & (2**53 - 1)) - 2**52) pi 2**-54`` in
  ``[-pi/4, pi/4)``; ``cos phi`` and ``sin phi`` by their Taylor series to ``phi^16`` and
  ``phi^17`` (first omitted terms below 1e-17); the value is ``cos phi, -sin phi, -cos phi,
  sin phi`` for ``n = 0, 1, 2, 3``.

Both agree with ``math.log`` and ``math.cos`` to a few units in the last place (the tests check
1e-15), so the numbers are the Box-Muller normals of the uniforms ``u`` and ``w 2**-55``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["normal", "paired_normal", "uniform01"]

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


#: atanh(s) / s = sum s^(2n) / (2n + 1), n = 0..10, highest first (Horner).
ATANH_COEF = tuple(1.0 / (2 * n + 1) for n in range(10, -1, -1))
#: cos(phi) = sum (-1)^n phi^(2n) / (2n)!, n = 0..8; sin(phi) / phi: (-1)^n / (2n + 1)!
COS_COEF = tuple((-1.0) ** n / math.factorial(2 * n) for n in range(8, -1, -1))
SIN_COEF = tuple((-1.0) ** n / math.factorial(2 * n + 1) for n in range(8, -1, -1))
SQRT2 = math.sqrt(2.0)
LN2 = math.log(2.0)
#: pi 2**-54: one unit of the angle's 53 low bits is (pi / 2) 2**-53 [rad]
PHI_UNIT = math.pi * 2.0**-54


def _horner(x: np.ndarray, coef: tuple[float, ...]) -> np.ndarray:
    p = np.full_like(x, coef[0])
    for c in coef[1:]:
        p = p * x + c
    return p


def log_unit(k: np.ndarray) -> np.ndarray:
    """``ln(k 2**-53)`` for uint64 ``k`` in ``[1, 2**53]`` with integer and float64 operations
    only (module docstring): the kernels repeat them in this order, bit for bit."""
    kn = k.astype(np.uint64)
    sh = np.zeros(kn.shape, dtype=np.float64)
    for step in (32, 16, 8, 4, 2, 1):  # normalise: top bit to bit 53
        c = kn < np.uint64(1 << (54 - step))
        kn = np.where(c, kn << np.uint64(step), kn)
        sh = np.where(c, sh + step, sh)
    m = kn.astype(np.float64) * 2.0**-53  # [1, 2), exact
    big = m > SQRT2
    m = np.where(big, m * 0.5, m)
    e = np.where(big, 1.0 - sh, -sh)
    s = (m - 1.0) / (m + 1.0)
    return e * LN2 + 2.0 * s * _horner(s * s, ATANH_COEF)


def cos_turn(w: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``cos(2 pi w 2**-55 - q pi / 2)`` for uint64 ``w < 2**55`` and ``q`` in {0, 1} (module
    docstring); integer and float64 operations only, repeated by the kernels bit for bit."""
    v = w + np.uint64(1 << 52)
    n = ((v >> np.uint64(53)) - q.astype(np.uint64)) & np.uint64(3)
    phi = ((v & np.uint64((1 << 53) - 1)).astype(np.float64) - 2.0**52) * PHI_UNIT
    p2 = phi * phi
    c = _horner(p2, COS_COEF)
    s = phi * _horner(p2, SIN_COEF)
    val = np.where((n & np.uint64(1)) == 0, c, s)
    neg = ((n + np.uint64(1)) & np.uint64(2)) != 0  # n = 1, 2
    return np.where(neg, -val, val)


def paired_normal(seed, step: int, index, stream: int) -> np.ndarray:
    """Standard normal float64 numbers keyed by (seed, step, index, stream), shape as
    ``uniform01``: indices ``2j`` and ``2j + 1`` are the two outputs of one Box-Muller pair
    (module docstring), evaluated without libm so the kernels vectorise it bit for bit.

    Independent of ``normal`` and ``uniform01`` of other streams; shares sub-streams 1 and 2 of
    ``stream`` with ``normal`` (do not draw both from one stream).
    """
    index = np.asarray(index)
    if not np.issubdtype(index.dtype, np.integer):
        raise TypeError(f"index must be an integer array, got dtype {index.dtype}")
    idx = index.astype(np.int64).view(np.uint64) if index.dtype.kind == "i" else index
    idx = idx.astype(np.uint64)
    pair = idx >> np.uint64(1)
    with np.errstate(over="ignore"):
        h1 = _hash(seed, step, pair, (int(stream) << 2) | 1)
        h2 = _hash(seed, step, pair, (int(stream) << 2) | 2)
        k = (h1 >> np.uint64(11)) + np.uint64(1)
    r = np.sqrt(-2.0 * log_unit(k))
    return r * cos_turn(h2 >> np.uint64(9), idx & np.uint64(1))
