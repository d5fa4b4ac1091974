"""``pure_pursuit.variant = "regulated"``: Nav2's Regulated Pure Pursuit on a batch of lanes,
plus a single-robot controller (:class:`RegulatedPurePursuit`).

Parameters ``regulated.*`` (Nav2's names and defaults, units in the names); the desired speed is
``pure_pursuit.speed_mps``. Each step of a regulated lane:

1. **Lookahead** (:func:`lookahead_distance`): ``|v| lookahead_time_s`` clamped to
   ``[min_lookahead_m, max_lookahead_m]``, with ``v`` the previous applied speed (or the fixed
   ``lookahead_dist_m`` with ``velocity_scaled_lookahead`` off). The lookahead point is this far
   along the path from the report's forward projection.
2. **Curvature** ``kappa = 2 sin(alpha) / L`` of the arc to the lookahead point (the report's
   ``pursuit_curvature``; Nav2's ``2 y / L^2``).
3. **Regulated speed** (:func:`regulated_speed`): ``v_des`` scaled by ``r / min_radius_m`` when
   the turning radius ``r = 1 / |kappa|`` is below ``min_radius_m``; by ``cost_scaling_gain d /
   cost_scaling_dist_m`` when the nearest obstacle is closer than ``cost_scaling_dist_m`` to the
   robot's centre (``d`` = clearance + robot radius; Nav2 recovers ``d`` from the costmap's
   inflation cost); the smaller of the two, floored at ``min_speed_mps``; then at most
   ``v_des * remaining / approach_distance_m`` within ``approach_distance_m`` of the path's end
   (floored at ``min_approach_speed_mps``); clamped to ``[0, v_des]``.
4. After the navigator (:func:`override_command`): **rotate to heading** - when the pursued
   direction (the loop passes VFH's steering direction, the target where VFH has none: Nav2
   has no VFH, and rotating toward the carrot undid VFH's detours, all four static seed runs
   ending stuck) is more than ``rotate_min_angle_rad`` off, ``v = 0`` and ``omega = +-
   rotate_omega_radps`` toward it; **collision check** - the command ``(v, omega)`` projected
   along its arc, every ``collision_step_m`` up to ``|v| collision_time_s`` and at most the
   distance to the lookahead point (Nav2 projects up to the carrot), against the world at time
   t; a sample inside an obstacle (clearance < robot radius) sets ``v = 0`` (omega is kept, so
   the robot can still turn; Nav2's controller raises and the robot stops).

Not modelled: Nav2's rotate to the goal's heading (paths here have no goal heading), reversing,
and the acceleration limits (the loop's ``limit_command`` applies the robot's).
"""

from __future__ import annotations

import numpy as np

from purevfh.sim._ufunc import clip
from purevfh.sim.geometry import clearance_all
from purevfh.sim.motion.robot import integrate_arc

from .pure_pursuit import lookahead_target, make_paths, project_forward, pursuit_curvature


def lookahead_distance(v_mps, p) -> np.ndarray:
    """Lookahead [m] of regulated lanes from the previous applied speed ``v_mps`` (N,)."""
    scaled = clip(np.abs(v_mps) * p["regulated.lookahead_time_s"], p["regulated.min_lookahead_m"],
                  p["regulated.max_lookahead_m"])
    return np.where(p["regulated.velocity_scaled_lookahead"], scaled,
                    p["regulated.lookahead_dist_m"])


def curvature_scale(kappa, min_radius_m) -> np.ndarray:
    """Speed factor of the curvature regulation: ``r / min_radius_m`` for a turning radius
    ``r = 1 / |kappa|`` below ``min_radius_m``, else 1."""
    radius = 1.0 / np.maximum(np.abs(kappa), 1e-12)
    return np.where(radius < min_radius_m, radius / np.maximum(min_radius_m, 1e-12), 1.0)


def proximity_scale(obstacle_dist_m, scaling_dist_m, gain) -> np.ndarray:
    """Speed factor of the proximity regulation: ``gain d / scaling_dist_m`` for an obstacle
    distance ``d`` (from the robot's centre) below ``scaling_dist_m``, else 1."""
    d = np.maximum(obstacle_dist_m, 0.0)
    return np.where(d < scaling_dist_m, gain * d / np.maximum(scaling_dist_m, 1e-12), 1.0)


def approach_speed(v_des, remaining_m, approach_dist_m, min_approach_mps) -> np.ndarray:
    """Speed limit [m/s] near the goal: ``v_des remaining / approach_dist_m`` within
    ``approach_dist_m`` of the path's end, floored at ``min_approach_mps``; else ``v_des``."""
    scale = np.where(remaining_m < approach_dist_m,
                     remaining_m / np.maximum(approach_dist_m, 1e-12), 1.0)
    return np.where(v_des * scale < min_approach_mps, min_approach_mps, v_des * scale)


def regulated_speed(kappa, clearance_m, remaining_m, p) -> np.ndarray:
    """Regulated linear speed [m/s] (module docstring, step 3); ``clearance_m`` is the loop's
    clearance (obstacle distance less the robot radius)."""
    v_des = p["pure_pursuit.speed_mps"]
    v_curv = v_des * curvature_scale(kappa, p["regulated.min_radius_m"])
    v_cost = v_des * proximity_scale(clearance_m + p["robot.radius_m"],
                                     p["regulated.cost_scaling_dist_m"],
                                     p["regulated.cost_scaling_gain"])
    v = np.maximum(np.minimum(v_curv, v_cost), p["regulated.min_speed_mps"])
    v = np.minimum(v, approach_speed(v_des, remaining_m, p["regulated.approach_distance_m"],
                                     p["regulated.min_approach_speed_mps"]))
    return clip(v, 0.0, v_des)


def nav_fields(target_rel, dist_m, clearance_m, remaining_m, p):
    """The navigator's inputs of regulated lanes: (v_cruise = the regulated speed [m/s],
    theta_t [rad], sin(theta_t), kappa [1/m], turn_gain = 2 v / L [rad/s])."""
    theta_t, sin_t, kappa = pursuit_curvature(target_rel, dist_m)
    v = regulated_speed(kappa, clearance_m, remaining_m, p)
    return v, theta_t, sin_t, kappa, 2.0 * v / np.maximum(dist_m, 1e-6)


def rotate_to_heading(v, omega, target_rel, p):
    """(v, omega) with the turn in place toward the target where it is more than
    ``rotate_min_angle_rad`` off the heading."""
    rotate = np.abs(target_rel) > p["regulated.rotate_min_angle_rad"]
    turn = np.where(target_rel > 0.0, 1.0, -1.0) * p["regulated.rotate_omega_radps"]
    return np.where(rotate, 0.0, v), np.where(rotate, turn, omega)


def samples_ahead(v, dist_m, p) -> np.ndarray:
    """(N,) number of collision-check samples: arc lengths ``i * collision_step_m``, i >= 1, up
    to ``min(|v| collision_time_s, dist_m)``."""
    reach = np.minimum(np.abs(v) * p["regulated.collision_time_s"], dist_m)
    return np.floor(reach / p["regulated.collision_step_m"] + 1e-9).astype(np.int64)


def collision_ahead(x, y, theta, v, omega, dist_m, p, clearance_fn) -> np.ndarray:
    """(N,) bool: a sample of the arc of (v, omega) from the pose is inside an obstacle
    (``clearance_fn(px, py)`` = clearance of the points before the robot radius, (N,))."""
    n = samples_ahead(v, dist_m, p)
    hit = np.zeros(np.shape(x), dtype=bool)
    step = p["regulated.collision_step_m"]
    speed = np.maximum(np.abs(v), 1e-12)
    for i in range(1, int(n.max(initial=0)) + 1):
        px, py, _ = integrate_arc(x, y, theta, v, omega, i * step / speed)
        inside = clearance_fn(px, py) - p["robot.radius_m"] < 0.0
        hit |= (i <= n) & inside
    return hit


def override_command(v, omega, x, y, theta, target_rel, dist_m, p, clearance_fn):
    """The post-navigator stage of regulated lanes: rotate to heading, then v = 0 where the
    command's arc would collide (module docstring, step 4)."""
    v, omega = rotate_to_heading(v, omega, target_rel, p)
    hit = collision_ahead(x, y, theta, v, omega, dist_m, p, clearance_fn)
    return np.where(hit, 0.0, v), omega


def world_clearance(bounds, circles, rects, walls, grid):
    """clearance_fn over the given lanes' obstacles (geometry.clearance_all)."""
    return lambda px, py: clearance_all(px, py, bounds, circles, rects, walls, grid)


#: Nav2's defaults of the parameters the single-robot controller takes (regulated.* names).
DEFAULTS = {"pure_pursuit.speed_mps": 0.5, "robot.radius_m": 0.2,
            "regulated.velocity_scaled_lookahead": True, "regulated.lookahead_dist_m": 0.6,
            "regulated.lookahead_time_s": 1.5, "regulated.min_lookahead_m": 0.3,
            "regulated.max_lookahead_m": 0.9, "regulated.min_radius_m": 0.9,
            "regulated.min_speed_mps": 0.25, "regulated.cost_scaling_dist_m": 0.6,
            "regulated.cost_scaling_gain": 1.0, "regulated.approach_distance_m": 0.6,
            "regulated.min_approach_speed_mps": 0.05, "regulated.rotate_min_angle_rad": 0.785,
            "regulated.rotate_omega_radps": 1.8, "regulated.collision_time_s": 1.0,
            "regulated.collision_step_m": 0.05}


class RegulatedPurePursuit:
    """One robot's controller: ``ctrl((x, y, theta), v_mps, clearance_m=inf, clearance_fn=None)``
    -> ``(v, omega, carrot)`` with ``v_mps`` the robot's current speed, ``clearance_m`` its
    clearance (obstacle distance less the radius) and ``clearance_fn(px, py)`` the obstacle
    distance of points for the collision check (None: free space). Keeps its forward projection
    between calls; the command is Pure Pursuit's ``omega = v kappa`` with the regulations above
    (no VFH). ``params`` override :data:`DEFAULTS` by their dotted names."""

    def __init__(self, waypoints, **params):
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise KeyError(f"unknown parameters {sorted(unknown)}")
        self.p = {k: np.array([float(v)]) for k, v in {**DEFAULTS, **params}.items()}
        self.path = make_paths([np.asarray(waypoints, dtype=np.float64)])
        self.s_m = np.zeros(1)

    def __call__(self, pose, v_mps: float, clearance_m: float = np.inf, clearance_fn=None):
        x, y, theta = (np.array([float(c)]) for c in pose)
        p = self.p
        la = lookahead_distance(np.array([float(v_mps)]), p)
        self.s_m = project_forward(x, y, self.path, self.s_m, la + 1.5)
        tg = lookahead_target(x, y, theta, self.path, self.s_m, la)
        remaining = self.path.total - self.s_m
        v, _, _, kappa, _ = nav_fields(tg.target_rel, tg.dist_m, np.array([clearance_m]),
                                       remaining, p)
        fn = clearance_fn or (lambda px, py: np.full(np.shape(px), np.inf))
        v, omega = override_command(v, v * kappa, x, y, theta, tg.target_rel, tg.dist_m, p, fn)
        return float(v[0]), float(omega[0]), (float(tg.x[0]), float(tg.y[0]))
