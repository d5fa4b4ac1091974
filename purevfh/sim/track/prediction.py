"""Predictive avoidance (``vfh.prediction``): what VFH sees includes where movers will be.

The stage sits between sensing and the recovery mode / avoidance: it takes the sensed scan and
returns the scan every later stage reads, and the lanes' tracks (:mod:`.tracker`).

* ``none``: the scan as sensed (the report's VFH); the tracks are left as they are.
* ``swept``: the scan updates the tracks (:func:`.tracker.track_step`); each confirmed track
  (``track.confirm_hits`` updates) at least ``track.min_speed_mps`` fast is then drawn into
  the scan as the disc of radius ``track.radius_m`` swept along its velocity over
  ``vfh.predict_horizon_s``: :data:`SWEEP_DISCS` discs at ``x + v tau_k``, ``tau_k = H k /
  (K - 1)``, ``k = 0..K-1`` (their spacing ``|v| H / (K - 1)`` is at most 0.2 m for 0.8 m/s
  over 2 s, below the 0.3 m radius, so they overlap into a capsule), each beam shortened to
  its first intersection with a disc (:func:`sweep_into`).
* ``swept_oracle``: the same discs from the simulator's true movers (position at t, velocity
  the difference of the closed-form positions at t + dt and t over dt, their true radius),
  every mover whether seen or not: the upper bound the tracker is measured against.
* ``vo``, ``vo_oracle``: the same objects as a velocity obstacle at the cruise speed
  ``pure_pursuit.speed_mps`` truncated at the horizon (:func:`vo_into`): each beam reads the
  distance the robot would drive along it before coming within the object's radius plus
  ``robot.radius_m`` of it (speed x time to collision).

Why swept discs and velocity obstacles: a VFH histogram is a map of where the robot must not
steer *now*; a mover is dangerous where it will be while the robot drives there. The velocity
obstacle (Fiorini & Shiller 1998, "Motion planning in dynamic environments using velocity
obstacles", IJRR 17(7)) is the set of robot velocities that collide within a time horizon; for
a robot that steers by direction at a nearly fixed speed, ``vo`` samples it at the cruise speed
on the beam directions, and the directions whose rays meet the mover's path swept over the
horizon (``swept``) are a simpler, more conservative cover of it; neither changes VFH itself
(the obstacle is "enlarged" along its motion, as VFH+ enlarges obstacles by the robot
radius, Ulrich & Borenstein 1998). The swept
region is conservative (the robot need not be at a disc's place when the mover is) and is cut
at the horizon, which the studies sweep. A disc that contains the robot is skipped (no beam
starts outside it; the nearer discs of the same sweep still count).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from purevfh.model import algorithms
from purevfh.sim.variants import StageTable
from purevfh.sim.world import WorldBatch, mover_circles

from .tracker import TrackState, track_step

#: Discs per swept path (module docstring).
SWEEP_DISCS = 9


class PredictInputs(NamedTuple):
    """The stage's per-lane inputs: the sensed scan (N, B) [m], the pose (N,), the tracks, the
    worlds (the oracle's movers) and the time t [s] of the step."""

    ranges: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    tracks: TrackState
    world: WorldBatch
    t: float


def sweep_into(ranges, x, y, theta, angles, pos, vel, radius_m, use, horizon_s) -> np.ndarray:
    """The scan (N, B) with each beam shortened to its first crossing of a swept disc (module
    docstring): objects ``pos``, ``vel`` (N, Q, 2), their radii (N, Q) and whether each is swept
    (N, Q); the horizon (N,) [s]. A beam from (x, y) along u meets the disc (c, r) at ``b -
    sqrt(b^2 - (|w|^2 - r^2))``, ``w = c - (x, y)``, ``b = u . w``, when ``b > 0``, the
    discriminant is >= 0 and ``|w|^2 > r^2`` (the robot outside the disc)."""
    out = ranges.copy()
    if not use.any():
        return out
    ang = theta[:, None] + angles[None, :]
    ux, uy = np.cos(ang)[:, :, None], np.sin(ang)[:, :, None]  # (N, B, 1)
    h = np.asarray(horizon_s)[:, None]
    r2 = (radius_m * radius_m)[:, None, :]
    for k in range(SWEEP_DISCS):
        tau = h * k / (SWEEP_DISCS - 1)  # (N, 1)
        wx = (pos[..., 0] + vel[..., 0] * tau - x[:, None])[:, None, :]  # (N, 1, Q)
        wy = (pos[..., 1] + vel[..., 1] * tau - y[:, None])[:, None, :]
        c2 = wx * wx + wy * wy - r2
        b = ux * wx + uy * wy
        disc = b * b - c2
        meets = use[:, None, :] & (c2 > 0.0) & (b > 0.0) & (disc >= 0.0)
        with np.errstate(invalid="ignore"):
            d = np.where(meets, b - np.sqrt(np.where(meets, disc, 0.0)), np.inf)
        out = np.minimum(out, d.min(axis=2))
    return out


def vo_into(ranges, x, y, theta, angles, pos, vel, radius_m, use, horizon_s, speed_mps
            ) -> np.ndarray:
    """The scan (N, B) with each beam shortened to the distance the robot drives along it at
    ``speed_mps`` (N,) before meeting an object (``pos``, ``vel`` (N, Q, 2), ``radius_m`` (N, Q):
    the mover's radius plus the robot's; ``use`` (N, Q)) within ``horizon_s`` (N,) [s]: the
    velocity obstacle at that speed, truncated at the horizon (module docstring). With ``w`` the
    object's position relative to the robot and ``g = v_obj - speed u`` the relative velocity,
    ``|w + g tau| = R`` first at ``tau = (-b - sqrt(b^2 - |g|^2 c)) / |g|^2``, ``b = w . g``,
    ``c = |w|^2 - R^2``, when ``c > 0`` (not overlapping now), ``b < 0`` (closing) and the
    discriminant is >= 0; the beam reads ``speed tau`` when ``tau <= horizon``."""
    out = ranges.copy()
    if not use.any():
        return out
    ang = theta[:, None] + angles[None, :]
    ux, uy = np.cos(ang)[:, :, None], np.sin(ang)[:, :, None]  # (N, B, 1)
    s = np.asarray(speed_mps)[:, None, None]
    wx = (pos[..., 0] - x[:, None])[:, None, :]  # (N, 1, Q)
    wy = (pos[..., 1] - y[:, None])[:, None, :]
    c = wx * wx + wy * wy - (radius_m * radius_m)[:, None, :]
    gx = vel[..., 0][:, None, :] - s * ux  # (N, B, Q)
    gy = vel[..., 1][:, None, :] - s * uy
    aa = gx * gx + gy * gy
    b = wx * gx + wy * gy
    disc = b * b - aa * c
    meets = use[:, None, :] & (c > 0.0) & (b < 0.0) & (disc >= 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(meets, (-b - np.sqrt(np.where(meets, disc, 0.0))) / aa, np.inf)
    meets &= tau <= np.asarray(horizon_s)[:, None, None]
    d = np.where(meets, s * tau, np.inf)
    return np.minimum(out, d.min(axis=2))


def tracked(q: PredictInputs, p, angles, dt):
    """The tracks updated by the scan and the objects to predict: the confirmed ones at least
    track.min_speed_mps fast (positions, velocities (N, T, 2), radii track.radius_m (N, T),
    which (N, T))."""
    tr = track_step(q.tracks, q.ranges, q.x, q.y, q.theta, angles, dt, p)
    speed = np.sqrt(tr.vel[..., 0] ** 2 + tr.vel[..., 1] ** 2)
    use = ((tr.hits >= np.asarray(p["track.confirm_hits"])[:, None])
           & (speed >= np.asarray(p["track.min_speed_mps"])[:, None]))
    radius = np.broadcast_to(np.asarray(p["track.radius_m"], dtype=np.float64)[:, None],
                             use.shape)
    return tr, tr.pos, tr.vel, radius, use


def oracle_movers(world: WorldBatch, t: float, dt: float):
    """The true movers at time t: positions (N, M, 2) [m], velocities (N, M, 2) [m/s] (the
    closed-form positions' difference over ``[t, t + dt]``), radii (N, M) (NaN: padding)."""
    now, nxt = mover_circles(world, t), mover_circles(world, t + dt)
    return now[..., :2], (nxt[..., :2] - now[..., :2]) / dt, now[..., 2]


def oracle(q: PredictInputs, p, angles, dt):
    """The tracks as they were and the objects to predict: the true movers at least
    track.min_speed_mps fast (as :func:`tracked` returns them)."""
    pos, vel, radius = oracle_movers(q.world, q.t, dt)
    speed = np.sqrt(vel[..., 0] ** 2 + vel[..., 1] ** 2)
    use = np.isfinite(radius) & (speed >= np.asarray(p["track.min_speed_mps"])[:, None])
    pos, vel, radius = (np.where(np.isfinite(a), a, 0.0) for a in (pos, vel, radius))
    return q.tracks, pos, vel, radius, use


def unchanged(q: PredictInputs, p, angles, dt):
    """``none``: the sensed scan; the tracks as they were."""
    return q.ranges, q.tracks


def swept_with(objects):
    """The ``swept`` variant over the objects of ``objects`` (:func:`tracked`, :func:`oracle`):
    each swept into the scan as a disc over the horizon."""
    def variant(q: PredictInputs, p, angles, dt):
        if objects is oracle and q.world.n_movers == 0:
            return q.ranges, q.tracks
        tr, pos, vel, radius, use = objects(q, p, angles, dt)
        return sweep_into(q.ranges, q.x, q.y, q.theta, angles, pos, vel, radius, use,
                          p["vfh.predict_horizon_s"]), tr
    return variant


def vo_with(objects):
    """The ``vo`` variant over the objects of ``objects``: their velocity obstacle at the
    cruise speed, each enlarged by the robot's radius."""
    def variant(q: PredictInputs, p, angles, dt):
        if objects is oracle and q.world.n_movers == 0:
            return q.ranges, q.tracks
        tr, pos, vel, radius, use = objects(q, p, angles, dt)
        reach = radius + np.asarray(p["robot.radius_m"])[:, None]
        return vo_into(q.ranges, q.x, q.y, q.theta, angles, pos, vel, reach, use,
                       p["vfh.predict_horizon_s"], p["pure_pursuit.speed_mps"]), tr
    return variant


#: The stage's variants (vfh.prediction).
VARIANTS = StageTable("vfh.prediction", {
    "none": unchanged, "swept": swept_with(tracked), "swept_oracle": swept_with(oracle),
    "vo": vo_with(tracked), "vo_oracle": vo_with(oracle)})


def predict(q: PredictInputs, p, angles: np.ndarray, dt: float):
    """Every lane's ``vfh.prediction`` on its lanes: (the scan later stages read (N, B), the
    tracks)."""
    return VARIANTS.run(p, q, angles, dt)


#: Columns of a captured track row (model.interface.CAPTURE_FIELDS["tracks"]): position [m],
#: velocity [m/s] (world frame), id, confirmed (1/0), predicted (1: the prediction inflated the
#: scan by it); an empty row is NaN throughout.
TRACK_COLUMNS = ("x", "y", "vx", "vy", "id", "confirmed", "predicted")


def track_rows(tracks: TrackState, world: WorldBatch, t: float, dt: float, p,
               rows: int) -> np.ndarray:
    """What a recording shows of each lane's prediction at time t: (N, rows, 7) float64 in
    :data:`TRACK_COLUMNS`. Tracker lanes (``swept``, ``vo``): the tracks after this step's
    scan, slot by slot; oracle lanes: the true movers, mover slot j in row j (id j, confirmed
    1); ``none`` lanes and padding: NaN."""
    n = np.asarray(p["vfh.prediction"]).shape[0]
    out = np.full((n, rows, len(TRACK_COLUMNS)), np.nan)
    if rows == 0:
        return out
    c = algorithms.codes("vfh.prediction")
    mode = np.asarray(p["vfh.prediction"])
    min_speed = np.asarray(p["track.min_speed_mps"], dtype=np.float64)[:, None]
    trk = np.isin(mode, [c["swept"], c["vo"]])
    k = min(rows, tracks.pos.shape[1])
    speed = np.sqrt(tracks.vel[:, :k, 0] ** 2 + tracks.vel[:, :k, 1] ** 2)
    conf = tracks.hits[:, :k] >= np.asarray(p["track.confirm_hits"])[:, None]
    vals = np.concatenate([tracks.pos[:, :k], tracks.vel[:, :k],
                           tracks.ident[:, :k, None].astype(np.float64),
                           conf[..., None].astype(np.float64),
                           (conf & (speed >= min_speed))[..., None].astype(np.float64)], axis=2)
    live = trk[:, None] & (tracks.hits[:, :k] > 0)
    out[:, :k] = np.where(live[..., None], vals, np.nan)
    orc = np.isin(mode, [c["swept_oracle"], c["vo_oracle"]])
    if world.n_movers and orc.any():
        pos, vel, radius = oracle_movers(world, t, dt)
        m = min(rows, pos.shape[1])
        speed = np.sqrt(vel[:, :m, 0] ** 2 + vel[:, :m, 1] ** 2)
        ids = np.broadcast_to(np.arange(m, dtype=np.float64), (n, m))[..., None]
        vals = np.concatenate([pos[:, :m], vel[:, :m], ids, np.ones((n, m, 1)),
                               (speed >= min_speed)[..., None].astype(np.float64)], axis=2)
        live = orc[:, None] & np.isfinite(radius[:, :m])
        out[:, :m] = np.where(live[..., None], vals, out[:, :m])
    return out
