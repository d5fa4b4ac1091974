"""Nav2 Regulated Pure Pursuit's collision check of a command over a batch of lanes.

Re-expressed from ros-navigation/navigation2 at a3a97043,
``nav2_regulated_pure_pursuit_controller/src/collision_checker.cpp``
(``CollisionChecker::isCollisionImminent``): the current pose is checked first; then the
command (v, omega) is projected by Euler steps of ``projection_time`` (the time to move one
costmap cell, ``costmap_resolution / |v|``, or for a turn in place the time for the robot's rim
to move one cell, ``2 sin(res / 2 / r) / |omega|``) while ``i dt <`` the time horizon, stopping
once the projection is farther (straight line) from the pose than the distance limit (the
carrot's distance, or with ``min_distance_to_obstacle`` > 0 the extended one below). A pose is
in collision when an obstacle is within the robot's radius (Nav2: the footprint's cost is
lethal; here the world's exact distance stands in for the costmap).
"""

from __future__ import annotations

import numpy as np


def projection_time(v, omega, p) -> np.ndarray:
    """The projection's time step [s] (module docstring); inf for a robot at rest."""
    res, radius = p["regulated.costmap_resolution"], p["robot.radius_m"]
    turning = (np.abs(v) < 0.01) & (np.abs(omega) > 0.01)
    rim = 2.0 * np.sin(res / 2.0 / radius) / np.maximum(np.abs(omega), 1e-300)
    straight = np.where(np.abs(v) > 0.0, res / np.maximum(np.abs(v), 1e-300), np.inf)
    return np.where(turning, rim, straight)


def check_limits(v, carrot_dist_m, dist_to_path_end_m, p):
    """(time horizon [s], distance limit [m]) of the projection: the
    ``max_allowed_time_to_collision_up_to_carrot`` and the carrot's distance; with
    ``min_distance_to_obstacle`` > 0 the horizon is at least that distance over ``max(|v|,
    min_approach_linear_velocity)`` and, with a velocity-scaled lookahead, the limit is the
    larger of the carrot's distance and ``min_distance_to_obstacle`` (at most the path left
    unless ``allow_obstacle_checking_beyond_goal``), at most ``max_lookahead_dist``."""
    t_max = p["regulated.max_allowed_time_to_collision_up_to_carrot"]
    d_min = p["regulated.min_distance_to_obstacle"]
    on = d_min > 0.0
    t_ext = np.maximum(t_max, d_min / np.maximum(np.abs(v),
                                                  p["regulated.min_approach_linear_velocity"]))
    effective = np.where(p["regulated.allow_obstacle_checking_beyond_goal"], d_min,
                         np.minimum(d_min, dist_to_path_end_m))
    scaled = np.minimum(np.maximum(carrot_dist_m, effective), p["regulated.max_lookahead_dist"])
    limit = np.where(on & (np.asarray(p["regulated.use_velocity_scaled_lookahead_dist"]) != 0),
                     scaled, carrot_dist_m)
    return np.where(on, t_ext, t_max), limit


def collision_imminent(x, y, theta, v, omega, carrot_dist_m, dist_to_path_end_m, p,
                       clearance_fn) -> np.ndarray:
    """(N,) bool: the pose or the command's projection is in collision (module docstring);
    ``clearance_fn(px, py)`` is the obstacle distance of points from the robot's centre (N,)."""
    radius = p["robot.radius_m"]
    hit = clearance_fn(x, y) - radius < 0.0
    dt = projection_time(v, omega, p)
    t_max, limit = check_limits(v, carrot_dist_m, dist_to_path_end_m, p)
    px, py, th = np.array(x, dtype=float), np.array(y, dtype=float), np.array(theta, dtype=float)
    step_dt = np.where(np.isfinite(dt), dt, 0.0)
    going = np.isfinite(dt)
    i = 1
    while True:
        going &= i * dt < t_max  # Nav2's loop condition, before its i++
        if not going.any():
            break
        px = px + step_dt * v * np.cos(th)
        py = py + step_dt * v * np.sin(th)
        th = th + step_dt * omega
        going &= np.hypot(px - x, py - y) <= limit  # past the carrot: no longer checked
        hit |= going & (clearance_fn(px, py) - radius < 0.0)
        i += 1
    return hit
