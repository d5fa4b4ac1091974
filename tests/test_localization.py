"""Localization and odometry error (purevfh.sim.localization, purevfh.kernels.localization):
the pose the controller sees, the error recorded, the metrics, both engines, and that without
error every number is the one of the model before the feature (issue 27)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.engine.batching import make_batch
from purevfh.engine.localization_metrics import LOC_COLUMNS, localization_metrics
from purevfh.engine.metrics import METRIC_COLUMNS
from purevfh.engine.runner import run_batch
from purevfh.kernels import localization as kloc
from purevfh.kernels.layout import COLUMN, N_PARAMS, P
from purevfh.kernels.simulate import simulate_numba
from purevfh.model.interface import GOAL, SimResult
from purevfh.model.params import PARAMS
from purevfh.model.spec import RunSpec, run_id_of
from purevfh.sim import localization, noise
from purevfh.sim.motion.robot import integrate_arc
from purevfh.sim.simulate import simulate_reference
from purevfh.study import config, space

from .conftest import SEED_CONFIG, make_config
from .test_kernels import assert_engines_agree, assert_lane_independent, random_specs

LOC_KEYS = [k for k in PARAMS if k.startswith("localization.")]


def _with(spec: RunSpec, **params) -> RunSpec:
    p = {**spec.params, **{k.replace("__", "."): v for k, v in params.items()}}
    return RunSpec(run_id_of(p, spec.waypoints, spec.layout), p, spec.waypoints, spec.layout)


def _defaults() -> dict[str, np.ndarray]:
    return {k: np.array([PARAMS[k].default]) for k in LOC_KEYS}


def test_the_defaults_are_no_error_and_stay_out_of_run_ids():
    # noise 0, scale 1, bias 0: the estimate is the true pose, and runs stored before the keys
    # existed keep their ids (id_when_default=False)
    assert not localization.enabled(_defaults())[0]
    assert all(not PARAMS[k].id_when_default for k in LOC_KEYS)
    row = np.zeros(N_PARAMS)
    for k in LOC_KEYS:
        row[COLUMN[k]] = PARAMS[k].default
    assert not kloc.enabled(row)
    for k, v in (("localization.pose_noise_xy_m", 0.01), ("localization.odom_scale_v", 0.99),
                 ("localization.odom_bias_omega_radps", -1e-3)):
        assert localization.enabled({**_defaults(), k: np.array([v])})[0], k
        changed = row.copy()
        changed[COLUMN[k]] = v
        assert kloc.enabled(changed), k


def test_a_lane_without_error_reads_its_true_pose_unchanged():
    x, y, th = np.array([1.5, -2.0]), np.array([0.25, 3.0]), np.array([0.1, -3.0])
    on = np.array([False, False])
    xe, ye, te = localization.estimate(x, y, th, on, np.array([7, 8], dtype=np.uint64), 3,
                                       np.array([0.1, 0.1]), np.array([0.1, 0.1]))
    assert xe is x and ye is y and te is th  # the very arrays: no arithmetic on them
    on = np.array([True, False])  # the second lane keeps its pose bit for bit next to a noisy one
    xe, ye, te = localization.estimate(x, y, th, on, np.array([7, 8], dtype=np.uint64), 3,
                                       np.array([0.1, 0.1]), np.array([0.1, 0.1]))
    assert (xe[1], ye[1], te[1]) == (x[1], y[1], th[1]) and xe[0] != x[0]


def test_the_pose_noise_is_the_seeded_stream_3_of_sim_noise():
    # x, y, heading = odometry + std * normal(seed, step, index 0/1/2, stream 3), the heading
    # wrapped to [-pi, pi): the same numbers whichever engine draws them
    seed, k = np.array([12345], dtype=np.uint64), 17
    z = noise.normal(seed, k, np.arange(3), localization.STREAM_POSE_NOISE)[0]
    xe, ye, te = localization.estimate(np.array([1.0]), np.array([2.0]), np.array([3.1]),
                                       np.array([True]), seed, k, np.array([0.05]),
                                       np.array([0.2]))
    assert xe[0] == 1.0 + 0.05 * z[0] and ye[0] == 2.0 + 0.05 * z[1]
    assert te[0] == pytest.approx(math.remainder(3.1 + 0.2 * z[2], 2 * math.pi), abs=1e-12)
    p = np.zeros(N_PARAMS)
    p[P.localization_pose_noise_xy_m], p[P.localization_pose_noise_heading_rad] = 0.05, 0.2
    kx, ky, kt = kloc.estimate(1.0, 2.0, 3.1, seed[0], k, p)
    assert (kx, ky) == (xe[0], ye[0]) and kt == pytest.approx(te[0], abs=1e-15)


def test_the_pose_noise_has_the_configured_spread():
    # 4,000 steps of one lane: the sample std of each axis within 5 % of the std asked for (the
    # sample std's standard error is 1/sqrt(2 n) = 1.1 %), the mean within 4 standard errors
    n = 4000
    seeds = np.full(n, 3, dtype=np.uint64)
    z = np.stack([noise.normal(seeds[:1], k, np.arange(3), localization.STREAM_POSE_NOISE)[0]
                  for k in range(n)])
    xs = localization.estimate(np.zeros(1), np.zeros(1), np.zeros(1), np.array([True]),
                               seeds[:1], 5, np.array([0.1]), np.array([0.1]))
    assert xs[0][0] == 0.1 * z[5, 0]
    for j in range(3):
        assert z[:, j].std() == pytest.approx(1.0, rel=0.05)
        assert abs(z[:, j].mean()) < 4 / math.sqrt(n)


def test_odometry_with_scale_and_bias_by_hand():
    # scale 1.1 on v = 0.5 m/s over 0.1 s, no turn: 0.055 m along the heading; a bias of
    # 0.2 rad/s on omega = 0 turns the estimate by 0.02 rad per 0.1 s step
    x, y, th = localization.odometry_step(np.zeros(1), np.zeros(1), np.zeros(1), np.array([0.5]),
                                          np.zeros(1), 0.1, 1.1, 1.0, 0.0, 0.0)
    assert (x[0], y[0], th[0]) == (pytest.approx(0.055, abs=1e-15), 0.0, 0.0)
    x, y, th = localization.odometry_step(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1),
                                          np.zeros(1), 0.1, 1.0, 1.0, 0.0, 0.2)
    assert (x[0], y[0]) == (0.0, 0.0) and th[0] == pytest.approx(0.02, abs=1e-15)
    # a bias on v of 0.1 m/s on a robot at rest drifts 0.01 m per 0.1 s
    x, _, _ = localization.odometry_step(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1),
                                         np.zeros(1), 0.1, 1.0, 1.0, 0.1, 0.0)
    assert x[0] == pytest.approx(0.01, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi - 1e-9),
       st.floats(-2, 2), st.floats(-3, 3), st.floats(1e-3, 0.5))
def test_exact_odometry_integrates_exactly_the_true_motion(x, y, th, v, w, dt):
    # scale 1 and bias 0: the odometry is the true arc bit for bit, so a lane with pose noise
    # only has no drift (its estimate error is the noise alone)
    a = localization.odometry_step(np.array([x]), np.array([y]), np.array([th]), np.array([v]),
                                   np.array([w]), dt, 1.0, 1.0, 0.0, 0.0)
    b = integrate_arc(np.array([x]), np.array([y]), np.array([th]), np.array([v]),
                      np.array([w]), dt)
    assert all(np.array_equal(p, q) for p, q in zip(a, b, strict=True))
    e_xy, e_th = localization.estimate_error(a[0], a[1], a[2], *b)
    assert e_xy[0] == 0.0 and e_th[0] == 0.0


def test_localization_metrics_by_hand():
    # error 0, 1, 2 m over the recorded steps 0..2 (step 3 is after the end): mean 1, max 2;
    # heading errors 0, -0.5, 0.2: the largest magnitude 0.5
    traj = {"est_err_xy": np.array([[0.0, 1.0, 2.0, 9.0]]),
            "est_err_heading": np.array([[0.0, -0.5, 0.2, 3.0]])}
    res = SimResult(outcome=np.array([GOAL]), end_step=np.array([2]), traj=traj,
                    recovery_time_s=np.zeros(1), dt_s=0.1)
    m = localization_metrics(res).iloc[0]
    assert (m["loc_err_mean_m"], m["loc_err_max_m"], m["loc_err_heading_max_rad"]) == (
        1.0, 2.0, 0.5)
    assert set(LOC_COLUMNS) <= set(METRIC_COLUMNS)


def _straight(**params) -> RunSpec:
    specs, _ = space.expand(make_config(), {"sim.max_time_s": 8.0,
                                            **{k.replace("__", "."): v
                                               for k, v in params.items()}})
    return specs[0]


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_pose_noise_alone_is_the_recorded_error_step_by_step(engine):
    # scale 1, bias 0: the odometry is the true pose, so the error recorded at step k is the
    # noise of step k exactly: hypot(s z0, s z1) and the wrapped s z2 (s = the stds)
    s = _straight(localization__pose_noise_xy_m=0.03, localization__pose_noise_heading_rad=0.02)
    res = run_batch([s], trajectories="none", engine=engine).result
    n = int(res.end_step[0]) + 1
    z = np.stack([noise.normal(np.array([s.params["scenario.seed"]], dtype=np.uint64), k,
                               np.arange(3), localization.STREAM_POSE_NOISE)[0]
                  for k in range(n)])
    np.testing.assert_allclose(res.traj["est_err_xy"][0, :n], np.hypot(0.03 * z[:, 0],
                                                                        0.03 * z[:, 1]),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.traj["est_err_heading"][0, :n], 0.02 * z[:, 2], rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_a_speed_scale_error_is_the_distance_driven_times_the_scale_error(engine):
    # the straight path in open space, heading along it: the controller never turns, so the
    # odometry (v read 1.25 x) runs ahead along the line by 0.25 x the distance truly driven
    s = _straight(localization__odom_scale_v=1.25)
    res = run_batch([s], trajectories="none", engine=engine).result
    n = int(res.end_step[0]) + 1
    x, y = res.traj["x"][0, :n], res.traj["y"][0, :n]
    assert np.abs(y - y[0]).max() < 1e-9  # it stays on the line
    np.testing.assert_allclose(res.traj["est_err_xy"][0, :n], 0.25 * (x - x[0]), rtol=0,
                               atol=1e-9)
    # the controller believes itself 1.25 x as far: it slows for the goal early and, the path
    # being short, ends at the true goal later than without error (or not at all)
    base = run_batch([_straight()], trajectories="none", engine=engine).result
    assert res.end_step[0] > base.end_step[0] or res.outcome[0] != GOAL


def test_engines_agree_and_lanes_are_independent_with_localization_error():
    """Random worlds with every kind of error: the kernel follows the reference (same
    outcomes and end steps, every recorded value within ENGINE_ATOL, the estimate error
    included), and every lane equals that run alone and in the reversed batch, bit for bit."""
    specs = [_with(s, localization__pose_noise_xy_m=0.02 * (i % 3),
                   localization__pose_noise_heading_rad=0.01 * (i % 2),
                   localization__odom_scale_v=1.0 + 0.02 * (i % 4),
                   localization__odom_scale_omega=1.0 - 0.01 * (i % 3),
                   localization__odom_bias_v_mps=0.005 * (i % 2),
                   localization__odom_bias_omega_radps=0.002 * ((i + 1) % 3))
             for i, s in enumerate(random_specs(6, seed=43, max_time=8.0))]
    b = make_batch(specs)
    ref, fast = simulate_reference(b), simulate_numba(b)
    assert_engines_agree(ref, fast)
    assert (ref.traj["est_err_xy"].max(axis=1) > 0).sum() >= 5  # the errors are there
    assert_lane_independent(specs, fast, simulate_numba)
    assert_lane_independent(specs, ref, simulate_reference)


#: The seed scenarios' (steps, cte_rms_m, path_length_m, min_clearance_m) as the numba engine
#: computed them on main at c0055f8, before localization existed: with every localization.*
#: key at its default the runs are those, bit for bit (keyed by label: the run ids changed with
#: model version 4, whose changes touch only vfh_plus and regulated lanes).
BEFORE = {
    "wp1/open": (639, 0.06662959559641063, 15.230414379542271, 4.8),
    "wp2/open": (568, 0.04867865539377891, 13.466354846514495, 4.661996912074716),
    "wp3/open": (340, 0.0, 7.754647228730738, 4.8),
    "wp4/open": (530, 0.04963710261405508, 12.516257945766625, 4.8),
    "wp1/static": (875, 0.37414873335112414, 16.759084321336996, 0.04915100269020439),
    "wp2/static": (1226, 0.4634191211022379, 18.86673573783351, 0.04915100269020439),
    "wp3/static": (466, 0.415045649392269, 8.577061843914775, 0.07842693320949828),
    "wp4/static": (672, 0.417178437759974, 13.210505227866602, 0.06104379776892849),
    "wp1/dynamic": (661, 0.1298259914893372, 15.533750272341713, 0.4933630230545553),
    "wp2/dynamic": (603, 0.14419549340624283, 13.884914185249132, 0.4933630230545553),
    "wp3/dynamic": (340, 0.010586225749979347, 7.754596833795116, 1.3122801866388074),
    "wp4/dynamic": (566, 0.15459365103038233, 12.934623985996359, 0.15830431456584737),
}


def test_without_error_the_seed_runs_are_those_before_the_feature():
    specs, _ = space.expand(config.load(SEED_CONFIG))
    m = run_batch(specs, trajectories="none", engine="numba").metrics
    got = {r.label: (int(r.steps), r.cte_rms_m, r.path_length_m, r.min_clearance_m)
           for r in m.itertuples()}
    assert got == BEFORE
    assert (m[list(LOC_COLUMNS)] == 0).all().all()
