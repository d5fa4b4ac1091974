"""Metrics on hand-made trajectories with hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from purevfh.engine import batching as batchmod
from purevfh.engine.metrics import compute_metrics
from purevfh.model.interface import GOAL, TIMEOUT, TRAJ_FIELDS, SimResult
from purevfh.study import space

from .conftest import make_config


def _result(**arrays):
    n = len(arrays["x"])
    traj = {k: np.zeros((1, n)) for k in TRAJ_FIELDS}
    traj["heading_error"] = np.zeros((1, n))
    for k, v in arrays.items():
        traj[k] = np.asarray(v, dtype=np.float64)[None, :]
    traj["t"] = np.arange(n, dtype=np.float64)[None, :]
    return traj, n


def test_metrics_hand_case():
    cfg = make_config()
    specs, _ = space.expand(cfg)
    b = batchmod.make_batch(specs)  # reference path (1,2)->(9,2), length 8
    traj, n = _result(x=[1, 2, 3, 4, 5], y=[2, 2, 3, 3, 2], theta=[0, 0, 0, math.pi / 2, 0],
                      v=[1, 2, 2, 1, 0], omega=[0.1, -0.1, 0.1, 0.0, 0.0],
                      cte=[0, 0, 1, 1, 0], clearance=[3, 2, 1, 2, 3],
                      progress=[0, 1, 2, 3, 4])
    res = SimResult(outcome=np.array([TIMEOUT], dtype=np.int8), end_step=np.array([4]),
                    traj=traj, recovery_time_s=np.array([0.5]), dt_s=1.0)
    m = compute_metrics(b, res).iloc[0]
    # Segments: 1, sqrt2, 1, sqrt2 -> 2 + 2 sqrt2.
    assert m.path_length_m == pytest.approx(2 + 2 * math.sqrt(2))
    assert m.path_length_ratio == pytest.approx((2 + 2 * math.sqrt(2)) / 8)
    assert m.cte_rms_m == pytest.approx(math.sqrt(2 / 5))
    assert m.cte_mean_m == pytest.approx(0.4) and m.cte_max_m == 1.0
    # omega commands applied in steps 0..3: 0.1, -0.1, 0.1, 0 -> reversals 2;
    # angular acceleration between applied commands: -0.2, 0.2, -0.1 [rad/s^2] (dt = 1 s).
    assert m.omega_sign_reversals == 2
    assert m.ang_accel_rms_radps2 == pytest.approx(math.sqrt((0.04 + 0.04 + 0.01) / 3))
    # v applied 1, 2, 2, 1 (dt = 1 s); d2v = v[k+2] - 2 v[k+1] + v[k] for k = 0, 1:
    # (2 - 4 + 1) = -1 and (1 - 4 + 2) = -1, so the RMS jerk is 1 m/s^3.
    assert m.jerk_rms_mps3 == pytest.approx(1.0)
    # Heading turns 0, 0, +pi/2, -pi/2 -> pi rad over 2 + 2 sqrt2 m.
    assert m.heading_change_per_m_radpm == pytest.approx(math.pi / (2 + 2 * math.sqrt(2)))
    assert m.min_clearance_m == 1.0
    assert m.outcome == "timeout" and not m.success and math.isnan(m.time_to_goal_s)
    assert m.recovery_time_s == 0.5 and m.steps == 4
    assert m.waypoints_total == 1 and m.waypoints_reached == 0


def test_success_metrics_and_waypoints():
    cfg = make_config(paths={"straight": [[1.0, 2.0], [5.0, 2.0], [9.0, 2.0]]})
    specs, _ = space.expand(cfg)
    b = batchmod.make_batch(specs)
    traj, n = _result(x=[1, 3, 5, 7, 9], y=[2] * 5, progress=[0, 2, 4, 6, 8])
    res = SimResult(outcome=np.array([GOAL], dtype=np.int8), end_step=np.array([4]), traj=traj,
                    recovery_time_s=np.array([0.0]), dt_s=1.0)
    m = compute_metrics(b, res).iloc[0]
    assert m.success and m.time_to_goal_s == 4.0
    assert m.waypoints_total == 2 and m.waypoints_reached == 2  # passed (5, 2), reached goal
    assert m.path_length_ratio == 1.0


#: How far a run's float metrics may move with the batch it is simulated in (relative): its
#: trajectory is bit-identical in any batch, but the metrics sum over the batch's padded rows
#: (recorded values held after a lane's end, masked out), and NumPy's pairwise summation splits
#: a row into blocks by the row's length, i.e. by the batch's longest run. Every summed term is
#: >= 0 (lengths, |heading changes|, squares, |cte|), so the pairwise error bound, about
#: log2(rows) ulp of the sum (rows <= 200,001: 18 ulp = 4e-15), bounds the relative change;
#: 1e-13 leaves a margin. Seen: 2.9e-16 on the seed runs, 7.8e-16 between the seed study's
#: default sweep and --batch-lanes 1. Metrics are not made exact
#: because a per-lane summation order would change every stored metric in its last bits.
METRIC_BATCH_RTOL = 1e-13


def test_metrics_depend_on_the_batch_within_the_stated_tolerance(seed_specs):
    from purevfh.engine.runner import run_batch

    whole = run_batch(seed_specs, trajectories="all")
    alone = [run_batch([s], trajectories="all") for s in seed_specs]
    one = pd.concat([a.metrics for a in alone], ignore_index=True)
    tr_one = pd.concat([a.trajectories for a in alone], ignore_index=True)
    pd.testing.assert_frame_equal(whole.trajectories, tr_one, check_exact=True)
    for col in whole.metrics.columns.drop("wall_time_s"):
        a, b = whole.metrics[col], one[col]
        if a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=METRIC_BATCH_RTOL, atol=0, err_msg=col)
        else:
            pd.testing.assert_series_equal(a, b, check_exact=True)
