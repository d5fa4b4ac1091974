"""pure_pursuit.variant = "regulated" against Nav2's Regulated Pure Pursuit.

Reference: ros-navigation/navigation2 at a3a97043ee93d92fe8d70ec56d183933169beb1c (2026-08-21),
``nav2_regulated_pure_pursuit_controller/test/test_regulated_pp.cpp``, and the humble branch at
3c3db59d6969d8ecee8e68468693d006397f4a0c for the older lookahead tests. Every value below is
Nav2's; the function each follows from is named where it is asserted.

Ported (HEAD unless said): lookaheadAPI (5: 0.6, 0.6, 0.9, 0.525, 0.3), rotateTests'
shouldRotateToPath (3) and rotateToHeading (6: lin 0, 1.6, -1.6, 0.16, 1.16, 0.84),
applyConstraints (4: 0.25, 0.5, 0.25, 0.05), computeVelocityByDWPP (2: 0.125, 0.0),
testObstacleBeyondGoal (2: false, true), testDynamicParameter's values accepted by the schema
(26 of its 31 parameters; see below) - 48 expectations, all passing.

Not applicable (no counterpart here): basicAPI (setSpeedLimit: no speed-limit server) and
createCarrotMsg (ROS messages); rotateTests' shouldRotateToGoalHeading (5, stateless and
stateful goal checker: the goals here have no heading and no goal checker); testDynamicParameter's
ROS mechanics (parameter callbacks) and its keys not modelled (``max_linear_vel`` is
``pure_pursuit.speed_mps``; ``inflation_cost_scaling_factor``: no costmap, see
docs/regulated_pure_pursuit.md; ``use_cancel_deceleration``, ``cancel_deceleration``: runs are
never cancelled; ``allow_reversing`` and ``interpolate_curvature_after_goal`` are not among
its values);
testParameterWarnings (log messages); humble's findVelocitySignChange and lookahead-point
interpolation (the carrot here is at the lookahead's arc length along the path, not Nav2's
circle intersection) and transformGlobalPlan (no TF, no costmap pruning); the commented-out
cost-regulation cases of applyConstraints.

The issue's numbered cases (issue 25) come first, each asserting Nav2's value where the
previous code gave another (noted in the comment).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.kernels.follow import regulated_collision as kcol
from purevfh.kernels.follow import regulated_dynamic_window as kdw
from purevfh.kernels.follow import regulated_heuristics as kheur
from purevfh.kernels.follow import regulated_pure_pursuit as kreg
from purevfh.model import params
from purevfh.sim.follow import regulated_collision as col
from purevfh.sim.follow import regulated_dynamic_window as dw
from purevfh.sim.follow import regulated_heuristics as heur
from purevfh.sim.follow import regulated_pure_pursuit as reg

from .test_pp_variants import a1, lane_params, row

DT = 0.05  # Nav2's control period: controller_frequency 20 Hz (and sim.dt_s)
FAR = 100.0  # obstacle distance and path left beyond every regulation's distance [m]


def _kernel_world(bounds):
    """The kernels' world arguments (a box, no obstacles, no grid)."""
    from purevfh.kernels.pack import grid_arrays

    g = grid_arrays(None)
    return (np.array(bounds, dtype=float), np.zeros((4, 1)), 0, np.zeros((0, 5)),
            np.zeros((0, 4)), -1, g.cells, g.gf, g.gm, g.dist, g.feat)


def _wall_fn(wall_x):
    """clearance_fn of a wall x = wall_x (the obstacle distance of points left of it) [m]."""
    return reg.world_clearance(np.array([[-5.0, -5.0, wall_x, 5.0]]), None, None, None, None)


def _imminent(x, v, omega, carrot, end, p, wall_x):
    """collision_imminent of the robot at (x, 0) heading +x, in both engines (equal)."""
    got = bool(col.collision_imminent(*a1(x, 0.0, 0.0, v, omega, carrot, end), p,
                                      _wall_fn(wall_x))[0])
    k = kcol.collision_imminent(x, 0.0, 0.0, v, omega, carrot, end, row(p),
                                *_kernel_world([-5.0, -5.0, wall_x, 5.0]))
    assert k == got
    return got


# --------------------------------------------------------------- the numbered cases


def test_case1_default_lookahead_is_nav2s_fixed_0_6():
    # parameter_handler.cpp: use_velocity_scaled_lookahead_dist defaults to false, lookahead_dist
    # 0.6 -> getLookAheadDistance is 0.6 at rest and at 10 m/s (before: true, 0.3 and 0.9)
    assert params.PARAMS["regulated.use_velocity_scaled_lookahead_dist"].default is False
    p = lane_params()
    for v in (0.0, 10.0):
        assert heur.lookahead_distance(a1(v)[0], p)[0] == 0.6
        assert kheur.lookahead_distance(v, row(p)) == 0.6


@pytest.mark.parametrize("kappa,obst,arc,straight,want,before", [
    # r = 1/1.6 = 0.625 < 0.9: 0.5 * 0.625 / 0.9 = 0.3472; then the approach factor 0.3 / 0.6
    (1.6, FAR, 0.3, 0.3, 0.5 * 0.625 / 0.9 * 0.5, 0.25),
    # cost: 0.5 * 0.45 / 0.6 = 0.375; approach 0.375 * 0.4 / 0.6 = 0.25
    (0.0, 0.45, 0.4, 0.4, 0.25, 1.0 / 3.0),
    # 0.5 m of arc (< 0.6, so the factor applies) but 0.354 m straight: 0.5 * 0.354 / 0.6
    (0.0, FAR, 0.5, 0.354, 0.5 * 0.354 / 0.6, 0.5 * 0.5 / 0.6),
])
def test_case2_approach_scales_the_constrained_speed_by_the_straight_distance(
        kappa, obst, arc, straight, want, before):
    # regulation_functions.hpp approachVelocityConstraint: min(v, max(v factor, 0.05)) with v
    # the already constrained speed and factor = hypot(path end) / approach_velocity_scaling_dist
    # once the remaining arc length is below it (before: v_des * arc / 0.6)
    p = lane_params()
    got = heur.apply_constraints(*a1(0.5, kappa, obst, arc, straight), p)[0]
    assert got == pytest.approx(want, rel=1e-12) and got != pytest.approx(before, rel=1e-3)
    assert kheur.apply_constraints(0.5, kappa, obst, arc, straight, row(p)) == got
    assert round(got, 3) in (0.174, 0.25, 0.295)  # the Nav2 values


@pytest.mark.parametrize("angle,omega_now,want", [
    (0.4, 1.75, 1.6), (-0.4, -1.75, -1.6), (0.4, 0.0, 0.16), (0.4, 1.0, 1.16), (-0.4, 1.0, 0.84)])
def test_case3_rotate_to_heading_clamps_and_slows_as_nav2(angle, omega_now, want):
    # rotateToHeading (test_regulated_pp.cpp rotateTests): 1.8 clamped to omega_now +- 3.2 * 0.05
    # = +-0.16, then at most sqrt(2 * 3.2 * 0.4) = 1.6; lin_v = 0 (before: always +-1.8)
    p = lane_params()
    v, w = heur.rotate_to_heading(*a1(angle, omega_now), DT, p)
    assert v[0] == 0.0 and w[0] == pytest.approx(want, abs=1e-12)
    assert kheur.rotate_to_heading(angle, omega_now, DT, row(p)) == (0.0, w[0])


def test_case4_collision_projection_steps_and_current_pose():
    # collision_checker.cpp: projection_time = 0.05 / 0.5 = 0.1 s; the loop runs while i dt < 1 s,
    # i = 1..9, the last pose at 0.45 m; a wall at 0.68 touches the 0.2 m disc beyond x = 0.48:
    # no collision (before: 10 samples to 0.5 m -> collision)
    p = lane_params()
    assert _imminent(0.0, 0.5, 0.0, 0.6, FAR, p, 0.68) is False
    assert _imminent(0.0, 0.5, 0.0, 0.6, FAR, p, 0.64) is True  # touched at 0.44 <= 0.45
    # the current pose is checked first: turning in place while overlapping (clearance 0.1 <
    # 0.2) is a collision (before: False, no samples at v = 0)
    assert _imminent(0.0, 0.0, 1.8, 0.6, FAR, p, 0.1) is True


@pytest.mark.parametrize("xy,want", [((-1.0, 1.0), 1.0), ((0.01, 0.01), 0.0), ((0.5, 0.25), 1.6)])
def test_case5_curvature_is_nav2s_2y_over_d2(xy, want):
    # calculateCurvature: 2 y / (x^2 + y^2) = 2 / 2 = 1.0 for (-1, 1) (before 1.414, the clipped
    # 2 sin(alpha) / L); 0 when x^2 + y^2 <= 0.001 (0.0002 here; before 100); (0.5, 0.25):
    # 0.5 / 0.3125 = 1.6
    assert heur.calculate_curvature(*a1(*xy))[0] == pytest.approx(want, rel=1e-12)
    assert kheur.calculate_curvature(*xy) == pytest.approx(want, rel=1e-12)


def test_case6_cost_scaling_gain_accepts_any_nonnegative_value():
    # Nav2 refuses only negative values (validateParameterUpdatesCallback); its tests set 4.0
    # (before: limited to [0, 1]). 4.0 with d = 0.3: 0.5 * 4 * 0.3 / 0.6 = 1.0, capped at 0.5
    assert params.coerce("regulated.cost_scaling_gain", 4.0) == 4.0
    with pytest.raises(params.ConfigError):
        params.coerce("regulated.cost_scaling_gain", -1.0)
    p = lane_params(**{"regulated.cost_scaling_gain": 4.0})
    assert heur.apply_constraints(*a1(0.5, 0.0, 0.3, FAR, FAR), p)[0] == 0.5


# --------------------------------------------------------------- Nav2's test_regulated_pp.cpp


def test_nav2_lookahead_api():
    # lookaheadAPI: default 0.6; fixed 0.6 at any speed; velocity scaled: 10 m/s -> 0.9 (max),
    # 0.35 -> 1.5 * 0.35 = 0.525, 0 -> 0.3 (min)
    p = lane_params()
    assert heur.lookahead_distance(a1(0.0)[0], p)[0] == 0.6
    assert heur.lookahead_distance(a1(10.0)[0], p)[0] == 0.6
    scaled = lane_params(**{"regulated.use_velocity_scaled_lookahead_dist": 1})
    for v, want in ((10.0, 0.9), (0.35, 0.525), (0.0, 0.3)):
        assert heur.lookahead_distance(a1(v)[0], scaled)[0] == pytest.approx(want, abs=1e-4)
        assert kheur.lookahead_distance(v, row(scaled)) == pytest.approx(want, abs=1e-4)


def test_nav2_should_rotate_to_path():
    # rotateTests: carrot (0, 0) -> atan2 0: false; (0.5, 0.25): 0.46 rad: false; (0.5, 1.0):
    # 1.107 rad > 0.785: true
    p = lane_params()
    for (x, y), want in (((0.0, 0.0), False), ((0.5, 0.25), False), ((0.5, 1.0), True)):
        angle = math.atan2(y, x)
        assert bool(heur.should_rotate_to_path(a1(angle)[0], p)[0]) is want
        assert kheur.should_rotate_to_path(angle, row(p)) is want
    off = lane_params(**{"regulated.use_rotate_to_heading": 0})
    assert not heur.should_rotate_to_path(a1(1.5)[0], off)[0]


def test_nav2_apply_constraints():
    # applyConstraints (pose cost 0 = free: no cost regulation; max_linear_vel 0.5):
    # raw 0, curvature 0.5 (r = 2 > 0.9) -> floored at the min speed 0.25; raw 1.0, curvature
    # 0.7407 (r = 1.35) -> clamped to 0.5; curvature 1000 -> 1.0 * 0.001 / 0.9 floored at 0.25;
    # a path of length 0 (end at the robot): factor 0 -> min_approach 0.05
    p = lane_params()
    for raw, kappa, arc, end, want in ((0.0, 0.5, 1.6, 1.6, 0.25), (1.0, 0.7407, 1.6, 1.6, 0.5),
                                       (1.0, 1000.0, 1.6, 1.6, 0.25), (1.0, 0.0, 0.0, 0.0, 0.05)):
        got = heur.apply_constraints(*a1(raw, kappa, np.inf, arc, end), p)[0]
        assert got == pytest.approx(want, abs=0.01)
        assert kheur.apply_constraints(raw, kappa, np.inf, arc, end, row(p)) == got


def test_nav2_compute_velocity_by_dwpp():
    # computeVelocityByDWPP: a straight 2 m path ahead, at rest, use_dynamic_window, no collision
    # detection: the window from rest is +-2.5 * 0.05 = 0.125, intersected with [0, 0.5]; the
    # line omega = 0 v gives (0.125, 0.0)
    ctrl = reg.RegulatedPurePursuit([[0.0, 0.0], [2.0, 0.0]], **{
        "regulated.use_dynamic_window": 1.0, "regulated.use_collision_detection": 0.0})
    v, omega, _ = ctrl((0.0, 0.0, 0.0), 0.0)
    assert (v, omega) == (0.125, 0.0)
    p = lane_params()
    assert kdw.dynamic_window_velocities(0.0, 0.0, 0.5, 0.0, 1.0, DT, row(p)) == (0.125, 0.0)
    # reversing (sign -1, v_regulated -0.5): the window [-0.125, 0] and the lowest v, -0.125
    assert kdw.dynamic_window_velocities(0.0, 0.0, -0.5, 0.0, -1.0, DT, row(p)) == (-0.125, 0.0)
    v, w = dw.dynamic_window_velocities(*a1(0.0, 0.0, -0.5, 0.0, -1.0), DT, p)
    assert (v[0], w[0]) == (-0.125, 0.0)


def test_nav2_obstacle_beyond_goal():
    # testObstacleBeyondGoal: velocity-scaled lookahead, max_lookahead_dist 2.0,
    # min_distance_to_obstacle 1.5; a lethal obstacle 1.0 m ahead beyond a 0.15 m path; v = 0.5,
    # carrot and path end 0.15 m; the fake costmap's robot radius 0.1. Disabled: the limit is
    # max(0.15, min(1.5, 0.15)) = 0.15 m -> false; enabled: max(0.15, 1.5) = 1.5 m over
    # max(1, 1.5 / 0.5) = 3 s -> the disc touches the obstacle at 0.9 m -> true
    over = {"regulated.use_velocity_scaled_lookahead_dist": 1, "regulated.max_lookahead_dist": 2.0,
            "regulated.min_distance_to_obstacle": 1.5, "robot.radius_m": 0.1}
    assert _imminent(0.0, 0.5, 0.0, 0.15, 0.15, lane_params(**over), 1.0) is False
    beyond = lane_params(**over, **{"regulated.allow_obstacle_checking_beyond_goal": 1})
    assert _imminent(0.0, 0.5, 0.0, 0.15, 0.15, beyond, 1.0) is True


#: testDynamicParameter's values (HEAD), each accepted by the schema under Nav2's name.
DYNAMIC = {"min_linear_vel": -1.0, "max_angular_vel": 2.0, "min_angular_vel": -2.0,
           "max_linear_accel": 2.0, "max_linear_decel": -2.0, "max_angular_accel": 3.0,
           "max_angular_decel": -3.0, "lookahead_dist": 7.0, "max_lookahead_dist": 7.0,
           "min_lookahead_dist": 6.0, "lookahead_time": 1.8, "rotate_to_heading_angular_vel": 18.0,
           "min_approach_linear_velocity": 1.0, "approach_velocity_scaling_dist": 0.8,
           "max_allowed_time_to_collision_up_to_carrot": 2.0, "min_distance_to_obstacle": 2.0,
           "cost_scaling_dist": 2.0, "cost_scaling_gain": 4.0,
           "regulated_linear_scaling_min_radius": 10.0, "rotate_to_heading_min_angle": 0.7,
           "regulated_linear_scaling_min_speed": 4.0, "use_velocity_scaled_lookahead_dist": False,
           "use_regulated_linear_velocity_scaling": False, "use_rotate_to_heading": False,
           "use_dynamic_window": True, "allow_obstacle_checking_beyond_goal": False}


def test_nav2_dynamic_parameter_values_are_accepted():
    for k, v in DYNAMIC.items():
        assert params.coerce(f"regulated.{k}", v) == v, k
    assert len(DYNAMIC) == 26


def test_every_nav2_default():
    # parameter_handler.cpp's defaults, one by one (Nav2's units: m, s, m/s, rad, rad/s, /s^2)
    want = {"use_velocity_scaled_lookahead_dist": False, "lookahead_dist": 0.6,
            "min_lookahead_dist": 0.3, "max_lookahead_dist": 0.9, "lookahead_time": 1.5,
            "use_fixed_curvature_lookahead": False, "curvature_lookahead_dist": 0.6,
            "interpolate_curvature_after_goal": False, "allow_reversing": False,
            "use_rotate_to_heading": True, "rotate_to_heading_min_angle": 0.785,
            "rotate_to_heading_angular_vel": 1.8, "max_angular_accel": 3.2,
            "use_regulated_linear_velocity_scaling": True,
            "regulated_linear_scaling_min_radius": 0.9, "regulated_linear_scaling_min_speed": 0.25,
            "use_cost_regulated_linear_velocity_scaling": True, "cost_scaling_dist": 0.6,
            "cost_scaling_gain": 1.0, "approach_velocity_scaling_dist": 0.6,
            "min_approach_linear_velocity": 0.05, "use_collision_detection": True,
            "max_allowed_time_to_collision_up_to_carrot": 1.0, "min_distance_to_obstacle": -1.0,
            "allow_obstacle_checking_beyond_goal": False, "use_dynamic_window": False,
            "min_linear_vel": -0.5, "max_angular_vel": 2.5, "min_angular_vel": -2.5,
            "max_linear_accel": 2.5, "max_linear_decel": -2.5, "max_angular_decel": -3.2,
            "costmap_resolution": 0.05}
    got = {k[len("regulated."):]: v.default for k, v in params.PARAMS.items()
           if k.startswith("regulated.")}
    assert got == want
    assert params.PARAMS["pure_pursuit.speed_mps"].default == 0.5  # Nav2's max_linear_vel


# --------------------------------------------------------------- hand cases and properties


def test_cost_regulation_off_and_curvature_regulation_off():
    # use_* switches: with both off only the min-speed floor and the approach remain
    p = lane_params(**{"regulated.use_regulated_linear_velocity_scaling": 0,
                       "regulated.use_cost_regulated_linear_velocity_scaling": 0})
    assert heur.apply_constraints(*a1(0.5, 5.0, 0.25, FAR, FAR), p)[0] == 0.5
    assert kheur.apply_constraints(0.5, 5.0, 0.25, FAR, FAR, row(p)) == 0.5


def test_collision_turning_in_place_projection_time():
    # turning in place: dt = 2 sin(0.025 / 0.2) / 1.8 = 0.1387 s, i = 1..7 within 1 s; in free
    # space the pose stays put, so no collision; clearance 0.25 > 0.2: none either
    p = lane_params()
    dt = col.projection_time(*a1(0.0, 1.8), p)[0]
    assert dt == pytest.approx(2.0 * math.sin(0.125) / 1.8, rel=1e-14)
    assert kcol.projection_time(0.0, 1.8, row(p)) == dt
    assert _imminent(0.0, 0.0, 1.8, 0.6, FAR, p, 0.25) is False
    assert col.projection_time(*a1(0.0, 0.0), p)[0] == math.inf  # at rest: nothing projected


def test_override_stops_with_a_zero_twist_on_collision():
    # Nav2 raises NoValidControl and the controller server publishes a zero Twist: (0, 0)
    p = lane_params()
    q = reg._Command(v=a1(0.5)[0], omega=a1(0.2)[0], v_cruise=a1(0.5)[0], kappa=a1(0.4)[0],
                     x=a1(0.0)[0], y=a1(0.0)[0],
                     theta=a1(0.0)[0], target_rel=a1(0.1)[0], dist_m=a1(0.6)[0],
                     v_prev=a1(0.5)[0], omega_prev=a1(0.2)[0], remaining_m=a1(FAR)[0])
    v, w = reg.override_command(q, a1(0.1)[0], p, DT, _wall_fn(0.5))
    assert (v[0], w[0]) == (0.0, 0.0)
    k = kreg.override_command(0.5, 0.2, 0.0, 0.0, 0.0, 0.1, 0.1, 0.6, 0.5, 0.2, FAR, 0.5, 0.4, DT,
                              row(p),
                              *_kernel_world([-5.0, -5.0, 0.5, 5.0]))
    assert k == (0.0, 0.0)
    v, w = reg.override_command(q, a1(0.1)[0], p, DT, _wall_fn(3.0))  # free: unchanged
    assert (v[0], w[0]) == (0.5, 0.2)


def test_fixed_curvature_lookahead_regulates_by_the_curvature_point():
    # a carrot straight ahead (curvature 0) and a curvature point at (0.5, 0.25) (1.6 1/m):
    # with use_fixed_curvature_lookahead the speed is 0.5 * 0.625 / 0.9
    from purevfh.sim.follow.pure_pursuit import Target

    def target(x, y):
        return Target(*a1(x, y, x, y, math.atan2(y, x), math.hypot(x, y)))

    tg, tc = target(0.6, 0.0), target(0.5, 0.25)
    for fixed, want in ((0, 0.5), (1, 0.5 * 0.625 / 0.9)):
        p = lane_params(**{"regulated.use_fixed_curvature_lookahead": fixed})
        got = reg.nav_fields(tg, tc, a1(FAR)[0], a1(FAR)[0], a1(FAR)[0], p)
        assert got[0][0] == pytest.approx(want, rel=1e-12)
        k = kreg.nav_fields(0.0, 0.6, 0.6, 0.0, 0.5, 0.25, FAR, FAR, FAR, row(p))
        assert k == tuple(float(a[0]) for a in got)


def test_allow_reversing_drives_backward_toward_a_carrot_behind():
    # computeVelocityCommands with allow_reversing (and use_rotate_to_heading off): the carrot
    # at (-0.5, 0.25) is behind (x < 0) -> x_vel_sign -1: v = -v_regulated, omega = v kappa
    # with kappa = 2 * 0.25 / 0.3125 = 1.6; the projection runs backward (free here)
    p = lane_params(**{"regulated.allow_reversing": 1, "regulated.use_rotate_to_heading": 0})
    target, dist, kappa, v_reg = math.atan2(0.25, -0.5), math.hypot(0.5, 0.25), 1.6, 0.3
    q = reg._Command(v=a1(0.0)[0], omega=a1(0.0)[0], v_cruise=a1(v_reg)[0], kappa=a1(kappa)[0],
                     x=a1(0.0)[0], y=a1(0.0)[0], theta=a1(0.0)[0], target_rel=a1(target)[0],
                     dist_m=a1(dist)[0], v_prev=a1(0.0)[0], omega_prev=a1(0.0)[0],
                     remaining_m=a1(FAR)[0])
    v, w = reg.override_command(q, a1(target)[0], p, DT, _wall_fn(3.0))
    assert (v[0], w[0]) == (-v_reg, -v_reg * kappa)
    k = kreg.override_command(0.0, 0.0, 0.0, 0.0, 0.0, target, target, dist, 0.0, 0.0, FAR, v_reg,
                              kappa, DT, row(p), *_kernel_world([-5.0, -5.0, 3.0, 5.0]))
    assert k == (v[0], w[0])
    # the backward projection: dt = 0.05 / 0.3 s, i = 1..5 -> about 0.25 m back; a wall 0.4 m
    # behind touches the 0.2 m disc beyond 0.2 m -> zero twist
    fn = reg.world_clearance(np.array([[-0.4, -5.0, 5.0, 5.0]]), None, None, None, None)
    assert (*reg.override_command(q, a1(target)[0], p, DT, fn),) == (0.0, 0.0)
    # without allow_reversing the navigator's command stands
    fwd = lane_params(**{"regulated.use_rotate_to_heading": 0})
    assert (*reg.override_command(q, a1(target)[0], fwd, DT, _wall_fn(3.0)),) == (0.0, 0.0)


def test_interpolate_curvature_after_goal_continues_past_the_end():
    # a path (0, 0) -> (1, 0) -> (1, 1) (2 m); at progress 1.8 the point 0.6 ahead is 0.4 m past
    # the end: clamped at (1, 1), or continued straight up to (1, 1.4)
    from purevfh.sim.follow.pure_pursuit import make_paths

    path = make_paths([np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])])
    for on, want in ((0, (1.0, 1.0)), (1, (1.0, 1.4))):
        p = lane_params(**{"regulated.interpolate_curvature_after_goal": on})
        tc = reg.curvature_point(*a1(0.0, 0.0, 0.0), path, a1(1.8)[0], p)
        assert (tc.x_l[0], tc.y_l[0]) == pytest.approx(want, abs=1e-12)
        k = kreg.curvature_point(0.0, 0.0, 1.0, 0.0, path.points[0], path.seg_len[0],
                                 path.cum[0], path.total[0], int(path.n_points[0]), 1.8, row(p))
        assert k == pytest.approx(want, abs=1e-12)


@settings(max_examples=150, deadline=None)
@given(st.floats(-0.6, 0.6), st.floats(-2.6, 2.6), st.floats(0.0, 0.6), st.floats(-20.0, 20.0))
def test_dynamic_window_result_lies_in_the_window_and_engines_agree(v_now, w_now, v_reg, kappa):
    # the optimum is a point of the (regulated) window, identical in both engines
    p = lane_params()
    v, w = dw.dynamic_window_velocities(*a1(v_now, w_now, v_reg, kappa, 1.0), DT, p)
    assert kdw.dynamic_window_velocities(v_now, w_now, v_reg, kappa, 1.0, DT, row(p)) == (v[0],
                                                                                        w[0])
    w_hi, w_lo = kdw.window_1d(w_now, 2.5, -2.5, 3.2, -3.2, DT)
    assert w_lo - 1e-12 <= w[0] <= w_hi + 1e-12
    v_hi, v_lo = kdw.regulated_window(*kdw.window_1d(v_now, 0.5, -0.5, 2.5, -2.5, DT), v_reg)
    assert v_lo - 1e-12 <= v[0] <= v_hi + 1e-12


@settings(max_examples=150, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(-50.0, 50.0), st.floats(-0.1, 2.0), st.floats(0.0, 2.0),
       st.floats(0.0, 2.0))
def test_regulated_speed_is_bounded_and_engines_agree(raw, kappa, obst, arc, end):
    # applyConstraints is in [0, max_linear_vel] and the kernel gives the same number
    p = lane_params()
    got = heur.apply_constraints(*a1(raw, kappa, obst, arc, end), p)[0]
    assert 0.0 <= got <= 0.5
    assert kheur.apply_constraints(raw, kappa, obst, arc, end, row(p)) == got


@settings(max_examples=150, deadline=None)
@given(st.floats(-3.1, 3.1), st.floats(-2.0, 2.0))
def test_rotate_to_heading_never_overshoots(angle, omega_now):
    # |omega| <= sqrt(2 a |angle|), and within +-a dt of the current rate unless slowed
    p = lane_params()
    _, w = heur.rotate_to_heading(*a1(angle, omega_now), DT, p)
    assert abs(w[0]) <= math.sqrt(2 * 3.2 * abs(angle)) + 1e-12
    assert kheur.rotate_to_heading(angle, omega_now, DT, row(p))[1] == w[0]


def test_collision_engines_agree_on_random_commands():
    rng = np.random.default_rng(3)
    for _ in range(150):
        x, v, w = rng.uniform(-0.2, 0.3), rng.uniform(-0.1, 0.6), rng.uniform(-2.5, 2.5)
        carrot, end, wall = rng.uniform(0.05, 1.0), rng.uniform(0.0, 2.0), rng.uniform(0.3, 1.2)
        over = {"regulated.min_distance_to_obstacle": rng.choice([-1.0, 0.8]),
                "regulated.use_velocity_scaled_lookahead_dist": rng.integers(2),
                "regulated.allow_obstacle_checking_beyond_goal": rng.integers(2)}
        _imminent(x, v, w, carrot, end, lane_params(**over), wall)  # asserts equality
