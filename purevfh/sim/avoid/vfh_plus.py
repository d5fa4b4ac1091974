"""VFH+ (``vfh.variant = "vfh_plus"``) with the semantics of MATLAB's controllerVFH (Ulrich &
Borenstein 1998), batched over lanes, plus the single-robot object :class:`VFHPlus` and the
one-scan call :func:`controller_vfh` (MATLAB's ``steeringDir = vfh(ranges, angles, target)``).

What and why
------------
A second obstacle-avoidance variant beside the lab report's VFH (:mod:`.vfh`): no certainty
grid, obstacles enlarged by the robot radius and a safety distance, a binary histogram with
hysteresis, a mask from the robot's turning circles and a cost over candidate directions. Every
function handles ``N`` lanes at once; the compiled kernel (:mod:`purevfh.kernels.avoid.vfh_plus`)
follows each expression in the same order, so both engines give the same bits.

What was read: MathWorks' controllerVFH reference page
(https://uk.mathworks.com/help/nav/ref/controllervfh-system-object.html, "VFH+", "NaN when no
obstacle-free direction") and the structure of MATLAB's internal VectorFieldHistogramBase as the
third-party port hubernikus/fast_obstacle_avoidance reproduces it
(``fast_obstacle_avoidance/comparison/m_histogram_base.py`` and ``test_vfh_python_matlab.py`` at
commit 4c4f84ec9abf63e8f1250ceb62c727187daebf1a); nothing copied. docs/vfh_plus.md lists each
semantic with its source and the points where purevfh had differed (issue 25).

Steps (:func:`vfh_plus_step`)
-----------------------------
Sector centres ``c_k = -pi + (2k + 1) pi / S``, ``k = 0..S-1`` (MATLAB's ``linspace(-pi + pi/S,
pi - pi/S, S)``, written as this product so both engines get the same bits), ``alpha = 2 pi /
S``. A reading (range ``r`` at beam angle ``theta``) counts when it is a return (``r <
range_max_m``, finite) with ``distance_min_m <= r <= distance_max_m``; ``rs = R + S_d`` (robot
radius ``robot.radius_m`` plus ``safety_distance_m``).

1. ``polar_density``: each counted reading weighs ``distance_max_m - r``. With ``rs > 0`` it is
   spread over the sectors with ``|wrap(c_k - theta)| <= asin(q)``, ``q = rs / r`` capped at
   ``1 - eps`` (MATLAB's cap: a reading nearer than ``rs`` covers a half-turn minus about 2e-8
   rad, never a sector exactly ``pi/2`` away). With ``rs = 0`` MATLAB's primary histogram:
   the reading goes to the sector k with ``c_k <= theta < c_(k+1)`` (``histc`` over the
   centres; ``theta = c_(S-1)`` to the last sector); a reading outside ``[c_0, c_(S-1)]``,
   where MATLAB's ``histc`` returns bin 0 (no sector), is dropped. Sums in beam order.
2. ``binary_histogram``: blocked where ``h > threshold_high``, free where
   ``h < threshold_low``, else the previous step's state (initially free).
3. ``turning_limits`` + ``masked_free``: turning circles of radius ``R_min =
   min_turning_radius_m`` centred at ``(0, +R_min)`` (left) and ``(0, -R_min)`` (right). A
   counted reading at ``(x, y) = r (cos theta, sin theta)`` blocks the right side when its
   distance to the right centre is below ``R_min + rs`` and ``theta <= 0``, the left side when
   its distance to the left centre is and ``theta >= 0`` (a reading at exactly 0 blocks both).
   ``phi_r`` is the angle of the last right-blocking reading in scan order (``c_0`` when none),
   ``phi_l`` that of the first left-blocking one (``c_(S-1)`` when none); for a scan in
   ascending angle order, the blocking readings nearest the heading. Sector k is free when it
   is free in the binary histogram and ``phi_r <= c_k <= phi_l`` (MATLAB masks ``c_k < phi_r``
   and ``c_k > phi_l``: the bound itself stays free).
4. ``select_direction``: the free runs of the masked histogram in index order; runs do not wrap
   around +-pi (a run ending at ``c_(S-1)`` and one starting at ``c_0`` are two runs, and a
   fully free histogram is one run from ``c_0`` to ``c_(S-1)``). A run from ``c_a`` to
   ``c_b`` has width ``(b - a) alpha``; narrower than ``narrow_opening_rad`` it gives its
   bisector ``c_a + (c_b - c_a) / 2``, else its edges moved inward, ``c_a +
   narrow_opening_rad / 2`` and ``c_b - narrow_opening_rad / 2``. Further candidates: the
   target (wrapped), the current heading 0 and the previous direction. A candidate counts when
   every sector whose centre is nearest to it (within ``sqrt(eps)`` of the smallest angular
   distance: both neighbours when it lies on a sector boundary, as the heading 0 does for even
   S) is free. Cost ``(target_weight |d(a, target)| + current_weight |d(a, 0)| +
   previous_weight |d(a, prev)|) / 3 * (sum of the weights)`` (``d`` the wrapped difference);
   among the candidates within ``sqrt(eps)`` of the lowest cost the smallest angle wins. NaN
   when no sector is free (MATLAB's "no obstacle-free direction").

The previous direction is MATLAB's: the robot-frame direction this lane returned last step
(not turned with the robot), 0 at the start. After a NaN step purevfh sets it to 0 (the
heading; the sources read do not show what MATLAB keeps then). In the time loop a NaN steering
direction means "blocked": the navigator stops and turns in place toward the target and the
recovery behaviour takes over (:mod:`purevfh.sim.navigate.navigator`).

The arcsine is libm's (``math.asin``), the one the compiled kernel calls: NumPy's SIMD
``arcsin`` differs from it in the last bit on AVX-512 machines.

Parameters carry their schema names (``vfh_plus.distance_min_m`` is ``distance_min_m`` here and
in the kernel, :data:`PARAMS`).

Shapes: ``N`` lanes, ``B`` beams, ``S`` sectors (``S >= 3``); ranges (N, B), beam angles (B,)
[rad, robot frame, in ``[-pi, pi]``], every parameter (N,) or a scalar; histograms (N, S).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["DEFAULTS", "EPS", "PARAMS", "TOL", "VFHPlus", "VFHPlusResult", "binary_histogram",
           "candidate_free", "controller_vfh", "cost", "enlargement", "masked_free", "next_prev",
           "polar_density", "primary_sector", "sector_centres", "sector_of", "select_direction",
           "turning_limits", "valid_readings", "vfh_plus_step", "wrap"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi
#: Machine epsilon of float64 (MATLAB's ``eps``): the enlargement's sine is capped at 1 - EPS.
EPS = float(np.finfo(np.float64).eps)
#: MATLAB's ``sqrt(eps)``: the tolerance for "nearest sector" and "lowest cost" ties.
TOL = math.sqrt(EPS)


def wrap(a):
    """Wrap angles [rad] in ``[-3 pi, 3 pi)`` to ``[-pi, pi)`` by adding or subtracting
    ``2 pi`` once (the same two expressions in the kernel)."""
    a = np.asarray(a, dtype=np.float64)
    return np.where(a >= _PI, a - _TWO_PI, np.where(a < -_PI, a + _TWO_PI, a))


def sector_centres(S: int) -> np.ndarray:
    """Sector centre angles ``-pi + (2k + 1) (pi / S)`` [rad] (S,)."""
    return -_PI + (2.0 * np.arange(S, dtype=np.float64) + 1.0) * (_PI / S)


def sector_of(a, S: int) -> np.ndarray:
    """The sector (int64) containing each wrapped angle ``a`` [rad]: ``floor((a + pi) / (2 pi /
    S))`` clipped to ``0..S-1`` (the density-ahead sector; the candidate check looks at its
    neighbours too, :func:`candidate_free`)."""
    k = np.floor((np.asarray(a, dtype=np.float64) + _PI) / (_TWO_PI / S))
    return np.clip(k, 0, S - 1).astype(np.int64)


def primary_sector(theta, S: int) -> np.ndarray:
    """MATLAB's primary-histogram bin (``histc`` over the centres) of beam angles ``theta``
    [rad] (B,): the k with ``c_k <= theta < c_(k+1)``, ``S - 1`` at ``theta = c_(S-1)``, -1
    (dropped) outside ``[c_0, c_(S-1)]``."""
    c = sector_centres(S)
    th = np.asarray(theta, dtype=np.float64)
    k = np.searchsorted(c, th, side="right") - 1
    return np.where(th > c[-1], -1, k).astype(np.int64)


def _lane(x, n: int) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), (n,)))


def valid_readings(ranges, range_max_m, distance_min_m, distance_max_m) -> np.ndarray:
    """Readings (N, B) bool that count: returns (finite, ``< range_max_m``) with
    ``distance_min_m <= r <= distance_max_m``."""
    r = np.asarray(ranges, dtype=np.float64)
    n = r.shape[0]
    with np.errstate(invalid="ignore"):
        return ((r < _lane(range_max_m, n)[:, None]) & (r >= _lane(distance_min_m, n)[:, None])
                & (r <= _lane(distance_max_m, n)[:, None]))


def enlargement(r, rs):
    """Enlargement half-angle ``asin(q)`` [rad], ``q = rs / r`` capped at ``1 - EPS``
    (MATLAB's cap), of readings ``r`` [m] with ``rs = R + S_d`` [m], by libm's asin (module
    docstring)."""
    q = np.asarray(rs, dtype=np.float64) / np.asarray(r, dtype=np.float64)
    q = np.where(q >= 1.0, 1.0 - EPS, q)
    flat = q.ravel()
    return np.fromiter(map(math.asin, flat.tolist()), np.float64, flat.size).reshape(q.shape)


def polar_density(ranges, angles, range_max_m, distance_min_m, distance_max_m, rs_m,
                  S: int) -> np.ndarray:
    """Polar obstacle density h (N, S): each counted reading adds ``distance_max_m - r`` to the
    sectors within its enlargement angle, or with ``rs_m = 0`` to its primary-histogram sector
    (module docstring, step 1), in beam order. ``rs_m`` = robot radius + safety distance [m]
    per lane."""
    r = np.asarray(ranges, dtype=np.float64)
    n = r.shape[0]
    th = np.asarray(angles, dtype=np.float64)
    valid = valid_readings(r, range_max_m, distance_min_m, distance_max_m)
    d_max = _lane(distance_max_m, n)
    rs = _lane(rs_m, n)
    primary = rs == 0.0
    prim_k = primary_sector(th, S)
    h = np.zeros((n, S))
    c = sector_centres(S)
    for b in np.flatnonzero(valid.any(axis=0)):
        ok = valid[:, b]
        rb = np.where(ok, r[:, b], 1.0)
        enl = enlargement(rb, np.where(primary, 1.0, rs))
        inside = (np.abs(wrap(c - th[b]))[None, :] <= enl[:, None]) & ~primary[:, None]
        if prim_k[b] >= 0:
            inside[:, prim_k[b]] |= primary
        h += np.where(inside & ok[:, None], (d_max - rb)[:, None], 0.0)
    return h


def binary_histogram(h, blocked_prev, threshold_low, threshold_high) -> np.ndarray:
    """Blocked sectors (N, S) bool: ``h > high`` blocked, ``h < low`` free, else the previous
    state ``blocked_prev`` (N, S)."""
    h = np.asarray(h, dtype=np.float64)
    n = h.shape[0]
    lo = _lane(threshold_low, n)[:, None]
    hi = _lane(threshold_high, n)[:, None]
    return np.where(h > hi, True, np.where(h < lo, False, blocked_prev))


def turning_limits(ranges, angles, valid, min_turning_radius_m, rs_m, S: int):
    """``(phi_l, phi_r)`` (N,) [rad]: the turning-circle limits of step 3 (module docstring):
    the first left-blocking reading's angle (``c_(S-1)`` when none), the last right-blocking
    one's (``c_0`` when none), in scan order."""
    r = np.asarray(ranges, dtype=np.float64)
    n, nb = r.shape
    th = np.asarray(angles, dtype=np.float64)
    rmin = _lane(min_turning_radius_m, n)[:, None]
    reach = rmin + _lane(rs_m, n)[:, None]
    c = sector_centres(S)
    with np.errstate(invalid="ignore"):
        x = r * np.cos(th)
        y = r * np.sin(th)
        yl = y - rmin
        yr = y + rmin
        left = valid & (np.sqrt(x * x + yl * yl) < reach) & (th >= 0.0)
        right = valid & (np.sqrt(x * x + yr * yr) < reach) & (th <= 0.0)
    first_l = np.argmax(left, axis=1)
    last_r = nb - 1 - np.argmax(right[:, ::-1], axis=1)
    phi_l = np.where(left.any(axis=1), th[first_l], c[-1])
    phi_r = np.where(right.any(axis=1), th[last_r], c[0])
    return phi_l, phi_r


def masked_free(blocked, phi_l, phi_r) -> np.ndarray:
    """Free sectors (N, S) of the masked histogram: free in the binary histogram and with
    centre in ``[phi_r, phi_l]`` (both bounds free, as MATLAB's)."""
    S = blocked.shape[1]
    c = sector_centres(S)[None, :]
    return ~blocked & (c >= np.asarray(phi_r)[:, None]) & (c <= np.asarray(phi_l)[:, None])


def cost(a, target, prev, target_weight, current_weight, previous_weight):
    """MATLAB's cost of candidates a [rad] (N, K): ``(target_weight |d(a, target)| +
    current_weight |d(a, 0)| + previous_weight |d(a, prev)|) / 3 * (the weights' sum)``, in
    this order (``d`` the wrapped difference)."""
    total = (target_weight + current_weight) + previous_weight
    return ((target_weight * np.abs(wrap(a - target)) + current_weight * np.abs(wrap(a - 0.0))
             + previous_weight * np.abs(wrap(a - prev))) / 3.0) * total


def candidate_free(a, free) -> np.ndarray:
    """Whether each candidate a [rad] (N, K) counts: every sector whose centre is within
    ``TOL`` of the smallest angular distance ``|wrap(c_k - a)|`` to it is free (on a sector
    boundary both neighbours). Only the sector containing a and its two neighbours can be
    nearest, so those three are checked."""
    S = free.shape[1]
    c = sector_centres(S)
    k0 = sector_of(a, S)
    ks = [(k0 - 1) % S, k0, (k0 + 1) % S]
    d = [np.abs(wrap(c[k] - a)) for k in ks]
    m = np.minimum(np.minimum(d[0], d[1]), d[2])
    ok = np.ones(np.shape(a), dtype=bool)
    for k, dk in zip(ks, d, strict=True):
        ok &= np.take_along_axis(free, k, axis=1) | ~(dk - m < TOL)
    return ok


def _runs(free):
    """Starts (N, S) bool of the free runs (not wrapping around +-pi) and each start's last
    sector (N, S) int64."""
    n, S = free.shape
    start = free & ~np.concatenate([np.zeros((n, 1), dtype=bool), free[:, :-1]], axis=1)
    idx = np.arange(S)
    nxt = np.minimum.accumulate(np.where(free, S, idx)[:, ::-1], axis=1)[:, ::-1]
    return start, np.maximum(nxt - 1, idx[None, :])


def select_direction(free, target_rel, prev_rel, narrow_opening_rad, target_weight,
                     current_weight, previous_weight) -> np.ndarray:
    """Steering direction (N,) [rad] from the masked free sectors (N, S), step 4 of the module
    docstring; NaN where no sector is free."""
    free = np.asarray(free, dtype=bool)
    n, S = free.shape
    alpha = _TWO_PI / S
    c = sector_centres(S)
    col = lambda v: _lane(v, n)[:, None]  # noqa: E731
    tgt, prev, nr = col(wrap(_lane(target_rel, n))), col(wrap(_lane(prev_rel, n))), \
        col(narrow_opening_rad)
    start, last = _runs(free)
    width = (last - np.arange(S)[None, :]).astype(np.float64) * alpha
    lo = np.broadcast_to(c[None, :], (n, S))
    hi = c[last]
    narrow = start & (width < nr)
    wide = start & ~(width < nr)
    cand = np.concatenate([lo + (hi - lo) * 0.5, lo + nr * 0.5, hi - nr * 0.5, tgt,
                           np.zeros((n, 1)), prev], axis=1)
    ok = np.concatenate([narrow, wide, wide, np.ones((n, 3), dtype=bool)], axis=1)
    ok &= candidate_free(cand, free)
    cst = np.where(ok, cost(cand, tgt, prev, col(target_weight), col(current_weight),
                            col(previous_weight)), np.inf)
    best = cst.min(axis=1, keepdims=True)
    with np.errstate(invalid="ignore"):  # inf - inf where nothing counts: NaN, not a tie
        pick = np.where(ok & (cst - best < TOL), cand, np.inf).min(axis=1)
    return np.where(free.any(axis=1) & np.isfinite(pick), pick, np.nan)


class VFHPlusResult(NamedTuple):
    """Output of :func:`vfh_plus_step` per lane: steering direction [rad] (N,) (NaN: none),
    polar density (N, S), blocked sectors of the binary histogram (N, S) (the next step's
    state), masked free sectors (N, S), turning limits phi_l, phi_r [rad] (N,)."""

    steer_rel: np.ndarray
    h: np.ndarray
    blocked: np.ndarray
    free: np.ndarray
    phi_l: np.ndarray
    phi_r: np.ndarray


#: The ``vfh_plus.*`` parameters (purevfh.model.params), by their names in the section: the
#: keyword arguments of :func:`vfh_plus_step` and of the kernel's ``vfh_plus_lane``.
PARAMS = ("distance_min_m", "distance_max_m", "safety_distance_m", "min_turning_radius_m",
          "threshold_low", "threshold_high", "narrow_opening_rad", "target_weight",
          "current_weight", "previous_weight")


def vfh_plus_step(ranges, angles, target_rel, prev_rel, blocked_prev, *, sectors: int,
                  range_max_m, radius_m, distance_min_m, distance_max_m, safety_distance_m,
                  min_turning_radius_m, threshold_low, threshold_high, narrow_opening_rad,
                  target_weight, current_weight, previous_weight) -> VFHPlusResult:
    """One VFH+ step for N lanes (module docstring); ``prev_rel`` (N,) the previous direction
    [rad] (finite), ``blocked_prev`` (N, S) the previous binary histogram. The parameters are
    ``sensor.range_max_m``, ``robot.radius_m`` and the ``vfh_plus.*`` ones (:data:`PARAMS`),
    each named as in the schema."""
    rs = np.asarray(radius_m, dtype=np.float64) + np.asarray(safety_distance_m, dtype=np.float64)
    h = polar_density(ranges, angles, range_max_m, distance_min_m, distance_max_m, rs, sectors)
    blocked = binary_histogram(h, blocked_prev, threshold_low, threshold_high)
    valid = valid_readings(ranges, range_max_m, distance_min_m, distance_max_m)
    phi_l, phi_r = turning_limits(ranges, angles, valid, min_turning_radius_m, rs, sectors)
    free = masked_free(blocked, phi_l, phi_r)
    steer = select_direction(free, target_rel, prev_rel, narrow_opening_rad, target_weight,
                             current_weight, previous_weight)
    return VFHPlusResult(steer, h, blocked, free, phi_l, phi_r)


def next_prev(steer_rel) -> np.ndarray:
    """The previous direction for the next step: the steering direction, 0 after NaN."""
    s = np.asarray(steer_rel, dtype=np.float64)
    return np.where(np.isnan(s), 0.0, s)


#: MATLAB controllerVFH's defaults (its robot radius 0.1 m; no range limit: every finite
#: reading is a return) under the schema's names: the single-robot object's parameters.
DEFAULTS = {"vfh.sectors": 180, "sensor.range_max_m": math.inf, "robot.radius_m": 0.1,
            "vfh_plus.distance_min_m": 0.05, "vfh_plus.distance_max_m": 2.0,
            "vfh_plus.safety_distance_m": 0.1, "vfh_plus.min_turning_radius_m": 0.1,
            "vfh_plus.target_weight": 5.0, "vfh_plus.current_weight": 2.0,
            "vfh_plus.previous_weight": 2.0, "vfh_plus.threshold_low": 3.0,
            "vfh_plus.threshold_high": 10.0, "vfh_plus.narrow_opening_rad": 0.8}


def _checked(params: dict) -> dict:
    """:data:`DEFAULTS` overridden by ``params`` (dotted schema names), refused when a name is
    unknown, the thresholds are out of order or there are fewer than 3 sectors."""
    unknown = set(params) - set(DEFAULTS)
    if unknown:
        raise KeyError(f"unknown parameters {sorted(unknown)}")
    p = {**DEFAULTS, **{k: float(v) for k, v in params.items()}}
    if p["vfh_plus.threshold_low"] > p["vfh_plus.threshold_high"]:
        raise ValueError("vfh_plus.threshold_low: must be <= vfh_plus.threshold_high")
    if int(p["vfh.sectors"]) != p["vfh.sectors"] or p["vfh.sectors"] < 3:
        raise ValueError("vfh.sectors: must be an integer >= 3")
    return p


def _one_scan(p: dict, ranges, angles, target_dir, previous_dir, blocked) -> VFHPlusResult:
    r = np.asarray(ranges, dtype=np.float64).reshape(1, -1)
    th = np.asarray(angles, dtype=np.float64).reshape(-1)
    if r.shape[1] != th.shape[0]:
        raise ValueError(f"ranges and angles differ in length ({r.shape[1]} vs {th.shape[0]})")
    if not (math.isfinite(float(target_dir)) and math.isfinite(float(previous_dir))):
        raise ValueError("target and previous direction must be finite")
    return vfh_plus_step(
        r, th, np.array([float(target_dir)]), np.array([float(previous_dir)]), blocked[None, :],
        sectors=int(p["vfh.sectors"]), range_max_m=p["sensor.range_max_m"],
        radius_m=p["robot.radius_m"], **{name: p[f"vfh_plus.{name}"] for name in PARAMS})


def controller_vfh(ranges, angles, target_dir, previous_dir=0.0, blocked=None,
                   **params) -> float:
    """One call of MATLAB's controllerVFH step, ``steeringDir = vfh(ranges, angles,
    targetDir)``, for one scan: the steering direction [rad, robot frame, counter-clockwise
    positive; NaN: no obstacle-free direction]. ``ranges`` [m] and ``angles`` [rad] (B,) as a
    lidarScan holds them (NaN and Inf readings do not count), ``target_dir`` [rad];
    ``previous_dir`` [rad] is the object's previous direction (0 for a fresh object) and
    ``blocked`` (S,) its binary histogram (all free for a fresh object). ``params`` override
    :data:`DEFAULTS` by their dotted schema names, e.g. ``controller_vfh(r, a, 0.1,
    **{"vfh.sectors": 20})``. For a sequence of scans use :class:`VFHPlus`, which keeps both."""
    p = _checked(params)
    S = int(p["vfh.sectors"])
    b = np.zeros(S, dtype=bool) if blocked is None else np.asarray(blocked, dtype=bool)
    if b.shape != (S,):
        raise ValueError(f"blocked: expected {S} sectors, got shape {b.shape}")
    return float(_one_scan(p, ranges, angles, target_dir, previous_dir, b).steer_rel[0])


class VFHPlus:
    """One robot's VFH+ as MATLAB's controllerVFH object:
    ``VFHPlus(**params)(ranges, angles, target_dir) -> steering_dir`` [rad, robot frame,
    counter-clockwise positive; NaN: no free direction]. ``params`` override :data:`DEFAULTS`
    by their dotted schema names (``VFHPlus(**{"vfh_plus.distance_max_m": 3.0})``), the names a
    config uses. Keeps the previous direction and the binary histogram between calls;
    :meth:`reset` forgets both (MATLAB's ``reset(vfh)``)."""

    def __init__(self, **params):
        self.params = _checked(params)
        self.sectors = int(self.params["vfh.sectors"])
        self.reset()

    def reset(self) -> None:
        """Forget the previous direction (0) and the binary histogram (all free)."""
        self.previous_direction = 0.0
        self.blocked = np.zeros(self.sectors, dtype=bool)
        self.last = None

    def __call__(self, ranges, angles, target_dir) -> float:
        res = _one_scan(self.params, ranges, angles, target_dir, self.previous_direction,
                        self.blocked)
        self.blocked = res.blocked[0].copy()
        steer = float(res.steer_rel[0])
        self.previous_direction = float(next_prev(steer))
        self.last = res
        return steer
