"""The avoidance stage's dispatch by ``vfh.variant``: each variant on the lanes that use it.

The time loop (:func:`purevfh.sim.simulate.step`) calls :func:`avoid` with the report's VFH as
a function of a lane selection, so the report's call stays exactly as it was (the same arrays
when every lane uses it: the same bits). What the loop needs from a variant, per lane
(:class:`AvoidOut`): the steering direction (NaN: none), the density straight ahead (the
navigator's optional speed reduction), a histogram (S,) and valley bounds for recordings.

* ``report``: the smoothed histogram ``h~``, its density straight ahead, the candidate valley.
* ``vfh_plus``: the polar obstacle density ``h`` (:func:`.vfh_plus.polar_density`) and its
  value in the sector containing the heading (``vfh_plus.sector_of(0)``), valley bounds -1
  (no valley in this sense). For recordings ``h`` is rolled into the report's sector order
  (entry k = VFH+ sector ``k + S // 4``, centred within half a sector of the report's sector
  k at ``k alpha - pi/2`` when 4 divides S), so the recording's bars stand at the right angles.
  Its state between steps: the previous direction (robot frame, MATLAB's) and the binary
  histogram, in ``LaneState.vfhp_prev_rad`` / ``vfhp_blocked``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from purevfh.model import algorithms

from . import vfh, vfh_plus

VFH_PLUS = algorithms.code("vfh.variant", "vfh_plus")


class AvoidOut(NamedTuple):
    """The avoidance stage's output per lane: steering direction [rad] (N,) (NaN: none),
    density straight ahead (N,), histogram for recordings (N, S), valley bounds (N,) int64
    (-1: none), and VFH+'s state after the step: previous direction [rad] (N,) and blocked
    sectors (N, S)."""

    steer_rel: np.ndarray
    density_ahead: np.ndarray
    hist: np.ndarray
    valley_lo: np.ndarray
    valley_hi: np.ndarray
    prev_rad: np.ndarray
    blocked: np.ndarray


def state_sectors(variant_codes, sectors: int) -> int:
    """Columns of VFH+'s blocked-sector state: the sector count when a lane uses VFH+, else 0
    (a batch without VFH+ carries no (N, S) state)."""
    return sectors if np.any(np.asarray(variant_codes) == VFH_PLUS) else 0


def plus_step(ranges, angles, target_rel, prev_rad, blocked, p, sectors: int):
    """VFH+ for the lanes of ``p`` (parameters by dotted name): (steer, density ahead, h in
    the report's sector order, next previous direction, blocked)."""
    res = vfh_plus.vfh_plus_step(
        ranges, angles, target_rel, prev_rad, blocked, range_max_m=p["sensor.range_max_m"],
        robot_radius_m=p["robot.radius_m"], d_min_m=p["vfh_plus.distance_min_m"],
        d_max_m=p["vfh_plus.distance_max_m"], safety_m=p["vfh_plus.safety_distance_m"],
        r_min_m=p["vfh_plus.min_turning_radius_m"], threshold_low=p["vfh_plus.threshold_low"],
        threshold_high=p["vfh_plus.threshold_high"], narrow_rad=p["vfh_plus.narrow_opening_rad"],
        w_target=p["vfh_plus.target_weight"], w_current=p["vfh_plus.current_weight"],
        w_prev=p["vfh_plus.previous_weight"], sectors=sectors)
    ahead = int(vfh_plus.sector_of(0.0, sectors))
    hist = np.roll(res.h, -(sectors // 4), axis=1)  # the report's sector order (docstring)
    return (res.steer_rel, res.h[:, ahead].copy(), hist, vfh_plus.next_prev(res.steer_rel),
            res.blocked)


def avoid(report: Callable[[object], vfh.VFHResult], ranges, angles, target_rel, p,
          prev_rad, blocked, sectors: int) -> AvoidOut:
    """Every lane's avoidance by its ``vfh.variant``: ``report(sel)`` is the report's VFH on
    the lanes ``sel`` (``slice(None)``: all); VFH+ runs on its own lanes. VFH+'s state
    (``prev_rad`` (N,), ``blocked`` (N, S)) changes on its lanes only."""
    plus = np.asarray(p["vfh.variant"]) == VFH_PLUS
    if not plus.any():
        res = report(slice(None))
        return AvoidOut(res.steer_rel, vfh.obstacle_density_ahead(res.h_smooth, sectors),
                        res.h_smooth, res.valley_lo, res.valley_hi, prev_rad, blocked)
    n = plus.shape[0]
    steer = np.empty(n)
    dens = np.empty(n)
    hist = np.empty((n, sectors))
    lo = np.full(n, -1, dtype=np.int64)
    hi = np.full(n, -1, dtype=np.int64)
    prev_out = np.array(prev_rad, dtype=np.float64, copy=True)
    blocked_out = np.array(blocked, dtype=bool, copy=True)
    rep = np.flatnonzero(~plus)
    if rep.size:
        res = report(rep)
        steer[rep], hist[rep] = res.steer_rel, res.h_smooth
        dens[rep] = vfh.obstacle_density_ahead(res.h_smooth, sectors)
        lo[rep], hi[rep] = res.valley_lo, res.valley_hi
    idx = np.flatnonzero(plus)
    sub = {k: np.asarray(a)[idx] if np.ndim(a) else a for k, a in p.items()}
    s, d, h, pr, bl = plus_step(np.asarray(ranges)[idx], angles, np.asarray(target_rel)[idx],
                                np.asarray(prev_rad)[idx], np.asarray(blocked)[idx], sub,
                                sectors)
    steer[idx], dens[idx], hist[idx], prev_out[idx], blocked_out[idx] = s, d, h, pr, bl
    return AvoidOut(steer, dens, hist, lo, hi, prev_out, blocked_out)
