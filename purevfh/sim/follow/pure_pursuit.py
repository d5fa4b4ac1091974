"""Pure Pursuit path following on a batch of reference polylines.

The reference path of a lane is the polyline through its waypoints. Paths of different lanes are
padded to a common number of points ``P`` by repeating the last waypoint, which adds zero-length
segments that nothing can project onto beyond the goal.

Each step:

1. **Projection, forward only.** The robot's progress ``s`` [m of arc length] is the arc length of
   the closest path point, searched only in the arc-length window ``[s_prev, s_prev + window_m]``.
   Progress therefore never decreases and never jumps to a far-away part of a path that loops back
   near itself (a global nearest-point search would).
2. **Lookahead point** at arc length ``min(s + lookahead_m, total_length)``: it slides along the
   path and clamps to the last waypoint at the end, so the robot is pulled into the goal.
3. **Target direction** ``alpha = atan2(y_L, x_L)`` of the lookahead point ``(x_L, y_L)`` in
   the robot frame (:func:`lookahead_target`; VFH steers toward it).
4. **Curvature** to reach the lookahead point on a circular arc:
   ``kappa = 2 * y_L / L**2`` with ``L**2 = x_L**2 + y_L**2`` (the lab report's eq. 6.3;
   equivalently ``2 sin(alpha) / L``). The loop uses the ``2 sin(alpha) / L`` form with
   ``alpha`` clipped to +-pi/2 (:func:`pursuit_curvature`), so a point behind the robot gives
   the tightest turn instead of a weak one.
5. **Cruise speed** ``speed_mps``, scaled by ``d_goal / L_d`` over the last lookahead of the path
   so the robot arrives without overshoot (:func:`cruise_speed`; the navigator floors it at
   ``min_speed_mps``).

``pure_pursuit.variant = "report"`` is this algorithm (the only one registered so far).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from purevfh.sim._ufunc import clip
from purevfh.sim.geometry import length


@dataclass(frozen=True)
class PathBatch:
    """Reference polylines of N lanes, padded to P points.

    Attributes:
        points: (N, P, 2) waypoints [m].
        seg_len: (N, P-1) segment lengths [m] (0 for padding).
        cum: (N, P) arc length at each waypoint [m]; ``cum[:, 0] == 0``.
        total: (N,) total path length [m].
        n_points: (N,) number of real waypoints per lane.
    """

    points: np.ndarray
    seg_len: np.ndarray
    cum: np.ndarray
    total: np.ndarray
    n_points: np.ndarray

    def take(self, idx: np.ndarray) -> PathBatch:
        """The paths of the lanes ``idx`` (int array) as a batch, in that order."""
        return PathBatch(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))

    @property
    def seg_start(self) -> np.ndarray:
        return self.points[:, :-1, :]

    @functools.cached_property
    def seg_vec(self) -> np.ndarray:
        """(N, P-1, 2) segment vectors [m] (computed once per batch, like the ones below)."""
        return self.points[:, 1:, :] - self.points[:, :-1, :]

    @functools.cached_property
    def safe_len(self) -> np.ndarray:
        """(N, P-1) segment lengths with 1 for zero-length padding (a safe divisor)."""
        return np.where(self.seg_len > 0, self.seg_len, 1.0)

    @functools.cached_property
    def safe_len2(self) -> np.ndarray:
        """(N, P-1) squared segment lengths with 1 for zero-length padding."""
        len2 = self.seg_len**2
        return np.where(len2 > 0, len2, 1.0)

    @functools.cached_property
    def last_real_seg(self) -> np.ndarray:
        """(N,) index of each lane's last real (non-padding) segment."""
        return np.minimum(np.maximum(self.n_points - 2, 0), self.seg_len.shape[1] - 1)

    @property
    def goal(self) -> np.ndarray:
        """(N, 2) last waypoint [m]."""
        return self.points[:, -1, :]


def make_paths(waypoints: list[np.ndarray] | list[list[list[float]]]) -> PathBatch:
    """Stack per-lane waypoint lists (each (P_i, 2), P_i >= 2) into a padded PathBatch."""
    arrays = [np.asarray(w, dtype=np.float64).reshape(-1, 2) for w in waypoints]
    if any(len(a) < 2 for a in arrays):
        raise ValueError("a path needs at least two waypoints")
    p = max(len(a) for a in arrays)
    points = np.empty((len(arrays), p, 2))
    for i, a in enumerate(arrays):
        points[i, : len(a)] = a
        points[i, len(a):] = a[-1]
    seg = points[:, 1:, :] - points[:, :-1, :]
    seg_len = np.hypot(seg[..., 0], seg[..., 1])
    cum = np.concatenate([np.zeros((len(arrays), 1)), np.cumsum(seg_len, axis=1)], axis=1)
    return PathBatch(points=points, seg_len=seg_len, cum=cum, total=cum[:, -1].copy(),
                     n_points=np.array([len(a) for a in arrays], dtype=np.int64))


def project_onto_segments(px, py, path: PathBatch):
    """Unclamped segment parameter t (N, P-1) of the orthogonal projection of (px, py)."""
    a = path.seg_start
    d = path.seg_vec
    dx = px[:, None] - a[..., 0]
    dy = py[:, None] - a[..., 1]
    return (dx * d[..., 0] + dy * d[..., 1]) / path.safe_len2


def distance_at(px, py, path: PathBatch, t):
    a = path.seg_start
    d = path.seg_vec
    qx = a[..., 0] + t * d[..., 0]
    qy = a[..., 1] + t * d[..., 1]
    return length(px[:, None] - qx, py[:, None] - qy)


def project_forward(
    px: np.ndarray, py: np.ndarray, path: PathBatch, s_prev: np.ndarray, window_m: np.ndarray
) -> np.ndarray:
    """New progress s (N,) [m]: nearest path point with arc length in [s_prev, s_prev + window]."""
    s_hi = s_prev + window_m
    c0 = path.cum[:, :-1]
    seg_len = path.seg_len
    safe_len = path.safe_len
    t_lo = clip((s_prev[:, None] - c0) / safe_len, 0.0, 1.0)
    t_hi = clip((s_hi[:, None] - c0) / safe_len, 0.0, 1.0)
    t = clip(project_onto_segments(px, py, path), t_lo, t_hi)
    dist = distance_at(px, py, path, t)
    # Segments entirely outside the window (and zero-length padding) are not candidates.
    candidate = (path.cum[:, 1:] >= s_prev[:, None]) & (c0 <= s_hi[:, None]) & (seg_len > 0)
    dist = np.where(candidate, dist, np.inf)
    j = np.argmin(dist, axis=1)
    rows = np.arange(len(px))
    s_new = c0[rows, j] + t[rows, j] * seg_len[rows, j]
    none = ~np.isfinite(dist[rows, j])
    return np.where(none, s_prev, np.maximum(s_new, s_prev))


def distance_to_path(px: np.ndarray, py: np.ndarray, path: PathBatch) -> np.ndarray:
    """Unsigned distance (N,) [m] from the points to the whole reference polyline."""
    t = clip(project_onto_segments(px, py, path), 0.0, 1.0)
    dist = distance_at(px, py, path, t)
    # Zero-length padding segments collapse onto the goal, which is on the path anyway.
    return dist.min(axis=1)


def point_at(path: PathBatch, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point (x, y) [m] and tangent heading [rad] at arc length s (N,), clamped to the path."""
    s = clip(s, 0.0, path.total)
    j = np.count_nonzero(path.cum[:, 1:-1] <= s[:, None], axis=1)  # segment index, 0..nseg-1
    rows = np.arange(len(s))
    # Skip zero-length padding: the last real segment carries the tangent at the goal.
    j = np.minimum(j, path.last_real_seg)
    t = clip((s - path.cum[rows, j]) / path.safe_len[rows, j], 0.0, 1.0)
    a = path.seg_start[rows, j]
    d = path.seg_vec[rows, j]
    return a[:, 0] + t * d[:, 0], a[:, 1] + t * d[:, 1], np.arctan2(d[:, 1], d[:, 0])


def lookahead_point(path: PathBatch, s: np.ndarray, lookahead_m: np.ndarray):
    """Lookahead point (x, y) [m] at arc length min(s + lookahead, total)."""
    lx, ly, _ = point_at(path, np.minimum(s + lookahead_m, path.total))
    return lx, ly


def to_robot_frame(x, y, theta, px, py) -> tuple[np.ndarray, np.ndarray]:
    """World point (px, py) expressed in the robot frame (x forward, y left) [m]."""
    dx = px - x
    dy = py - y
    c = np.cos(theta)
    s = np.sin(theta)
    return c * dx + s * dy, -s * dx + c * dy


class Target(NamedTuple):
    """The lookahead point of :func:`lookahead_target`: world (x, y) [m], robot frame
    (x_l, y_l) [m], its direction ``target_rel`` [rad] and distance ``dist_m`` [m]."""

    x: np.ndarray
    y: np.ndarray
    x_l: np.ndarray
    y_l: np.ndarray
    target_rel: np.ndarray
    dist_m: np.ndarray


def lookahead_target(x, y, theta, path: PathBatch, s, lookahead_m) -> Target:
    """The lookahead point at progress ``s`` (N,) and its robot-frame direction and distance."""
    lx, ly = lookahead_point(path, s, lookahead_m)
    xl, yl = to_robot_frame(x, y, theta, lx, ly)
    return Target(lx, ly, xl, yl, np.arctan2(yl, xl), length(xl, yl))


def pursuit_curvature(target_rel, dist_m):
    """Pure Pursuit's curvature toward the target: ``(theta_t, sin(theta_t), kappa)`` with
    ``theta_t`` the target direction clipped to +-pi/2 and ``kappa = 2 sin(theta_t) / L``
    [1/m] (``L`` floored at 1e-6 m)."""
    half_pi = 0.5 * np.pi
    theta_t = clip(target_rel, -half_pi, half_pi)
    sin_t = np.sin(theta_t)
    return theta_t, sin_t, 2.0 * sin_t / np.maximum(dist_m, 1e-6)


def turn_gain(v_cruise_mps, speed_mps, min_speed_mps, dist_m):
    """Pure Pursuit's turn gain [rad/s]: its angular rate toward a direction theta is
    ``gain sin(theta)``, ``gain = 2 v / L`` with ``v`` the cruise speed floored at
    ``min(min_speed_mps, speed_mps)`` (the navigator's speed floor) and ``L`` the distance to the
    lookahead point (floored at 1e-6 m), so ``gain sin(theta_t) = v kappa``."""
    v = np.maximum(v_cruise_mps, np.minimum(min_speed_mps, speed_mps))
    return 2.0 * v / np.maximum(dist_m, 1e-6)


def cruise_speed(speed_mps, lookahead_m, remaining_m, goal_dist_m):
    """Commanded speed [m/s] before the navigator's reductions: ``speed_mps``, scaled by
    ``clip(d_goal / L_d, 0, 1)`` once the remaining path is within one lookahead."""
    final = remaining_m <= lookahead_m
    approach = clip(goal_dist_m / lookahead_m, 0.0, 1.0)
    return speed_mps * np.where(final, approach, 1.0)


def curvature_to_point(x_l: np.ndarray, y_l: np.ndarray) -> np.ndarray:
    """Pure Pursuit curvature [1/m] of the arc through a robot-frame point: 2 y_L / L^2."""
    l2 = x_l**2 + y_l**2
    return np.where(l2 > 0, 2.0 * y_l / np.where(l2 > 0, l2, 1.0), 0.0)
