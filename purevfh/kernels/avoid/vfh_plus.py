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

import numpy as np
from numba import njit

from purevfh.kernels.common import HALF_PI, INF, PI, TWO_PI, jit
from purevfh.kernels.layout import P

#: :data:`purevfh.kernels.common.jit` inlined into its caller at numba IR level: for
#: :func:`sure_run`, whose (int, int, bool) return left :func:`polar_density` ~10 % slower as a
#: call (measured side by side on BARN scans); scalars only, so no array copies.
jit_inline = njit(cache=True, nogil=True, error_model="numpy", inline="always")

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


#: Coefficients c0..c4 of the odd polynomial ``x + x^3 (c0 + c1 y + ... + c4 y^4)``, ``y = x^2``,
#: that :func:`asin_approx` evaluates for ``0 <= x <= 1/2``: a minimax-style fit (Lawson
#: iterations on 600 Chebyshev nodes) of ``(asin(x) - x) / x^3`` weighted by ``x^3``, i.e. of
#: the absolute error; its largest error on [0, 1/2] is ~1.5e-9 rad.
ASIN_C = (0.1666682152985322, 0.07493077179914759, 0.04570778761770333, 0.023142284356105793,
          0.04376304103742734)
#: Bound [rad] on ``|asin_approx(q) - math.asin(q)|`` for ``0 <= q <= 1 - EPS``: ~3x the largest
#: error measured on a dense grid (~3.1e-9 above q = 1/2, where the identity doubles the
#: polynomial's error; tests/test_vfh_plus.py checks the bound, grid spacing included).
ASIN_APPROX_ERR_RAD = 1e-8
#: How far [rad] an enlargement's edge must clear every sector centre for
#: :func:`polar_density` to decide the sectors from :func:`asin_approx` (100 x
#: :data:`ASIN_APPROX_ERR_RAD`; the reference's own rounding is ~1e-14 rad). Closer, the exact
#: arcsine and the reference's test decide (:func:`_enlarged`): on BARN's 180 sectors about one
#: reading in 10,000.
EDGE_MARGIN_RAD = 1e-6


@jit
def _asin_poly(x):
    """The odd polynomial of :data:`ASIN_C` (``asin(x)`` within ~1.5e-9 for ``|x| <= 1/2``), in
    Estrin's order (two independent halves: a shorter dependency chain than Horner's, ~4 % of
    :func:`polar_density` on BARN, measured)."""
    y = x * x
    y2 = y * y
    c0, c1, c2, c3, c4 = ASIN_C
    return x + x * y * ((c0 + c1 * y) + y2 * ((c2 + c3 * y) + y2 * c4))


@jit
def asin_approx(q):
    """``asin(q)`` within :data:`ASIN_APPROX_ERR_RAD` for ``0 <= q <= 1 - EPS`` without libm:
    the polynomial up to ``q = 1/2``, above it ``pi/2 - 2 asin(sqrt((1 - q) / 2))`` (its
    argument <= 1/2; ``1 - q`` and the halving are exact there), so the error stays bounded up
    to ``q -> 1`` where asin's slope is unbounded. Only decides sectors clear of the edges by
    :data:`EDGE_MARGIN_RAD` (:func:`polar_density`); never added anywhere."""
    if q <= 0.5:
        return _asin_poly(q)
    return HALF_PI - 2.0 * _asin_poly(math.sqrt((1.0 - q) * 0.5))


@jit
def polar_density(ranges, angles, nb, range_max_m, distance_min_m, distance_max_m, rs_m, S, h):
    """Polar obstacle density into ``h`` (S,): each counted reading adds ``distance_max_m - r``
    to the sectors within ``asin(q)`` of its angle, ``q = rs_m / r`` capped at ``1 - EPS``, or
    with ``rs_m = 0`` to its primary-histogram sector, in beam order.

    The same sectors get the same additions in the same (beam) order as the reference's test
    ``|wrap(centre(k) - th)| <= asin(q)`` on every sector, bit for bit, without testing them: a
    reading's sectors are the run :func:`sure_run` decides from :func:`asin_approx`, added
    untested; only a reading whose enlargement edge lies within :data:`EDGE_MARGIN_RAD` of a
    sector centre (on BARN about one in 10,000) takes libm's arcsine and the reference's test at
    the edges (:func:`_enlarged`). On BARN's 720 beams and 180 sectors: testing all 180 sectors
    per reading cost ~130,000 tests per step, the edge tests and a libm arcsine per reading
    ~20 us per call, this ~10 us (tests/test_vfh_plus.py and the README's Speed section)."""
    for k in range(S):
        h[k] = 0.0
    scale = S / TWO_PI  # [sectors / rad]
    margin = EDGE_MARGIN_RAD * scale  # [sectors]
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
        j0, j1, sure = sure_run(th, q, scale, margin)
        if sure:
            _add_wrapped(wgt, h, j0, j1, S)
        else:
            _enlarged(th, math.asin(q), wgt, S, h)


@jit_inline
def sure_run(th, q, scale, margin):
    """``(j0, j1, True)`` when the sectors ``k = j mod S``, ``j = j0..j1``, are exactly those
    the reference's test ``|wrap(centre(k) - th)| <= asin(q)`` passes, decided without libm;
    ``(0, -1, False)`` when this cannot decide (``scale = S / (2 pi)``, ``margin =
    EDGE_MARGIN_RAD * scale``).

    Why: in index units ``th`` sits at ``u = (th + pi) S / (2 pi) - 1/2`` (centre(k) = th at k =
    u) and the enlargement spans ``half = asin(q) S / (2 pi)``; the test passes at k iff k's
    circular index distance to u is at most ``half``, up to the rounding of the reference's
    expressions and of libm's asin (~1e-14 rad: a few roundings of angles <= 3 pi). With
    ``half`` from :func:`asin_approx` (off by at most :data:`ASIN_APPROX_ERR_RAD`) and u, u -+
    half computed here (~1e-15 rad more), an integer j at least ``margin`` (1e-6 rad: 100 times
    the arcsine's bound, ~1e8 times the rounding) from both edges ``u -+ half`` passes iff it
    lies between them. When both edges clear their nearest integer by more than ``margin``,
    every sector is decided: the run ``floor(u - half) + 1 .. floor(u + half)`` (at most S/2 + 1
    sectors, ``half <= S/4``, so each once). Undecided: an edge within ``margin``, ``q <= 0``
    (the bound holds for ``0 <= q <= 1 - EPS``), ``th`` outside ``[-pi, pi]`` or NaN (the
    circular reading of the reference's single wrap)."""
    half = asin_approx(q) * scale
    u = (th + PI) * scale - 0.5
    x0 = u - half
    x1 = u + half
    fl0 = math.floor(x0)
    fl1 = math.floor(x1)
    f0 = x0 - fl0  # exact: the fraction of x0
    f1 = x1 - fl1
    if (q > 0.0 and f0 > margin and f0 < 1.0 - margin and f1 > margin and f1 < 1.0 - margin
            and -PI <= th <= PI):
        return int(fl0) + 1, int(fl1), True
    return 0, -1, False


@jit
def _add_wrapped(wgt, h, j0, j1, S):
    """``h[k] += wgt`` for the sectors ``k = j mod S``, ``j = j0..j1`` (``-S < j0``, ``j1 < 2S``,
    fewer than S of them)."""
    if j1 < j0:
        return
    if j0 < 0:
        j0 += S
        j1 += S
    elif j0 >= S:
        j0 -= S
        j1 -= S
    if j1 < S:
        _add_run(wgt, h, j0, j1)
    else:
        _add_run(wgt, h, j0, S - 1)
        _add_run(wgt, h, 0, j1 - S)


@jit
def _enlarged(th, enl, wgt, S, h):
    """Add ``wgt`` to every sector k with ``|wrap(centre(k) - th)| <= enl``: the reference's
    test, on the sectors where it could go either way (:func:`polar_density`'s way for the
    readings :func:`sure_run` cannot decide, with libm's ``enl = asin(q)``). In index units,
    ``th`` sits at ``u = (th + pi) S / (2 pi) - 1/2`` (centre(k) = th at k = u) and the
    enlargement spans ``half = enl S / (2 pi)``; a sector more than ``half + 1`` from u
    (circularly) is more than ``enl + 2 pi / S`` from th and one within ``half - 1`` less than
    ``enl - 2 pi / S``, both far beyond any rounding of these expressions (~1e-15 rad). So the
    candidates ``lo..hi`` (u -+ half, widened by one) are tested only at their three outermost
    indices on each side; those between pass for sure and get the addition untested. When the
    candidates cover the circle, every sector is tested."""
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
    """``h[k0..k1] += wgt`` (sectors inside the enlargement for sure; ``0 <= k0``, ``k1 <
    len(h)``). Unsigned indices: numba then skips its negative-index wrap-around on each access
    and LLVM vectorises the loop (half the time of signed indices on BARN's runs of ~23 sectors,
    measured)."""
    if k1 < k0:
        return
    for k in range(np.uint64(k0), np.uint64(k1 + 1)):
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
