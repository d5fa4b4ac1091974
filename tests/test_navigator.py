"""The navigator law that follows VFH (navigator.law = "vfh_pursuit") and the Bug-style recovery
(navigator.recovery = "boundary"): hand-derived values for the reproductions of the review,
properties of the law (hypothesis), the recovery's pieces in both engines, and the runs the
acceptance names (the seed study with the report's rule, a U trap)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.engine.batching import make_batch
from purevfh.engine.dispatch import simulate
from purevfh.kernels.layout import COLUMN, N_PARAMS
from purevfh.kernels.navigate import navigator as knav
from purevfh.kernels.navigate import recovery as krec
from purevfh.model import algorithms
from purevfh.model.interface import GOAL, STUCK
from purevfh.sim.navigate import recovery
from purevfh.sim.navigate.navigator import NavInputs, navigate
from purevfh.study import config, space

from .conftest import SEED_CONFIG, make_config

DEG = math.pi / 180.0


def _params(law: str, **over) -> dict:
    """The schema's defaults as one lane's parameters (dotted name -> value), the law's code."""
    p = {k: config.PARAMS[k].default for k in config.LANE_KEYS}
    for key in algorithms.REGISTRY:
        p[key] = algorithms.code(key, p[key])
    p["navigator.law"] = algorithms.code("navigator.law", law)
    p.update(over)
    return p


def _row(p: dict) -> np.ndarray:
    fp = np.zeros(N_PARAMS)
    for k, j in COLUMN.items():
        fp[j] = float(p[k])
    return fp


def command(law, target_deg, steer_deg, dist_m=1.0, v_cruise=0.5, density=0.0, goal_clear=False,
            **over):
    """(v, omega) of one lane by the reference and the kernel (asserted equal to 1e-15)."""
    p = _params(law, **over)
    target, steer = target_deg * DEG, steer_deg * DEG
    th_t = min(max(target, -math.pi / 2), math.pi / 2)
    sin_t = math.sin(th_t)
    kappa = 2.0 * sin_t / dist_m
    floor = min(p["pure_pursuit.min_speed_mps"], p["pure_pursuit.speed_mps"])
    gain = 2.0 * max(v_cruise, floor) / dist_m  # the report's Pure Pursuit turn gain 2 v / L
    q = NavInputs(*(np.array([a], dtype=float) for a in (
        v_cruise, th_t, sin_t, kappa, target, steer, density, gain)), np.array([goal_clear]))
    v, w, _ = navigate(q, {k: np.array([val]) for k, val in p.items()})
    kv, kw, _ = knav.navigate(v_cruise, th_t, sin_t, kappa, target, steer, density, gain,
                              goal_clear, _row(p))
    assert kv == pytest.approx(v[0], abs=1e-15) and kw == pytest.approx(w[0], abs=1e-15)
    return kv, kw


# --------------------------------------------------------------------------- the reproductions

def test_target_left_steer_less_left_turns_left():
    # Review case 1: target 90 deg, VFH 20 deg, L = 1 m, v = 0.5 m/s. blend: v kappa + k_s
    # (sin 20 - sin 90) = 0.5 * 2 + 2 (0.342 - 1) = -0.316 rad/s, a right turn.
    _, w_blend = command("blend", 90, 20)
    assert w_blend == pytest.approx(1.0 + 2.0 * (math.sin(20 * DEG) - 1.0), abs=1e-12)
    assert w_blend < 0
    # vfh_pursuit: Pure Pursuit toward 20 deg, 2 v / L sin 20 = 0.342 rad/s (the correction
    # would turn away from 20 deg, so it is dropped); speed 0.5 cos(70 deg) = 0.171 m/s
    v, w = command("vfh_pursuit", 90, 20)
    assert w == pytest.approx(math.sin(20 * DEG), abs=1e-12) and w > 0
    assert v == pytest.approx(0.5 * math.cos(70 * DEG), abs=1e-12)


def test_target_right_steer_less_right_turns_right():
    # Review case 2 (the seed runs' 333 steps that turn against both directions have this
    # shape): target -70 deg, VFH -15 deg, L = 1 m. blend: -sin 70 + 2 (sin 70 - sin 15) =
    # +0.422 rad/s, left; vfh_pursuit: sin(-15 deg) = -0.259 rad/s, right.
    _, w_blend = command("blend", -70, -15)
    assert w_blend == pytest.approx(-math.sin(70 * DEG) + 2 * (math.sin(70 * DEG)
                                                                - math.sin(15 * DEG)), abs=1e-12)
    assert w_blend > 0
    _, w = command("vfh_pursuit", -70, -15)
    assert w == pytest.approx(-math.sin(15 * DEG), abs=1e-12)


def test_speed_reduction_slows_but_does_not_freeze_the_turn():
    # Review case 3: with speed reduction and a dense histogram ahead (h_c >= h_m) the speed
    # is the floor 0.05 m/s; target and VFH at +80 deg. blend turns at v kappa = 0.05 * 2 sin 80
    # = 0.098 rad/s (creeps straight on); vfh_pursuit turns at the cruise speed's rate
    # 2 * 0.5 / 1 * sin 80 = 0.985 rad/s while it creeps.
    dense = {"navigator.speed_reduction": True}
    v_b, w_b = command("blend", 80, 80, density=50.0, **dense)
    assert v_b == pytest.approx(0.05) and w_b == pytest.approx(0.1 * math.sin(80 * DEG))
    v, w = command("vfh_pursuit", 80, 80, density=50.0, **dense)
    assert v == pytest.approx(0.05) and w == pytest.approx(math.sin(80 * DEG), abs=1e-12)


def test_equals_pure_pursuit_when_vfh_steers_at_the_target():
    for target in (-120, -60, -5, 0, 12, 45, 89, 170):
        v, w = command("vfh_pursuit", target, target, dist_m=0.8)
        v_pp, w_pp = command("pure_pursuit_only", target, target, dist_m=0.8)
        assert v == v_pp and w == pytest.approx(w_pp, abs=1e-15), target


def test_correction_adds_authority_on_the_other_side():
    # target +30 deg, VFH -40 deg: omega = sin(-40) + k_f (sin(-40) - sin 30) with k_f = 4
    # (|sin(-40)| = 0.64 > 0.2: no fade) = -0.643 - 4.57 = -5.21 rad/s (the robot's limit then
    # clips it); speed 0.5 cos 70 * min(1, (cos 40 + 0.05) / (cos 30 + 0.05)).
    v, w = command("vfh_pursuit", 30, -40)
    s40, s30 = math.sin(40 * DEG), math.sin(30 * DEG)
    assert w == pytest.approx(-s40 + 4.0 * (-s40 - s30), abs=1e-12)
    assert v == pytest.approx(0.5 * math.cos(70 * DEG) * (math.cos(40 * DEG) + 0.05)
                              / (math.cos(30 * DEG) + 0.05), abs=1e-12)


def test_final_approach_to_a_clear_goal_steers_at_it():
    # VFH has no notion of the goal's distance: a wall beyond the goal can block the goal's
    # sectors. Goal 0.4 m away behind on the right (-136 deg), VFH straight on (-2 deg), cruise
    # 0.2 m/s (the approach slow-down), gain 2 * 0.2 / 0.4 = 1: without the rule the robot
    # stops (e = 134 deg > 90) and turns at sin(-2 deg) = -0.035 rad/s, a deadlock ...
    v, w = command("vfh_pursuit", -136, -2, dist_m=0.4, v_cruise=0.2)
    assert v == 0.0 and w == pytest.approx(-math.sin(2 * DEG), abs=1e-12)
    # ... with the straight line to the goal clear it drives Pure Pursuit at the goal: omega =
    # gain sin(-90 deg) = -1 rad/s, v = 0.2 m/s (e = 0, heading ratio 1)
    v, w = command("vfh_pursuit", -136, -2, dist_m=0.4, v_cruise=0.2, goal_clear=True)
    assert v == pytest.approx(0.2) and w == pytest.approx(-1.0, abs=1e-12)
    # the other laws ignore it (blend keeps version 2's numbers)
    assert command("blend", -136, -2, goal_clear=True) == command("blend", -136, -2)


angle = st.floats(-math.pi + 1e-6, math.pi - 1e-6)


@settings(max_examples=200, deadline=None)
@given(target=angle, steer=angle, dist=st.floats(0.1, 3.0), v=st.floats(0.0, 2.0))
def test_vfh_pursuit_turns_toward_vfh_and_grows_with_it(target, steer, dist, v):
    p = _params("vfh_pursuit")
    fp = _row(p)
    th_t = min(max(target, -math.pi / 2), math.pi / 2)
    sin_t = math.sin(th_t)
    gain = 2.0 * max(v, 0.05) / dist

    def omega(s):
        return knav.navigate(v, th_t, sin_t, 2 * sin_t / dist, target, s, 0.0, gain, False,
                             fp)[1]

    w = omega(steer)
    # sign agreement: omega turns toward theta_s (0 only straight ahead)
    assert w * steer >= 0 and (w != 0 or abs(steer) < 1e-300 or gain == 0)
    # monotone: a direction further left never turns less left
    assert omega(min(steer + 0.01, math.pi - 1e-6)) >= w - 1e-12
    # continuous: a 1e-7 rad change of theta_s changes omega by at most (g + k_f / 0.2) 1e-7
    k_f = p["navigator.follow_gain_radps"]
    assert abs(omega(steer + 1e-7) - w) <= (gain + k_f + k_f / 0.2) * 2e-7 + 1e-12


# --------------------------------------------------------------------------- the recovery

ANGLES = -math.pi + 2 * math.pi * np.arange(36) / 36  # 10-degree beams, 0 is beam 18


def _scan(**returns):
    """A (1, 36) scan reading 6 m except the given beams (index -> range)."""
    r = np.full((1, 36), 6.0)
    for b, d in returns.items():
        r[0, int(b[1:])] = d
    return r


def _both_headings(ranges, side, target):
    ref = recovery.boundary_heading(ranges, ANGLES, np.array([side]), 0.6, 2.0,
                                    np.array([target]))[0]
    ker = krec.boundary_heading(ranges[0], ANGLES, 36, side, 0.6, 2.0, target)
    assert ker == pytest.approx(ref, abs=1e-15)
    return ref


def test_boundary_heading_turns_along_the_obstacle():
    # a wall dead ahead at the follow distance: go left along it (+90 deg) keeping it on the
    # right; mirrored for side -1
    assert _both_headings(_scan(b18=0.6), 1.0, 0.0) == pytest.approx(math.pi / 2)
    assert _both_headings(_scan(b18=0.6), -1.0, 0.0) == pytest.approx(-math.pi / 2)
    # 0.5 m too far: turn 0.5 rad (K_DIST 1 rad/m) toward it; too close: away
    assert _both_headings(_scan(b18=1.1), 1.0, 0.0) == pytest.approx(math.pi / 2 - 0.5)
    assert _both_headings(_scan(b18=0.3), 1.0, 0.0) == pytest.approx(math.pi / 2 + 0.3)
    # far too far: clipped at 20 degrees from the obstacle direction
    assert _both_headings(_scan(b18=1.9), 1.0, 0.0) == pytest.approx(math.pi / 9)
    # the nearest return behind (beam 0, -180 deg) is outside the 120-degree cone around the
    # target: the wall ahead at 1.0 m is followed instead
    assert _both_headings(_scan(b0=0.4, b18=1.0), 1.0, 0.0) == pytest.approx(
        math.pi / 2 - 0.4)
    # nothing within follow_range_m (2 m): head for the target
    assert _both_headings(_scan(b18=2.5), 1.0, 0.3) == 0.3


def test_target_clear_needs_every_beam_near_the_target_direction():
    # target at 0, lookahead point 1 m away, R = 0.2 m: beams within atan2(0.2, 1) = 11.3 deg
    # of 0 (beams 17, 18, 19 at -10, 0, 10 deg) must read >= 1.2 m
    for scan, want in ((_scan(), True), (_scan(b19=1.19), False), (_scan(b19=1.21), True),
                       (_scan(b20=0.3), True)):
        ref = recovery.target_clear(scan, ANGLES, np.array([0.0]), np.array([1.0]),
                                    np.array([0.2]), np.array([6.0]))[0]
        assert ref == want
        assert krec.target_clear(scan[0], ANGLES, 36, 0.0, 1.0, 0.2, 6.0) == want


def _plan(follow, blocked, stalled, progress, scan, entry=1.0, target=0.2):
    p = _params("vfh_pursuit")
    ref = recovery.plan(recovery.PlanInputs(
        np.array([follow]), np.array([1.0]), np.array([entry]), np.array([blocked]),
        np.array([stalled]), np.array([progress]), scan, np.array([target]), np.array([1.0])),
        {k: np.array([v]) for k, v in p.items()}, ANGLES)
    ker = krec.plan(follow, 1.0, entry, blocked, stalled, progress, scan[0], ANGLES, 36, target,
                    1.0, _row(p))
    assert bool(ref.follow[0]) == ker[0] and ref.entry_s[0] == ker[2]
    assert ker[3] == pytest.approx(ref.aim_rel[0], abs=1e-15)
    return ker


def test_plan_enters_on_no_valley_or_a_stall_and_leaves_past_the_entry():
    wall = _scan(b18=0.6)
    # no valley last step: enter, side of the target (+0.2 rad: left), entry at the progress
    f, side, entry, aim = _plan(False, True, 0.0, 3.0, wall)
    assert f and side == 1.0 and entry == 3.0 and aim == pytest.approx(math.pi / 2)
    # no progress for longer than trap_time_s (8 s): enter; for less: do not
    assert _plan(False, False, 8.01, 3.0, wall)[0] and not _plan(False, False, 7.99, 3.0, wall)[0]
    # following, the target clear, progress past the entry by more than stall_distance_m
    # (0.2 m): leave (aim back at the target); not yet past, or the target blocked: stay
    clear = _scan()
    assert _plan(True, False, 0.0, 1.21, clear)[0] is False
    assert _plan(True, False, 0.0, 1.21, clear)[3] == 0.2
    assert _plan(True, False, 0.0, 1.19, clear)[0] is True
    assert _plan(True, False, 0.0, 1.5, _scan(b19=0.5))[0] is True  # beam at 10 deg, 0.2 rad off
    # rotate lanes never follow
    p = _params("vfh_pursuit", **{"navigator.recovery": algorithms.code("navigator.recovery",
                                                                        "rotate")})
    assert krec.plan(False, 1.0, 0.0, True, 0.0, 3.0, wall[0], ANGLES, 36, 0.2, 1.0,
                     _row(p))[0] is False


# --------------------------------------------------------------------------- whole runs

def _outcomes(cfg, over=None):
    specs, _ = space.expand(cfg, over or {})
    res = simulate(make_batch(specs))
    return {f"{s.params['scenario.path']}/{s.params['scenario.layout']}": int(res.outcome[i])
            for i, s in enumerate(specs)}


@pytest.mark.parametrize("speed_reduction", [False, True])
def test_seed_open_and_static_reach_the_goal_with_the_reports_rule(speed_reduction):
    # Acceptance: configs/seed.toml runs the report's valley rule (no hysteresis) and every
    # open and static scenario reaches the goal, with Borenstein & Koren's speed reduction too.
    cfg = config.load(SEED_CONFIG)
    assert cfg.base["vfh.prev_direction_weight"] == 0.0
    got = _outcomes(cfg, {"navigator.speed_reduction": speed_reduction})
    assert {k: v for k, v in got.items() if "dynamic" not in k} == {
        f"wp{i}/{lay}": GOAL for i in range(1, 5) for lay in ("open", "static")}


def test_boundary_following_escapes_a_u_trap_that_rotating_does_not():
    # A U of walls 1.6 m wide and 1.2 m deep, its mouth toward the robot, the straight path
    # (0, 0) -> (10, 0) running into its bottom at x = 5: turning in place reveals nothing new
    # and the robot ends stuck; following the boundary takes it around the U to the goal.
    walls = [[5.0, -0.8, 5.0, 0.8], [3.8, -0.8, 5.0, -0.8], [3.8, 0.8, 5.0, 0.8]]
    cfg = make_config(paths={"straight": [[0.0, 0.0], [10.0, 0.0]]},
                      layouts={"box": {"bounds": [-4, -6, 14, 6], "walls": walls}},
                      sim={"max_time_s": 120.0})
    assert _outcomes(cfg, {"navigator.recovery": "rotate"}) == {"straight/box": STUCK}
    assert _outcomes(cfg, {"navigator.recovery": "boundary"}) == {"straight/box": GOAL}
