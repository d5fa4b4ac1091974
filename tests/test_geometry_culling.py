"""The angular and range culling of rectangles and walls in the numba ray cast
(kernels.geometry.cast_rect_culled, cast_wall_culled) changes no range.

ray_cast_fan casts a rectangle or wall only on the beams inside its angular span (seen from the
origin, plus margins) and skips it when it lies beyond the range. The brute-force cast is
cast_rect / cast_wall on every beam (the reference's expressions, tests/test_kernels.py). The
scan clips every raw distance to the range (sense.lidar.ranges_from_raw: a raw distance >=
range_max_m reads range_max_m, "no return"), so the property is: raw distances clipped to the
range are bit for bit equal, and every return within the range is the brute force's own value.
The scenes aim beams at corners and wall ends (tangent beams, within a few ulp and at the span
margin), put obstacles behind and around the origin, next to it (closer than NEAR_M) and at the
range limit.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.kernels import geometry as kgeom
from purevfh.kernels.common import INF
from purevfh.kernels.pack import beam_layout
from purevfh.sim.sense.lidar import beam_angles

NO_BOUNDS = np.full(4, np.nan)


def _casts(ox, oy, th, fov_deg, nb, rmax, rects, walls, cull=True):
    """(culled raw, brute-force raw) of one pose, both (nb,); the same beam directions."""
    ang = beam_angles(nb, math.radians(fov_deg))
    b0, db, per = beam_layout(ang, math.radians(fov_deg))
    if not cull:
        db = per = 0.0
    crp, srp = kgeom.pad_beams(np.cos(ang), np.sin(ang))
    c = np.empty_like(crp)
    s = np.empty_like(crp)
    raw = np.empty_like(crp)
    circ = np.empty((4, 1))
    kgeom.ray_cast_fan(ox, oy, th, math.cos(th), math.sin(th), crp, srp, nb, b0, db, per, rmax,
                       NO_BOUNDS, circ, 0, rects, walls, c, s, raw)
    brute = np.full_like(crp, INF)
    for r in rects:
        kgeom.cast_rect(ox, oy, r, c, s, brute)
    for w in walls:
        kgeom.cast_wall(ox, oy, w, c, s, brute)
    return raw[:nb], brute[:nb]


def _assert_same_scan(raw, brute, rmax):
    np.testing.assert_array_equal(np.minimum(raw, rmax), np.minimum(brute, rmax))
    within = brute < rmax
    np.testing.assert_array_equal(raw[within], brute[within])


def _rect_corners(r):
    cx, cy, hw, hh, a = r
    ca, sa = math.cos(a), math.sin(a)
    return [(cx + ca * i * hw - sa * j * hh, cy + sa * i * hw + ca * j * hh)
            for i in (-1, 1) for j in (-1, 1)]


coord = st.floats(-8.0, 8.0)
size = st.floats(0.01, 3.0)
fovs = st.sampled_from([360.0, 270.0, 180.0, 90.0, 37.3])
#: how far off the aimed corner or wall end the aimed beam points [rad]: exactly, a few ulp,
#: around the span margin (2e-4 rad plus a beam), and anywhere
nudges = st.sampled_from([0.0, 1e-15, -1e-15, 1e-9, -1e-9, 2e-4, -2e-4, 3e-4, -3e-4, 0.05])


@st.composite
def scenes(draw):
    """A pose, a fan, rectangles and walls, one beam aimed at a corner or an end and a range
    near that obstacle's distance (or anywhere)."""
    nb = draw(st.integers(2, 181))
    fov = draw(fovs)
    ox, oy = draw(coord), draw(coord)
    rects = np.array([[draw(coord), draw(coord), draw(size), draw(size),
                       draw(st.floats(-4.0, 4.0))] for _ in range(draw(st.integers(0, 3)))])
    walls = np.array([[draw(coord), draw(coord), draw(coord), draw(coord)]
                      for _ in range(draw(st.integers(0, 3)))])
    rects = rects.reshape(-1, 5)
    walls = walls.reshape(-1, 4)
    if draw(st.booleans()) and walls.shape[0]:  # the origin on a wall's line, beyond its end
        x0, y0, x1, y1 = walls[0]
        k = draw(st.sampled_from([-2.0, -0.5, 1.5, 3.0, 0.5]))
        ox, oy = x0 + k * (x1 - x0), y0 + k * (y1 - y0)
    points = [p for r in rects for p in _rect_corners(r)] + \
        [p for w in walls for p in ((w[0], w[1]), (w[2], w[3]))]
    th = draw(st.floats(-math.pi, math.pi))
    rmax = draw(st.floats(0.2, 30.0))
    if points:
        px, py = points[draw(st.integers(0, len(points) - 1))]
        ang = beam_angles(nb, math.radians(fov))
        k = draw(st.integers(0, nb - 1))
        th = math.atan2(py - oy, px - ox) - ang[k] + draw(nudges)
        if draw(st.booleans()):  # the range limit at that point's distance
            rmax = max(math.hypot(px - ox, py - oy) * (1.0 + draw(st.sampled_from(
                [0.0, 1e-15, -1e-15, 1e-9, -1e-9]))), 1e-3)
    return ox, oy, th, fov, nb, rmax, rects, walls


@settings(max_examples=400, deadline=None)
@given(scenes())
def test_culled_rect_and_wall_casts_equal_brute_force(scene):
    ox, oy, th, fov, nb, rmax, rects, walls = scene
    raw, brute = _casts(ox, oy, th, fov, nb, rmax, rects, walls)
    _assert_same_scan(raw, brute, rmax)


def test_culling_on_many_random_poses_and_near_obstacles():
    """Dense random check: 3,000 poses around random rectangles and walls, a third of them
    within 1e-6 .. 1e-3 m of an obstacle (next to it; the NEAR_M fallback and the widest spans),
    all four fan shapes of the test above."""
    rng = np.random.default_rng(5)
    hits = 0
    for q in range(3000):
        rects = np.column_stack([rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2),
                                 rng.uniform(0.05, 2, 2), rng.uniform(0.05, 2, 2),
                                 rng.uniform(-3.2, 3.2, 2)])
        rects[1, 4] = 0.0  # axis-aligned: beams along its edges have a zero component
        walls = np.column_stack([rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2),
                                 rng.uniform(-5, 5, 2), rng.uniform(-5, 5, 2)])
        ox, oy = rng.uniform(-7, 7, 2)
        if q % 3 == 0:  # next to a corner of rectangle 0 or an end of wall 0, just outside
            px, py = _rect_corners(rects[0])[q % 4] if q % 2 else walls[0, :2]
            d = 10.0 ** rng.uniform(-6, -3)
            a = rng.uniform(-math.pi, math.pi)
            ox, oy = px + d * math.cos(a), py + d * math.sin(a)
        fov = (360.0, 270.0, 90.0, 200.0)[q % 4]
        rmax = rng.uniform(0.5, 12.0)
        raw, brute = _casts(ox, oy, rng.uniform(-math.pi, math.pi), fov, 97, rmax, rects, walls)
        _assert_same_scan(raw, brute, rmax)
        hits += int(np.sum(brute < rmax))
    assert hits > 50_000  # the scenes do hit things


def test_origin_inside_a_rectangle_reads_zero_on_every_beam():
    """Inside a rectangle every beam reads 0 (the reference's slab rule), culled or not."""
    rect = np.array([[1.0, 1.0, 0.5, 0.25, 0.3]])
    for cull in (True, False):
        raw, brute = _casts(1.1, 0.95, 0.4, 270.0, 33, 6.0, rect, np.zeros((0, 4)), cull)
        assert np.all(raw == 0.0) and np.all(brute == 0.0)


def test_a_rectangle_and_a_wall_behind_the_fan_or_beyond_range_are_not_seen():
    """Hand-derived: a 90 deg fan facing +x from the origin; a square at x = -3 (behind) and a
    wall 7 m ahead with range 6 read no return; the same wall with range 8 is hit at 7 m by the
    beam along +x (beam 4 of 9), and nothing else changes."""
    rect = np.array([[-3.0, 0.0, 0.5, 0.5, 0.0]])
    wall = np.array([[7.0, -0.1, 7.0, 0.1]])
    raw, brute = _casts(0.0, 0.0, 0.0, 90.0, 9, 6.0, rect, wall)
    assert np.all(np.minimum(raw, 6.0) == 6.0)
    _assert_same_scan(raw, brute, 6.0)
    raw, brute = _casts(0.0, 0.0, 0.0, 90.0, 9, 8.0, rect, wall)
    assert raw[4] == 7.0 and np.all(np.isinf(np.delete(raw, 4)))
