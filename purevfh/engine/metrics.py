"""Per-run metrics computed from a batch's recorded arrays (one row per lane).

All metrics use the recorded steps ``0..end_step`` of each lane (sample period dt):

* ``outcome`` - goal | collision | timeout | stuck; ``success`` - outcome == goal.
* ``time_to_goal_s`` [s] - time of the goal step; NaN unless the goal was reached.
* ``sim_time_s`` [s] - time at which the lane ended; ``steps`` - recorded steps after the start.
* ``path_length_m`` [m] - length of the driven polyline; ``path_length_ratio`` [-] - that over
  the reference path's length (1 = as long as the reference; < 1 when corners are cut).
* ``cte_rms_m``, ``cte_mean_m``, ``cte_max_m`` [m] - cross-track error = distance from the robot
  to the reference polyline, RMS / mean / max over steps.
* ``heading_error_rms_rad`` [rad] - RMS of heading minus the path tangent at the projection.
* ``ang_accel_rms_radps2`` [rad/s^2] - RMS of the finite difference of omega.
* ``jerk_rms_mps3`` [m/s^3] - RMS of the second finite difference of v. Kept as stored
  experiments have it, but dominated by start-up: the end of the acceleration ramp is one
  sample of ``a_max / dt`` (20 m/s^3 in the report's setup), so a straight run scores about
  ``20 / sqrt(steps)`` and reads rougher than a run that swerves.
* ``jerk_rms_tracking_mps3`` [m/s^3] - the same jerk over the tracking phase only: the samples
  ``k_r + 2 <= k <= k_e`` (all three velocities ``v_{k-2..k}`` inside ``[k_r, k_e]``), ``k_r``
  and ``k_e`` the first and last command steps whose speed is at least
  ``min(pure_pursuit.speed_mps, max_k v_k) - 1e-9`` (the command, or the run's top speed when
  it never reaches it): the start-up ramp and the final slow-down to the goal (whose start is
  one sample of about ``v^2 / (L dt)``, 5 m/s^3) are left out; slowing down in between counts.
* ``curvature_rate_rms_pm_s`` [1/(m s)] - RMS of ``(kappa_k - kappa_{k-1}) / dt`` with the
  commanded curvature ``kappa_k = omega_k / v_k``, over pairs of command steps both driven at
  ``v >= KAPPA_MIN_SPEED_MPS`` (0.1 m/s: below it, at start-up or turning in place, omega / v
  is large and says nothing about the path). 0 on a line and on a circle.
* ``curvature_integral_rad`` [rad] - ``integral |kappa| ds`` along the path driven: the sum of
  ``|wrap(theta_{k+1} - theta_k)|`` over the command steps driven at
  ``v >= KAPPA_MIN_SPEED_MPS`` (turning in place adds nothing). 2 pi per lap of a circle.
* ``heading_change_per_m_radpm`` [rad/m] - total absolute heading change over path length.
* ``omega_sign_reversals`` [-] - sign changes of omega, ignoring |omega| < 1e-3 rad/s.
* ``min_clearance_m`` [m] - smallest distance between the footprint and any obstacle
  (boundary included); negative = penetration (only in collisions).
* ``waypoints_reached`` [-] - waypoints after the start that the path projection passed (the
  last one counts only when the goal was reached); ``waypoints_total`` [-].
* ``recovery_time_s`` [s] - total time spent in recovery: steps following a boundary or
  with no VFH valley (docs/metrics.md).
* ``overshoot_max_m``, ``overshoot_mean_m`` [m] - corner overshoot: at each corner of the
  reference path (an inner waypoint where it turns by at least ``CORNER_MIN_TURN_RAD``), the
  largest distance from the robot to the corner's two segments while it is on the outside of the
  turn, over the steps whose progress lies within ``CORNER_WINDOW_M`` of the corner (at most half
  of either segment); worst and mean over the corners reached (NaN when none);
  ``overshoot_corners`` [-] - the corners reached (:func:`corner_overshoot`).
* ``oscillation_per_m`` [1/m] - sign changes of the commanded curvature ``omega / v`` per metre
  driven, ignoring steps with ``|kappa| < OSCILLATION_DEADBAND_PM`` or ``v < KAPPA_MIN_SPEED_MPS``
  (a change across such a gap counts once): weaving, 2 per wavelength (:func:`sign_changes`).
* ``layout_obtained_count`` [-] - circles the layout's generator drew for this run (fewer than
  asked when its region had no room; null without a generator). Not a dotted name: it is an
  outcome of the layout, not a parameter (``layout.count`` is the one asked for).
* ``loc_err_mean_m``, ``loc_err_max_m``, ``loc_err_heading_max_rad`` - the localization error
  (:mod:`purevfh.engine.localization_metrics`).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from purevfh.engine import dynamic_metrics
from purevfh.model.interface import GOAL, OUTCOMES, SimResult
from purevfh.sim.batch import Batch
from purevfh.sim.motion.robot import wrap_angle

from .localization_metrics import LOC_COLUMNS, localization_metrics

#: Deadband for counting omega sign reversals [rad/s].
OMEGA_DEADBAND_RADPS = 1e-3
#: Speed below which the commanded curvature omega / v is not used [m/s] (a fifth of the
#: report's 0.5 m/s cruise speed; the start-up ramp passes it in two steps at 1 m/s^2).
KAPPA_MIN_SPEED_MPS = 0.1
#: Tolerance of "the speed reached its command" (jerk_rms_tracking_mps3) [m/s].
SPEED_REACHED_TOL_MPS = 1e-9
#: Smallest turn of the reference path at an inner waypoint that makes it a corner [rad] (30 deg:
#: the seed paths' corners turn by 88-127 deg; a thinned BARN path's small kinks are not corners).
CORNER_MIN_TURN_RAD = math.pi / 6
#: Half-width of a corner's window along the path, in path progress [m] (capped at half of each
#: adjacent segment so that windows never overlap): Pure Pursuit starts the turn about one
#: lookahead (0.25-2 m in the seed study) before the corner and settles within a few after it.
CORNER_WINDOW_M = 2.0
#: Dead band of the commanded curvature for oscillation_per_m [1/m]: a turn radius above 10 m is
#: driving straight. A weave y = A sin(2 pi s / lam) has peak curvature A (2 pi / lam)^2, so at
#: lam = 2 m the band ignores weaving below ~1 cm of amplitude (sensor-noise jitter), and counts
#: a visible 5 cm weave (0.49 1/m).
OSCILLATION_DEADBAND_PM = 0.1

METRIC_COLUMNS = (
    "outcome", "success", "time_to_goal_s", "sim_time_s", "steps", "path_length_m",
    "path_length_ratio", "cte_rms_m", "cte_mean_m", "cte_max_m", "heading_error_rms_rad",
    "ang_accel_rms_radps2", "jerk_rms_mps3", "heading_change_per_m_radpm",
    "omega_sign_reversals", "min_clearance_m", "waypoints_reached", "waypoints_total",
    "recovery_time_s", "layout_obtained_count", "jerk_rms_tracking_mps3",
    "curvature_rate_rms_pm_s", "curvature_integral_rad", "overshoot_max_m", "overshoot_mean_m",
    "overshoot_corners", "oscillation_per_m",
    *dynamic_metrics.COLUMNS,  # mover_collision, min_ttc_movers_s (engine.dynamic_metrics)
)
METRIC_COLUMNS += LOC_COLUMNS  # loc_err_*: purevfh.engine.localization_metrics

#: Non-float metric columns and their (nullable) pandas dtypes; the rest are float64.
METRIC_DTYPES = {"outcome": "string", "success": "bool", "steps": "Int64",
                 "omega_sign_reversals": "Int64", "waypoints_reached": "Int64",
                 "waypoints_total": "Int64", "layout_obtained_count": "Int64",
                 "overshoot_corners": "Int64",
                 "mover_collision": dynamic_metrics.COLUMNS["mover_collision"]}


def _masked_rms(a: np.ndarray, m: np.ndarray) -> np.ndarray:
    cnt = m.sum(axis=1)
    return np.where(cnt > 0, np.sqrt(np.where(m, a * a, 0.0).sum(axis=1) / np.maximum(cnt, 1)),
                    0.0)


def tracking_phase(v: np.ndarray, cmd_valid: np.ndarray,
                   v_cmd_mps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last command steps ``(k_r, k_e)`` (N,) each whose speed is at least
    ``min(v_cmd, top speed) - 1e-9``: the start-up ramp ends at ``k_r``, the slow-down to the
    goal (or the stop) starts after ``k_e`` (both 0 for a lane without command steps)."""
    top = np.where(cmd_valid, v, -np.inf).max(axis=1, initial=-np.inf)
    goal = np.minimum(np.asarray(v_cmd_mps, dtype=np.float64), top) - SPEED_REACHED_TOL_MPS
    reached = cmd_valid & (v >= goal[:, None])
    rows = v.shape[1]
    any_r = reached.any(axis=1)
    first = np.where(any_r, reached.argmax(axis=1), 0)
    last = np.where(any_r, rows - 1 - reached[:, ::-1].argmax(axis=1), 0)
    return first, last


def curvature_measures(v: np.ndarray, w: np.ndarray, theta: np.ndarray, cmd_valid: np.ndarray,
                       dt: float) -> tuple[np.ndarray, np.ndarray]:
    """``(curvature_rate_rms_pm_s, curvature_integral_rad)`` (N,) each, as the module docstring
    defines them, from commands v [m/s], omega [rad/s] and headings theta [rad] (N, rows)."""
    moving = cmd_valid & (v >= KAPPA_MIN_SPEED_MPS)
    kappa = np.where(moving, w / np.where(moving, v, 1.0), 0.0)  # [1/m]
    rate = np.diff(kappa, axis=1) / dt
    rate_rms = _masked_rms(rate, moving[:, 1:] & moving[:, :-1])
    turn = np.abs(wrap_angle(np.diff(theta, axis=1)))  # step k -> k + 1, driven by command k
    integral = np.where(moving[:, :-1], turn, 0.0).sum(axis=1)
    return rate_rms, integral


def oscillation_per_m(v: np.ndarray, w: np.ndarray, cmd_valid: np.ndarray,
                      length_m: np.ndarray) -> np.ndarray:
    """(N,) sign changes of the commanded curvature ``omega / v`` [1/m] per metre driven
    (``length_m``; 0 when nothing was driven), over the command steps at ``v >=
    KAPPA_MIN_SPEED_MPS`` outside the dead band ``OSCILLATION_DEADBAND_PM``."""
    moving = cmd_valid & (v >= KAPPA_MIN_SPEED_MPS)
    kappa = np.where(moving, w / np.where(moving, v, 1.0), 0.0)
    changes = sign_changes(kappa, moving, OSCILLATION_DEADBAND_PM)
    return np.where(length_m > 0, changes / np.maximum(length_m, 1e-12), 0.0)


def corners(points: np.ndarray, n_points: np.ndarray) -> np.ndarray:
    """(N, P) turn angle [rad] of each lane's path at each waypoint (+ left), 0 at the ends, at
    padding, at zero-length segments and where it turns by less than ``CORNER_MIN_TURN_RAD``."""
    seg = np.diff(points, axis=1)
    heading = np.arctan2(seg[..., 1], seg[..., 0])
    turn = np.zeros(points.shape[:2])
    turn[:, 1:-1] = wrap_angle(heading[:, 1:] - heading[:, :-1])
    length = np.hypot(seg[..., 0], seg[..., 1])
    real = np.zeros(points.shape[:2], dtype=bool)
    real[:, 1:-1] = (length[:, 1:] > 0) & (length[:, :-1] > 0)
    real &= np.arange(points.shape[1])[None, :] < (n_points - 1)[:, None]
    return np.where(real & (np.abs(turn) >= CORNER_MIN_TURN_RAD), turn, 0.0)


def _segment_distance(px, py, ax, ay, bx, by):
    """Distance [m] from points p to the segments a-b (arrays that broadcast; a == b: to a)."""
    ux, uy = bx - ax, by - ay
    len2 = ux * ux + uy * uy
    t = np.clip(((px - ax) * ux + (py - ay) * uy) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
    return np.hypot(px - (ax + t * ux), py - (ay + t * uy))


def _cross(a: np.ndarray, b: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """z of (b - a) x (p - a) for a, b (N, 2, 1) and p = (x, y) (N, T): > 0 left of a -> b."""
    return (b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (b[:, 1] - a[:, 1]) * (x - a[:, 0])


def corner_overshoot(points: np.ndarray, n_points: np.ndarray, x: np.ndarray, y: np.ndarray,
                     progress: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(N, P) overshoot [m] at each corner (:func:`corners`) of each lane: the largest distance
    from the robot (x, y (N, T) [m]) to the corner's two segments at the steps ``valid`` whose
    progress [m] lies within ``CORNER_WINDOW_M`` of the corner's arc length, counting 0 where the
    robot is inside the turn (left of both segments' lines at a left turn, right of both at a
    right turn). NaN for waypoints that are no corner and corners no step reached."""
    turn = corners(points, n_points)
    seg_len = np.hypot(*np.moveaxis(np.diff(points, axis=1), -1, 0))
    cum = np.concatenate([np.zeros((len(points), 1)), np.cumsum(seg_len, axis=1)], axis=1)
    out = np.full(points.shape[:2], np.nan)
    for i in np.flatnonzero((turn != 0).any(axis=0)):
        rows = np.flatnonzero(turn[:, i] != 0)  # the lanes turning at waypoint i
        half = np.minimum(CORNER_WINDOW_M, 0.5 * np.minimum(seg_len[rows, i - 1],
                                                              seg_len[rows, i]))
        near = valid[rows] & (np.abs(progress[rows] - cum[rows, i, None]) <= half[:, None])
        # only the steps in a window enter the maximum: the geometry runs on those (lane, step)
        # pairs alone, elementwise the same operations as on the whole (N, T) arrays
        li, ti = np.nonzero(near)
        if li.size == 0:
            continue
        lane = rows[li]
        px, py = x[lane, ti], y[lane, ti]
        a, c, b = (points[lane, j, :, None] for j in (i - 1, i, i + 1))  # (K, 2, 1) each
        side = np.sign(turn[lane, i])
        left_in = side * _cross(a, c, px[:, None], py[:, None])[:, 0]  # > 0: inner side
        left_out = side * _cross(c, b, px[:, None], py[:, None])[:, 0]
        dist = np.minimum(_segment_distance(px, py, a[:, 0, 0], a[:, 1, 0], c[:, 0, 0],
                                            c[:, 1, 0]),
                          _segment_distance(px, py, c[:, 0, 0], c[:, 1, 0], b[:, 0, 0],
                                            b[:, 1, 0]))
        outside = np.where((left_in >= 0) & (left_out >= 0), 0.0, dist)
        starts = np.flatnonzero(np.r_[True, li[1:] != li[:-1]])  # li is sorted by lane
        out[rows[li[starts]], i] = np.maximum.reduceat(outside, starts)
    return out


def sign_changes(values: np.ndarray, valid: np.ndarray, deadband: float) -> np.ndarray:
    """(N,) sign changes along axis 1 of ``values`` (N, T) over the ``valid`` steps with
    ``|value| >= deadband``; the others are skipped, so a change across them counts once."""
    sign = np.where(valid & (np.abs(values) >= deadband), np.sign(values), 0.0)
    col = np.where(sign != 0, np.arange(values.shape[1])[None, :], 0)
    filled = np.take_along_axis(sign, np.maximum.accumulate(col, axis=1), axis=1)
    return ((filled[:, 1:] != filled[:, :-1]) & (filled[:, :-1] != 0)).sum(axis=1)


def _overshoot_columns(batch: Batch, tr: dict, valid: np.ndarray) -> dict[str, np.ndarray]:
    """``overshoot_max_m``, ``overshoot_mean_m``, ``overshoot_corners`` of each lane."""
    per = corner_overshoot(batch.paths.points, batch.paths.n_points, tr["x"], tr["y"],
                           tr["progress"], valid)
    reached = np.isfinite(per)
    count = reached.sum(axis=1)
    total = np.where(reached, per, 0.0).sum(axis=1)
    worst = np.where(reached, per, -np.inf).max(axis=1, initial=-np.inf)
    return {"overshoot_max_m": np.where(count > 0, worst, np.nan),
            "overshoot_mean_m": np.where(count > 0, total / np.maximum(count, 1), np.nan),
            "overshoot_corners": count.astype(np.int64)}


def compute_metrics(batch: Batch, res: SimResult) -> pd.DataFrame:
    """One row per lane with the metrics defined in the module docstring."""
    tr = res.traj
    n, rows = tr["x"].shape
    idx = np.arange(rows)[None, :]
    end = res.end_step[:, None]
    valid = idx <= end
    dt = res.dt_s
    step_valid = (idx[:, 1:] <= end)  # segment k-1 -> k inside the run
    dx = np.diff(tr["x"], axis=1)
    dy = np.diff(tr["y"], axis=1)
    length = np.where(step_valid, np.hypot(dx, dy), 0.0).sum(axis=1)
    dtheta = np.abs(wrap_angle(np.diff(tr["theta"], axis=1)))
    turn = np.where(step_valid, dtheta, 0.0).sum(axis=1)
    # Commands: the one applied during step k is recorded at k; the last step's is 0 (stopped).
    cmd_valid = idx < end
    w = tr["omega"]
    alpha = np.diff(w, axis=1) / dt
    alpha_valid = idx[:, 1:] < end
    v = tr["v"]
    jerk = np.diff(v, n=2, axis=1) / dt**2
    jerk_valid = idx[:, 2:] < end
    k_r, k_e = tracking_phase(v, cmd_valid, batch["pure_pursuit.speed_mps"])
    jerk_tracking_valid = (jerk_valid & (idx[:, 2:] >= k_r[:, None] + 2)
                           & (idx[:, 2:] <= k_e[:, None]))
    kappa_rate_rms, kappa_integral = curvature_measures(v, w, tr["theta"], cmd_valid, dt)
    reversals = sign_changes(w, cmd_valid, OMEGA_DEADBAND_RADPS)
    cte = tr["cte"]
    cnt = valid.sum(axis=1)
    path = batch.paths
    lane = np.arange(n)
    s_end = tr["progress"][lane, res.end_step]
    n_pts = path.n_points
    inner = (np.arange(path.cum.shape[1])[None, :] >= 1) & (
        np.arange(path.cum.shape[1])[None, :] < (n_pts - 1)[:, None])
    passed = inner & (path.cum <= s_end[:, None] + 1e-9)
    success = res.outcome == GOAL
    end_t = tr["t"][lane, res.end_step]
    df = pd.DataFrame({
        "outcome": [OUTCOMES[int(c)] for c in res.outcome],
        "success": success,
        "time_to_goal_s": np.where(success, end_t, np.nan),
        "sim_time_s": end_t,
        "steps": res.end_step.astype(np.int64),
        "path_length_m": length,
        "path_length_ratio": length / path.total,
        "cte_rms_m": _masked_rms(cte, valid),
        "cte_mean_m": np.where(valid, cte, 0.0).sum(axis=1) / cnt,
        "cte_max_m": np.where(valid, cte, -np.inf).max(axis=1),
        "heading_error_rms_rad": _masked_rms(tr["heading_error"], valid),
        "ang_accel_rms_radps2": _masked_rms(alpha, alpha_valid),
        "jerk_rms_mps3": _masked_rms(jerk, jerk_valid),
        "heading_change_per_m_radpm": np.where(length > 0, turn / np.maximum(length, 1e-12), 0.0),
        "omega_sign_reversals": reversals,
        "min_clearance_m": np.where(valid, tr["clearance"], np.inf).min(axis=1),
        "waypoints_reached": passed.sum(axis=1) + success.astype(np.int64),
        "waypoints_total": n_pts - 1,
        "recovery_time_s": res.recovery_time_s,
        "layout_obtained_count": pd.array([s.obtained_count for s in batch.specs],
                                          dtype=METRIC_DTYPES["layout_obtained_count"]),
        "jerk_rms_tracking_mps3": _masked_rms(jerk, jerk_tracking_valid),
        "curvature_rate_rms_pm_s": kappa_rate_rms,
        "curvature_integral_rad": kappa_integral,
        **_overshoot_columns(batch, tr, valid),
        "oscillation_per_m": oscillation_per_m(v, w, cmd_valid, length),
        **dynamic_metrics.mover_metrics(batch, res),
    })
    return pd.concat([df, localization_metrics(res)], axis=1)
