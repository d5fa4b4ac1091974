"""``pure_pursuit.variant = "matlab"``: Pure Pursuit with MATLAB's ``controllerPurePursuit``
semantics, on a batch of lanes, plus a single-robot controller (:class:`MatlabPurePursuit`).

The controller's three properties map onto parameters: DesiredLinearVelocity =
``pure_pursuit.speed_mps``, LookaheadDistance = ``pure_pursuit.lookahead_m``,
MaxAngularVelocity = ``pure_pursuit_matlab.max_omega_radps`` (MATLAB's defaults 0.1 m/s, 1 m,
1 rad/s are the single-robot controller's). Each step:

1. **Projection** (:func:`project_from_segment`): the closest point of the path on the segment
   that holds the last projection and the segments after it that start within one lookahead
   distance of arc length past it. Unlike the report's ``project_forward`` the search starts at
   the last *segment*, not the last arc length, so the projection may move back within that
   segment; the loop's progress of a matlab lane is this projection.
2. **Lookahead point** the lookahead distance along the path from the projection, the last
   waypoint past the end (the report's ``lookahead_point``, the same rule).
3. **Command** (:func:`matlab_command`): ``alpha`` = direction of the lookahead point from the
   heading, ``omega = 2 sin(alpha) / L_d`` with ``L_d`` the lookahead *parameter* (not the
   distance to the point), a turn of 1 rad/s when the point is straight behind (``|alpha| ~
   pi``), saturated at the max angular velocity; ``v`` the constant desired velocity (no
   slow-down near the goal). omega does not scale with v (the report: omega = v kappa).

In the loop (:func:`nav_fields`) a matlab lane hands the navigator ``v_cruise`` = speed_mps,
``kappa = omega / v`` (so the blend law's ``v kappa`` is MATLAB's omega) and the turn gain
``2 / L_d`` [rad/s].
"""

from __future__ import annotations

import numpy as np

from purevfh.sim._ufunc import clip

from .pure_pursuit import (
    PathBatch,
    distance_at,
    lookahead_target,
    make_paths,
    project_onto_segments,
)

#: |alpha| this close to pi counts as "lookahead point straight behind" (MATLAB: sqrt(eps)).
BEHIND_TOL_RAD = float(np.sqrt(np.finfo(np.float64).eps))
#: The turn rate [rad/s] used when the lookahead point is straight behind (before saturation).
BEHIND_OMEGA_RADPS = 1.0


def segment_of(path: PathBatch, s: np.ndarray) -> np.ndarray:
    """(N,) index of the real segment that holds arc length s (the segment point_at uses)."""
    j = np.count_nonzero(path.cum[:, 1:-1] <= s[:, None], axis=1)
    return np.minimum(j, path.last_real_seg)


def project_from_segment(px, py, path: PathBatch, s_prev, lookahead_m) -> np.ndarray:
    """New projection s (N,) [m]: the closest point on the segment holding ``s_prev`` and the
    later segments starting within ``lookahead_m`` past ``s_prev`` (``s_prev`` if none)."""
    nseg = path.seg_len.shape[1]
    j_prev = segment_of(path, s_prev)
    c0 = path.cum[:, :-1]
    t = clip(project_onto_segments(px, py, path), 0.0, 1.0)
    dist = distance_at(px, py, path, t)
    j = np.arange(nseg)[None, :]
    candidate = ((j >= j_prev[:, None]) & (c0 <= (s_prev + lookahead_m)[:, None])
                 & (path.seg_len > 0))
    dist = np.where(candidate, dist, np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(px))
    s_new = c0[rows, best] + t[rows, best] * path.seg_len[rows, best]
    return np.where(np.isfinite(dist[rows, best]), s_new, s_prev)


def matlab_command(target_rel, speed_mps, lookahead_m, max_omega_radps):
    """MATLAB's (v [m/s], omega [rad/s]) toward a lookahead point in direction ``target_rel``
    (atan2 of the robot-frame point, in [-pi, pi])."""
    omega = 2.0 * np.sin(target_rel) / lookahead_m
    behind = np.abs(np.abs(target_rel) - np.pi) < BEHIND_TOL_RAD
    omega = np.where(behind, np.where(target_rel >= 0.0, 1.0, -1.0) * BEHIND_OMEGA_RADPS, omega)
    v = np.broadcast_to(np.asarray(speed_mps, dtype=np.float64), np.shape(omega)).copy()
    return v, clip(omega, -max_omega_radps, max_omega_radps)


def nav_fields(target_rel, p):
    """The navigator's inputs of matlab lanes: (v_cruise [m/s], theta_t [rad], sin(theta_t),
    kappa [1/m], turn_gain [rad/s]) with ``v_cruise kappa`` = MATLAB's omega."""
    lookahead = p["pure_pursuit.lookahead_m"]
    v, omega = matlab_command(target_rel, p["pure_pursuit.speed_mps"], lookahead,
                              p["pure_pursuit_matlab.max_omega_radps"])
    half_pi = 0.5 * np.pi
    theta_t = clip(target_rel, -half_pi, half_pi)
    return v, theta_t, np.sin(theta_t), omega / v, 2.0 / lookahead


class MatlabPurePursuit:
    """One robot's controller with MATLAB's interface: ``ctrl((x, y, theta))`` -> ``(v, omega,
    lookahead_point)``; keeps its last projection between calls, like ``controllerPurePursuit``
    (the first call searches from the first segment). Uses the batch functions above."""

    def __init__(self, waypoints, desired_linear_velocity: float = 0.1,
                 lookahead_distance: float = 1.0, max_angular_velocity: float = 1.0):
        self.path = make_paths([np.asarray(waypoints, dtype=np.float64)])
        self.desired_linear_velocity = float(desired_linear_velocity)
        self.lookahead_distance = float(lookahead_distance)
        self.max_angular_velocity = float(max_angular_velocity)
        self.s_m = np.zeros(1)

    def __call__(self, pose) -> tuple[float, float, tuple[float, float]]:
        x, y, theta = (np.array([float(c)]) for c in pose)
        la = np.array([self.lookahead_distance])
        self.s_m = project_from_segment(x, y, self.path, self.s_m, la)
        tg = lookahead_target(x, y, theta, self.path, self.s_m, la)
        v, omega = matlab_command(tg.target_rel, self.desired_linear_velocity, la,
                                  self.max_angular_velocity)
        return float(v[0]), float(omega[0]), (float(tg.x[0]), float(tg.y[0]))


__all__ = ["MatlabPurePursuit", "matlab_command", "nav_fields",
           "project_from_segment", "segment_of"]
