"""VFH+ (``vfh.variant = "vfh_plus"``) as MATLAB's controllerVFH implements Ulrich & Borenstein
(1998), batched over lanes, plus the single-robot object :class:`VFHPlus`.

What and why
------------
A second obstacle-avoidance variant beside the lab report's VFH (:mod:`.vfh`): no certainty
grid, obstacles enlarged by the robot radius and a safety distance, a binary histogram with
hysteresis, a mask from the robot's turning circles and a cost over candidate directions. Every
function handles ``N`` lanes at once; the compiled kernel (:mod:`purevfh.kernels.avoid.vfh_plus`)
follows each expression in the same order, so both engines give the same bits.

Steps (:func:`vfh_plus_step`)
-----------------------------
1. ``polar_density``: sector centres ``c_k = -pi + (2k + 1) pi / S``, ``k = 0..S-1`` (MATLAB's
   ``linspace(-pi + pi/S, pi - pi/S, S)``, written as this product so both engines get the same
   bits). A reading (range ``r`` at beam angle ``theta``) counts when ``distance_min_m <= r <=
   distance_max_m`` and it is a return (``r < range_max_m``, finite). It weighs
   ``distance_max_m - r`` and is spread over the sectors with ``|wrap(c_k - theta)| <=
   asin(min(1, (R + S_d) / r))`` (robot radius R = ``robot.radius_m``, safety distance S_d =
   ``safety_distance_m``). Each sector sums its readings in beam order.
2. ``binary_histogram``: blocked where ``h > threshold_high``, free where
   ``h < threshold_low``, else the previous step's state (initially free).
3. ``masked_free``: turning circles of radius ``R_min = min_turning_radius_m`` centred at
   ``(0, +R_min)`` (left) and ``(0, -R_min)`` (right) in the robot frame. A reading at
   ``(x, y)`` blocks a side when its squared distance to that centre is below
   ``(R_min + R + S_d)**2``. The left limit ``phi_l`` is the smallest angle ``theta >= 0`` of a
   reading blocking the left side (``+pi`` when none), the right limit ``phi_r`` the largest
   ``theta < 0`` blocking the right side (``-pi`` when none). Sector k is free when it is free
   in the binary histogram and ``phi_r < c_k < phi_l``.
4. ``select_direction``: the free runs of the masked histogram (circular; a run's width is
   the angle between its edge sectors' centres, ``(n - 1) 2 pi / S``). A run narrower than
   ``narrow_opening_rad`` gives its bisector, a wider one its two edges moved
   ``narrow_opening_rad / 2`` inward. When every sector is free there are no edges. Further
   candidates: the target, the current heading (0) and the previous direction, each when its
   sector (``floor((a + pi) / (2 pi / S))``) is free. Cost ``target_weight |d(c, target)| +
   current_weight |c| + previous_weight |d(c, prev)|`` (``d`` the wrapped difference); the
   lowest cost wins, ties go to the smallest angle. NaN when no sector is free.

The previous direction is MATLAB's: the robot-frame direction this lane returned last step
(not turned with the robot), 0 at the start and again after a step that returned NaN.

The arcsine is libm's (``math.asin``), the one the compiled kernel calls: NumPy's SIMD
``arcsin`` differs from it in the last bit on AVX-512 machines.

Parameters carry their schema names (``vfh_plus.distance_min_m`` is ``distance_min_m`` here and
in the kernel, :data:`PARAMS`).

Shapes: ``N`` lanes, ``B`` beams, ``S`` sectors; ranges (N, B), beam angles (B,) [rad, robot
frame, in ``[-pi, pi)``], every parameter (N,) or a scalar; histograms (N, S).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["DEFAULTS", "PARAMS", "VFHPlus", "VFHPlusResult", "binary_histogram", "masked_free",
           "next_prev", "polar_density", "sector_centres", "sector_of", "select_direction",
           "vfh_plus_step", "wrap"]

_PI = math.pi
_TWO_PI = 2.0 * math.pi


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
    S))`` clipped to ``0..S-1``."""
    k = np.floor((np.asarray(a, dtype=np.float64) + _PI) / (_TWO_PI / S))
    return np.clip(k, 0, S - 1).astype(np.int64)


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
    """Enlargement half-angle ``asin(min(1, rs / r))`` [rad] of readings ``r`` [m] with
    ``rs = R + S_d`` [m], by libm's asin (module docstring)."""
    q = np.minimum(np.asarray(rs, dtype=np.float64) / np.asarray(r, dtype=np.float64), 1.0)
    flat = q.ravel()
    return np.fromiter(map(math.asin, flat.tolist()), np.float64, flat.size).reshape(q.shape)


def polar_density(ranges, angles, range_max_m, distance_min_m, distance_max_m, rs_m,
                  S: int) -> np.ndarray:
    """Polar obstacle density h (N, S): each counted reading adds ``distance_max_m - r`` to the
    sectors within its enlargement angle (module docstring, step 1), in beam order. ``rs_m`` =
    robot radius + safety distance [m] per lane."""
    r = np.asarray(ranges, dtype=np.float64)
    n, nb = r.shape
    th = np.asarray(angles, dtype=np.float64)
    valid = valid_readings(r, range_max_m, distance_min_m, distance_max_m)
    d_max = _lane(distance_max_m, n)
    rs = _lane(rs_m, n)
    h = np.zeros((n, S))
    c = sector_centres(S)
    for b in np.flatnonzero(valid.any(axis=0)):
        ok = valid[:, b]
        rb = np.where(ok, r[:, b], 1.0)
        enl = enlargement(rb, rs)
        inside = np.abs(wrap(c - th[b]))[None, :] <= enl[:, None]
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


def turning_limits(ranges, angles, valid, min_turning_radius_m, rs_m):
    """``(phi_l, phi_r)`` (N,) [rad]: the turning-circle limits of step 3 (module docstring).
    A reading is at ``x = r cos(theta)``, ``y = r sin(theta)``."""
    r = np.asarray(ranges, dtype=np.float64)
    n = r.shape[0]
    th = np.asarray(angles, dtype=np.float64)
    rmin = _lane(min_turning_radius_m, n)[:, None]
    reach = rmin + _lane(rs_m, n)[:, None]
    reach2 = reach * reach
    with np.errstate(invalid="ignore"):
        x = r * np.cos(th)
        y = r * np.sin(th)
        yl = y - rmin
        yr = y + rmin
        left = valid & ((x * x + yl * yl) < reach2) & (th >= 0.0)
        right = valid & ((x * x + yr * yr) < reach2) & (th < 0.0)
    phi_l = np.min(np.where(left, th, _PI), axis=1, initial=_PI)
    phi_r = np.max(np.where(right, th, -_PI), axis=1, initial=-_PI)
    return phi_l, phi_r


def masked_free(blocked, phi_l, phi_r) -> np.ndarray:
    """Free sectors (N, S) of the masked histogram: free in the binary histogram and with
    centre strictly between the right and left limits."""
    S = blocked.shape[1]
    c = sector_centres(S)[None, :]
    return ~blocked & (c > np.asarray(phi_r)[:, None]) & (c < np.asarray(phi_l)[:, None])


def _cost(a, target, prev, target_weight, current_weight, previous_weight):
    """``target_weight |d(a, target)| + current_weight |a| + previous_weight |d(a, prev)|`` for
    candidates a (N, K), in this order."""
    return ((target_weight * np.abs(wrap(a - target)) + current_weight * np.abs(a))
            + previous_weight * np.abs(wrap(a - prev)))


def select_direction(free, target_rel, prev_rel, narrow_opening_rad, target_weight,
                     current_weight, previous_weight) -> np.ndarray:
    """Steering direction (N,) [rad] from the masked free sectors (N, S), step 4 of the module
    docstring; NaN where no sector is free."""
    free = np.asarray(free, dtype=bool)
    n, S = free.shape
    alpha = _TWO_PI / S
    c = sector_centres(S)
    col = lambda v: _lane(v, n)[:, None]  # noqa: E731
    tgt, prev, nr = col(wrap(_lane(target_rel, n))), col(prev_rel), col(narrow_opening_rad)
    # run lengths: the first blocked sector at or after each start (doubled circle)
    idx = np.arange(2 * S)
    dbl = np.concatenate([free, free], axis=1)
    nxt = np.minimum.accumulate(np.where(dbl, 4 * S, idx)[:, ::-1], axis=1)[:, ::-1][:, :S]
    start = free & ~np.roll(free, 1, axis=1)  # no start when every sector is free
    length = (nxt - np.arange(S)).astype(np.float64)  # sectors in the run from k
    width = (length - 1.0) * alpha
    lo = c[None, :]
    hi_k = (np.arange(S)[None, :] + length.astype(np.int64) - 1) % S
    hi = c[hi_k]
    narrow = start & (width < nr)
    wide = start & ~(width < nr)
    bis = wrap(lo + width * 0.5)
    lo_in = wrap(lo + nr * 0.5)
    hi_in = wrap(hi - nr * 0.5)
    zero = np.zeros((n, 1))
    special = np.concatenate([tgt, zero, prev], axis=1)  # target, current heading, previous
    special_ok = np.take_along_axis(free, sector_of(special, S), axis=1)
    cand = np.concatenate([bis, lo_in, hi_in, special], axis=1)
    ok = np.concatenate([narrow, wide, wide, special_ok], axis=1)
    cost = _cost(cand, tgt, prev, col(target_weight), col(current_weight), col(previous_weight))
    cost = np.where(ok, cost, np.inf)
    best = cost.min(axis=1, keepdims=True)
    pick = np.where(ok & (cost == best), cand, np.inf).min(axis=1)
    return np.where(free.any(axis=1), pick, np.nan)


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
    phi_l, phi_r = turning_limits(ranges, angles, valid, min_turning_radius_m, rs)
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


class VFHPlus:
    """One robot's VFH+ in the spirit of MATLAB's controllerVFH:
    ``VFHPlus(**params)(ranges, angles, target_dir) -> steering_dir`` [rad, robot frame,
    counter-clockwise positive; NaN: no free direction]. ``params`` override :data:`DEFAULTS`
    by their dotted schema names (``VFHPlus(**{"vfh_plus.distance_max_m": 3.0})``), the names a
    config uses. Keeps the previous direction and the binary histogram between calls;
    :meth:`reset` forgets both."""

    def __init__(self, **params):
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise KeyError(f"unknown parameters {sorted(unknown)}")
        self.params = {**DEFAULTS, **{k: float(v) for k, v in params.items()}}
        self.sectors = int(self.params["vfh.sectors"])
        if self.params["vfh_plus.threshold_low"] > self.params["vfh_plus.threshold_high"]:
            raise ValueError("vfh_plus.threshold_low: must be <= vfh_plus.threshold_high")
        self.reset()

    def reset(self) -> None:
        """Forget the previous direction (0) and the binary histogram (all free)."""
        self.previous_direction = 0.0
        self.blocked = np.zeros(self.sectors, dtype=bool)
        self.last = None

    def __call__(self, ranges, angles, target_dir) -> float:
        r = np.asarray(ranges, dtype=np.float64)[None, :]
        th = np.asarray(angles, dtype=np.float64)
        p = self.params
        res = vfh_plus_step(
            r, th, np.array([float(target_dir)]), np.array([self.previous_direction]),
            self.blocked[None, :], sectors=self.sectors, range_max_m=p["sensor.range_max_m"],
            radius_m=p["robot.radius_m"], **{name: p[f"vfh_plus.{name}"] for name in PARAMS})
        self.blocked = res.blocked[0].copy()
        steer = float(res.steer_rel[0])
        self.previous_direction = float(next_prev(steer))
        self.last = res
        return steer
