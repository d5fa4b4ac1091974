"""Metrics of a run among moving obstacles (issue 27), from its recorded poses and the movers'
closed-form motion (:func:`purevfh.sim.world.mover_circles`):

* ``mover_collision`` - the run ended in a collision and a mover overlaps the footprint at
  the end step (distance of the centres below ``robot.radius_m`` plus the mover's radius);
  False in every other run, also in a world without movers.
* ``min_ttc_movers_s`` [s] - the least time to collision with a mover over the recorded steps
  ``0..E``: at step k, with the robot's velocity ``v_k (cos theta_k, sin theta_k)`` and each
  mover's ``(p(t_k + dt) - p(t_k)) / dt``, both held constant, the first ``tau >= 0`` at which
  the centres are ``robot.radius_m + r`` apart (0 when they overlap already; no value when
  they never are). NaN when no step of the run was on a collision course (or no movers). It
  is the quantity vfh.prediction = vo turns into ranges (purevfh.sim.track.prediction).
"""

from __future__ import annotations

import numpy as np

from purevfh.model.interface import COLLISION, SimResult
from purevfh.sim.batch import Batch
from purevfh.sim.world import movers_at

#: The columns this module adds to a metrics row, with their pandas dtypes.
COLUMNS = {"mover_collision": "boolean", "min_ttc_movers_s": "float64"}


def time_to_collision(wx, wy, gx, gy, reach_m) -> np.ndarray:
    """First ``tau >= 0`` with ``|w + g tau| = reach_m`` (0 when ``|w| <= reach_m``, inf when
    never), elementwise: ``w`` the mover's position relative to the robot, ``g`` its relative
    velocity."""
    c = wx * wx + wy * wy - reach_m * reach_m
    a = gx * gx + gy * gy
    b = wx * gx + wy * gy
    disc = b * b - a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where((b < 0.0) & (disc >= 0.0), (-b - np.sqrt(np.maximum(disc, 0.0))) / a,
                       np.inf)
    return np.where(c <= 0.0, 0.0, tau)


#: (lane, step) pairs evaluated at once by :func:`mover_metrics` (memory: ~1 kB per pair and
#: mover over the temporaries).
PAIRS_PER_CHUNK = 16_384


def mover_metrics(batch: Batch, res: SimResult) -> dict[str, np.ndarray]:
    """The :data:`COLUMNS` of every lane (module docstring). Evaluated on every lane's own
    steps ``0..E`` only, as (lane, step) pairs in chunks: each pair's numbers are elementwise
    those of a step-by-step loop over the batch's longest run, and the minimum over a lane's
    steps is exact, so the result does not depend on the batch either."""
    n = batch.n
    flag = np.zeros(n, dtype=bool)
    ttc = np.full(n, np.inf)
    world = batch.world
    if world.n_movers:
        tr, dt = res.traj, res.dt_s
        end = np.asarray(res.end_step, dtype=np.int64)
        counts = end + 1
        lane_of = np.repeat(np.arange(n), counts)
        step_of = np.arange(int(counts.sum())) - np.repeat(np.cumsum(counts) - counts, counts)
        r_robot = np.asarray(batch["robot.radius_m"], dtype=np.float64)
        collided = res.outcome == COLLISION
        for a in range(0, lane_of.size, PAIRS_PER_CHUNK):
            li, k = lane_of[a:a + PAIRS_PER_CHUNK], step_of[a:a + PAIRS_PER_CHUNK]
            t = k * dt
            bounds, bounce, patrol = world.bounds[li], world.bounce[li], world.patrol[li]
            now, nxt = movers_at(bounds, bounce, patrol, t), movers_at(bounds, bounce, patrol,
                                                                        t + dt)
            x, y, th, v = (tr[f][li, k][:, None] for f in ("x", "y", "theta", "v"))
            reach = r_robot[li, None] + now[..., 2]
            wx, wy = now[..., 0] - x, now[..., 1] - y
            gx = (nxt[..., 0] - now[..., 0]) / dt - v * np.cos(th)
            gy = (nxt[..., 1] - now[..., 1]) / dt - v * np.sin(th)
            tau = np.where(np.isfinite(reach), time_to_collision(wx, wy, gx, gy, reach), np.inf)
            np.minimum.at(ttc, li, tau.min(axis=1))
            at_end = (k == end[li]) & collided[li]
            overlap = np.sqrt(wx * wx + wy * wy) < reach
            flag[li[at_end]] = overlap[at_end].any(axis=1)
    return {"mover_collision": pd_bool(flag),
            "min_ttc_movers_s": np.where(np.isfinite(ttc), ttc, np.nan)}


def pd_bool(a: np.ndarray):
    """A nullable-boolean column (error rows hold null)."""
    import pandas as pd

    return pd.array(a, dtype="boolean")
