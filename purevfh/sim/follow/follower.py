"""The path-follower stage: each lane's ``pure_pursuit.variant``.

:data:`VARIANTS` is the stage's table (:class:`purevfh.sim.variants.StageTable`): variant name
-> its :class:`Follower`, the functions of the two points where the time loop
(:func:`purevfh.sim.simulate.step`) consults the follower, each over the lanes that use it:

* ``pursue(q: PursueInputs, p) -> Pursuit`` (:func:`pursue`): the path projection (progress),
  the lookahead point and what the navigator gets of the follower (cruise speed, clipped target
  direction and its sine, curvature, turn gain);
* ``override(q: OverrideInputs, p, grids) -> (v, omega)`` (:func:`override`): the command
  after the navigator (``unchanged`` for a follower without one).

The variants: ``report`` (:mod:`.pure_pursuit`: forward-only projection, the lookahead point
``lookahead_m`` ahead, curvature ``2 sin(alpha) / L``, cruise speed scaled down over the last
lookahead), ``matlab`` (:mod:`.matlab_pure_pursuit`: its own projection and command) and
``regulated`` (:mod:`.regulated_pure_pursuit`: Nav2's lookahead, curvature and regulated speed,
then rotate to heading, the dynamic window and the collision check after the navigator).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from purevfh.model import algorithms

from ..variants import StageTable
from ..world import WorldBatch
from . import matlab_pure_pursuit as matlab
from . import regulated_heuristics
from . import regulated_pure_pursuit as regulated
from .pure_pursuit import (
    PathBatch,
    cruise_speed,
    lookahead_target,
    project_forward,
    pursuit_curvature,
    turn_gain,
)


class PursueInputs(NamedTuple):
    """What the follower sees of one step, per lane: pose [m, m, rad], the path, the previous
    progress [m], the projection's search window [m], the previous applied speed [m/s], the
    clearance [m] and the distance to the goal [m]."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    path: PathBatch
    s_prev: np.ndarray
    window_m: np.ndarray
    v_prev: np.ndarray
    clearance_m: np.ndarray
    goal_dist_m: np.ndarray


class Pursuit(NamedTuple):
    """The follower's output per lane: progress [m], the lookahead point (world x, y [m], robot
    frame x_l, y_l [m], direction ``target_rel`` [rad], distance ``dist_m`` [m]) and for the
    navigator (purevfh.sim.navigate.navigator.NavInputs) the cruise speed [m/s], the clipped
    target direction ``theta_t`` [rad], its sine, the curvature ``kappa`` [1/m] and the turn
    gain [rad/s]."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    x_l: np.ndarray
    y_l: np.ndarray
    target_rel: np.ndarray
    dist_m: np.ndarray
    v_cruise: np.ndarray
    theta_t: np.ndarray
    sin_t: np.ndarray
    kappa: np.ndarray
    turn_gain_radps: np.ndarray


class OverrideInputs(NamedTuple):
    """What a follower sees after the navigator, per lane: the command (v [m/s], omega
    [rad/s]), the pose, the lookahead point's direction and distance, VFH's steering direction
    (NaN: none), the world (purevfh.sim.world.WorldBatch), its circles at time t (N, M, 3),
    the occupancy-grid index (None: no grids; the grids themselves are shared), the last
    applied command (v_prev [m/s], omega_prev [rad/s]), the path's arc length left [m], the
    follower's cruise speed [m/s] and curvature [1/m] of this step and the control period dt_s
    [s]."""

    v: np.ndarray
    omega: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    target_rel: np.ndarray
    dist_m: np.ndarray
    steer_rel: np.ndarray
    world: WorldBatch
    circles: np.ndarray
    grid_index: np.ndarray | None
    v_prev: np.ndarray
    omega_prev: np.ndarray
    remaining_m: np.ndarray
    v_cruise: np.ndarray
    kappa: np.ndarray
    dt_s: float


class Follower(NamedTuple):
    """A path follower's functions (module docstring)."""

    pursue: Callable[..., Pursuit]
    override: Callable[..., tuple[np.ndarray, np.ndarray]]


def pursuit(q: PursueInputs, s, lookahead_m, nav) -> Pursuit:
    """The Pursuit of progress ``s`` and lookahead distance ``lookahead_m`` [m]; ``nav(tg,
    remaining_m)`` gives the navigator's fields (v_cruise, theta_t, sin_t, kappa,
    turn_gain_radps)."""
    tg = lookahead_target(q.x, q.y, q.theta, q.path, s, lookahead_m)
    return Pursuit(s, *tg, *nav(tg, q.path.total - s))


def report_pursue(q: PursueInputs, p) -> Pursuit:
    """``report``: the forward projection, the lookahead point ``lookahead_m`` ahead, curvature
    and cruise speed of the report's Pure Pursuit."""
    speed, lookahead = p["pure_pursuit.speed_mps"], p["pure_pursuit.lookahead_m"]

    def nav(tg, remaining_m):
        theta_t, sin_t, kappa = pursuit_curvature(tg.target_rel, tg.dist_m)
        v_cruise = cruise_speed(speed, lookahead, remaining_m, q.goal_dist_m)
        return v_cruise, theta_t, sin_t, kappa, turn_gain(
            v_cruise, speed, p["pure_pursuit.min_speed_mps"], tg.dist_m)

    s = project_forward(q.x, q.y, q.path, q.s_prev, q.window_m)
    return pursuit(q, s, lookahead, nav)


def matlab_pursue(q: PursueInputs, p) -> Pursuit:
    """``matlab``: MATLAB's projection from the last segment and its command."""
    lookahead = p["pure_pursuit.lookahead_m"]
    s = matlab.project_from_segment(q.x, q.y, q.path, q.s_prev, lookahead)
    return pursuit(q, s, lookahead, lambda tg, _: matlab.nav_fields(tg.target_rel, p))


def regulated_pursue(q: PursueInputs, p) -> Pursuit:
    """``regulated``: the forward projection, Nav2's lookahead from the previous speed, its
    curvature (of the carrot or the fixed curvature point) and regulated speed."""
    s = project_forward(q.x, q.y, q.path, q.s_prev, q.window_m)
    tc = regulated.curvature_point(q.x, q.y, q.theta, q.path, s, p)
    return pursuit(q, s, regulated_heuristics.lookahead_distance(q.v_prev, p),
                   lambda tg, remaining_m: regulated.nav_fields(
                       tg, tc, q.clearance_m, remaining_m, q.goal_dist_m, p))


def unchanged(q: OverrideInputs, p, grids) -> tuple[np.ndarray, np.ndarray]:
    """No override: the navigator's command."""
    return q.v, q.omega


def regulated_override(q: OverrideInputs, p, grids) -> tuple[np.ndarray, np.ndarray]:
    """``regulated``: rotate to heading, the dynamic window and the collision check of the
    command. Rotate to heading turns toward the direction the navigator pursues, VFH's where it
    is defined and the lane's law uses VFH, else the carrot, so it does not undo VFH's
    detours."""
    vfh_used = np.asarray(p["navigator.law"]) != algorithms.code("navigator.law",
                                                                 "pure_pursuit_only")
    pursued = np.where(np.isfinite(q.steer_rel) & vfh_used, q.steer_rel, q.target_rel)
    w = q.world
    grid = None if q.grid_index is None else (grids, q.grid_index)
    fn = regulated.world_clearance(w.bounds, q.circles, w.rects, w.walls, grid)
    return regulated.override_command(q, pursued, p, q.dt_s, fn)


#: pure_pursuit.variant -> its Follower (algorithms.REGISTRY["pure_pursuit.variant"]).
VARIANTS = StageTable("pure_pursuit.variant", {
    "report": Follower(report_pursue, unchanged),
    "matlab": Follower(matlab_pursue, unchanged),
    "regulated": Follower(regulated_pursue, regulated_override),
})


def pursue(q: PursueInputs, p) -> Pursuit:
    """Every lane's path following by its ``pure_pursuit.variant``, each on its own lanes."""
    return VARIANTS.run(p, q, hook="pursue")


def override(q: OverrideInputs, p, grids) -> tuple[np.ndarray, np.ndarray]:
    """Every lane's command after the navigator by its ``pure_pursuit.variant``."""
    return VARIANTS.run(p, q, grids, hook="override")
