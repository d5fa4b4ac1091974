"""Corner overshoot and oscillation (issue 29) on hand-built trajectories with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.engine.metrics import (
    CORNER_WINDOW_M,
    OSCILLATION_DEADBAND_PM,
    corner_overshoot,
    oscillation_per_m,
    sign_changes,
)

L_PATH = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0]])  # a left turn of 90 deg at (5, 0)


def _progress(path: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Arc length of the nearest point of the polyline (what the recorded progress is)."""
    best = np.full(x.shape, np.inf)
    out = np.zeros(x.shape)
    cum = 0.0
    for a, b in zip(path[:-1], path[1:], strict=True):
        u = b - a
        n = float(u @ u)
        t = np.clip(((x - a[0]) * u[0] + (y - a[1]) * u[1]) / n, 0, 1)
        d = np.hypot(x - a[0] - t * u[0], y - a[1] - t * u[1])
        take = d < best
        best = np.where(take, d, best)
        out = np.where(take, cum + t * math.sqrt(n), out)
        cum += math.sqrt(n)
    return out


def _overshoot(path, x, y):
    x, y = np.asarray(x, float)[None, :], np.asarray(y, float)[None, :]
    return corner_overshoot(path[None], np.array([len(path)]), x, y,
                            _progress(path, x, y), np.ones(x.shape, dtype=bool))[0]


def _polyline(*pts, step=0.01):
    """Dense samples of the polyline through pts."""
    xs, ys = [], []
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(2, int(math.hypot(b[0] - a[0], b[1] - a[1]) / step))
        t = np.linspace(0, 1, n, endpoint=False)
        xs.append(a[0] + t * (b[0] - a[0]))
        ys.append(a[1] + t * (b[1] - a[1]))
    return np.concatenate(xs + [[pts[-1][0]]]), np.concatenate(ys + [[pts[-1][1]]])


def test_overshooting_an_l_corner_by_d_gives_d():
    # The robot drives on along y = 0 for d = 0.3 m past the corner, goes up at x = 5.3 (0.3 m
    # outside the outgoing leg x = 5) and returns to the leg at y = 3: the largest distance to
    # the corner's legs while outside the turn is 0.3 m exactly (the whole stretch at x = 5.3).
    x, y = _polyline((0, 0), (5.3, 0), (5.3, 1.5), (5, 3), (5, 5))
    per = _overshoot(L_PATH, x, y)
    assert math.isnan(per[0]) and math.isnan(per[2])  # the ends are no corners
    assert per[1] == pytest.approx(0.3, abs=1e-12)


def test_arc_bulging_outside_the_corner():
    # A circular arc of radius 1 centred on the corner (5, 0) from (4, 0) round the outside
    # (through (5, -1) and (6, 0)) to (5, 1). Right of the incoming leg and before the corner
    # its distance to the legs is |y| < 1; beyond both legs' lines (x > 5, y < 0) the nearest
    # point is the corner itself, at the radius; right of the outgoing leg it is x - 5 < 1. So
    # the overshoot is exactly the radius, 1 m.
    ang = np.linspace(math.pi, 2.5 * math.pi, 4001)  # 270 deg: (4, 0), (5, -1), (6, 0), (5, 1)
    x, y = 5 + np.cos(ang), np.sin(ang)
    x = np.concatenate([np.linspace(0, 4, 400, endpoint=False), x, np.full(400, 5.0)])
    y = np.concatenate([np.zeros(400), y, np.linspace(1, 5, 400)])
    assert _overshoot(L_PATH, x, y)[1] == pytest.approx(1.0, abs=1e-9)


def test_cutting_the_corner_inside_is_no_overshoot():
    # The diagonal (4, 0) -> (5, 1) lies left of both legs' lines (x <= 5, y >= 0): inside.
    x, y = _polyline((0, 0), (4, 0), (5, 1), (5, 5))
    assert _overshoot(L_PATH, x, y)[1] == 0.0


def test_outside_beyond_the_window_does_not_count():
    # 0.5 m right of the incoming leg (y = -0.5) only before x = 5 - W - 0.01: outside the turn,
    # but farther from the corner (in progress) than the window, so only the later part counts.
    start = 5 - CORNER_WINDOW_M - 0.5
    x, y = _polyline((0, -0.5), (start, -0.5), (start + 0.01, 0), (5, 0), (5, 5))
    assert _overshoot(L_PATH, x, y)[1] == pytest.approx(0.0, abs=1e-12)


def test_unreached_corner_and_straight_path_are_nan():
    x, y = _polyline((0, 0), (2, 0))  # stops 3 m before the corner (window 2 m)
    assert math.isnan(_overshoot(L_PATH, x, y)[1])
    straight = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])  # collinear: no corner
    x, y = _polyline((0, 0.2), (10, 0.2))
    assert np.isnan(_overshoot(straight, x, y)).all()


rigid = st.tuples(st.floats(-math.pi, math.pi), st.floats(-50, 50), st.floats(-50, 50))


@settings(max_examples=60, deadline=None)
@given(rigid, st.floats(0.0, 1.0), st.floats(0.2, 1.2), st.booleans())
def test_overshoot_is_nonnegative_and_invariant_to_rigid_motion_and_mirroring(
        motion, d, back, mirror):
    # a family of trajectories overshooting the L corner by d; moving (and mirroring: a right
    # turn) path and trajectory together keeps every distance and side, so the overshoot too
    x, y = _polyline((0, 0), (5 + d, 0), (5 + d, back), (5, back + 1.0), (5, 5))
    base = _overshoot(L_PATH, x, y)[1]
    assert base >= 0.0 and base == pytest.approx(d, abs=1e-9)
    a, tx, ty = motion
    s = -1.0 if mirror else 1.0
    c, si = math.cos(a), math.sin(a)

    def move(px, py):
        py = s * py
        return c * px - si * py + tx, si * px + c * py + ty

    path = np.stack(move(L_PATH[:, 0], L_PATH[:, 1]), axis=1)
    mx, my = move(x, y)
    assert _overshoot(path, mx, my)[1] == pytest.approx(base, abs=1e-9)


# ----------------------------------------------------------------------------- oscillation


def _osc(v, w, length):
    v, w = np.asarray(v, float)[None, :], np.asarray(w, float)[None, :]
    return oscillation_per_m(v, w, np.ones(v.shape, dtype=bool), np.array([length]))[0]


def test_sinusoid_of_known_wavelength():
    # v = 0.5 m/s, omega = 0.5 sin(2 pi t / 4 s): kappa = sin(2 pi s / 2 m), wavelength 2 m.
    # Over 5 periods (10 m) it changes sign at every half period except the last sample (0, in
    # the band): 2 * 5 - 1 = 9 changes in 10 m.
    t = np.arange(400) * 0.05
    w = 0.5 * np.sin(2 * math.pi * t / 4.0)
    assert _osc(np.full(400, 0.5), w, 10.0) == pytest.approx(9 / 10.0, rel=1e-12)


def test_straight_line_and_circle_do_not_oscillate():
    assert _osc(np.full(100, 0.5), np.zeros(100), 5.0) == 0.0
    assert _osc(np.full(100, 0.5), np.full(100, -0.3), 5.0) == 0.0  # constant curvature


def test_dead_band_suppresses_small_noise():
    rng = np.random.default_rng(7)
    # |kappa| = |omega| / 0.5 < 0.1 1/m: jitter inside the band counts nothing ...
    noise = rng.uniform(-0.049, 0.049, 1000) * 0.5 * OSCILLATION_DEADBAND_PM / 0.05
    assert np.abs(noise / 0.5).max() < OSCILLATION_DEADBAND_PM
    assert _osc(np.full(1000, 0.5), noise, 25.0) == 0.0
    # ... the same sign pattern scaled above it counts every change
    big = np.sign(noise) * 0.5 * 2 * OSCILLATION_DEADBAND_PM
    changes = int((np.sign(noise)[1:] != np.sign(noise)[:-1]).sum())
    assert changes > 100 and _osc(np.full(1000, 0.5), big, 25.0) == changes / 25.0


def test_slow_steps_are_skipped_like_the_band():
    # +, then turning in place (v = 0: kappa undefined), then -: one change across the gap
    v = np.r_[np.full(5, 0.5), np.zeros(5), np.full(5, 0.5)]
    w = np.r_[np.full(5, 0.2), np.full(5, -1.0), np.full(5, -0.2)]
    assert _osc(v, w, 1.0) == 1.0


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(-2, 2), min_size=2, max_size=60), st.floats(0.01, 0.5))
def test_sign_changes_invariants(values, band):
    a = np.asarray(values)[None, :]
    ok = np.ones(a.shape, dtype=bool)
    n = sign_changes(a, ok, band)[0]
    # time reversal and mirroring (negation) keep the count; it is below the samples in band
    assert sign_changes(a[:, ::-1], ok, band)[0] == n
    assert sign_changes(-a, ok, band)[0] == n
    assert 0 <= n <= max(0, int((np.abs(a) >= band).sum()) - 1)


def _overshoot_whole_arrays(points, n_points, x, y, progress, valid):
    """corner_overshoot as it was before it ran on the windows' steps alone: every step of every
    lane through the geometry, masked afterwards (the reference for the test below)."""
    from purevfh.engine.metrics import corners

    def _segment_distance(px, py, ax, ay, bx, by):
        ux, uy = bx - ax, by - ay
        len2 = ux * ux + uy * uy
        t = np.clip(((px - ax) * ux + (py - ay) * uy) / np.where(len2 > 0, len2, 1.0), 0.0, 1.0)
        return np.hypot(px - (ax + t * ux), py - (ay + t * uy))

    def _cross(a, b, x, y):
        return (b[:, 0] - a[:, 0]) * (y - a[:, 1]) - (b[:, 1] - a[:, 1]) * (x - a[:, 0])

    turn = corners(points, n_points)
    seg_len = np.hypot(*np.moveaxis(np.diff(points, axis=1), -1, 0))
    cum = np.concatenate([np.zeros((len(points), 1)), np.cumsum(seg_len, axis=1)], axis=1)
    out = np.full(points.shape[:2], np.nan)
    for i in np.flatnonzero((turn != 0).any(axis=0)):
        half = np.minimum(CORNER_WINDOW_M, 0.5 * np.minimum(seg_len[:, i - 1], seg_len[:, i]))
        near = valid & (np.abs(progress - cum[:, i, None]) <= half[:, None]) \
            & (turn[:, i, None] != 0)
        a, c, b = (points[:, j, :, None] for j in (i - 1, i, i + 1))
        side = np.sign(turn[:, i, None])
        left_in = side * _cross(a, c, x, y)
        left_out = side * _cross(c, b, x, y)
        dist = np.minimum(_segment_distance(x, y, a[:, 0], a[:, 1], c[:, 0], c[:, 1]),
                          _segment_distance(x, y, c[:, 0], c[:, 1], b[:, 0], b[:, 1]))
        outside = np.where((left_in >= 0) & (left_out >= 0), 0.0, dist)
        worst = np.where(near, outside, -np.inf).max(axis=1)
        out[:, i] = np.where(near.any(axis=1), worst, np.nan)
    return out


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), pts=st.integers(2, 9),
       steps=st.integers(1, 80))
def test_overshoot_on_window_steps_equals_whole_arrays_bit_for_bit(seed, n, pts, steps):
    # the metric runs the geometry on the (lane, step) pairs inside a corner's window only
    # (4x faster metrics on BARN's many-cornered paths); a maximum of the same elementwise
    # values, so every stored overshoot must be the same number, NaNs in the same places
    rng = np.random.default_rng(seed)
    points = np.round(rng.uniform(-3, 3, (n, pts, 2)), 1)  # rounding: repeated points too
    n_points = rng.integers(2, pts + 1, n)
    for k in range(n):  # padding repeats the last point, as make_paths pads
        points[k, n_points[k]:] = points[k, n_points[k] - 1]
    x, y = rng.uniform(-4, 4, (2, n, steps))
    progress = np.cumsum(rng.uniform(-0.2, 1.0, (n, steps)), axis=1)
    valid = np.arange(steps)[None, :] <= rng.integers(0, steps, n)[:, None]
    new = corner_overshoot(points, n_points, x, y, progress, valid)
    old = _overshoot_whole_arrays(points, n_points, x, y, progress, valid)
    assert np.array_equal(new.view(np.int64), old.view(np.int64))
