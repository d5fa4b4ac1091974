"""sim.follow.regulated_dynamic_window for one lane: Nav2's Dynamic Window Pure Pursuit
(ros-navigation/navigation2 a3a97043, dynamic_window_pure_pursuit_functions.hpp)."""

from __future__ import annotations

import math

from purevfh.kernels.common import jit
from purevfh.kernels.layout import P

EPS = 1e-3  # sim.follow.regulated_dynamic_window.EPS


@jit
def window_1d(current, max_vel, min_vel, max_accel, max_decel, dt_s):
    """sim.follow.regulated_dynamic_window.window_1d: (high, low)."""
    if current > EPS:
        hi, lo = current + max_accel * dt_s, current + max_decel * dt_s
    elif current < -EPS:
        hi, lo = current - max_decel * dt_s, current - max_accel * dt_s
    else:
        hi, lo = current + max_accel * dt_s, current - max_accel * dt_s
    return min(hi, max_vel), max(lo, min_vel)


@jit
def regulated_window(v_hi, v_lo, regulated_linear_vel):
    """sim.follow.regulated_dynamic_window.regulated_window: (high, low)."""
    reg_lo = min(0.0, regulated_linear_vel)
    reg_hi = max(0.0, regulated_linear_vel)
    lo = max(v_lo, reg_lo)
    hi = min(v_hi, reg_hi)
    if lo > hi:
        if lo > reg_hi:
            hi = lo
        else:
            lo = hi
    return hi, lo


@jit
def optimal_velocity(v_hi, v_lo, w_hi, w_lo, curvature, sign):
    """sim.follow.regulated_dynamic_window.optimal_velocity: (v, omega)."""
    if abs(curvature) < 1e-3:
        v = v_hi if sign >= 0.0 else v_lo
        if w_lo <= 0.0 <= w_hi:
            return v, 0.0
        return v, (w_lo if abs(w_lo) <= abs(w_hi) else w_hi)
    k = curvature
    best_score, best_v, best_w = -math.inf, 0.0, 0.0
    for j in range(4):
        if j == 0:
            cv, cw = v_lo, k * v_lo
        elif j == 1:
            cv, cw = v_hi, k * v_hi
        elif j == 2:
            cv, cw = w_lo / k, w_lo
        else:
            cv, cw = w_hi / k, w_hi
        if v_lo <= cv <= v_hi and w_lo <= cw <= w_hi and cv * sign > best_score:
            best_score, best_v, best_w = cv * sign, cv, cw
    if best_score > -math.inf:
        return best_v, best_w
    denom = math.sqrt(k * k + 1.0)
    near_d, near_score, near_v, near_w = math.inf, -math.inf, 0.0, 0.0
    for j in range(4):
        cv = v_lo if j < 2 else v_hi
        cw = w_lo if j % 2 == 0 else w_hi
        d = abs(k * cv - cw) / denom
        if d < near_d or (abs(d - near_d) <= 1e-3 and cv * sign > near_score):
            near_d, near_score, near_v, near_w = d, cv * sign, cv, cw
    return near_v, near_w


@jit
def dynamic_window_velocities(v_now, omega_now, regulated_linear_vel, curvature, sign, dt_s,
                              p):
    """sim.follow.regulated_dynamic_window.dynamic_window_velocities for one lane."""
    v_hi, v_lo = window_1d(v_now, p[P.pure_pursuit_speed_mps], p[P.regulated_min_linear_vel],
                           p[P.regulated_max_linear_accel], p[P.regulated_max_linear_decel],
                           dt_s)
    w_hi, w_lo = window_1d(omega_now, p[P.regulated_max_angular_vel],
                           p[P.regulated_min_angular_vel], p[P.regulated_max_angular_accel],
                           p[P.regulated_max_angular_decel], dt_s)
    v_hi, v_lo = regulated_window(v_hi, v_lo, regulated_linear_vel)
    return optimal_velocity(v_hi, v_lo, w_hi, w_lo, curvature, sign)
