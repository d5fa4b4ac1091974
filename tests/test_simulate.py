"""The batched simulator: seed-study acceptance, outcomes, determinism, lane independence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from purevfh.engine import batching as batchmod
from purevfh.engine.dispatch import simulate
from purevfh.model.interface import COLLISION, GOAL, STUCK, TIMEOUT
from purevfh.sim.world import make_worlds, mover_circles
from purevfh.study import config, space

from .conftest import BOUNDS, make_config


@pytest.fixture(scope="module")
def seed_result(seed_specs):
    b = batchmod.make_batch(seed_specs)
    return seed_specs, b, simulate(b)


def test_seed_open_and_static_runs_reach_the_goal(seed_result):
    specs, _, res = seed_result
    for i, s in enumerate(specs):
        if s.params["scenario.layout"] in ("open", "static"):
            assert res.outcome[i] == GOAL, s.label
            clearance = res.lane_traj(i)["clearance"]
            assert clearance.min() > 0.0, s.label  # never touched an obstacle


def test_seed_dynamic_runs_end_with_an_outcome(seed_result):
    specs, _, res = seed_result
    dyn = [i for i, s in enumerate(specs) if s.params["scenario.layout"] == "dynamic"]
    assert len(dyn) == 4
    assert all(res.outcome[i] in (GOAL, COLLISION, TIMEOUT, STUCK) for i in dyn)


def test_batch_ends_when_all_lanes_end_and_finished_lanes_stop(seed_result):
    _, _, res = seed_result
    assert res.traj["x"].shape[1] == res.end_step.max() + 1
    for i, e in enumerate(res.end_step):
        for k in ("x", "y", "theta"):
            tail = res.traj[k][i, e:]
            assert np.all(tail == tail[0])  # held after the end
        assert np.all(res.traj["v"][i, e:] == 0.0) and np.all(res.traj["omega"][i, e:] == 0.0)


def _specs(cfg, **over):
    specs, _ = space.expand(cfg, over)
    return specs


def test_same_config_and_seed_give_identical_arrays(seed_specs):
    specs = [s for s in seed_specs if s.params["scenario.layout"] != "open"][:4]
    noisy = [space.RunSpec(s.run_id, {**s.params, "sensor.noise_std_m": 0.05,
                                     "sensor.dropout_prob": 0.05, "sim.max_time_s": 15.0},
                          s.waypoints, s.layout) for s in specs]
    a = simulate(batchmod.make_batch(noisy))
    b = simulate(batchmod.make_batch(noisy))
    for k in a.traj:
        assert np.array_equal(a.traj[k], b.traj[k], equal_nan=True), k
    assert np.array_equal(a.outcome, b.outcome)


def test_batch_of_n_equals_n_single_runs(seed_specs):
    # Mixed paths (2 and 3 waypoints), layouts (0..5 circles, movers) and noise per lane.
    specs = []
    for j, s in enumerate(seed_specs[::2]):
        p = {**s.params, "sim.max_time_s": 12.0, "sensor.noise_std_m": 0.02 * (j % 3),
             "sensor.dropout_prob": 0.03 * (j % 2), "scenario.seed": j,
             "pure_pursuit.lookahead_m": 0.5 + 0.25 * j, "vfh.smoothing_window": 3 + j}
        specs.append(space.RunSpec(f"r{j}", p, s.waypoints, s.layout))
    res = simulate(batchmod.make_batch(specs))
    for i, s in enumerate(specs):
        one = simulate(batchmod.make_batch([s]))
        assert one.outcome[0] == res.outcome[i]
        assert one.end_step[0] == res.end_step[i]
        full, single = res.lane_traj(i), one.lane_traj(0)
        for k in full:
            assert np.array_equal(full[k], single[k], equal_nan=True), (s.label, k)


def test_timeout():
    cfg = make_config(sim={"max_time_s": 1.0})
    res = simulate(batchmod.make_batch(_specs(cfg)))
    # 8 m at <= 0.5 m/s cannot finish in 1 s; the lane ends at t = 1.0 = step 20 (dt 0.05).
    assert res.outcome[0] == TIMEOUT and res.end_step[0] == 20


def test_open_straight_line_reaches_goal_in_expected_time():
    cfg = make_config()
    specs = _specs(cfg)
    res = simulate(batchmod.make_batch(specs))
    t = res.lane_traj(0)
    assert res.outcome[0] == GOAL
    # Oracle: 8 m path, goal radius 0.25 m, cruise 0.5 m/s, accelerating at 1 m/s^2 (0.125 m
    # lost) and slowing down on the last lookahead metre: more than 7.75 / 0.5 = 15.5 s, and
    # the slow-down (v = 0.5 d / L) costs at most L / 0.5 * ln(L / r) = 2.8 s more.
    assert 15.5 < t["t"][-1] < 15.5 + 0.3 + 2.8
    assert np.max(np.abs(t["y"] - 2.0)) < 1e-9  # straight: no lateral motion at all
    assert np.max(t["cte"]) < 1e-9


def test_collision_when_vfh_sees_nothing():
    # A threshold no density can reach makes every sector free: the robot drives straight into
    # the circle on its path and the lane ends as a collision with negative clearance.
    cfg = make_config(vfh={"valley_threshold": 1e12},
                      layouts={"box": {"bounds": BOUNDS, "circles": [[5.0, 2.0, 0.5]]}})
    res = simulate(batchmod.make_batch(_specs(cfg)))
    t = res.lane_traj(0)
    assert res.outcome[0] == COLLISION
    assert t["clearance"][-1] < 0 <= t["clearance"][-2]
    # The robot's centre stops within one step of x = 5 - 0.5 - 0.2 = 4.3.
    assert t["x"][-1] == pytest.approx(4.3, abs=0.5 * 0.05 + 1e-9)


@pytest.mark.parametrize("recovery,limit", [("rotate", "recovery_timeout_s"),
                                            ("boundary", "follow_timeout_s")])
def test_stuck_when_boxed_in(recovery, limit):
    # Walls 0.6 m around the start: every sector is blocked, VFH returns NaN, the robot turns in
    # place (rotating toward the target, or toward its side while boundary following finds no
    # valley either) and is declared stuck once the recovery exceeds its limit (2 s here).
    walls = [[0.4, 1.4, 1.6, 1.4], [1.6, 1.4, 1.6, 2.6], [1.6, 2.6, 0.4, 2.6], [0.4, 2.6, 0.4, 1.4]]
    cfg = make_config(navigator={"recovery": recovery, limit: 2.0},
                      layouts={"box": {"bounds": BOUNDS, "walls": walls}})
    res = simulate(batchmod.make_batch(_specs(cfg)))
    assert res.outcome[0] == STUCK
    # the recovery starts at step 0 (no valley from the first scan) and counts dt per step
    # until it exceeds 2 s: 41 steps of 0.05 s
    assert res.recovery_time_s[0] == pytest.approx(2.05, abs=0.051)
    t = res.lane_traj(0)
    assert np.all(t["x"] == 1.0) and np.all(t["y"] == 2.0)  # rotates in place, never drives


circle = st.tuples(st.floats(1.0, 9.0), st.floats(0.5, 3.5), st.floats(0.1, 0.6))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(circles=st.lists(circle, max_size=6), n_movers=st.integers(0, 2),
       lookahead=st.floats(0.3, 2.0), speed=st.floats(0.2, 1.0), seed=st.integers(0, 100))
def test_no_trajectory_point_inside_an_obstacle_unless_collision(circles, n_movers, lookahead,
                                                                 speed, seed):
    # Keep the start and goal free so the scenario is valid.
    circles = [c for c in circles if min(np.hypot(c[0] - 1, c[1] - 2),
                                         np.hypot(c[0] - 9, c[1] - 2)) > c[2] + 0.3]
    movers = [{"kind": "patrol", "radius": 0.3, "a": [3.0 + 2 * m, 0.5], "b": [3.0 + 2 * m, 3.5],
               "speed_mps": 0.4} for m in range(n_movers)]
    layout = {"bounds": BOUNDS, "circles": [list(c) for c in circles], "movers": movers}
    cfg = make_config(sim={"max_time_s": 10.0}, layouts={"box": layout},
                      pure_pursuit={"lookahead_m": lookahead, "speed_mps": speed},
                      sensor={"noise_std_m": 0.02}, scenario={"path": "straight",
                                                              "layout": "box", "seed": seed})
    specs = _specs(cfg)
    res = simulate(batchmod.make_batch(specs))
    t = res.lane_traj(0)
    r = 0.2
    # Independent oracle (plain distance formulas, not the simulator's geometry module).
    world = make_worlds([layout])
    inside = np.zeros(len(t["x"]), dtype=bool)
    for cx, cy, cr in circles:
        inside |= np.hypot(t["x"] - cx, t["y"] - cy) < cr + r
    for k, tk in enumerate(t["t"]):
        for mx, my, mr in mover_circles(world, tk)[0]:
            inside[k] |= np.hypot(t["x"][k] - mx, t["y"][k] - my) < mr + r
    x0, y0, x1, y1 = BOUNDS
    inside |= (t["x"] < x0 + r) | (t["x"] > x1 - r) | (t["y"] < y0 + r) | (t["y"] > y1 - r)
    if res.outcome[0] == COLLISION:
        assert inside[-1] and not inside[:-1].any()  # the first contact ends the lane
    else:
        assert not inside.any()


def test_config_error_for_waypoint_outside_world():
    with pytest.raises(config.ConfigError, match=r"paths.straight\[1\]"):
        space.expand(make_config(paths={"straight": [[1.0, 2.0], [20.0, 2.0]]}))


def test_reference_lanes_do_not_depend_on_the_batch():
    # The NumPy reference shares cell tables, window groups and working sets across a batch:
    # mixed cell sizes, d_max, range_max, windows, noise and obstacles per lane must still give
    # every lane exactly the numbers it gets alone and in the reversed batch.
    from purevfh.sim.simulate import simulate_reference

    from .test_kernels import assert_lane_independent, random_specs

    specs = random_specs(10, seed=40, max_time=10.0)  # 4 lanes end early: the set shrinks
    full = simulate_reference(batchmod.make_batch(specs))
    assert_lane_independent(specs, full, simulate_reference)
