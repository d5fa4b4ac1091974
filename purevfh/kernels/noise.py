"""Counter-based noise (purevfh.sim.noise), bit for bit: splitmix64 of (seed, step, index,
stream), uniform and normal numbers. The scan's normals (purevfh.sim.noise.paired_normal) need
no libm call and no branch (integer shifts, selects, fixed polynomials), so :func:`fill_pairs`
draws a list of Box-Muller pairs in one vectorised loop. The polynomial coefficients are the
reference's own constants (imported, so both engines use the same doubles)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from purevfh.sim.noise import ATANH_COEF, COS_COEF, LN2, PHI_UNIT, SIN_COEF, SQRT2

from .common import PI, jit

#: The per-beam normal and its parts: inlined at numba IR level into the caller's loop (LLVM
#: does not inline a function this long, and a call per beam keeps the loop scalar).
inline_jit = njit(cache=True, nogil=True, error_model="numpy", inline="always")

# splitmix64 constants (purevfh.sim.noise).
_G = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_U1 = np.uint64(1)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_TWO_M53 = 2.0**-53


@jit
def _mix(z):
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@jit
def hash_prefix(seed, step, key):
    """The part of the noise hash that does not depend on the beam index."""
    h = _mix(seed + (np.uint64(key) + _U1) * _G)
    return _mix(h + (np.uint64(step) + _U1) * _G)


@jit
def unit_from(prefix, index):
    h = _mix(prefix + (np.uint64(index) + _U1) * _G)
    return np.float64(h >> _S11) * _TWO_M53


@jit
def uniform01(seed, step, index, stream):
    return unit_from(hash_prefix(seed, step, stream << 2), index)


@jit
def normal(seed, step, index, stream):
    u1 = unit_from(hash_prefix(seed, step, (stream << 2) | 1), index)
    u2 = unit_from(hash_prefix(seed, step, (stream << 2) | 2), index)
    return math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * PI * u2)


_U0 = np.uint64(0)
_S1 = np.uint64(1)
_S2 = np.uint64(2)
_S3 = np.uint64(3)
_S9 = np.uint64(9)
_S53 = np.uint64(53)
_HALF_TURN = np.uint64(1 << 52)
_LOW53 = np.uint64((1 << 53) - 1)
_A = ATANH_COEF
_C = COS_COEF
_S = SIN_COEF


@inline_jit
def _shift_up(kn, sh, step):
    """One step of purevfh.sim.noise.log_unit's normalisation (a select, no branch)."""
    c = kn < (_S1 << np.uint64(54 - step))
    return (kn << np.uint64(step)) if c else kn, (sh + step) if c else sh


@inline_jit
def log_unit(k):
    """purevfh.sim.noise.log_unit: ln(k 2**-53) for k in [1, 2**53], the same operations."""
    sh = 0.0
    kn, sh = _shift_up(k, sh, 32)
    kn, sh = _shift_up(kn, sh, 16)
    kn, sh = _shift_up(kn, sh, 8)
    kn, sh = _shift_up(kn, sh, 4)
    kn, sh = _shift_up(kn, sh, 2)
    kn, sh = _shift_up(kn, sh, 1)
    m = np.float64(kn) * _TWO_M53
    big = m > SQRT2
    m = m * 0.5 if big else m
    e = (1.0 - sh) if big else -sh
    s = (m - 1.0) / (m + 1.0)
    x = s * s
    p = _A[0]
    p = p * x + _A[1]
    p = p * x + _A[2]
    p = p * x + _A[3]
    p = p * x + _A[4]
    p = p * x + _A[5]
    p = p * x + _A[6]
    p = p * x + _A[7]
    p = p * x + _A[8]
    p = p * x + _A[9]
    p = p * x + _A[10]
    return e * LN2 + 2.0 * s * p


@inline_jit
def quarter_turn(w):
    """The parts of purevfh.sim.noise.cos_turn that do not depend on q: the quadrant before q
    (v >> 53, 0..4), cos phi and sin phi."""
    v = w + _HALF_TURN
    phi = (np.float64(v & _LOW53) - 2.0**52) * PHI_UNIT
    x = phi * phi
    c = _C[0]
    c = c * x + _C[1]
    c = c * x + _C[2]
    c = c * x + _C[3]
    c = c * x + _C[4]
    c = c * x + _C[5]
    c = c * x + _C[6]
    c = c * x + _C[7]
    c = c * x + _C[8]
    t = _S[0]
    t = t * x + _S[1]
    t = t * x + _S[2]
    t = t * x + _S[3]
    t = t * x + _S[4]
    t = t * x + _S[5]
    t = t * x + _S[6]
    t = t * x + _S[7]
    t = t * x + _S[8]
    return v >> _S53, c, phi * t


@inline_jit
def in_quadrant(n, c, s):
    """cos(n pi/2 + phi) from c = cos phi, s = sin phi: c, -s, -c, s for n & 3 = 0, 1, 2, 3."""
    n = n & _S3
    val = c if (n & _S1) == _U0 else s
    return -val if ((n + _S1) & _S2) != _U0 else val


@inline_jit
def cos_turn(w, q):
    """purevfh.sim.noise.cos_turn: cos(2 pi w 2**-55 - q pi/2), the same operations."""
    n, c, s = quarter_turn(w)
    return in_quadrant(n - q, c, s)


@inline_jit
def pair_uniforms(p1, p2, j):
    """Pair ``j``'s uniforms as purevfh.sim.noise.paired_normal draws them: k in [1, 2**53]
    (u = k 2**-53) and w < 2**55 (theta = 2 pi w 2**-55), from hash_prefix p1, p2."""
    c = (np.uint64(j) + _U1) * _G
    return (_mix(p1 + c) >> _S11) + _U1, _mix(p2 + c) >> _S9


@inline_jit
def paired_normal_from(p1, p2, index):
    """purevfh.sim.noise.paired_normal for one index, given hash_prefix(seed, step, key) of
    sub-streams 1 (p1) and 2 (p2); branch-free."""
    i = np.uint64(index)
    k, w = pair_uniforms(p1, p2, i >> _S1)
    r = math.sqrt(-2.0 * log_unit(k))
    return r * cos_turn(w, i & _S1)


@jit
def fill_pairs(p1, p2, pairs, out):
    """out[2t], out[2t + 1] = paired_normal_from(p1, p2, i) for i = 2 pairs[t], 2 pairs[t] + 1:
    both outputs of Box-Muller pair ``pairs[t]`` from one log, sqrt and polynomial pair.
    Branch-free, so LLVM vectorises it over t."""
    for t in range(pairs.shape[0]):
        k, w = pair_uniforms(p1, p2, pairs[t])
        r = math.sqrt(-2.0 * log_unit(k))
        q, c, s = quarter_turn(w)
        out[2 * t] = r * in_quadrant(q, c, s)
        out[2 * t + 1] = r * in_quadrant(q - _U1, c, s)


@jit
def paired_normal(seed, step, index, stream):
    """purevfh.sim.noise.paired_normal for one (seed, step, index, stream)."""
    p1 = hash_prefix(seed, step, (stream << 2) | 1)
    p2 = hash_prefix(seed, step, (stream << 2) | 2)
    return paired_normal_from(p1, p2, index)
