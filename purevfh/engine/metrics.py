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
* ``layout_obtained_count`` [-] - circles the layout's generator drew for this run (fewer than
  asked when its region had no room; null without a generator). Not a dotted name: it is an
  outcome of the layout, not a parameter (``layout.count`` is the one asked for).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from purevfh.engine import dynamic_metrics
from purevfh.model.interface import GOAL, OUTCOMES, SimResult
from purevfh.sim.batch import Batch
from purevfh.sim.motion.robot import wrap_angle

#: Deadband for counting omega sign reversals [rad/s].
OMEGA_DEADBAND_RADPS = 1e-3
#: Speed below which the commanded curvature omega / v is not used [m/s] (a fifth of the
#: report's 0.5 m/s cruise speed; the start-up ramp passes it in two steps at 1 m/s^2).
KAPPA_MIN_SPEED_MPS = 0.1
#: Tolerance of "the speed reached its command" (jerk_rms_tracking_mps3) [m/s].
SPEED_REACHED_TOL_MPS = 1e-9

METRIC_COLUMNS = (
    "outcome", "success", "time_to_goal_s", "sim_time_s", "steps", "path_length_m",
    "path_length_ratio", "cte_rms_m", "cte_mean_m", "cte_max_m", "heading_error_rms_rad",
    "ang_accel_rms_radps2", "jerk_rms_mps3", "heading_change_per_m_radpm",
    "omega_sign_reversals", "min_clearance_m", "waypoints_reached", "waypoints_total",
    "recovery_time_s", "layout_obtained_count", "jerk_rms_tracking_mps3",
    "curvature_rate_rms_pm_s", "curvature_integral_rad",
    *dynamic_metrics.COLUMNS,  # mover_collision, min_ttc_movers_s (engine.dynamic_metrics)
)

#: Non-float metric columns and their (nullable) pandas dtypes; the rest are float64.
METRIC_DTYPES = {"outcome": "string", "success": "bool", "steps": "Int64",
                 "omega_sign_reversals": "Int64", "waypoints_reached": "Int64",
                 "waypoints_total": "Int64", "layout_obtained_count": "Int64",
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
    sign = np.where(cmd_valid & (np.abs(w) >= OMEGA_DEADBAND_RADPS), np.sign(w), 0.0)
    # Reversals: forward-fill the sign over deadband gaps, then count changes between non-zeros.
    col = np.where(sign != 0, np.arange(rows)[None, :], 0)
    filled = np.take_along_axis(sign, np.maximum.accumulate(col, axis=1), axis=1)
    reversals = ((filled[:, 1:] != filled[:, :-1]) & (filled[:, :-1] != 0)).sum(axis=1)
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
        **dynamic_metrics.mover_metrics(batch, res),
    })
    return df
