"""Nav2 Regulated Pure Pursuit's regulation functions over a batch of lanes: the lookahead, the
curvature, the linear-speed heuristics and the turn in place.

Re-expressed from ros-navigation/navigation2 at a3a97043 (2026-08-21),
``nav2_regulated_pure_pursuit_controller``: ``regulation_functions.hpp`` (namespace
``heuristics``) and ``regulated_pure_pursuit_controller.cpp`` (``getLookAheadDistance``,
``calculateCurvature``, ``applyConstraints``, ``shouldRotateToPath``, ``rotateToHeading``).
``p`` maps the schema's dotted keys (``regulated.*``, Nav2's parameter names) to (N,) arrays.
"""

from __future__ import annotations

import numpy as np

from purevfh.sim._ufunc import clip


def lookahead_distance(v_mps, p) -> np.ndarray:
    """``getLookAheadDistance`` [m]: ``lookahead_dist``, or with
    ``use_velocity_scaled_lookahead_dist`` ``|v| lookahead_time`` clamped to
    ``[min_lookahead_dist, max_lookahead_dist]`` (``v_mps`` (N,) the current speed)."""
    scaled = clip(np.abs(v_mps) * p["regulated.lookahead_time"],
                  p["regulated.min_lookahead_dist"], p["regulated.max_lookahead_dist"])
    return np.where(p["regulated.use_velocity_scaled_lookahead_dist"], scaled,
                    p["regulated.lookahead_dist"])


def calculate_curvature(x_l, y_l) -> np.ndarray:
    """``calculateCurvature`` [1/m] of the arc through the robot-frame point (x_l, y_l):
    ``2 y / (x^2 + y^2)``, 0 when the squared distance is at most 0.001 m^2."""
    d2 = x_l * x_l + y_l * y_l
    return np.where(d2 > 0.001, 2.0 * y_l / np.where(d2 > 0.001, d2, 1.0), 0.0)


def curvature_constraint(raw_linear_vel, curvature, regulated_linear_scaling_min_radius):
    """``curvatureConstraint`` [m/s]: ``v (1 - |r - r_min| / r_min)`` (= ``v r / r_min``) for a
    turning radius ``r = |1 / curvature|`` below ``r_min``, else ``v``."""
    r_min = regulated_linear_scaling_min_radius
    radius = 1.0 / np.maximum(np.abs(curvature), 1e-300)
    scale = 1.0 - np.abs(radius - r_min) / np.where(r_min > 0.0, r_min, 1.0)
    return np.where(radius < r_min, raw_linear_vel * scale, raw_linear_vel)


def cost_constraint(raw_linear_vel, obstacle_dist_m, cost_scaling_dist, cost_scaling_gain):
    """``costConstraint`` [m/s] with the obstacle distance ``d`` from the robot's centre given
    (Nav2 recovers it from the inflation cost at the pose, ``(f r - ln(cost) + ln 253) / f``,
    which is ``d`` exactly for the inflation layer's ``cost = 253 exp(-f (d - r))``):
    ``v gain d / cost_scaling_dist`` for ``d < cost_scaling_dist``, else ``v``. Nav2 skips
    free cells (beyond the inflation radius); here every finite distance counts."""
    d = np.maximum(obstacle_dist_m, 0.0)
    near = np.minimum(d, cost_scaling_dist)  # d where it is used (no inf * 0)
    dist = np.where(cost_scaling_dist > 0.0, cost_scaling_dist, 1.0)
    return np.where(d < cost_scaling_dist, raw_linear_vel * cost_scaling_gain * near / dist,
                    raw_linear_vel)


def approach_velocity_scaling_factor(remaining_m, end_dist_m, approach_velocity_scaling_dist):
    """``approachVelocityScalingFactor``: with less than ``approach_velocity_scaling_dist`` of
    path left (arc length ``remaining_m``), the straight-line distance to the path's end
    ``end_dist_m`` over that distance; else 1."""
    dist = np.where(approach_velocity_scaling_dist > 0.0, approach_velocity_scaling_dist, 1.0)
    return np.where(remaining_m < approach_velocity_scaling_dist, end_dist_m / dist, 1.0)


def approach_velocity_constraint(constrained_linear_vel, remaining_m, end_dist_m,
                                 min_approach_linear_velocity, approach_velocity_scaling_dist):
    """``approachVelocityConstraint`` [m/s]: ``min(v, max(v factor, min_approach))`` with ``v``
    the already constrained speed."""
    factor = approach_velocity_scaling_factor(remaining_m, end_dist_m,
                                              approach_velocity_scaling_dist)
    approach = np.maximum(constrained_linear_vel * factor, min_approach_linear_velocity)
    return np.minimum(constrained_linear_vel, approach)


def apply_constraints(linear_vel, curvature, obstacle_dist_m, remaining_m, end_dist_m, p):
    """``applyConstraints`` [m/s] of the raw speed ``linear_vel`` (the controller passes
    ``max_linear_vel`` = ``pure_pursuit.speed_mps``): the smaller of the curvature and cost
    regulations (each with its ``use_*`` switch), at least
    ``regulated_linear_scaling_min_speed``, then the approach slow-down, clamped to
    ``[0, max_linear_vel]`` (Nav2 then multiplies by the direction of travel,
    :func:`velocity_sign`; here the override does)."""
    v_max = p["pure_pursuit.speed_mps"]
    v_curv = np.where(p["regulated.use_regulated_linear_velocity_scaling"], curvature_constraint(
        linear_vel, curvature, p["regulated.regulated_linear_scaling_min_radius"]), linear_vel)
    v_cost = np.where(p["regulated.use_cost_regulated_linear_velocity_scaling"], cost_constraint(
        linear_vel, obstacle_dist_m, p["regulated.cost_scaling_dist"],
        p["regulated.cost_scaling_gain"]), linear_vel)
    v = np.maximum(np.minimum(v_curv, v_cost), p["regulated.regulated_linear_scaling_min_speed"])
    v = approach_velocity_constraint(v, remaining_m, end_dist_m,
                                     p["regulated.min_approach_linear_velocity"],
                                     p["regulated.approach_velocity_scaling_dist"])
    return clip(np.abs(v), 0.0, v_max)


def velocity_sign(carrot_x_m, p) -> np.ndarray:
    """The direction of travel (``computeVelocityCommands``' ``x_vel_sign``): -1 where
    ``allow_reversing`` and the carrot is behind the robot (robot-frame x < 0), else +1."""
    back = (np.asarray(p["regulated.allow_reversing"]) != 0) & (carrot_x_m < 0.0)
    return np.where(back, -1.0, 1.0)


def should_rotate_to_path(angle_to_path, p) -> np.ndarray:
    """``shouldRotateToPath``: ``use_rotate_to_heading`` and the direction ``angle_to_path``
    [rad] more than ``rotate_to_heading_min_angle`` off the heading."""
    return (np.asarray(p["regulated.use_rotate_to_heading"]) != 0) & (
        np.abs(angle_to_path) > p["regulated.rotate_to_heading_min_angle"])


def rotate_to_heading(angle_to_path, omega_now, dt_s, p):
    """``rotateToHeading``: (v = 0, omega) with omega ``+-rotate_to_heading_angular_vel`` toward
    ``angle_to_path`` [rad], clamped to the current rate ``omega_now`` +- ``max_angular_accel
    dt_s`` and then to at most ``sqrt(2 max_angular_accel |angle|)`` (no overshoot)."""
    sign = np.where(angle_to_path > 0.0, 1.0, -1.0)
    accel = p["regulated.max_angular_accel"]
    omega = clip(sign * p["regulated.rotate_to_heading_angular_vel"], omega_now - accel * dt_s,
                 omega_now + accel * dt_s)
    to_stop = np.sqrt(2.0 * accel * np.abs(angle_to_path))
    omega = np.where(np.abs(omega) > to_stop, sign * to_stop, omega)
    return np.zeros(np.shape(omega)), omega
