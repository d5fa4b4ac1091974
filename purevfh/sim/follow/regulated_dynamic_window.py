"""Nav2 Regulated Pure Pursuit's Dynamic Window Pure Pursuit (``use_dynamic_window``) over a
batch of lanes.

Re-expressed from ros-navigation/navigation2 at a3a97043,
``nav2_regulated_pure_pursuit_controller/include/.../dynamic_window_pure_pursuit_functions.hpp``:
the window of (v, omega) reachable in one control step from the last command (acceleration
``max_*_accel`` away from zero, deceleration ``max_*_decel`` (negative) toward it), limited to
``[min, max]_linear_vel`` and ``[min, max]_angular_vel``; intersected with ``[0, v_regulated]``;
then the point of the line ``omega = curvature v`` in the window with the largest ``sign v`` or,
when the line misses the window, the corner nearest to the line (``sign`` the direction of
travel, -1 reversing).
"""

from __future__ import annotations

import numpy as np

EPS = 1e-3  # Nav2's threshold of a current velocity counted as zero [m/s or rad/s]


def window_1d(current, max_vel, min_vel, max_accel, max_decel, dt_s):
    """(high, low) of one axis' window (``compute_window``): moving forward, ``current +
    max_accel dt`` and ``current + max_decel dt``; backward mirrored; at rest ``+-max_accel dt``;
    clipped to ``max_vel`` / ``min_vel``."""
    hi = np.where(current > EPS, current + max_accel * dt_s,
                  np.where(current < -EPS, current - max_decel * dt_s, current + max_accel * dt_s))
    lo = np.where(current > EPS, current + max_decel * dt_s,
                  np.where(current < -EPS, current - max_accel * dt_s, current - max_accel * dt_s))
    return np.minimum(hi, max_vel), np.maximum(lo, min_vel)


def regulated_window(v_hi, v_lo, regulated_linear_vel):
    """``applyRegulationToDynamicWindow``: the linear window intersected with ``[min(0, v_reg),
    max(0, v_reg)]``; an empty intersection collapses onto the nearer bound. (high, low)."""
    reg_lo = np.minimum(0.0, regulated_linear_vel)
    reg_hi = np.maximum(0.0, regulated_linear_vel)
    lo = np.maximum(v_lo, reg_lo)
    hi = np.minimum(v_hi, reg_hi)
    empty = lo > hi
    hi2 = np.where(empty & (lo > reg_hi), lo, hi)
    lo2 = np.where(empty & ~(lo > reg_hi), hi, lo)
    return hi2, lo2


def optimal_velocity(v_hi, v_lo, w_hi, w_lo, curvature, sign):
    """``computeOptimalVelocityWithinDynamicWindow``: (v, omega); ``sign`` (N,) +-1."""
    straight = np.abs(curvature) < 1e-3
    w_zero = np.where((w_lo <= 0.0) & (0.0 <= w_hi), 0.0,
                      np.where(np.abs(w_lo) <= np.abs(w_hi), w_lo, w_hi))
    k = np.where(straight, 1.0, curvature)
    cands = ((v_lo, k * v_lo), (v_hi, k * v_hi), (w_lo / k, w_lo), (w_hi / k, w_hi))
    best_score = np.full(np.shape(v_hi), -np.inf)
    best_v = np.zeros(np.shape(v_hi))
    best_w = np.zeros(np.shape(v_hi))
    for cv, cw in cands:
        inside = ((cv >= v_lo) & (cv <= v_hi) & (cw >= w_lo) & (cw <= w_hi)
                  & (cv * sign > best_score))
        best_score = np.where(inside, cv * sign, best_score)
        best_v, best_w = np.where(inside, cv, best_v), np.where(inside, cw, best_w)
    found = np.isfinite(best_score)
    denom = np.sqrt(k * k + 1.0)
    near_d = np.full(np.shape(v_hi), np.inf)
    near_score = np.full(np.shape(v_hi), -np.inf)
    near_v = np.zeros(np.shape(v_hi))
    near_w = np.zeros(np.shape(v_hi))
    for cv, cw in ((v_lo, w_lo), (v_lo, w_hi), (v_hi, w_lo), (v_hi, w_hi)):
        d = np.abs(k * cv - cw) / denom
        take = (d < near_d) | ((np.abs(d - near_d) <= 1e-3) & (cv * sign > near_score))
        near_d = np.where(take, d, near_d)
        near_score = np.where(take, cv * sign, near_score)
        near_v, near_w = np.where(take, cv, near_v), np.where(take, cw, near_w)
    v = np.where(straight, np.where(sign >= 0.0, v_hi, v_lo), np.where(found, best_v, near_v))
    w = np.where(straight, w_zero, np.where(found, best_w, near_w))
    return v, w


def dynamic_window_velocities(v_now, omega_now, regulated_linear_vel, curvature, sign, dt_s, p):
    """``computeDynamicWindowVelocities``: (v [m/s], omega [rad/s]) from the last command
    (``v_now``, ``omega_now``), the regulated speed (signed), the curvature [1/m] and the
    direction of travel ``sign``."""
    v_hi, v_lo = window_1d(v_now, p["pure_pursuit.speed_mps"], p["regulated.min_linear_vel"],
                           p["regulated.max_linear_accel"], p["regulated.max_linear_decel"],
                           dt_s)
    w_hi, w_lo = window_1d(omega_now, p["regulated.max_angular_vel"],
                           p["regulated.min_angular_vel"], p["regulated.max_angular_accel"],
                           p["regulated.max_angular_decel"], dt_s)
    v_hi, v_lo = regulated_window(v_hi, v_lo, regulated_linear_vel)
    return optimal_velocity(v_hi, v_lo, w_hi, w_lo, curvature, sign)
