"""VFH+ (purevfh.sim.avoid.vfh_plus, ``vfh.variant = "vfh_plus"``) for one lane, bit for bit:
the polar density, the binary histogram with hysteresis, the turning-circle mask and the
direction selection, each the reference's expressions in the reference's order.

:func:`vfh_plus_lane` runs the four stages (the avoidance stage, :mod:`.avoidance`, calls it for
VFH+ lanes through :func:`vfh_plus_params`); ``*_batch`` run them for N lanes (tests). Parameters
carry their schema names (``vfh_plus.distance_min_m`` is ``distance_min_m``), as in the
reference.
"""

from __future__ import annotations

import math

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
def _counts(r, range_max_m, distance_min_m, distance_max_m):
    """A reading that counts: a return (< range_max, not NaN) within the distance limits."""
    return r < range_max_m and r >= distance_min_m and r <= distance_max_m


@jit
def polar_density(ranges, angles, nb, range_max_m, distance_min_m, distance_max_m, rs_m, S, h):
    """Polar obstacle density into ``h`` (S,): each counted reading adds ``distance_max_m - r``
    to the sectors within ``asin(min(1, rs_m / r))`` of its angle, in beam order."""
    for k in range(S):
        h[k] = 0.0
    for b in range(nb):
        r = ranges[b]
        if not _counts(r, range_max_m, distance_min_m, distance_max_m):
            continue
        enl = math.asin(min(rs_m / r, 1.0))
        th = angles[b]
        wgt = distance_max_m - r
        for k in range(S):
            if abs(wrap(centre(k, S) - th)) <= enl:
                h[k] += wgt


@jit
def binary_histogram(h, S, threshold_low, threshold_high, blocked):
    """Update the blocked sectors in place: ``h > threshold_high`` blocked, ``h <
    threshold_low`` free, else kept."""
    for k in range(S):
        if h[k] > threshold_high:
            blocked[k] = True
        elif h[k] < threshold_low:
            blocked[k] = False


@jit
def turning_limits(ranges, angles, cr, sr, nb, range_max_m, distance_min_m, distance_max_m,
                   min_turning_radius_m, rs_m):
    """(phi_l, phi_r) [rad] of the turning circles (reference turning_limits); ``cr``, ``sr``
    the beams' cos and sin."""
    reach = min_turning_radius_m + rs_m
    reach2 = reach * reach
    phi_l = PI
    phi_r = -PI
    for b in range(nb):
        r = ranges[b]
        if not _counts(r, range_max_m, distance_min_m, distance_max_m):
            continue
        th = angles[b]
        x = r * cr[b]
        y = r * sr[b]
        if th >= 0.0:
            yl = y - min_turning_radius_m
            if x * x + yl * yl < reach2 and th < phi_l:
                phi_l = th
        else:
            yr = y + min_turning_radius_m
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
def _cost(a, target, prev, target_weight, current_weight, previous_weight):
    return ((target_weight * abs(wrap(a - target)) + current_weight * abs(a))
            + previous_weight * abs(wrap(a - prev)))


@jit
def _better(cost, a, best_cost, best_a):
    return cost < best_cost or (cost == best_cost and a < best_a)


@jit
def select_direction(free, S, n_free, target, prev, narrow_opening_rad, target_weight,
                     current_weight, previous_weight):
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
            if width < narrow_opening_rad:
                a = wrap(lo + width * 0.5)
                cst = _cost(a, tgt, prev, target_weight, current_weight, previous_weight)
                if _better(cst, a, best_cost, best_a):
                    best_cost, best_a = cst, a
            else:
                hi = centre((k + n - 1) % S, S)
                a = wrap(lo + narrow_opening_rad * 0.5)
                cst = _cost(a, tgt, prev, target_weight, current_weight, previous_weight)
                if _better(cst, a, best_cost, best_a):
                    best_cost, best_a = cst, a
                a = wrap(hi - narrow_opening_rad * 0.5)
                cst = _cost(a, tgt, prev, target_weight, current_weight, previous_weight)
                if _better(cst, a, best_cost, best_a):
                    best_cost, best_a = cst, a
    for j in range(3):
        a = tgt if j == 0 else (0.0 if j == 1 else prev)
        if free[sector_of(a, S)]:
            cst = _cost(a, tgt, prev, target_weight, current_weight, previous_weight)
            if _better(cst, a, best_cost, best_a):
                best_cost, best_a = cst, a
    return best_a


@jit
def vfh_plus_lane(ranges, angles, cr, sr, nb, target, prev, S, range_max_m, radius_m,
                  distance_min_m, distance_max_m, safety_distance_m, min_turning_radius_m,
                  threshold_low, threshold_high, narrow_opening_rad, target_weight,
                  current_weight, previous_weight, h, blocked, free):
    """One VFH+ step of one lane: fills ``h``, updates ``blocked`` (the state), fills
    ``free``; returns the steering direction [rad] (NaN: none). The parameters are named as in
    the schema (sim.avoid.vfh_plus.PARAMS)."""
    rs_m = radius_m + safety_distance_m
    polar_density(ranges, angles, nb, range_max_m, distance_min_m, distance_max_m, rs_m, S, h)
    binary_histogram(h, S, threshold_low, threshold_high, blocked)
    phi_l, phi_r = turning_limits(ranges, angles, cr, sr, nb, range_max_m, distance_min_m,
                                  distance_max_m, min_turning_radius_m, rs_m)
    n_free = masked_free(blocked, S, phi_l, phi_r, free)
    return select_direction(free, S, n_free, target, prev, narrow_opening_rad, target_weight,
                            current_weight, previous_weight)


@jit
def vfh_plus_batch(ranges, angles, cr, sr, target, prev, blocked_prev, S, range_max_m, radius_m,
                   distance_min_m, distance_max_m, safety_distance_m, min_turning_radius_m,
                   threshold_low, threshold_high, narrow_opening_rad, target_weight,
                   current_weight, previous_weight, steer, h, blocked, free):
    """:func:`vfh_plus_lane` for N lanes (per-lane parameters (N,); ``cr``, ``sr`` the beams'
    cos and sin as NumPy computes them, like pack): writes ``steer`` (N,), ``h``, ``blocked``
    (from ``blocked_prev``) and ``free`` (N, S)."""
    nb = angles.shape[0]
    for i in range(ranges.shape[0]):
        blocked[i, :] = blocked_prev[i, :]
        steer[i] = vfh_plus_lane(
            ranges[i], angles, cr, sr, nb, target[i], prev[i], S, range_max_m[i], radius_m[i],
            distance_min_m[i], distance_max_m[i], safety_distance_m[i], min_turning_radius_m[i],
            threshold_low[i], threshold_high[i], narrow_opening_rad[i], target_weight[i],
            current_weight[i], previous_weight[i], h[i], blocked[i], free[i])


@jit
def vfh_plus_params(ranges, angles, cr, sr, nb, target, prev, S, p, h, blocked, free):
    """:func:`vfh_plus_lane` with the parameters read from the lane's row ``p`` (the avoidance
    stage's call, kernels.avoid.avoidance)."""
    return vfh_plus_lane(ranges, angles, cr, sr, nb, target, prev, S, p[P.sensor_range_max_m],
                         p[P.robot_radius_m], p[P.vfh_plus_distance_min_m],
                         p[P.vfh_plus_distance_max_m], p[P.vfh_plus_safety_distance_m],
                         p[P.vfh_plus_min_turning_radius_m], p[P.vfh_plus_threshold_low],
                         p[P.vfh_plus_threshold_high], p[P.vfh_plus_narrow_opening_rad],
                         p[P.vfh_plus_target_weight], p[P.vfh_plus_current_weight],
                         p[P.vfh_plus_previous_weight], h, blocked, free)
