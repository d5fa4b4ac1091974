"""Mover tracking from range scans, N lanes at once: clusters, association, alpha-beta filter.

Each step of a lane (docs/tracking.md):

1. **Clusters** (:func:`clusters`): the returns (beams shorter than ``sensor.range_max_m``) in
   beam order; a beam starts a new cluster when the previous beam had no return or its range
   differs by more than ``track.jump_m``. Beam 0 always starts one (the fan is not wrapped
   around: a mover exactly behind the robot, at +-pi, is seen as two halves). A cluster with
   fewer than ``track.min_points`` returns or wider than ``track.max_cluster_m`` (first to last
   return: walls, large obstacles) is no measurement. The measurement is the returns' mean
   point moved ``pi r / 4`` outward along its bearing, ``r = track.radius_m``: the mean depth
   of a circle's visible half seen from afar by beams uniform in angle (uniform in the lateral
   coordinate u, depth ``sqrt(r^2 - u^2)``, mean ``pi r / 4``). At most :data:`MAX_CLUSTERS`,
   the first in beam order.
2. **Association** (:func:`associate`): greedy global nearest neighbour. Each live track is
   predicted at constant velocity over ``dt``; repeatedly the (track, cluster) pair of least
   distance not above ``track.gate_m`` among the unpaired ones is paired (ties: the lower
   track, then the lower cluster index).
3. **Filter** (:func:`update`): an alpha-beta filter (the steady-state constant-velocity Kalman
   filter; Kalata 1984's tracking index relates beta ~ alpha^2 / (2 - alpha)): residual ``e =
   z - x_pred``, ``x = x_pred + alpha e``, ``v = v + beta e / dt``. A track without a
   measurement coasts (``x = x_pred``) and is dropped after more than ``track.max_misses``
   such steps; an unpaired cluster starts a track (velocity 0, a new id) in the lowest free
   slot, as long as one of :data:`MAX_TRACKS` is free. A track is *confirmed* after
   ``track.confirm_hits`` updates.

Why not filterpy: its filters are one object per target (Python state, a call per target and
step), neither batched over lanes nor compilable by numba, and the fixed-gain alpha-beta filter
is four lines with a closed-form steady state that the tests check.

The state (:class:`TrackState`) is fixed-size per lane, so it batches: the compiled engine
(:mod:`purevfh.kernels.track.tracker`) mirrors these functions one lane at a time.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Tracks per lane.
MAX_TRACKS = 8
#: Measurements (clusters) per lane and step.
MAX_CLUSTERS = 24
#: The outward shift of a cluster's mean point, per metre of assumed radius (module docstring).
CENTROID_SHIFT = math.pi / 4.0


class TrackState(NamedTuple):
    """The tracks of N lanes: position and velocity (N, T, 2) [m, m/s] (world frame), updates
    (hits; 0: the slot is free) and steps since the last update (misses) (N, T) int64, the
    track's id (N, T) int64 and the lane's next id (N,) int64."""

    pos: np.ndarray
    vel: np.ndarray
    hits: np.ndarray
    misses: np.ndarray
    ident: np.ndarray
    next_id: np.ndarray


def initial_tracks(n: int) -> TrackState:
    """No tracks in any of n lanes."""
    t = MAX_TRACKS
    return TrackState(np.zeros((n, t, 2)), np.zeros((n, t, 2)), np.zeros((n, t), np.int64),
                      np.zeros((n, t), np.int64), np.zeros((n, t), np.int64),
                      np.zeros(n, np.int64))


def clusters(ranges, x, y, theta, angles, range_max_m, jump_m, max_cluster_m, min_points,
             radius_m) -> tuple[np.ndarray, np.ndarray]:
    """The measurements of a scan (module docstring, step 1): points (N, C, 2) [m] (world
    frame) and their validity (N, C), C = MAX_CLUSTERS, in beam order. ``ranges`` (N, B),
    pose (N,), beam angles (B,) [rad], the parameters (N,)."""
    n, nb = ranges.shape
    hit = ranges < np.asarray(range_max_m)[:, None]
    prev_hit = np.zeros_like(hit)
    prev_hit[:, 1:] = hit[:, :-1]
    jump = np.zeros_like(hit)
    jump[:, 1:] = np.abs(ranges[:, 1:] - ranges[:, :-1]) > np.asarray(jump_m)[:, None]
    start = hit & (~prev_hit | jump)
    label = np.cumsum(start, axis=1) - 1  # the cluster of each return
    ang = theta[:, None] + angles[None, :]
    px = x[:, None] + ranges * np.cos(ang)
    py = y[:, None] + ranges * np.sin(ang)
    flat = (np.arange(n)[:, None] * nb + label)[hit]
    size = n * nb
    cnt = np.bincount(flat, minlength=size).reshape(n, nb)
    sx = np.bincount(flat, weights=px[hit], minlength=size).reshape(n, nb)
    sy = np.bincount(flat, weights=py[hit], minlength=size).reshape(n, nb)
    nxt_start = np.ones_like(hit)
    nxt_start[:, :-1] = start[:, 1:] | ~hit[:, 1:]
    end = hit & nxt_start
    fx, fy, lx, ly = (np.zeros((n, nb)) for _ in range(4))
    lane = np.nonzero(start)[0]
    fx[lane, label[start]], fy[lane, label[start]] = px[start], py[start]
    lane = np.nonzero(end)[0]
    lx[lane, label[end]], ly[lane, label[end]] = px[end], py[end]
    width = np.sqrt((lx - fx) ** 2 + (ly - fy) ** 2)
    ok = (cnt >= np.asarray(min_points)[:, None]) & (width <= np.asarray(max_cluster_m)[:, None])
    with np.errstate(invalid="ignore", divide="ignore"):
        mx, my = sx / cnt, sy / cnt
        dx, dy = mx - x[:, None], my - y[:, None]
        dist = np.sqrt(dx * dx + dy * dy)
        shift = CENTROID_SHIFT * np.asarray(radius_m)[:, None] / dist
        zx, zy = mx + shift * dx, my + shift * dy
    rank = np.cumsum(ok, axis=1) - 1
    keep = ok & (rank < MAX_CLUSTERS)
    z = np.zeros((n, MAX_CLUSTERS, 2))
    valid = np.zeros((n, MAX_CLUSTERS), dtype=bool)
    lane = np.nonzero(keep)[0]
    z[lane, rank[keep], 0], z[lane, rank[keep], 1] = zx[keep], zy[keep]
    valid[lane, rank[keep]] = True
    return z, valid


def associate(pred: np.ndarray, alive: np.ndarray, z: np.ndarray, valid: np.ndarray,
              gate_m) -> np.ndarray:
    """The cluster of each track (N, T) int64 (-1: none) by greedy global nearest neighbour
    (module docstring, step 2): predicted positions (N, T, 2), live tracks (N, T), clusters
    (N, C, 2) and their validity (N, C), the gate (N,) [m]."""
    n, t = alive.shape
    c = z.shape[1]
    dx = z[:, None, :, 0] - pred[:, :, None, 0]
    dy = z[:, None, :, 1] - pred[:, :, None, 1]
    d = np.sqrt(dx * dx + dy * dy)
    usable = alive[:, :, None] & valid[:, None, :] & (d <= np.asarray(gate_m)[:, None, None])
    d = np.where(usable, d, np.inf)
    pair = np.full((n, t), -1, dtype=np.int64)
    rows = np.arange(n)
    for _ in range(min(t, c)):
        flat = d.reshape(n, t * c)
        k = np.argmin(flat, axis=1)  # the first least entry: lower track, then cluster
        ok = np.isfinite(flat[rows, k])
        if not ok.any():
            break
        j, q = k // c, k % c
        pair[rows[ok], j[ok]] = q[ok]
        d[rows[ok], j[ok], :] = np.inf
        d[rows[ok], :, q[ok]] = np.inf
    return pair


def update(st: TrackState, z: np.ndarray, valid: np.ndarray, dt: float, gate_m, alpha, beta,
           max_misses) -> TrackState:
    """The tracks after one scan's measurements (module docstring, steps 2-3)."""
    n, t = st.hits.shape
    alive = st.hits > 0
    pred = st.pos + st.vel * dt
    pair = associate(pred, alive, z, valid, gate_m)
    paired = pair >= 0
    meas = np.take_along_axis(z, np.maximum(pair, 0)[:, :, None], axis=1)
    a = np.asarray(alpha)[:, None, None]
    b = np.asarray(beta)[:, None, None]
    e = meas - pred
    pos = np.where(paired[:, :, None], pred + a * e, pred)
    vel = np.where(paired[:, :, None], st.vel + b * e / dt, st.vel)
    hits = np.where(paired, st.hits + 1, st.hits)
    misses = np.where(paired, 0, st.misses + 1)
    dropped = alive & ~paired & (misses > np.asarray(max_misses)[:, None])
    free = ~alive | dropped
    pos = np.where(free[:, :, None], 0.0, pos)
    vel = np.where(free[:, :, None], 0.0, vel)
    hits = np.where(free, 0, hits)
    misses = np.where(free, 0, misses)
    # unpaired clusters start tracks: the k-th (cluster order) in the k-th free slot
    used = np.zeros(valid.shape, dtype=bool)
    lane, j = np.nonzero(paired)
    used[lane, pair[lane, j]] = True
    spare = valid & ~used
    n_spare = spare.sum(axis=1)
    order = np.argsort(~spare, axis=1, kind="stable")  # the spare clusters first, in order
    slot_rank = np.cumsum(free, axis=1) - 1
    new = free & (slot_rank < n_spare[:, None])
    src = np.take_along_axis(order, np.minimum(slot_rank, z.shape[1] - 1), axis=1)
    zn = np.take_along_axis(z, src[:, :, None], axis=1)
    pos = np.where(new[:, :, None], zn, pos)
    hits = np.where(new, 1, hits)
    ident = np.where(new, st.next_id[:, None] + slot_rank, np.where(free, 0, st.ident))
    next_id = st.next_id + new.sum(axis=1)
    return TrackState(pos, vel, hits, misses, ident, next_id)


def track_step(st: TrackState, ranges, x, y, theta, angles, dt: float, p) -> TrackState:
    """One scan into the tracks of the lanes (``p``: their parameters by dotted name)."""
    z, valid = clusters(ranges, x, y, theta, angles, p["sensor.range_max_m"], p["track.jump_m"],
                        p["track.max_cluster_m"], p["track.min_points"], p["track.radius_m"])
    return update(st, z, valid, dt, p["track.gate_m"], p["track.alpha"], p["track.beta"],
                  p["track.max_misses"])
