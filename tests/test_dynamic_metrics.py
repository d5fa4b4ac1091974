"""Moving-obstacle metrics (engine/dynamic_metrics) evaluated on each run's own steps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.engine import dynamic_metrics
from purevfh.engine.batching import make_batch
from purevfh.model.interface import COLLISION, GOAL, SimResult
from purevfh.sim.world import mover_circles
from purevfh.study import config, space

SEED = Path(__file__).resolve().parents[1] / "configs" / "seed.toml"


def _dynamic_batch():
    """The seed config's four runs among movers (a bouncing and a patrolling kind)."""
    specs, _ = space.expand(config.load(SEED))
    return make_batch([s for s in specs if s.layout.get("movers")])


def _step_loop(batch, res):
    """The metrics as a loop over the steps of the batch's longest run, every lane at each
    step (how they were computed before they ran on (lane, step) pairs): the reference."""
    n = batch.n
    flag = np.zeros(n, dtype=bool)
    ttc = np.full(n, np.inf)
    tr, dt = res.traj, res.dt_s
    r_robot = np.asarray(batch["robot.radius_m"], dtype=np.float64)[:, None]
    lanes = np.arange(n)
    for k in range(int(res.end_step.max()) + 1):
        t = k * dt
        now, nxt = mover_circles(batch.world, t), mover_circles(batch.world, t + dt)
        x, y, th, v = (tr[f][:, k][:, None] for f in ("x", "y", "theta", "v"))
        reach = r_robot + now[..., 2]
        wx, wy = now[..., 0] - x, now[..., 1] - y
        gx = (nxt[..., 0] - now[..., 0]) / dt - v * np.cos(th)
        gy = (nxt[..., 1] - now[..., 1]) / dt - v * np.sin(th)
        tau = np.where(np.isfinite(reach),
                       dynamic_metrics.time_to_collision(wx, wy, gx, gy, reach), np.inf)
        ttc = np.where(k <= res.end_step, np.minimum(ttc, tau.min(axis=1)), ttc)
        at_end = (k == res.end_step) & (res.outcome == COLLISION)
        overlap = np.sqrt(wx * wx + wy * wy) < reach
        flag[lanes[at_end]] = overlap[at_end].any(axis=1)
    return flag, np.where(np.isfinite(ttc), ttc, np.nan)


BATCH = _dynamic_batch()


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), steps=st.integers(1, 300),
       chunk=st.sampled_from([7, 100, dynamic_metrics.PAIRS_PER_CHUNK]))
def test_pairs_equal_the_step_loop_bit_for_bit(seed, steps, chunk):
    # random poses over the world (near the movers often enough to give finite times and
    # overlaps), random end steps and outcomes: the (lane, step) evaluation must give the
    # stored numbers of the step loop exactly, in any chunking (the metrics Parquet files of
    # a sweep stay bit for bit)
    rng = np.random.default_rng(seed)
    n = BATCH.n
    x0, y0, x1, y1 = BATCH.world.bounds[0]
    traj = {"x": rng.uniform(x0, x1, (n, steps)), "y": rng.uniform(y0, y1, (n, steps)),
            "theta": rng.uniform(-4, 4, (n, steps)), "v": rng.uniform(0, 1.5, (n, steps))}
    res = SimResult(outcome=rng.choice([COLLISION, GOAL], n).astype(np.int8),
                    end_step=rng.integers(0, steps, n), traj=traj,
                    recovery_time_s=np.zeros(n), dt_s=0.05)
    old = dynamic_metrics.PAIRS_PER_CHUNK
    dynamic_metrics.PAIRS_PER_CHUNK = chunk
    try:
        got = dynamic_metrics.mover_metrics(BATCH, res)
    finally:
        dynamic_metrics.PAIRS_PER_CHUNK = old
    flag, ttc = _step_loop(BATCH, res)
    assert np.array_equal(got["mover_collision"].to_numpy(dtype=bool), flag)
    assert np.array_equal(got["min_ttc_movers_s"].view(np.int64), ttc.view(np.int64))
