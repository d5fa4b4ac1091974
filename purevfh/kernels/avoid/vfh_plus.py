"""VFH+ (purevfh.sim.avoid.vfh_plus, ``vfh.variant = "vfh_plus"``) for one lane, bit for bit:
the polar density, the binary histogram with hysteresis, the turning-circle mask and the
direction selection, each the reference's expressions in the reference's order.

:func:`vfh_plus_lane` runs the four stages (the time loop calls it for VFH+ lanes through
:func:`vfh_plus_params`; the report's VFH keeps its own inlined stages and scratch);
``*_batch`` run them for N lanes (tests).
"""

from __future__ import annotations

import math

import numpy as np

from purevfh.kernels.common import INF, PI, TWO_PI, jit
from purevfh.kernels.layout import P


@jit
def wrap(a):
    """purevfh.sim.avoid.vfh_plus.wrap: one 2 pi added or subtracted into [-pi, pi)."""
    if a >= PI:
        return a - TWO_PI
    if a < -PI:
        return a + TWO_PI
    return a


@jit
def centre(k, S):
    """Centre angle of sector k [rad]: ``-pi + (2k + 1) (pi / S)``."""
    return -PI + (2.0 * k + 1.0) * (PI / S)


@jit
def sector_of(a, S):
    """The sector containing the wrapped angle a: ``floor((a + pi) / (2 pi / S))`` in 0..S-1."""
    k = math.floor((a + PI) / (TWO_PI / S))
    if k < 0.0:
        return 0
    if k > S - 1:
        return S - 1
    return int(k)


@jit
def _counts(r, rmax, dmin, dmax):
    """A reading that counts: a return (< range_max, not NaN) within the distance limits."""
    return r < rmax and r >= dmin and r <= dmax


@jit
def vfhp_scratch(S):
    """A lane's VFH+ buffers: density h (S,), blocked sectors (S,) (the state, all free) and
    masked free sectors (S,)."""
    return np.zeros(S), np.zeros(S, dtype=np.bool_), np.zeros(S, dtype=np.bool_)


@jit
def polar_density(ranges, angles, nb, rmax, dmin, dmax, rs, S, h):
    """Polar obstacle density into ``h`` (S,): each counted reading adds ``d_max - r`` to the
    sectors within ``asin(min(1, rs / r))`` of its angle, in beam order."""
    for k in range(S):
        h[k] = 0.0
    for b in range(nb):
        r = ranges[b]
        if not _counts(r, rmax, dmin, dmax):
            continue
        enl = math.asin(min(rs / r, 1.0))
        th = angles[b]
        wgt = dmax - r
        for k in range(S):
            if abs(wrap(centre(k, S) - th)) <= enl:
                h[k] += wgt


@jit
def binary_histogram(h, S, lo, hi, blocked):
    """Update the blocked sectors in place: ``h > hi`` blocked, ``h < lo`` free, else kept."""
    for k in range(S):
        if h[k] > hi:
            blocked[k] = True
        elif h[k] < lo:
            blocked[k] = False


@jit
def turning_limits(ranges, angles, cr, sr, nb, rmax, dmin, dmax, rmin, rs):
    """(phi_l, phi_r) [rad] of the turning circles (reference turning_limits); ``cr``, ``sr``
    the beams' cos and sin."""
    reach = rmin + rs
    reach2 = reach * reach
    phi_l = PI
    phi_r = -PI
    for b in range(nb):
        r = ranges[b]
        if not _counts(r, rmax, dmin, dmax):
            continue
        th = angles[b]
        x = r * cr[b]
        y = r * sr[b]
        if th >= 0.0:
            yl = y - rmin
            if x * x + yl * yl < reach2 and th < phi_l:
                phi_l = th
        else:
            yr = y + rmin
            if x * x + yr * yr < reach2 and th > phi_r:
                phi_r = th
    return phi_l, phi_r


@jit
def masked_free(blocked, S, phi_l, phi_r, free):
    """Free sectors of the masked histogram into ``free`` (S,); returns their number."""
    n = 0
    for k in range(S):
        c = centre(k, S)
        free[k] = (not blocked[k]) and c > phi_r and c < phi_l
        if free[k]:
            n += 1
    return n


@jit
def _cost(a, target, prev, wt, wc, wp):
    return (wt * abs(wrap(a - target)) + wc * abs(a)) + wp * abs(wrap(a - prev))


@jit
def _better(cost, a, best_cost, best_a):
    return cost < best_cost or (cost == best_cost and a < best_a)


@jit
def select_direction(free, S, n_free, target, prev, nr, wt, wc, wp):
    """The steering direction [rad] from the masked free sectors (reference select_direction):
    the lowest-cost candidate, ties to the smallest angle; NaN when no sector is free."""
    if n_free == 0:
        return math.nan
    alpha = TWO_PI / S
    tgt = wrap(target)
    best_cost = INF
    best_a = INF
    if n_free < S:
        for k in range(S):
            if not free[k] or free[(k - 1) % S]:
                continue  # not the start of a run
            n = 1
            while free[(k + n) % S]:
                n += 1
            width = (n - 1.0) * alpha
            lo = centre(k, S)
            if width < nr:
                a = wrap(lo + width * 0.5)
                cst = _cost(a, tgt, prev, wt, wc, wp)
                if _better(cst, a, best_cost, best_a):
                    best_cost, best_a = cst, a
            else:
                hi = centre((k + n - 1) % S, S)
                a = wrap(lo + nr * 0.5)
                cst = _cost(a, tgt, prev, wt, wc, wp)
                if _better(cst, a, best_cost, best_a):
                    best_cost, best_a = cst, a
                a = wrap(hi - nr * 0.5)
                cst = _cost(a, tgt, prev, wt, wc, wp)
                if _better(cst, a, best_cost, best_a):
                    best_cost, best_a = cst, a
    for j in range(3):
        a = tgt if j == 0 else (0.0 if j == 1 else prev)
        if free[sector_of(a, S)]:
            cst = _cost(a, tgt, prev, wt, wc, wp)
            if _better(cst, a, best_cost, best_a):
                best_cost, best_a = cst, a
    return best_a


@jit
def vfh_plus_lane(ranges, angles, cr, sr, nb, target, prev, S, rmax, radius, dmin, dmax,
                  safety, rmin, lo, hi, nr, wt, wc, wp, h, blocked, free):
    """One VFH+ step of one lane: fills ``h``, updates ``blocked`` (the state), fills
    ``free``; returns the steering direction [rad] (NaN: none)."""
    rs = radius + safety
    polar_density(ranges, angles, nb, rmax, dmin, dmax, rs, S, h)
    binary_histogram(h, S, lo, hi, blocked)
    phi_l, phi_r = turning_limits(ranges, angles, cr, sr, nb, rmax, dmin, dmax, rmin, rs)
    n_free = masked_free(blocked, S, phi_l, phi_r, free)
    return select_direction(free, S, n_free, target, prev, nr, wt, wc, wp)


@jit
def vfh_plus_batch(ranges, angles, cr, sr, target, prev, blocked_prev, S, rmax, radius, dmin,
                   dmax, safety, rmin, lo, hi, nr, wt, wc, wp, steer, h, blocked, free):
    """:func:`vfh_plus_lane` for N lanes (per-lane parameters (N,); ``cr``, ``sr`` the beams'
    cos and sin as NumPy computes them, like pack): writes ``steer`` (N,), ``h``, ``blocked``
    (from ``blocked_prev``) and ``free`` (N, S)."""
    nb = angles.shape[0]
    for i in range(ranges.shape[0]):
        blocked[i, :] = blocked_prev[i, :]
        steer[i] = vfh_plus_lane(ranges[i], angles, cr, sr, nb, target[i], prev[i], S,
                                 rmax[i], radius[i], dmin[i], dmax[i], safety[i], rmin[i],
                                 lo[i], hi[i], nr[i], wt[i], wc[i], wp[i], h[i], blocked[i],
                                 free[i])


@jit
def vfh_plus_params(ranges, angles, cr, sr, nb, target, prev, S, p, h, blocked, free):
    """:func:`vfh_plus_lane` with the parameters read from the lane's row ``p`` (the time
    loop's call: fewer arguments in the loop's code)."""
    return vfh_plus_lane(ranges, angles, cr, sr, nb, target, prev, S, p[P.sensor_range_max_m],
                         p[P.robot_radius_m], p[P.vfh_plus_distance_min_m],
                         p[P.vfh_plus_distance_max_m], p[P.vfh_plus_safety_distance_m],
                         p[P.vfh_plus_min_turning_radius_m], p[P.vfh_plus_threshold_low],
                         p[P.vfh_plus_threshold_high], p[P.vfh_plus_narrow_opening_rad],
                         p[P.vfh_plus_target_weight], p[P.vfh_plus_current_weight],
                         p[P.vfh_plus_previous_weight], h, blocked, free)
