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

#: float64 machine epsilon (MATLAB's eps) and its square root (sim.avoid.vfh_plus.EPS, TOL).
EPS = 2.220446049250313e-16
TOL = 1.4901161193847656e-08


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
def primary_sector(th, S):
    """MATLAB's primary-histogram bin of the beam angle th (reference primary_sector): the
    largest k with ``centre(k) <= th``, -1 below ``centre(0)`` or above ``centre(S - 1)``."""
    if th > centre(S - 1, S):
        return -1
    k = -1
    for j in range(S):
        if centre(j, S) <= th:
            k = j
        else:
            break
    return k


@jit
def polar_density(ranges, angles, nb, range_max_m, distance_min_m, distance_max_m, rs_m, S, h):
    """Polar obstacle density into ``h`` (S,): each counted reading adds ``distance_max_m - r``
    to the sectors within ``asin(q)`` of its angle, ``q = rs_m / r`` capped at ``1 - EPS``, or
    with ``rs_m = 0`` to its primary-histogram sector, in beam order.

    A reading tests only the sectors around its angle (:func:`_enlarged`), not all S: the same
    test on every sector that can pass it, so the same sectors get the same additions in the
    same (beam) order, bit for bit; on BARN's 720 beams and 180 sectors this stage tested
    ~130,000 sectors per step when the field is within ``distance_max_m``."""
    for k in range(S):
        h[k] = 0.0
    for b in range(nb):
        r = ranges[b]
        if not _counts(r, range_max_m, distance_min_m, distance_max_m):
            continue
        th = angles[b]
        wgt = distance_max_m - r
        if rs_m == 0.0:
            k = primary_sector(th, S)
            if k >= 0:
                h[k] += wgt
            continue
        q = rs_m / r
        if q >= 1.0:
            q = 1.0 - EPS
        _enlarged(th, math.asin(q), wgt, S, h)


@jit
def _enlarged(th, enl, wgt, S, h):
    """Add ``wgt`` to every sector k with ``|wrap(centre(k) - th)| <= enl``: the reference's
    test, on the sectors where it could go either way. In index units, ``th`` sits at ``u =
    (th + pi) S / (2 pi) - 1/2`` (centre(k) = th at k = u) and the enlargement spans ``half =
    enl S / (2 pi)``; a sector more than ``half + 1`` from u (circularly) is more than ``enl + 2
    pi / S`` from th and one within ``half - 1`` less than ``enl - 2 pi / S``, both far beyond
    any rounding of these expressions (~1e-15 rad). So the candidates ``lo..hi`` (u -+ half,
    widened by one) are tested only at their three outermost indices on each side; those
    between pass for sure and get the addition untested. When the candidates cover the circle,
    every sector is tested."""
    half = enl * (S / TWO_PI)
    u = (th + PI) * (S / TWO_PI) - 0.5
    lo = int(math.floor(u - half)) - 1
    hi = int(math.ceil(u + half)) + 1
    if hi - lo + 1 >= S:
        _test_run(th, enl, wgt, S, h, 0, S - 1)
        return
    a = lo + 3  # lo + 3 > u - half + 1: surely inside, as is everything up to hi - 3
    b = hi - 3
    if a > b:  # a short run: test it all
        _test_run(th, enl, wgt, S, h, lo, hi)
        return
    _test_run(th, enl, wgt, S, h, lo, a - 1)
    _test_run(th, enl, wgt, S, h, b + 1, hi)
    # the sure ones, as at most two runs inside 0..S-1 (plain loops)
    if a < 0:
        a += S
        b += S
    if b < S:
        _add_run(wgt, h, a, b)
    elif a >= S:
        _add_run(wgt, h, a - S, b - S)
    else:
        _add_run(wgt, h, a, S - 1)
        _add_run(wgt, h, 0, b - S)


@jit
def _test_run(th, enl, wgt, S, h, j0, j1):
    """The reference's test and addition on the sectors j0..j1 (indices modulo S; the range
    holds each sector at most once)."""
    for j in range(j0, j1 + 1):
        k = j
        if k < 0:
            k += S
        elif k >= S:
            k -= S
        if abs(wrap(centre(k, S) - th)) <= enl:
            h[k] += wgt


@jit
def _add_run(wgt, h, k0, k1):
    """``h[k0..k1] += wgt`` (sectors inside the enlargement for sure)."""
    for k in range(k0, k1 + 1):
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
                   min_turning_radius_m, rs_m, S):
    """(phi_l, phi_r) [rad] of the turning circles (reference turning_limits): the first
    left-blocking reading's angle (theta >= 0; centre(S - 1) when none), the last right-blocking
    one's (theta <= 0; centre(0) when none); ``cr``, ``sr`` the beams' cos and sin."""
    reach = min_turning_radius_m + rs_m
    phi_l = centre(S - 1, S)
    phi_r = centre(0, S)
    found_l = False
    for b in range(nb):
        r = ranges[b]
        if not _counts(r, range_max_m, distance_min_m, distance_max_m):
            continue
        th = angles[b]
        x = r * cr[b]
        y = r * sr[b]
        if th >= 0.0 and not found_l:
            yl = y - min_turning_radius_m
            if math.sqrt(x * x + yl * yl) < reach:
                phi_l = th
                found_l = True
        if th <= 0.0:
            yr = y + min_turning_radius_m
            if math.sqrt(x * x + yr * yr) < reach:
                phi_r = th
    return phi_l, phi_r


@jit
def masked_free(blocked, S, phi_l, phi_r, free):
    """Free sectors of the masked histogram into ``free`` (S,) (centre in [phi_r, phi_l]);
    returns their number."""
    n = 0
    for k in range(S):
        c = centre(k, S)
        free[k] = (not blocked[k]) and c >= phi_r and c <= phi_l
        if free[k]:
            n += 1
    return n


@jit
def cost(a, target, prev, target_weight, current_weight, previous_weight):
    """MATLAB's cost of candidate a (reference cost), the same expression in the same order."""
    total = (target_weight + current_weight) + previous_weight
    return ((target_weight * abs(wrap(a - target)) + current_weight * abs(wrap(a - 0.0))
             + previous_weight * abs(wrap(a - prev))) / 3.0) * total


@jit
def candidate_free(a, free, S):
    """Whether candidate a counts (reference candidate_free): every sector among the one
    containing a and its two neighbours within TOL of the smallest distance is free."""
    k0 = sector_of(a, S)
    km = k0 - 1 if k0 > 0 else S - 1
    kq = k0 + 1 if k0 < S - 1 else 0
    d0 = abs(wrap(centre(k0, S) - a))
    dm = abs(wrap(centre(km, S) - a))
    dq = abs(wrap(centre(kq, S) - a))
    m = min(min(dm, d0), dq)
    if dm - m < TOL and not free[km]:
        return False
    if d0 - m < TOL and not free[k0]:
        return False
    if dq - m < TOL and not free[kq]:
        return False
    return True


@jit
def _visit(a, free, S, tgt, prev, target_weight, current_weight, previous_weight, best,
           lo_cost, pick):
    """One candidate of :func:`_sweep`: the lowest cost so far and the smallest angle within
    TOL of ``best``."""
    if candidate_free(a, free, S):
        cst = cost(a, tgt, prev, target_weight, current_weight, previous_weight)
        if cst < lo_cost:
            lo_cost = cst
        if cst - best < TOL and a < pick:
            pick = a
    return lo_cost, pick


@jit
def _sweep(free, S, tgt, prev, narrow_opening_rad, target_weight, current_weight,
           previous_weight, best):
    """Every candidate (runs in index order, not wrapping; then target, heading 0, previous):
    (the lowest cost, the smallest angle with cost within TOL of ``best``)."""
    alpha = TWO_PI / S
    lo_cost = INF
    pick = INF
    k = 0
    while k < S:
        if not free[k]:
            k += 1
            continue
        j = k
        while j + 1 < S and free[j + 1]:
            j += 1
        width = (j - k) * alpha
        lo = centre(k, S)
        hi = centre(j, S)
        if width < narrow_opening_rad:
            n_cand = 1
            a0 = lo + (hi - lo) * 0.5
        else:
            n_cand = 2
            a0 = lo + narrow_opening_rad * 0.5
        a1 = hi - narrow_opening_rad * 0.5
        for m in range(n_cand):
            lo_cost, pick = _visit(a0 if m == 0 else a1, free, S, tgt, prev, target_weight,
                                   current_weight, previous_weight, best, lo_cost, pick)
        k = j + 1
    for a in (tgt, 0.0, prev):
        lo_cost, pick = _visit(a, free, S, tgt, prev, target_weight, current_weight,
                               previous_weight, best, lo_cost, pick)
    return lo_cost, pick


@jit
def select_direction(free, S, n_free, target, prev, narrow_opening_rad, target_weight,
                     current_weight, previous_weight):
    """The steering direction [rad] from the masked free sectors (reference select_direction):
    among the candidates within TOL of the lowest cost the smallest angle; NaN when no sector
    is free. Two sweeps over the candidates: the lowest cost, then the pick."""
    if n_free == 0:
        return math.nan
    tgt = wrap(target)
    prv = wrap(prev)
    best, _ = _sweep(free, S, tgt, prv, narrow_opening_rad, target_weight, current_weight,
                     previous_weight, INF)
    if best == INF:
        return math.nan
    _, pick = _sweep(free, S, tgt, prv, narrow_opening_rad, target_weight, current_weight,
                     previous_weight, best)
    return pick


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
                                  distance_max_m, min_turning_radius_m, rs_m, S)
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
