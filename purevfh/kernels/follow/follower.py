"""The path-follower stage (purevfh.sim.follow.follower) for one lane, by its
``pure_pursuit.variant``: :func:`pursue` and :func:`override`, the two points where the time loop
consults the follower, each one branch per variant (the reference's table,
purevfh.sim.follow.follower.VARIANTS). Both borrow the loop's arrays (common.stage)."""

from __future__ import annotations

import math

from purevfh.kernels.common import length, stage
from purevfh.kernels.layout import P, V

from . import matlab_pure_pursuit as matlab
from . import regulated_heuristics
from . import regulated_pure_pursuit as regulated
from .pure_pursuit import (
    cruise_speed,
    lookahead_target,
    project_forward,
    pursuit_curvature,
    turn_gain,
)


@stage
def pursue(x, y, ct, st, pts, seg_len, cum, total_m, n_points, s_prev, window_m, v_prev,
           clearance_m, goal_dist_m, p):
    """The lane's path following at one step (sim.follow.follower.pursue): (progress [m],
    lookahead distance [m], the lookahead point's direction [rad] and robot-frame x_l, y_l [m],
    and for the navigator v_cruise [m/s], theta_t [rad], sin(theta_t), kappa [1/m], turn gain
    [rad/s]). Inputs: the pose (x, y and the heading's cos, sin), the lane's path arrays, the
    previous progress [m], the projection's search window [m], the previous applied speed
    [m/s], the clearance [m], the distance to the goal [m] and the parameter row ``p``."""
    variant = p[P.pure_pursuit_variant]
    lookahead_m = p[P.pure_pursuit_lookahead_m]
    if variant == V.pure_pursuit_variant.report:  # kernels.follow.pure_pursuit
        s = project_forward(x, y, pts, seg_len, cum, s_prev, window_m)
        target, xl, yl = lookahead_target(x, y, ct, st, pts, seg_len, cum, total_m, n_points, s,
                                          lookahead_m)
        dist_m = length(xl, yl)
        speed = p[P.pure_pursuit_speed_mps]
        theta_t, sin_t, kappa = pursuit_curvature(target, dist_m)
        v_cruise = cruise_speed(speed, lookahead_m, total_m - s, goal_dist_m)
        gain = turn_gain(v_cruise, speed, p[P.pure_pursuit_min_speed_mps], dist_m)
        return s, lookahead_m, target, xl, yl, v_cruise, theta_t, sin_t, kappa, gain
    if variant == V.pure_pursuit_variant.matlab:  # kernels.follow.matlab_pure_pursuit
        s = matlab.project_from_segment(x, y, pts, seg_len, cum, total_m, n_points, s_prev,
                                        lookahead_m)
        target, xl, yl = lookahead_target(x, y, ct, st, pts, seg_len, cum, total_m, n_points, s,
                                          lookahead_m)
        v_cruise, theta_t, sin_t, kappa, gain = matlab.nav_fields(target, p)
        return s, lookahead_m, target, xl, yl, v_cruise, theta_t, sin_t, kappa, gain
    if variant == V.pure_pursuit_variant.regulated:  # kernels.follow.regulated_pure_pursuit
        s = project_forward(x, y, pts, seg_len, cum, s_prev, window_m)
        la = regulated_heuristics.lookahead_distance(v_prev, p)
        target, xl, yl = lookahead_target(x, y, ct, st, pts, seg_len, cum, total_m, n_points, s,
                                          la)
        xc, yc = regulated.curvature_point(x, y, ct, st, pts, seg_len, cum, total_m, n_points, s,
                                           p)
        v_cruise, theta_t, sin_t, kappa, gain = regulated.nav_fields(
            target, length(xl, yl), xl, yl, xc, yc, clearance_m, total_m - s, goal_dist_m, p)
        return s, la, target, xl, yl, v_cruise, theta_t, sin_t, kappa, gain
    raise ValueError("unknown pure_pursuit.variant code")


@stage
def override(v, omega, x, y, theta, steer, target, dist_m, v_prev, omega_prev, remaining_m,
             v_cruise, kappa, dt_s, p, bounds, circ, n_circ, rects, walls, grid_i, g_cells, g_f,
             g_m, g_dist, g_feat):
    """The lane's command after the navigator (sim.follow.follower.override): (v [m/s], omega
    [rad/s]). ``regulated`` rotates to heading toward VFH's direction where it is defined and
    the law uses VFH (else the target), applies the dynamic window from the last command
    (v_prev [m/s], omega_prev [rad/s]) and checks the command's projection against the world
    (the lane's arrays as the loop's clearance takes them; ``remaining_m`` the path left [m],
    ``dt_s`` the control period [s]; with ``allow_reversing`` and the carrot behind, the
    command is ``(-v_cruise, -v_cruise kappa)``); the others keep the navigator's."""
    if p[P.pure_pursuit_variant] == V.pure_pursuit_variant.regulated:
        pursued = target
        if steer == steer and abs(steer) < math.inf and (
                p[P.navigator_law] != V.navigator_law.pure_pursuit_only):
            pursued = steer
        return regulated.override_command(v, omega, x, y, theta, pursued, target, dist_m, v_prev,
                                          omega_prev, remaining_m, v_cruise, kappa, dt_s, p,
                                          bounds, circ, n_circ, rects, walls, grid_i, g_cells,
                                          g_f, g_m, g_dist, g_feat)
    return v, omega  # report, matlab: no override
