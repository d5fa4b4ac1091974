"""``pure_pursuit.variant = "regulated"`` for one lane (purevfh.sim.follow.
regulated_pure_pursuit): velocity-scaled lookahead, regulated speed, rotate to heading and the
collision check of the command."""

from __future__ import annotations

import math

from purevfh.kernels.common import clip, jit
from purevfh.kernels.geometry import clearance
from purevfh.kernels.layout import P
from purevfh.kernels.motion.robot import integrate_arc
from purevfh.kernels.occupancy_geometry import grid_distance

from .pure_pursuit import pursuit_curvature


@jit
def lookahead_distance(v, p):
    """sim.follow.regulated_pure_pursuit.lookahead_distance for one lane [m]."""
    if p[P.regulated_velocity_scaled_lookahead] == 0.0:
        return p[P.regulated_lookahead_dist_m]
    return clip(abs(v) * p[P.regulated_lookahead_time_s], p[P.regulated_min_lookahead_m],
                p[P.regulated_max_lookahead_m])


@jit
def regulated_speed(kappa, clear_m, remaining, p):
    """sim.follow.regulated_pure_pursuit.regulated_speed for one lane [m/s]."""
    v_des = p[P.pure_pursuit_speed_mps]
    min_r = p[P.regulated_min_radius_m]
    radius = 1.0 / max(abs(kappa), 1e-12)
    v_curv = v_des * (radius / max(min_r, 1e-12) if radius < min_r else 1.0)
    d = max(clear_m + p[P.robot_radius_m], 0.0)
    dist = p[P.regulated_cost_scaling_dist_m]
    v_cost = v_des * (p[P.regulated_cost_scaling_gain] * d / max(dist, 1e-12) if d < dist
                      else 1.0)
    v = max(min(v_curv, v_cost), p[P.regulated_min_speed_mps])
    ad = p[P.regulated_approach_distance_m]
    scale = remaining / max(ad, 1e-12) if remaining < ad else 1.0
    v_app = v_des * scale
    if v_app < p[P.regulated_min_approach_speed_mps]:
        v_app = p[P.regulated_min_approach_speed_mps]
    return clip(min(v, v_app), 0.0, v_des)


@jit
def nav_fields(target, dist, clear_m, remaining, p):
    """sim.follow.regulated_pure_pursuit.nav_fields for one lane: (v_cruise, theta_t, sin_t,
    kappa, turn_gain)."""
    theta_t, sin_t, kappa = pursuit_curvature(target, dist)
    v = regulated_speed(kappa, clear_m, remaining, p)
    return v, theta_t, sin_t, kappa, 2.0 * v / max(dist, 1e-6)


@jit
def override_command(v, omega, x, y, theta, target, dist, p, b, circ, nc, rects, walls, grid_i,
                     g_cells, g_f, g_m, g_dist, g_feat):
    """sim.follow.regulated_pure_pursuit.override_command for one lane (world arrays as the
    loop's clearance takes them): rotate to heading, then v = 0 if the arc collides."""
    if abs(target) > p[P.regulated_rotate_min_angle_rad]:
        v = 0.0
        omega = (1.0 if target > 0.0 else -1.0) * p[P.regulated_rotate_omega_radps]
    step = p[P.regulated_collision_step_m]
    reach = min(abs(v) * p[P.regulated_collision_time_s], dist)
    n = int(math.floor(reach / step + 1e-9))
    speed = max(abs(v), 1e-12)
    radius = p[P.robot_radius_m]
    for i in range(1, n + 1):
        px, py, _ = integrate_arc(x, y, theta, v, omega, i * step / speed)
        c = clearance(px, py, b, circ, nc, rects, walls)
        if grid_i >= 0:
            c = min(c, grid_distance(px, py, grid_i, g_cells, g_f, g_m, g_dist, g_feat))
        if c - radius < 0.0:
            return 0.0, omega
    return v, omega
