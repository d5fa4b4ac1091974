"""sim.follow.regulated_collision for one lane: Nav2 Regulated Pure Pursuit's collision check
of a command (ros-navigation/navigation2 a3a97043, collision_checker.cpp), against the lane's
world arrays as the loop's clearance takes them."""

from __future__ import annotations

import math

from purevfh.kernels.common import jit
from purevfh.kernels.geometry import clearance
from purevfh.kernels.layout import P
from purevfh.kernels.occupancy_geometry import grid_distance


@jit
def projection_time(v, omega, p):
    """sim.follow.regulated_collision.projection_time for one lane [s]."""
    res, radius = p[P.regulated_costmap_resolution], p[P.robot_radius_m]
    if abs(v) < 0.01 and abs(omega) > 0.01:
        return 2.0 * math.sin(res / 2.0 / radius) / abs(omega)
    if abs(v) > 0.0:
        return res / abs(v)
    return math.inf


@jit
def check_limits(v, carrot_dist_m, dist_to_path_end_m, p):
    """sim.follow.regulated_collision.check_limits for one lane: (horizon [s], limit [m])."""
    t_max = p[P.regulated_max_allowed_time_to_collision_up_to_carrot]
    d_min = p[P.regulated_min_distance_to_obstacle]
    if d_min <= 0.0:
        return t_max, carrot_dist_m
    t_ext = max(t_max, d_min / max(abs(v), p[P.regulated_min_approach_linear_velocity]))
    limit = carrot_dist_m
    if p[P.regulated_use_velocity_scaled_lookahead_dist] != 0.0:
        effective = d_min
        if p[P.regulated_allow_obstacle_checking_beyond_goal] == 0.0:
            effective = min(d_min, dist_to_path_end_m)
        limit = min(max(carrot_dist_m, effective), p[P.regulated_max_lookahead_dist])
    return t_ext, limit


@jit
def world_distance(px, py, b, circ, nc, rects, walls, grid_i, g_cells, g_f, g_m, g_dist, g_feat):
    """The obstacle distance of a point from the world arrays (the loop's clearance) [m]."""
    c = clearance(px, py, b, circ, nc, rects, walls)
    if grid_i >= 0:
        c = min(c, grid_distance(px, py, grid_i, g_cells, g_f, g_m, g_dist, g_feat))
    return c


@jit
def collision_imminent(x, y, theta, v, omega, carrot_dist_m, dist_to_path_end_m, p, b, circ, nc,
                       rects, walls, grid_i, g_cells, g_f, g_m, g_dist, g_feat):
    """sim.follow.regulated_collision.collision_imminent for one lane."""
    radius = p[P.robot_radius_m]
    if world_distance(x, y, b, circ, nc, rects, walls, grid_i, g_cells, g_f, g_m, g_dist,
                      g_feat) - radius < 0.0:
        return True
    dt = projection_time(v, omega, p)
    if not dt < math.inf:
        return False
    t_max, limit = check_limits(v, carrot_dist_m, dist_to_path_end_m, p)
    px, py, th = x, y, theta
    i = 1
    while i * dt < t_max:
        px = px + dt * v * math.cos(th)
        py = py + dt * v * math.sin(th)
        th = th + dt * omega
        if math.hypot(px - x, py - y) > limit:
            return False
        if world_distance(px, py, b, circ, nc, rects, walls, grid_i, g_cells, g_f, g_m, g_dist,
                          g_feat) - radius < 0.0:
            return True
        i += 1
    return False
