"""The BARN Challenge's course and rules (purevfh.worlds.barn_course, engine.barn_score) against
values converted by hand from run.py (github.com/Daffan/the-barn-challenge at bf5a226 and
aa448aa), and the sensor's mounting offset in both engines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.engine.barn_score import barn_columns, barn_score
from purevfh.model.errors import ConfigError
from purevfh.model.params import PARAMS
from purevfh.sim.sense import lidar
from purevfh.study import config, space
from purevfh.worlds import barn, barn_course

S2 = math.sqrt(2.0)

# run.py's path_coord_to_gazebo_coord: cell (r, c) -> (0.15 r - 0.075 - 4.5, 0.15 c + 0.075 + 5)
#   = (0.15 r - 4.575, 0.15 c + 5.075). Start (-2.25, 3) [v2024] or (-2, 3) [v2022], goal
# start + (0, 10). Length = |start - conv(first)| + 0.15 (straight + sqrt 2 diagonal steps of
# the path file) + |conv(last) - goal|.
#
# world 0: first (26, 0) -> (-0.675, 5.075), last (18, 29) -> (-1.875, 9.425); 21 straight and
#   20 diagonal steps (one repeated cell adds 0).
#   v2024: start leg (1.575, 2.075): sqrt(2.480625 + 4.305625) = sqrt(6.78625);
#          goal leg (-0.375, 3.575): sqrt(0.140625 + 12.780625) = sqrt(12.92125)
#   v2022: start leg (1.325, 2.075): sqrt(1.755625 + 4.305625) = sqrt(6.06125);
#          goal leg (-0.125, 3.575): sqrt(0.015625 + 12.780625) = sqrt(12.79625)
# world 171: first (15, 0) -> (-2.325, 5.075), last (24, 29) -> (-0.975, 9.425); 18 straight,
#   13 diagonal.
#   v2024: (-0.075, 2.075): sqrt(0.005625 + 4.305625) = sqrt(4.31125);
#          (-1.275, 3.575): sqrt(1.625625 + 12.780625) = sqrt(14.40625)
#   v2022: (-0.325, 2.075): sqrt(0.105625 + 4.305625) = sqrt(4.41125);
#          (-1.025, 3.575): sqrt(1.050625 + 12.780625) = sqrt(13.83125)
# world 299: first (24, 0) -> (-0.975, 5.075), last (25, 29) -> (-0.825, 9.425); 24 straight,
#   5 diagonal.
#   v2024: (1.275, 2.075): sqrt(1.625625 + 4.305625) = sqrt(5.93125);
#          (-1.425, 3.575): sqrt(2.030625 + 12.780625) = sqrt(14.81125)
#   v2022: (1.025, 2.075): sqrt(1.050625 + 4.305625) = sqrt(5.35625);
#          (-1.175, 3.575): sqrt(1.380625 + 12.780625) = sqrt(14.16125)
HAND = {
    (0, "v2024"): math.sqrt(6.78625) + 0.15 * (21 + 20 * S2) + math.sqrt(12.92125),
    (0, "v2022"): math.sqrt(6.06125) + 0.15 * (21 + 20 * S2) + math.sqrt(12.79625),
    (171, "v2024"): math.sqrt(4.31125) + 0.15 * (18 + 13 * S2) + math.sqrt(14.40625),
    (171, "v2022"): math.sqrt(4.41125) + 0.15 * (18 + 13 * S2) + math.sqrt(13.83125),
    (299, "v2024"): math.sqrt(5.93125) + 0.15 * (24 + 5 * S2) + math.sqrt(14.81125),
    (299, "v2022"): math.sqrt(5.35625) + 0.15 * (24 + 5 * S2) + math.sqrt(14.16125),
}
# In purevfh's frame (x = Gazebo y - 5.1, y = Gazebo x + 4.5): start (3 - 5.1, -2.25 + 4.5) =
# (-2.1, 2.25), goal (13 - 5.1, 2.25) = (7.9, 2.25) [v2024]; (-2.1, 2.5), (7.9, 2.5) [v2022].
ENDS = {"v2024": ([-2.1, 2.25], [7.9, 2.25]), "v2022": ([-2.1, 2.5], [7.9, 2.5])}


def _doc(**scenario):
    return {"sim": {"max_time_s": 100.0}, "robot": {"radius_m": 0.267},
            "pure_pursuit": {"goal_radius_m": 1.0, "speed_mps": 1.0},
            "scenario": {"barn_world": 0, **scenario}}


def _specs(**scenario):
    return space.expand(config.parse(_doc(**scenario), "x.toml"))[0]


@pytest.mark.parametrize(("world", "rules"), sorted(HAND))
def test_start_goal_and_length_against_hand_converted_run_py(world, rules):
    (path,) = _specs(barn_world=world, barn_rules=rules)
    (goal,) = _specs(barn_world=world, barn_rules=rules, barn_mode="goal")
    start, end = ENDS[rules]
    assert path.waypoints[0] == pytest.approx(start, abs=1e-12)
    assert path.waypoints[-1] == pytest.approx(end, abs=1e-12)
    assert goal.waypoints == [path.waypoints[0], path.waypoints[-1]]
    # mode path: 0.5 m straight ahead first (the start faces +x, Gazebo's +y), then the A*
    # path's cell centres (the world file's cylinder positions), then the goal
    assert path.waypoints[1] == pytest.approx([start[0] + 0.5, start[1]], abs=1e-12)
    assert path.waypoints[2:-1] == barn.load_world(world).reference
    w = barn.load_world(world)
    assert barn_course.reference_length_m(w.cells, rules) == pytest.approx(HAND[world, rules],
                                                                           rel=1e-13)
    # the repeated first cell of the path file adds nothing: the raw file gives the same length
    raw = np.load(barn.world_files(world)[1])
    assert barn_course.reference_length_m(raw, rules) == pytest.approx(HAND[world, rules],
                                                                       rel=1e-13)


def test_course_layout_is_the_gazebo_pen_and_open_ground():
    (spec,) = _specs(barn_world=171)
    lay = spec.layout
    # the pen of the world files: rows 0 and 29 continued from Gazebo y = 5.025 down to 0.075
    # (purevfh x in [-5.1, 0]) and closed at Gazebo y = 0.075 (x in [-5.1, -4.95]), squares of
    # 0.15 m like the field's cells
    assert lay["rectangles"] == [[-2.55, 0.075, 5.1, 0.15, 0.0], [-2.55, 4.425, 5.1, 0.15, 0.0],
                                 [-5.025, 2.25, 0.15, 4.5, 0.0]]
    assert lay["bounds"] == [-5.1, -4.0, 12.0, 8.5]
    assert lay["grid"]["sha256"] == barn.load_world(171).layout["grid"]["sha256"]
    # Gazebo -> purevfh: the field cylinder of cell (r, c) at (-4.425 + 0.15 r, 5.175 + 0.15 c)
    # lands on the cell centre ((c + 0.5) 0.15, (r + 0.5) 0.15)
    assert barn_course.from_gazebo(-4.425 + 0.15 * 7, 5.175 + 0.15 * 3) == pytest.approx(
        (3.5 * 0.15, 7.5 * 0.15), abs=1e-12)
    # the old geometry stays a named option with its own world
    (field,) = _specs(barn_world=171, barn_geometry="field")
    assert field.layout["bounds"] == [-1.0, 0.0, 5.5, 4.5]
    assert field.waypoints == barn.load_world(171).reference and field.run_id != spec.run_id


@pytest.mark.parametrize(("rules", "want"), [("v2024", [0.5, 0.5, 0.25, 0.125, 0.125]),
                                             ("v2022", [0.25, 0.25, 0.25, 0.125, 0.125])])
def test_score_at_2_4_8_t_opt_under_each_rules_version(rules, want):
    r = barn_course.RULES[rules]
    t_opt = 5.7  # s, any
    t = np.array([1.0, 2.0, 4.0, 8.0, 20.0]) * t_opt
    # v2024 clips t to [2, 8] t_opt: 1/2, 1/2, 1/4, 1/8, 1/8; v2022 to [4, 8]: 1/4 up to 4 t_opt
    got = barn_score(np.ones(5, bool), t, t_opt, r.clip_low, r.clip_high)
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)
    assert barn_score([False], [2 * t_opt], t_opt, r.clip_low, r.clip_high)[0] == 0.0


def test_rules_names_match_the_schema():
    assert set(barn_course.RULES) == {"v2024", "v2022"}
    assert PARAMS["scenario.barn_rules"].default == next(iter(barn_course.RULES))
    assert PARAMS["scenario.barn_geometry"].default == barn_course.GEOMETRIES[0]
    for key, bad in (("barn_rules", "2023"), ("barn_geometry", "gazebo")):
        with pytest.raises(ConfigError, match=f"scenario.{key}: must be one of"):
            _specs(**{key: bad})


def test_clock_starts_at_the_first_step_0_1_m_from_the_start():
    t = np.tile(np.arange(6) * 0.05, (3, 1))
    # lane 0 reaches exactly 0.1 m at step 3 (0.15 s); lane 1 never moves; lane 2 would reach
    # it at step 4, after its run ended (end step 2)
    x = np.array([[0, 0.02, 0.06, 0.1, 0.2, 0.3], [0.0] * 6, [0, 0, 0, 0, 0.3, 0.3]]) + 1.0
    y = np.zeros((3, 6))
    got = barn_course.motion_start_s(t, x, y, np.array([5, 5, 2]))
    assert got[0] == t[0, 3] and np.isnan(got[1]) and np.isnan(got[2])
    # diagonal: (0.06, 0.07) is 0.092 m away, (0.08, 0.08) 0.113 m
    got = barn_course.motion_start_s(t[:1], np.array([[0, 0.03, 0.06, 0.08, 0.2, 0.2]]),
                                     np.array([[0, 0.04, 0.07, 0.08, 0.2, 0.2]]), np.array([5]))
    assert got[0] == t[0, 3]


def test_simulated_runs_use_the_clock_and_run_py_length():
    from purevfh.engine.runner import run_batch

    specs = _specs(barn_world=0, barn_rules="v2022") + _specs(barn_world=0)
    out = run_batch(specs, trajectories="none")
    m = out.metrics
    for i, spec in enumerate(specs):
        rules = spec.params["scenario.barn_rules"]
        assert m["barn_path_length_m"].iloc[i] == pytest.approx(HAND[0, rules], rel=1e-13)
        assert m["barn_t_opt_s"].iloc[i] == pytest.approx(HAND[0, rules] / 2.0, rel=1e-13)
        start = m["barn_motion_start_s"].iloc[i]
        # at rest, 1 m/s^2: 0.1 m takes sqrt(0.2) = 0.45 s at least; by then it has moved
        assert 0.4 < start < 2.0
        traj = out.result.traj
        d = np.hypot(traj["x"][i] - traj["x"][i, 0], traj["y"][i] - traj["y"][i, 0])
        k = int(round(start / out.result.dt_s))
        assert d[k] >= 0.1 > d[k - 1]
        if m["success"].iloc[i]:
            t = m["time_to_goal_s"].iloc[i] - start
            assert m["barn_time_s"].iloc[i] == pytest.approx(t, abs=1e-12)
            r = barn_course.RULES[rules]
            t_opt = m["barn_t_opt_s"].iloc[i]
            want = t_opt / min(max(t, r.clip_low * t_opt), r.clip_high * t_opt)
            assert m["barn_score"].iloc[i] == pytest.approx(want, rel=1e-12)


def test_barn_columns_without_a_trajectory_clock_from_zero():
    from purevfh.engine.runner import run_batch

    specs = _specs(barn_world=0)
    m = run_batch(specs, trajectories="none").metrics
    plain = barn_columns(specs, m[["success", "time_to_goal_s"]])
    assert plain["barn_motion_start_s"].iloc[0] == 0.0
    assert plain["barn_time_s"].iloc[0] == m["time_to_goal_s"].iloc[0] or not m["success"].iloc[0]


# --- the sensor's mounting offset -----------------------------------------------------------
def test_mount_turns_the_offset_with_the_heading():
    # heading 90 deg: 0.5 m ahead is +y, 0.25 m to the left is -x
    sx, sy = lidar.mount(np.array([1.0]), np.array([2.0]), np.array([math.pi / 2]), 0.5, 0.25)
    assert sx[0] == pytest.approx(0.75, abs=1e-15) and sy[0] == pytest.approx(2.5, abs=1e-15)
    x, y, th = np.array([0.3, -1.7]), np.array([1e-3, 2.5]), np.array([0.4, -2.9])
    zx, zy = lidar.mount(x, y, th, 0.0, 0.0)
    assert (zx == x).all() and (zy == y).all()  # a zero offset is the pose, bit for bit


def _box_run(engine, offset_x, offset_y, heading_deg=0.0):
    """A 2 s run in an empty box [-5, 5]^2 from the origin toward +x (or the heading)."""
    from purevfh.engine.batching import make_batch
    from purevfh.engine.dispatch import simulate

    a = math.radians(heading_deg)
    doc = {"paths": {"p": [[0.0, 0.0], [3 * math.cos(a), 3 * math.sin(a)]]},
           "layouts": {"b": {"bounds": [-5, -5, 5, 5]}},
           "sim": {"max_time_s": 2.0}, "sensor": {"offset_x_m": offset_x, "offset_y_m": offset_y,
                                                  "beams": 4, "fov_deg": 360.0,
                                                  "range_max_m": 20.0},
           "scenario": {"path": "p", "layout": "b"}}
    specs = space.expand(config.parse(doc, "box.toml"))[0]
    batch = make_batch(specs)
    return simulate(batch, capture=engine == "numba", engine=engine), specs


def test_offset_scan_hand_geometry_reference():
    # robot at the origin facing +x, sensor 0.055 m ahead and 0.25 m left: beams at -180, -90,
    # 0, 90 deg (4 beams over 360) reach the box walls at 5 + 0.055, 5 + 0.25, 5 - 0.055,
    # 5 - 0.25 m
    rel = lidar.beam_angles(4, 2 * math.pi)
    sx, sy = lidar.mount(np.zeros(1), np.zeros(1), np.zeros(1), 0.055, 0.25)
    r = lidar.scan(sx, sy, np.zeros(1), rel, np.array([20.0]),
                   np.array([[-5.0, -5.0, 5.0, 5.0]]), None, None, None)
    np.testing.assert_allclose(r[0], [5.055, 5.25, 4.945, 4.75], rtol=0, atol=1e-12)


@pytest.mark.parametrize("heading_deg", [0.0, 37.0])
def test_offset_engines_agree_and_the_kernel_sees_the_hand_ranges(heading_deg):
    ref, specs = _box_run("numpy", 0.055, 0.25, heading_deg)
    fast, _ = _box_run("numba", 0.055, 0.25, heading_deg)
    for f in ("x", "y", "theta", "v"):
        np.testing.assert_allclose(fast.traj[f], ref.traj[f], rtol=0, atol=1e-9)
    assert (fast.outcome == ref.outcome).all()
    if heading_deg == 0.0:
        # step 0: at rest at the origin facing +x, as in the hand case above (captured as
        # float32)
        np.testing.assert_allclose(fast.capture["ranges"][0, 0], [5.055, 5.25, 4.945, 4.75],
                                   rtol=0, atol=1e-5)


def test_zero_offset_keeps_run_ids_and_results():
    a, specs = _box_run("numpy", 0.0, 0.0)
    b, specs_b = _box_run("numpy", 1e-3, 0.0)
    assert specs[0].run_id != specs_b[0].run_id
    from purevfh.model.params import identity_params

    assert "sensor.offset_x_m" not in identity_params(specs[0].params)
    assert "sensor.offset_x_m" in identity_params(specs_b[0].params)
