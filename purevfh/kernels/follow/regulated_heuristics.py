"""sim.follow.regulated_heuristics for one lane: Nav2 Regulated Pure Pursuit's lookahead,
curvature, linear-speed regulations and turn in place (ros-navigation/navigation2 a3a97043,
regulation_functions.hpp and regulated_pure_pursuit_controller.cpp)."""

from __future__ import annotations

import math

from purevfh.kernels.common import clip, jit
from purevfh.kernels.layout import P


@jit
def lookahead_distance(v, p):
    """sim.follow.regulated_heuristics.lookahead_distance for one lane [m]."""
    if p[P.regulated_use_velocity_scaled_lookahead_dist] == 0.0:
        return p[P.regulated_lookahead_dist]
    return clip(abs(v) * p[P.regulated_lookahead_time], p[P.regulated_min_lookahead_dist],
                p[P.regulated_max_lookahead_dist])


@jit
def calculate_curvature(x_l, y_l):
    """sim.follow.regulated_heuristics.calculate_curvature for one point [1/m]."""
    d2 = x_l * x_l + y_l * y_l
    if d2 > 0.001:
        return 2.0 * y_l / d2
    return 0.0


@jit
def curvature_constraint(raw_linear_vel, curvature, regulated_linear_scaling_min_radius):
    """sim.follow.regulated_heuristics.curvature_constraint for one lane [m/s]."""
    r_min = regulated_linear_scaling_min_radius
    radius = 1.0 / max(abs(curvature), 1e-300)
    if radius < r_min:
        return raw_linear_vel * (1.0 - abs(radius - r_min) / (r_min if r_min > 0.0 else 1.0))
    return raw_linear_vel


@jit
def cost_constraint(raw_linear_vel, obstacle_dist_m, cost_scaling_dist, cost_scaling_gain):
    """sim.follow.regulated_heuristics.cost_constraint for one lane [m/s]."""
    d = max(obstacle_dist_m, 0.0)
    if d < cost_scaling_dist:
        dist = cost_scaling_dist if cost_scaling_dist > 0.0 else 1.0
        return raw_linear_vel * cost_scaling_gain * d / dist
    return raw_linear_vel


@jit
def approach_velocity_constraint(constrained_linear_vel, remaining_m, end_dist_m,
                                 min_approach_linear_velocity, approach_velocity_scaling_dist):
    """sim.follow.regulated_heuristics.approach_velocity_constraint for one lane [m/s]."""
    factor = 1.0
    if remaining_m < approach_velocity_scaling_dist:
        dist = approach_velocity_scaling_dist if approach_velocity_scaling_dist > 0.0 else 1.0
        factor = end_dist_m / dist
    approach = max(constrained_linear_vel * factor, min_approach_linear_velocity)
    return min(constrained_linear_vel, approach)


@jit
def apply_constraints(linear_vel, curvature, obstacle_dist_m, remaining_m, end_dist_m, p):
    """sim.follow.regulated_heuristics.apply_constraints for one lane [m/s]."""
    v_max = p[P.pure_pursuit_speed_mps]
    v_curv = linear_vel
    if p[P.regulated_use_regulated_linear_velocity_scaling] != 0.0:
        v_curv = curvature_constraint(linear_vel, curvature,
                                      p[P.regulated_regulated_linear_scaling_min_radius])
    v_cost = linear_vel
    if p[P.regulated_use_cost_regulated_linear_velocity_scaling] != 0.0:
        v_cost = cost_constraint(linear_vel, obstacle_dist_m, p[P.regulated_cost_scaling_dist],
                                 p[P.regulated_cost_scaling_gain])
    v = max(min(v_curv, v_cost), p[P.regulated_regulated_linear_scaling_min_speed])
    v = approach_velocity_constraint(v, remaining_m, end_dist_m,
                                     p[P.regulated_min_approach_linear_velocity],
                                     p[P.regulated_approach_velocity_scaling_dist])
    return clip(abs(v), 0.0, v_max)


@jit
def velocity_sign(carrot_x_m, p):
    """sim.follow.regulated_heuristics.velocity_sign for one lane."""
    if p[P.regulated_allow_reversing] != 0.0 and carrot_x_m < 0.0:
        return -1.0
    return 1.0


@jit
def should_rotate_to_path(angle_to_path, p):
    """sim.follow.regulated_heuristics.should_rotate_to_path for one lane."""
    return (p[P.regulated_use_rotate_to_heading] != 0.0
            and abs(angle_to_path) > p[P.regulated_rotate_to_heading_min_angle])


@jit
def rotate_to_heading(angle_to_path, omega_now, dt_s, p):
    """sim.follow.regulated_heuristics.rotate_to_heading for one lane: (0, omega)."""
    sign = 1.0 if angle_to_path > 0.0 else -1.0
    accel = p[P.regulated_max_angular_accel]
    omega = clip(sign * p[P.regulated_rotate_to_heading_angular_vel], omega_now - accel * dt_s,
                 omega_now + accel * dt_s)
    to_stop = math.sqrt(2.0 * accel * abs(angle_to_path))
    if abs(omega) > to_stop:
        omega = sign * to_stop
    return 0.0, omega
