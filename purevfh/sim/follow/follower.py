"""The path-follower stage of the loop, per lane by ``pure_pursuit.variant``.

The loop (:func:`purevfh.sim.simulate.step`) calls these four functions; each computes the
report's Pure Pursuit for every lane (the same expressions as before the variants existed, so a
report lane's numbers are unchanged bit for bit) and replaces the values of the lanes of another
variant by that variant's, computed on those lanes only (lanes stay independent):

* :func:`progress` - the path projection (matlab: :mod:`.matlab_pure_pursuit`);
* :func:`lookahead_m` - the lookahead distance (regulated: velocity-scaled);
* :func:`nav_fields` - what the navigator gets: (v_cruise, theta_t, sin_t, kappa, turn_gain);
* :func:`after_navigator` - regulated lanes' rotate to heading and collision check.
"""

from __future__ import annotations

import numpy as np

from purevfh.model import algorithms

from . import matlab_pure_pursuit as matlab
from . import regulated_pure_pursuit as regulated
from .pure_pursuit import PathBatch, cruise_speed, project_forward, pursuit_curvature, turn_gain

_CODES = algorithms.codes("pure_pursuit.variant")


def lanes_of(p, name: str) -> np.ndarray | None:
    """Indices of the lanes whose pure_pursuit.variant is ``name``; None when there are none."""
    idx = np.flatnonzero(np.asarray(p["pure_pursuit.variant"]) == _CODES[name])
    return idx if idx.size else None


def sub(p, idx) -> dict:
    """The parameters of the lanes ``idx``."""
    return {k: np.asarray(a)[idx] if np.ndim(a) else a for k, a in p.items()}


def progress(x, y, path: PathBatch, s_prev, window_m, p) -> np.ndarray:
    """Path progress (N,) [m]: report and regulated ``project_forward``, matlab its own."""
    s = project_forward(x, y, path, s_prev, window_m)
    idx = lanes_of(p, "matlab")
    if idx is not None:
        s = s.copy()
        s[idx] = matlab.project_from_segment(x[idx], y[idx], path.take(idx), s_prev[idx],
                                             p["pure_pursuit.lookahead_m"][idx])
    return s


def lookahead_m(v_prev, p) -> np.ndarray:
    """Lookahead distance (N,) [m]: pure_pursuit.lookahead_m, regulated lanes' from speed."""
    la = p["pure_pursuit.lookahead_m"]
    idx = lanes_of(p, "regulated")
    if idx is not None:
        la = np.array(la, dtype=np.float64)
        la[idx] = regulated.lookahead_distance(v_prev[idx], sub(p, idx))
    return la


def nav_fields(tg, remaining_m, goal_dist_m, clearance_m, p):
    """(v_cruise [m/s], theta_t [rad], sin(theta_t), kappa [1/m], turn_gain [rad/s]) of every
    lane for the navigator (purevfh.sim.navigate.navigator.NavInputs)."""
    theta_t, sin_t, kappa = pursuit_curvature(tg.target_rel, tg.dist_m)
    v_cruise = cruise_speed(p["pure_pursuit.speed_mps"], p["pure_pursuit.lookahead_m"],
                            remaining_m, goal_dist_m)
    out = [v_cruise, theta_t, sin_t, kappa,
           turn_gain(v_cruise, p["pure_pursuit.speed_mps"], p["pure_pursuit.min_speed_mps"],
                     tg.dist_m)]
    m_idx, r_idx = lanes_of(p, "matlab"), lanes_of(p, "regulated")
    if m_idx is None and r_idx is None:
        return tuple(out)
    out = [np.array(a, dtype=np.float64) for a in out]
    if m_idx is not None:
        for a, val in zip(out, matlab.nav_fields(tg.target_rel[m_idx], sub(p, m_idx)), strict=True):
            a[m_idx] = val
    if r_idx is not None:
        for a, val in zip(out, regulated.nav_fields(tg.target_rel[r_idx], tg.dist_m[r_idx],
                                                    clearance_m[r_idx], remaining_m[r_idx],
                                                    sub(p, r_idx)), strict=True):
            a[r_idx] = val
    return tuple(out)


def after_navigator(v, omega, x, y, theta, tg, steer_rel, world, circles, grid, p):
    """The command (v, omega) after regulated lanes' overrides (others unchanged).
    Rotate-to-heading turns toward the direction the navigator pursues, VFH's ``steer_rel``
    where it is defined and the lane's law uses VFH, else the target, so it does not undo
    VFH's detours; ``world``, ``circles`` (at time t) and ``grid`` are the loop's geometry of
    all lanes."""
    idx = lanes_of(p, "regulated")
    if idx is None:
        return v, omega
    steer, target = np.asarray(steer_rel)[idx], tg.target_rel[idx]
    vfh_used = np.asarray(p["navigator.law"])[idx] != algorithms.code("navigator.law",
                                                                       "pure_pursuit_only")
    pursued = np.where(np.isfinite(steer) & vfh_used, steer, target)
    g = None if grid is None else (grid[0], grid[1][idx])
    fn = regulated.world_clearance(world.bounds[idx], circles[idx], world.rects[idx],
                                   world.walls[idx], g)
    v, omega = np.array(v, dtype=np.float64), np.array(omega, dtype=np.float64)
    v[idx], omega[idx] = regulated.override_command(
        v[idx], omega[idx], x[idx], y[idx], theta[idx], pursued, tg.dist_m[idx],
        sub(p, idx), fn)
    return v, omega
