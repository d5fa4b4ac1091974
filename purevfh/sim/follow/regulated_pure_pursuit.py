"""``pure_pursuit.variant = "regulated"``: Nav2's Regulated Pure Pursuit on a batch of lanes,
plus a single-robot controller (:class:`RegulatedPurePursuit`).

Read from ros-navigation/navigation2 at a3a97043 (2026-08-21; the humble branch at 3c3db59d
for the older lookahead tests): ``nav2_regulated_pure_pursuit_controller``'s
``parameter_handler.cpp`` (names and defaults: the schema's ``regulated.*``),
``regulated_pure_pursuit_controller.cpp`` (``computeVelocityCommands``, orchestrated here),
``regulation_functions.hpp`` (:mod:`.regulated_heuristics`), ``collision_checker.cpp``
(:mod:`.regulated_collision`) and ``dynamic_window_pure_pursuit_functions.hpp``
(:mod:`.regulated_dynamic_window`). The controller's ``max_linear_vel`` is
``pure_pursuit.speed_mps``; its control period is ``sim.dt_s``. Each step of a regulated lane:

1. **pursue** (:func:`nav_fields`, before the navigator): the lookahead (``getLookAheadDistance``
   from the previous applied speed), the carrot that far along the path from the report's
   forward projection, the curvature ``2 y / (x^2 + y^2)`` of the carrot (or of the point
   ``curvature_lookahead_dist`` ahead with ``use_fixed_curvature_lookahead``) and the regulated
   speed ``applyConstraints``; the navigator gets that speed and curvature (``pure_pursuit_only``
   then commands Nav2's ``omega = v curvature``; the VFH laws add VFH's steering).
2. **override** (:func:`override_command`, after the navigator): **rotate to heading** toward
   the pursued direction (VFH's steering where the law uses VFH and VFH has one, else the
   carrot: rotating toward the carrot undid VFH's detours) with Nav2's angular-acceleration
   clamp and slow-down; otherwise with ``use_dynamic_window`` the DWPP command from the last
   one; then the **collision check** of the command: a collision gives a zero twist (Nav2's
   controller raises ``NoValidControl`` and the controller server publishes zero velocity).

Not modelled (docs/regulated_pure_pursuit.md): the rotation to the goal's heading (goals here
have no heading), ``use_cancel_deceleration`` (runs are never cancelled),
the costmap (the world's exact obstacle distance stands in
for the inflation cost and the footprint's lethal cost) and Nav2's circle-intersection carrot
(the carrot here is at the lookahead's arc length along the path).
"""

from __future__ import annotations

import numpy as np

from purevfh.sim.geometry import clearance_all

from . import regulated_heuristics as heur
from .pure_pursuit import (
    Target,
    lookahead_target,
    make_paths,
    point_at,
    project_forward,
    pursuit_curvature,
    to_robot_frame,
)
from .regulated_collision import collision_imminent
from .regulated_dynamic_window import dynamic_window_velocities


def curvature_point(x, y, theta, path, s, p) -> Target:
    """The point ``curvature_lookahead_dist`` along the path from progress ``s``; past the
    path's end it stops there, or with ``interpolate_curvature_after_goal`` (Nav2: only with
    ``use_fixed_curvature_lookahead``) it continues straight along the last segment."""
    reach = s + p["regulated.curvature_lookahead_dist"]
    ex, ey, heading = point_at(path, reach)
    beyond = np.maximum(reach - path.total, 0.0) * (
        np.asarray(p["regulated.interpolate_curvature_after_goal"]) != 0)
    px, py = ex + beyond * np.cos(heading), ey + beyond * np.sin(heading)
    xl, yl = to_robot_frame(x, y, theta, px, py)
    return Target(px, py, xl, yl, np.arctan2(yl, xl), np.hypot(xl, yl))


def regulation_curvature(tg, tc, p) -> np.ndarray:
    """The curvature [1/m] of the regulation and the command: the carrot's ``tg``, or with
    ``use_fixed_curvature_lookahead`` that of the curvature point ``tc`` (both
    pure_pursuit.Target)."""
    fixed = np.asarray(p["regulated.use_fixed_curvature_lookahead"]) != 0
    return np.where(fixed, heur.calculate_curvature(tc.x_l, tc.y_l),
                    heur.calculate_curvature(tg.x_l, tg.y_l))


def nav_fields(tg, tc, clearance_m, remaining_m, end_dist_m, p):
    """The navigator's inputs of regulated lanes from the carrot ``tg`` and the curvature point
    ``tc``: (v_cruise = the regulated speed [m/s], theta_t [rad], sin(theta_t), kappa [1/m],
    turn_gain = 2 v / L [rad/s]); ``clearance_m`` is the loop's clearance (obstacle distance
    less the robot radius), ``remaining_m`` the path's arc length left, ``end_dist_m`` the
    straight-line distance to its end."""
    theta_t, sin_t, _ = pursuit_curvature(tg.target_rel, tg.dist_m)
    kappa = regulation_curvature(tg, tc, p)
    v = heur.apply_constraints(p["pure_pursuit.speed_mps"], kappa,
                               clearance_m + p["robot.radius_m"], remaining_m, end_dist_m, p)
    return v, theta_t, sin_t, kappa, 2.0 * v / np.maximum(tg.dist_m, 1e-6)


def command_curvature(v, omega, target_rel, dist_m) -> np.ndarray:
    """The curvature [1/m] the dynamic window follows: the navigator's ``omega / v``, or the
    carrot's where ``v`` is 0."""
    carrot = heur.calculate_curvature(dist_m * np.cos(target_rel), dist_m * np.sin(target_rel))
    moving = np.abs(v) > 1e-9
    return np.where(moving, omega / np.where(moving, v, 1.0), carrot)


def override_command(q, pursued_rel, p, dt_s, clearance_fn):
    """The post-navigator stage of regulated lanes (module docstring, step 2): ``q`` holds the
    navigator's (v, omega), the pose, the carrot's direction and distance, the last command
    (v_prev, omega_prev), the path left and the follower's regulated speed and curvature
    (v_cruise, kappa; follower.OverrideInputs); ``pursued_rel`` [rad] is the direction rotated
    toward. With ``allow_reversing`` and the carrot behind, the command is ``(-v_cruise,
    -v_cruise kappa)`` (Nav2's; VFH steers forward only). Returns (v [m/s], omega [rad/s])."""
    sign = heur.velocity_sign(q.dist_m * np.cos(q.target_rel), p)
    back = sign < 0.0  # reversing: Nav2's own command (-v_regulated, its curvature), no VFH
    v_nav = np.where(back, -q.v_cruise, q.v)
    w_nav = np.where(back, -q.v_cruise * q.kappa, q.omega)
    angle = np.where(back, np.angle(-np.exp(1j * pursued_rel)), pursued_rel)  # + pi, wrapped
    rotate = heur.should_rotate_to_path(angle, p)
    v_rot, w_rot = heur.rotate_to_heading(angle, q.omega_prev, dt_s, p)
    v_dw, w_dw = dynamic_window_velocities(
        q.v_prev, q.omega_prev, v_nav, command_curvature(v_nav, w_nav, q.target_rel, q.dist_m),
        sign, dt_s, p)
    window = np.asarray(p["regulated.use_dynamic_window"]) != 0
    v = np.where(rotate, v_rot, np.where(window, v_dw, v_nav))
    omega = np.where(rotate, w_rot, np.where(window, w_dw, w_nav))
    check = np.asarray(p["regulated.use_collision_detection"]) != 0
    hit = check & collision_imminent(q.x, q.y, q.theta, v, omega, q.dist_m, q.remaining_m, p,
                                     clearance_fn)
    return np.where(hit, 0.0, v), np.where(hit, 0.0, omega)


def world_clearance(bounds, circles, rects, walls, grid):
    """clearance_fn over the given lanes' obstacles (geometry.clearance_all)."""
    return lambda px, py: clearance_all(px, py, bounds, circles, rects, walls, grid)


def nav2_defaults() -> dict[str, float]:
    """Nav2's defaults of the parameters the single-robot controller takes: every
    ``regulated.*`` key of the schema with ``pure_pursuit.speed_mps`` (max_linear_vel),
    ``robot.radius_m`` (its footprint) and ``sim.dt_s`` (the control period, 1 / 20 Hz)."""
    from purevfh.model.params import PARAMS

    out = {k: float(v.default) for k, v in PARAMS.items() if k.startswith("regulated.")}
    return {**out, "pure_pursuit.speed_mps": 0.5, "robot.radius_m": 0.2, "sim.dt_s": 0.05}


class _Command:
    """The single-robot controller's OverrideInputs (the fields override_command reads)."""

    def __init__(self, **fields):
        self.__dict__.update(fields)


class RegulatedPurePursuit:
    """One robot's controller: ``ctrl((x, y, theta), v_mps, omega_radps=0, clearance_m=inf,
    clearance_fn=None) -> (v, omega, carrot)`` with the robot's current speeds, its clearance
    (obstacle distance less the radius) and ``clearance_fn(px, py)`` the obstacle distance of
    points for the collision check (None: free space). Pure Pursuit's ``omega = v kappa`` with
    Nav2's regulations (no VFH); keeps its forward projection and last command between calls.
    ``params`` override :func:`nav2_defaults` by their dotted names."""

    def __init__(self, waypoints, **params):
        defaults = nav2_defaults()
        unknown = set(params) - set(defaults)
        if unknown:
            raise KeyError(f"unknown parameters {sorted(unknown)}")
        self.p = {k: np.array([float(v)]) for k, v in {**defaults, **params}.items()}
        self.path = make_paths([np.asarray(waypoints, dtype=np.float64)])
        self.s_m = np.zeros(1)
        self.last = (np.zeros(1), np.zeros(1))

    def __call__(self, pose, v_mps: float, omega_radps: float = 0.0,
                 clearance_m: float = np.inf, clearance_fn=None):
        x, y, theta = (np.array([float(c)]) for c in pose)
        p, path = self.p, self.path
        la = heur.lookahead_distance(np.array([float(v_mps)]), p)
        self.s_m = project_forward(x, y, path, self.s_m, la + 1.5)
        tg = lookahead_target(x, y, theta, path, self.s_m, la)
        tc = curvature_point(x, y, theta, path, self.s_m, p)
        end = np.hypot(path.goal[:, 0] - x, path.goal[:, 1] - y)
        v, _, _, kappa, _ = nav_fields(tg, tc, np.array([clearance_m]), path.total - self.s_m,
                                       end, p)
        q = _Command(v=v, omega=v * kappa, v_cruise=v, kappa=kappa, x=x, y=y, theta=theta,
                     target_rel=tg.target_rel,
                     dist_m=tg.dist_m, v_prev=self.last[0], omega_prev=np.array([omega_radps]),
                     remaining_m=path.total - self.s_m)
        fn = clearance_fn or (lambda px, py: np.full(np.shape(px), np.inf))
        pursued = np.where(np.asarray(p["regulated.use_fixed_curvature_lookahead"]) != 0,
                           tc.target_rel, tg.target_rel)
        v, omega = override_command(q, pursued, p, p["sim.dt_s"], fn)
        self.last = (v, omega)
        return float(v[0]), float(omega[0]), (float(tg.x[0]), float(tg.y[0]))
