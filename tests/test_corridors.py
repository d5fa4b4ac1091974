"""The corridor / doorway generator (purevfh.worlds.corridors): hand geometry, the seeded draws,
layout.width_m, the refusals, and a run through a passage (issue 27)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.model.errors import ConfigError
from purevfh.worlds import schema, validate
from purevfh.worlds.corridors import (
    CORRIDOR_DEFAULTS,
    corridor_rectangles,
    generate_corridor,
    rect_distance,
)
from purevfh.worlds.generators import resolve

STRAIGHT = [[0.0, 0.0], [10.0, 0.0]]
L_PATH = [[0.0, 0.0], [6.0, 0.0], [6.0, 8.0]]


def test_a_doorway_across_a_straight_path_by_hand():
    # passage 0.8 m wide centred at x = 5 on the x axis, 0.2 m long, blocks 3 m wide: the left
    # block spans y in [0.4, 3.4] (centre 1.9), the right one y in [-3.4, -0.4]
    gen = {"kind": "corridor", "at_m": 5.0, "width_m": 0.8, "length_m": 0.2, "wall_m": 3.0}
    rects = generate_corridor(gen, STRAIGHT, seed=0)
    assert rects == [[5.0, 1.9, 0.2, 3.0, 0.0], [5.0, -1.9, 0.2, 3.0, 0.0]]
    # the gap between the blocks' inner faces is the width: the passage's centre is 0.4 m from
    # each block, a point 0.41 m off the axis is inside a block's reach of 0.01 m
    assert rect_distance(5.0, 0.0, rects[0]) == pytest.approx(0.4, abs=1e-12)
    assert rect_distance(5.0, 0.0, rects[1]) == pytest.approx(0.4, abs=1e-12)
    assert rect_distance(5.0, 0.5, rects[0]) == 0.0  # inside the left block


def test_the_passage_turns_and_shifts_with_angle_and_offset():
    # on the L path's second leg (heading +90 deg) at arc length 9 m: P = (6, 3); the axis
    # turned by +90 deg points along -x; an offset of 0.5 m to the axis' left moves the centre
    # to (6, 2.5); blocks of width 1 m at w = +-(0.5 + 0.5)
    rects = corridor_rectangles(6.0, 3.0, math.pi, 1.0, 2.0, 1.0, offset_m=0.5)
    assert rects[0][:2] == [pytest.approx(6.0, abs=1e-6), pytest.approx(1.5, abs=1e-6)]
    assert rects[1][:2] == [pytest.approx(6.0, abs=1e-6), pytest.approx(3.5, abs=1e-6)]
    assert rects[0][2:4] == [2.0, 1.0] and rects[0][4] == pytest.approx(180.0)
    gen = {"kind": "corridor", "at_m": 9.0, "width_m": 1.0, "length_m": 2.0, "wall_m": 1.0,
           "angle_deg": 90.0, "offset_m": 0.5}
    assert generate_corridor(gen, L_PATH, seed=0) == rects


@settings(max_examples=50, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20), st.floats(-math.pi, math.pi), st.floats(0.3, 3),
       st.floats(0.1, 5), st.floats(0.2, 5), st.floats(-1, 1))
def test_the_free_passage_is_width_wide_and_the_blocks_close_its_sides(x, y, psi, w, ln, wall,
                                                                         off):
    # in the passage's frame: its centre is clear of both blocks by w/2; a point on the axis
    # beyond either end lies outside the blocks; a point w/2 + wall/2 to either side is inside
    left, right = corridor_rectangles(x, y, psi, w, ln, wall, off)
    c, s = math.cos(psi), math.sin(psi)
    ox, oy = x - s * off, y + c * off
    for r in (left, right):
        assert rect_distance(ox, oy, r) == pytest.approx(0.5 * w, abs=1e-5)
    for side, r in ((1, left), (-1, right)):
        d = 0.5 * w + 0.5 * wall
        assert rect_distance(ox - s * side * d, oy + c * side * d, r) == 0.0


def test_each_seed_draws_its_passage_and_layout_width_m_replaces_the_width():
    gen = {"kind": "corridor", "at_m": [4.0, 6.0], "width_m": [0.6, 1.2], "length_m": 0.2,
           "angle_deg": [-10.0, 10.0], "offset_m": [-0.1, 0.1]}
    a = generate_corridor(gen, STRAIGHT, seed=1)
    assert a == generate_corridor(gen, STRAIGHT, seed=1)  # the same seed, the same passage
    assert a != generate_corridor(gen, STRAIGHT, seed=2)
    # the override takes the width only: the other draws (at, angle, offset) stay, so the
    # blocks' angle and along-axis position are the same and their gap is 0.7 m
    b = generate_corridor(gen, STRAIGHT, seed=1, width_m=0.7)
    assert b[0][4] == a[0][4] and b[0][2:4] == a[0][2:4]
    gap = math.hypot(b[0][0] - b[1][0], b[0][1] - b[1][1]) - b[0][3]
    assert gap == pytest.approx(0.7, abs=1e-5)
    lay = {"bounds": [-2, -4, 12, 4], "generate": gen}
    assert resolve(lay, STRAIGHT, 1, width_m=0.7).layout["rectangles"] == b
    assert "generate" not in resolve(lay, STRAIGHT, 1).layout


def test_refusals_name_the_key():
    with pytest.raises(ConfigError, match="layout.width_m: the layout has no corridor"):
        resolve({"bounds": [0, 0, 10, 10]}, STRAIGHT, 0, width_m=0.8)
    with pytest.raises(ConfigError, match="corridor of seed 0 lies .* from the path's start"):
        generate_corridor({"kind": "corridor", "at_m": 0.5}, STRAIGHT, 0)
    with pytest.raises(ConfigError, match=r"layouts.t.generate.width_m: expected a number or"):
        validate.check_layout({"bounds": [0, 0, 10, 10], "generate": {
            "kind": "corridor", "width_m": 0.0}}, "layouts.t")
    with pytest.raises(ConfigError, match="unknown key colour"):
        validate.check_layout({"bounds": [0, 0, 10, 10], "generate": {
            "kind": "corridor", "colour": 1}}, "layouts.t")
    assert validate.obstacle_count({"bounds": [0, 0, 1, 1],
                                    "generate": {"kind": "corridor"}}) == 2
    assert set(CORRIDOR_DEFAULTS) == {"kind", *(k.name for k in schema.GENERATORS["corridor"])}


def test_vfh_plus_passes_a_wide_doorway_and_not_one_narrower_than_the_robot():
    # robot.radius_m 0.2: a 0.3 m door is narrower than the robot's 0.4 m footprint, so no run
    # can pass it (it times out or gets stuck in front of it, never a goal); a 1.2 m door is
    # passed (configs/narrow.toml: VFH+ passes from 0.65 m)
    from purevfh.engine.runner import run_batch
    from purevfh.study import config, space

    doc = {"paths": {"p": STRAIGHT}, "scenario": {"path": "p", "layout": "door"},
           "layouts": {"door": {"bounds": [-4, -8, 14, 8], "generate": {
               "kind": "corridor", "at_m": 5.0, "length_m": 0.2, "wall_m": 9.0}}},
           "vfh": {"variant": "vfh_plus"}, "sim": {"max_time_s": 40.0}}
    specs, _ = space.expand(config.parse(doc, "door.toml"), {"layout.width_m": [0.3, 1.2]})
    m = run_batch(specs, trajectories="none", engine="numba").metrics
    got = dict(zip(m["layout.width_m"], m["outcome"], strict=True))
    assert got[1.2] == "goal" and got[0.3] != "goal"
    assert np.all(m["min_clearance_m"] >= 0)  # never through a wall
