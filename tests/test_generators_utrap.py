"""The seeded U-trap layout generator (generate = {kind = "utrap", ...})."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.study import config, space
from purevfh.worlds.generators import _rect_distance, path_point, resolve_layout

STRAIGHT = [[0.0, 0.0], [10.0, 0.0]]
L_PATH = [[0.0, 0.0], [6.0, 0.0], [6.0, 6.0]]


def _corners(r):
    """The four corners of a rectangle [cx, cy, w, h, angle_deg], sorted."""
    a = math.radians(r[4])
    c, s = math.cos(a), math.sin(a)
    pts = [(r[0] + c * du - s * dv, r[1] + s * du + c * dv)
           for du in (-r[2] / 2, r[2] / 2) for dv in (-r[3] / 2, r[3] / 2)]
    return sorted((round(x, 9), round(y, 9)) for x, y in pts)


def test_trap_on_a_straight_path_has_the_hand_derived_corners():
    # Path along +x, trap at arc length 5: the bottom's inner face is the line x = 5, the mouth
    # faces the start (x = 5 - depth = 3.5), opening |y| <= 1, walls 0.2 thick.
    lay = resolve_layout({"bounds": [-3, -4, 13, 4],
                          "generate": {"kind": "utrap", "at_m": 5.0, "width_m": 2.0,
                                       "depth_m": 1.5, "thickness_m": 0.2}}, STRAIGHT, seed=0)
    assert "generate" not in lay and len(lay["rectangles"]) == 3
    bottom, left, right = lay["rectangles"]
    assert _corners(bottom) == [(5.0, -1.2), (5.0, 1.2), (5.2, -1.2), (5.2, 1.2)]
    assert _corners(left) == [(3.5, 1.0), (3.5, 1.2), (5.0, 1.0), (5.0, 1.2)]
    assert _corners(right) == [(3.5, -1.2), (3.5, -1.0), (5.0, -1.2), (5.0, -1.0)]


def test_orientation_rotates_the_trap_about_its_path_point():
    # angle_deg = 90 turns the axis from +x to +y about (5, 0): the bottom then spans
    # x in [3.8, 6.2] (width 2 + 2 x 0.2) and y in [0, 0.2].
    lay = resolve_layout({"bounds": [-3, -4, 13, 4],
                          "generate": {"kind": "utrap", "at_m": 5.0, "width_m": 2.0,
                                       "depth_m": 1.5, "thickness_m": 0.2, "angle_deg": 90}},
                         STRAIGHT, seed=0)
    assert _corners(lay["rectangles"][0]) == [(3.8, 0.0), (3.8, 0.2), (6.2, 0.0), (6.2, 0.2)]


def test_trap_on_the_second_leg_of_an_l_path_faces_along_that_leg():
    # arc length 9 on (0,0)->(6,0)->(6,6) is (6, 3) heading +y: the bottom spans y in [3, 3.2]
    assert path_point(L_PATH, 9.0) == (6.0, 3.0, pytest.approx(math.pi / 2))
    lay = resolve_layout({"bounds": [-3, -3, 10, 10],
                          "generate": {"kind": "utrap", "at_m": 9.0, "width_m": 1.6,
                                       "depth_m": 1.0, "thickness_m": 0.2}}, L_PATH, seed=0)
    assert _corners(lay["rectangles"][0]) == [(5.0, 3.0), (5.0, 3.2), (7.0, 3.0), (7.0, 3.2)]


GEN = {"kind": "utrap", "at_m": [4.0, 6.0], "width_m": [1.2, 2.0], "depth_m": [1.0, 2.0],
       "thickness_m": 0.2, "angle_deg": [-30, 30]}


def test_same_seed_same_trap_other_seed_other_trap_start_and_goal_free():
    base = {"bounds": [-3, -4, 13, 4], "generate": GEN}
    a = resolve_layout(base, STRAIGHT, seed=4)
    assert a == resolve_layout(base, STRAIGHT, seed=4)
    assert a != resolve_layout(base, STRAIGHT, seed=5)
    for seed in range(20):
        rects = resolve_layout(base, STRAIGHT, seed=seed)["rectangles"]
        # clearance_m defaults to 1 m: start (0, 0) and goal (10, 0) at least that far from
        # every wall; the path point itself lies on the bottom's inner face (distance 0)
        for px, py in STRAIGHT:
            assert min(_rect_distance(px, py, r) for r in rects) >= 1.0
        widths = sorted(r[3] for r in rects)  # the bottom is width + 2 thickness across
        assert 1.2 + 0.4 - 1e-9 <= widths[-1] <= 2.0 + 0.4 + 1e-9


def test_sweep_over_seeds_gives_distinct_run_ids_and_concrete_rectangles():
    doc = {"paths": {"p": STRAIGHT}, "layouts": {"t": {"bounds": [-3, -4, 13, 4],
                                                       "generate": GEN}},
           "scenario": {"path": "p", "layout": "t"}, "sweep": {"seeds": 3}}
    specs, _ = space.expand(config.parse(doc, "t.toml"))
    assert len({s.run_id for s in specs}) == 3
    assert all(len(s.layout["rectangles"]) == 3 for s in specs)
    assert np.all([s.obtained_count is None for s in specs])


@pytest.mark.parametrize("gen, key", [
    ({"kind": "utrap", "width_m": -1.0}, "generate.width_m"),
    ({"kind": "utrap", "depth_m": [2.0, 1.0]}, "generate.depth_m"),
    ({"kind": "utrap", "thickness_m": 0}, "generate.thickness_m"),
    ({"kind": "utrap", "radius_m": 1.0}, "unknown key radius_m"),
])
def test_bad_utrap_is_a_config_error(gen, key):
    doc = {"paths": {"p": STRAIGHT}, "layouts": {"t": {"bounds": [-3, -4, 13, 4],
                                                       "generate": gen}},
           "scenario": {"path": "p", "layout": "t"}}
    with pytest.raises(config.ConfigError, match=key):
        config.parse(doc, "t.toml")


def test_trap_over_the_start_is_refused_with_one_line():
    doc = {"paths": {"p": STRAIGHT}, "layouts": {"t": {"bounds": [-3, -4, 13, 4],
           "generate": {"kind": "utrap", "at_m": 1.0, "depth_m": 1.5}}},
           "scenario": {"path": "p", "layout": "t"}}
    with pytest.raises(config.ConfigError, match="from the path's start") as e:
        space.expand(config.parse(doc, "t.toml"))
    # the line names the file and the layout whose generator refused
    assert str(e.value).startswith("t.toml: layouts.t.generate (kind utrap): the U trap")
    assert "\n" not in str(e.value)
