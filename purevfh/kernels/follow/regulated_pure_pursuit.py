"""``pure_pursuit.variant = "regulated"`` for one lane (purevfh.sim.follow.
regulated_pure_pursuit): Nav2's lookahead, curvature and regulated speed before the navigator;
rotate to heading, the dynamic window and the collision check after it."""

from __future__ import annotations

import math

from purevfh.kernels.common import jit
from purevfh.kernels.layout import P

from . import regulated_heuristics as heur
from .pure_pursuit import point_at, pursuit_curvature
from .regulated_collision import collision_imminent
from .regulated_dynamic_window import dynamic_window_velocities


@jit
def curvature_point(x, y, ct, st, pts, seg_len, cum, total, npts, s, p):
    """sim.follow.regulated_pure_pursuit.curvature_point for one lane at pose (x, y) with
    heading cos and sin (ct, st): the robot-frame (x_l, y_l) [m]."""
    reach = s + p[P.regulated_curvature_lookahead_dist]
    px, py, heading = point_at(pts, seg_len, cum, total, npts, reach)
    if p[P.regulated_interpolate_curvature_after_goal] != 0.0 and reach > total:
        px = px + (reach - total) * math.cos(heading)
        py = py + (reach - total) * math.sin(heading)
    dx, dy = px - x, py - y
    return ct * dx + st * dy, -st * dx + ct * dy


@jit
def nav_fields(target, dist, xl, yl, xc, yc, clear_m, remaining, end_dist, p):
    """sim.follow.regulated_pure_pursuit.nav_fields for one lane from the carrot (direction
    ``target``, distance ``dist``, robot frame ``xl, yl``) and the curvature point ``xc, yc``:
    (v_cruise, theta_t, sin_t, kappa, turn_gain)."""
    theta_t, sin_t, _ = pursuit_curvature(target, dist)
    if p[P.regulated_use_fixed_curvature_lookahead] != 0.0:
        kappa = heur.calculate_curvature(xc, yc)
    else:
        kappa = heur.calculate_curvature(xl, yl)
    v = heur.apply_constraints(p[P.pure_pursuit_speed_mps], kappa, clear_m + p[P.robot_radius_m],
                               remaining, end_dist, p)
    return v, theta_t, sin_t, kappa, 2.0 * v / max(dist, 1e-6)


@jit
def command_curvature(v, omega, target, dist):
    """sim.follow.regulated_pure_pursuit.command_curvature for one lane [1/m]."""
    if abs(v) > 1e-9:
        return omega / v
    return heur.calculate_curvature(dist * math.cos(target), dist * math.sin(target))


@jit
def override_command(v, omega, x, y, theta, pursued, target, dist, v_prev, omega_prev,
                     remaining, v_cruise, kappa, dt_s, p, b, circ, nc, rects, walls, grid_i,
                     g_cells, g_f, g_m, g_dist, g_feat):
    """sim.follow.regulated_pure_pursuit.override_command for one lane (world arrays as the
    loop's clearance takes them): (v, omega)."""
    sign = heur.velocity_sign(dist * math.cos(target), p)
    angle = pursued
    if sign < 0.0:
        v, omega = -v_cruise, -v_cruise * kappa
        angle = math.atan2(-math.sin(pursued), -math.cos(pursued))  # + pi, wrapped
    if heur.should_rotate_to_path(angle, p):
        v, omega = heur.rotate_to_heading(angle, omega_prev, dt_s, p)
    elif p[P.regulated_use_dynamic_window] != 0.0:
        v, omega = dynamic_window_velocities(v_prev, omega_prev, v,
                                             command_curvature(v, omega, target, dist), sign,
                                             dt_s, p)
    if p[P.regulated_use_collision_detection] != 0.0 and collision_imminent(
            x, y, theta, v, omega, dist, remaining, p, b, circ, nc, rects, walls, grid_i,
            g_cells, g_f, g_m, g_dist, g_feat):
        return 0.0, 0.0
    return v, omega
