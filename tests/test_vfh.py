"""Tests for purevfh.sim.avoid.vfh: sector convention, certainty histogram, smoothing, steering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from purevfh.sim.avoid.vfh import (
    angle_of_sector,
    certainty_histogram,
    obstacle_density_ahead,
    sector_of_angle,
    select_steering,
    smooth_histogram,
    vfh_step,
    window_sums,
)

PI = np.pi

# The report's VFH parameters (section 7.2) plus a 0.1 m grid and a 360 deg, 180-beam scan.
REPORT = dict(a=6.0, sectors=180, d_max_m=6.0, valley_threshold=2.0, s_max=10,
              smoothing_window=10, cell_size_m=0.1)
RANGE_MAX = 8.0
B = 180
BEAMS = -PI + np.arange(B) * (2 * PI / B)  # 2 deg spacing, includes 0 and -pi


def run(ranges, target, **over):
    p = dict(REPORT, **over)
    ranges = np.atleast_2d(np.asarray(ranges, dtype=float))
    n = ranges.shape[0]
    return vfh_step(
        ranges,
        BEAMS,
        np.broadcast_to(np.asarray(target, dtype=float), (n,)),
        range_max_m=np.full(n, RANGE_MAX),
        a=np.full(n, p["a"]),
        d_max_m=np.full(n, p["d_max_m"]),
        cell_size_m=np.full(n, p["cell_size_m"]),
        sectors=p["sectors"],
        smoothing_window=np.full(n, p["smoothing_window"], dtype=np.int64),
        valley_threshold=np.full(n, p["valley_threshold"]),
        s_max=np.full(n, p["s_max"], dtype=np.int64),
    )


def hist_from_free(free_sectors, S, blocked=10.0):
    """A (1, S) smoothed histogram: 0 in ``free_sectors``, ``blocked`` elsewhere."""
    h = np.full((1, S), blocked)
    h[0, np.asarray(free_sectors) % S] = 0.0
    return h


def steer(h, target_sector, s_max, threshold=1.0):
    S = h.shape[1]
    return select_steering(
        h, angle_of_sector(np.array([target_sector]), S), np.array([threshold]), np.array([s_max])
    )


# ---------------------------------------------------------------- sector convention


def test_sector_convention_anchors():
    S = 180
    # k = S/4 is centred on k*alpha - pi/2 = (S/4)(2 pi/S) - pi/2 = 0: straight ahead.
    assert angle_of_sector(S // 4, S) == 0.0
    # -pi/2 (robot's right) is the centre of sector 0; +pi/2 (left) of sector S/2.
    assert sector_of_angle(-PI / 2, S) == 0
    assert sector_of_angle(PI / 2, S) == S // 2
    assert sector_of_angle(0.0, S) == S // 4
    # Sector 0 covers [-pi/2 - alpha/2, -pi/2 + alpha/2): left edge included, right excluded.
    alpha = 2 * PI / S
    assert sector_of_angle(-PI / 2 - alpha / 2 + 1e-12, S) == 0
    assert sector_of_angle(-PI / 2 + alpha / 2 + 1e-12, S) == 1
    assert sector_of_angle(-PI / 2 - alpha / 2 - 1e-12, S) == S - 1


@pytest.mark.parametrize("S", [4, 8, 36, 90, 180, 7])
def test_sector_round_trip(S):
    k = np.arange(S)
    a = angle_of_sector(k, S)
    assert np.all(a >= -PI) and np.all(a < PI)
    np.testing.assert_array_equal(sector_of_angle(a, S), k)
    # Angles +-0.4 alpha around a centre stay in that sector.
    alpha = 2 * PI / S
    np.testing.assert_array_equal(sector_of_angle(a + 0.4 * alpha, S), k)
    np.testing.assert_array_equal(sector_of_angle(a - 0.4 * alpha, S), k)


def test_steering_formula_hand_example():
    S = 180  # alpha = 2 deg
    # theta = k_c*alpha - pi/2: k_c = 90 -> 180 deg - 90 deg = +90 deg (left)
    assert angle_of_sector(90, S) == pytest.approx(PI / 2, abs=1e-12)
    # k_c = 45.5 -> 91 deg - 90 deg = 1 deg
    assert angle_of_sector(45.5, S) == pytest.approx(np.deg2rad(1.0), abs=1e-12)
    # k_c = 0 -> -90 deg (right); k_c = 135 -> 270 - 90 = 180 deg, wrapped to -pi
    assert angle_of_sector(0, S) == pytest.approx(-PI / 2, abs=1e-12)
    assert angle_of_sector(135, S) == pytest.approx(-PI, abs=1e-12)


# ---------------------------------------------------------------- certainty histogram


def single_hist(ranges, angles, a=6.0, d_max=6.0, cell=0.1, S=180, rmax=RANGE_MAX):
    return certainty_histogram(
        np.atleast_2d(ranges), np.atleast_2d(angles), [rmax], [a], [d_max], [cell], S
    )[0]


def test_histogram_single_return_in_cell_centre():
    # A return straight ahead at x = 2.05 m, y = 0.05 m is the centre of cell (20, 0).
    x, y = 2.05, 0.05
    r, th = np.hypot(x, y), np.arctan2(y, x)
    h = single_hist([r], [th])
    d_cell = np.hypot(2.05, 0.05)
    expected = 6.0 - 6.0 / 6.0 * d_cell  # c = 1: m = 1^2 * (a - b d), b = a/d_max
    assert np.count_nonzero(h) == 1
    assert h[sector_of_angle(th, 180)] == pytest.approx(expected, rel=1e-12)


def test_histogram_two_returns_same_cell_count_squared():
    # Two returns in the same cell: c = 2 -> m = c^2 (a - b d) = 4 x the single value.
    pts = np.array([[2.02, 0.03], [2.08, 0.07]])
    r, th = np.hypot(*pts.T), np.arctan2(pts[:, 1], pts[:, 0])
    h2 = single_hist(r, th)
    h1 = single_hist(r[:1], th[:1])
    assert np.count_nonzero(h2) == 1
    assert h2.sum() == pytest.approx(4 * h1.sum(), rel=1e-12)


def test_histogram_two_cells_add_in_sector():
    # Two returns in different cells along the same direction add linearly (c = 1 each).
    pts = np.array([[1.05, 0.05], [3.05, 0.05]])
    r, th = np.hypot(*pts.T), np.arctan2(pts[:, 1], pts[:, 0])
    h = single_hist(r, th, S=36)  # coarse sectors: both cell centres in the ahead sector
    expected = sum(6.0 - np.hypot(*p) for p in pts)
    assert h.sum() == pytest.approx(expected, rel=1e-12)
    assert np.count_nonzero(h) == 1


def test_histogram_no_returns_at_range_max():
    # Beams at range_max are "no return": empty grid, zero histogram.
    h = single_hist(np.full(B, RANGE_MAX), BEAMS)
    assert np.all(h == 0.0)


def test_histogram_return_beyond_dmax_ignored():
    # 6.5 m < range_max but the cell centre is > d_max = 6 m: outside the active window.
    h = single_hist([6.5], [0.3])
    assert np.all(h == 0.0)


def test_histogram_nan_ranges_are_no_return():
    h = single_hist([np.nan, np.inf], [0.0, 0.1])
    assert np.all(h == 0.0)


# ---------------------------------------------------------------- smoothing


def test_smoothing_constant_unchanged():
    # The mean of 2w+1 equal values is that value.
    h = np.full((3, 36), 2.5)
    out = smooth_histogram(h, np.array([0, 3, 10]))
    np.testing.assert_allclose(out, h, rtol=1e-14)


def test_smoothing_impulse_wraps():
    # A unit impulse at sector 1 with w = 3 spreads 1/7 over sectors 1-3..1+3 = {34,35,0,1,2,3,4}.
    S, w = 36, 3
    h = np.zeros((1, S))
    h[0, 1] = 1.0
    out = smooth_histogram(h, np.array([w]))[0]
    expected = np.zeros(S)
    expected[np.arange(1 - w, 1 + w + 1) % S] = 1.0 / (2 * w + 1)
    np.testing.assert_allclose(out, expected, rtol=1e-14, atol=0)
    assert out.sum() == pytest.approx(1.0)


def test_smoothing_w0_identity():
    rng = np.random.default_rng(0)
    h = rng.random((4, 20))
    np.testing.assert_array_equal(smooth_histogram(h, np.zeros(4, dtype=np.int64)), h)


def test_smoothing_per_lane_windows_equal_single_lane():
    rng = np.random.default_rng(1)
    h = rng.random((4, 30)) * 5
    w = np.array([0, 2, 7, 1])
    batch = smooth_histogram(h, w)
    for i in range(4):
        np.testing.assert_array_equal(batch[i], smooth_histogram(h[i : i + 1], w[i : i + 1])[0])


def test_window_sums_match_direct_sums_and_the_binary_order():
    """Oracle 1: the plain sum of the 2w+1 sectors around k (math.fsum, exact then rounded
    once): the binary order differs from it by rounding only, at most ~(log2(2w+1) + 1)
    ulp of the sum of |h| (pairwise summation bound), here asserted at 1e-14 relative.
    Oracle 2: the documented order itself, written out by hand for w = 10 (2w + 1 = 21 =
    1 + 4 + 16): W_k = (P1[k] + P4[k + 1]) + P16[k + 5], bit for bit. Windows wider than the
    circle wrap around it several times."""
    rng = np.random.default_rng(11)
    S = 36
    h = rng.uniform(0, 5, (6, S)) * (rng.random((6, S)) < 0.6)
    w = np.array([0, 1, 3, 10, 17, 40])
    got = window_sums(h, w)
    for i, wi in enumerate(w):
        for k in range(S):
            direct = math.fsum(h[i, (k + np.arange(-wi, wi + 1)) % S])
            assert got[i, k] == pytest.approx(direct, rel=1e-14, abs=1e-14)
    hp = h[:, (np.arange(S + 20) - 10) % S]
    p2 = hp[:, :-1] + hp[:, 1:]
    p4 = p2[:, :-2] + p2[:, 2:]
    p8 = p4[:, :-4] + p4[:, 4:]
    p16 = p8[:, :-8] + p8[:, 8:]
    by_hand = (hp[:, :S] + p4[:, 1:1 + S]) + p16[:, 5:5 + S]
    np.testing.assert_array_equal(window_sums(h, np.full(6, 10)), by_hand)


def test_histogram_sums_cells_in_order_of_first_return():
    """Oracle: a direct per-beam loop (dict of cells in first-return order). Four beams whose
    cells (i, j) = (5, -3), (5, 3), (5, -3), (5, -1) share the sector straight ahead: its sum
    must be 0 + m(5,-3) + m(5,3) + m(5,-1) with c(5,-3) = 2, m = c^2 (a - b d). The cells were
    chosen so that summing them in ascending (i, j) order rounds differently (asserted), so
    the test tells the two orders apart."""
    cs, dmax, a, S = 0.1, 6.0, 6.0, 4  # four 90-degree sectors
    pts = [(0.55, -0.25), (0.55, 0.35), (0.55, -0.22), (0.55, -0.05)]
    ang = np.array([math.atan2(y, x) for x, y in pts])
    rng_ = np.array([math.hypot(x, y) for x, y in pts])
    h = certainty_histogram(rng_[None], ang, 10.0, a, dmax, cs, S)[0]
    cells: dict = {}
    for r, t in zip(rng_, ang, strict=True):
        key = (math.floor(r * math.cos(t) / cs), math.floor(r * math.sin(t) / cs))
        cells[key] = cells.get(key, 0) + 1
    assert list(cells.items()) == [((5, -3), 2), ((5, 3), 1), ((5, -1), 1)]

    def m(i, j, c):
        return c * c * (a - (a / dmax) * math.hypot((i + 0.5) * cs, (j + 0.5) * cs))

    first_order = ascending = 0.0
    for (i, j), c in cells.items():
        first_order += m(i, j, c)
    for (i, j), c in sorted(cells.items()):
        ascending += m(i, j, c)
    assert first_order != ascending
    k_ahead = int(sector_of_angle(0.0, S))
    assert h[k_ahead] == first_order and np.count_nonzero(h) == 1


# ---------------------------------------------------------------- steering on scans


@pytest.mark.parametrize("target", [0.0, 0.3, -1.2, 2.9, -PI, 1.0e-3])
def test_clear_scan_steers_at_target(target):
    # No returns -> every sector free -> one valley over the circle -> steer = target exactly.
    res = run(np.full(B, RANGE_MAX), target)
    assert res.steer_rel[0] == target
    assert res.n_valleys[0] == 1
    assert res.free.all()


def wall_scan(dist=1.5, half_span_deg=60.0):
    r = np.full(B, RANGE_MAX)
    m = np.abs(BEAMS) <= np.deg2rad(half_span_deg) + 1e-9
    r[m] = dist / np.cos(BEAMS[m])  # straight wall x = dist in the robot frame
    return r


def test_wall_ahead_steers_to_a_free_side():
    res = run(wall_scan(), 0.0)
    s = res.steer_rel[0]
    # The wall covers +-60 deg, so a free direction must lie beyond it.
    assert np.isfinite(s)
    assert abs(s) > np.deg2rad(60.0)
    kc = res.k_c[0]
    # k_c may be a half-integer: both neighbouring sectors must then be free.
    for k in {int(np.floor(kc)), int(np.ceil(kc))}:
        assert res.h_smooth[0, k % 180] < REPORT["valley_threshold"]
    # Straight ahead is blocked, and the obstacle density there is high.
    assert not res.free[0, 45]
    assert obstacle_density_ahead(res.h_smooth, 180)[0] > REPORT["valley_threshold"]


def test_ring_fully_blocked_gives_nan():
    # Every beam hits at 1 m: every smoothed sector is above the threshold -> no valley.
    res = run(np.full(B, 1.0), 0.4)
    assert np.isnan(res.steer_rel[0])
    assert np.isnan(res.k_c[0])
    assert res.valley_lo[0] == -1 and res.valley_hi[0] == -1
    assert res.n_valleys[0] == 0
    assert not res.free.any()


# ---------------------------------------------------------------- steering on histograms


def test_narrow_valley_steers_at_centre():
    # S = 36 (alpha = 10 deg); free sectors 10..13 (4 <= s_max = 6): centre k_c = 11.5,
    # theta = (11.5 - 9) * 10 deg = 25 deg.
    res = steer(hist_from_free(range(10, 14), 36), 20, s_max=6)
    assert res.valley_lo[0] == 10 and res.valley_hi[0] == 13
    assert res.k_c[0] == 11.5
    assert res.steer_rel[0] == pytest.approx(np.deg2rad(25.0))


def test_narrow_valley_target_inside_still_centre():
    # Narrow valley: k_c is the centre even when the target sector is free.
    res = steer(hist_from_free(range(10, 14), 36), 10, s_max=6)
    assert res.k_c[0] == 11.5


@pytest.mark.parametrize(
    ("target", "k_c"),
    [
        (5, 13.0),  # k_n = lo = 10, k_f = 10 + 6 = 16 inside -> k_c = 13 = k_n + s_max/2
        (33, 27.0),  # k_n = hi = 30, k_f = 36 outside -> 30 - 6 = 24 -> k_c = 27 = k_n - s_max/2
        (11, 13.0),  # inside but 1 < 3 from lo: clamped to lo + s_max/2
        (29, 27.0),  # inside but 1 < 3 from hi: clamped to hi - s_max/2
    ],
)
def test_wide_valley_near_border(target, k_c):
    res = steer(hist_from_free(range(10, 31), 36), target, s_max=6)
    assert res.valley_lo[0] == 10 and res.valley_hi[0] == 30
    assert res.k_c[0] == k_c
    assert res.steer_rel[0] == pytest.approx(angle_of_sector(k_c, 36))


def test_wide_valley_target_deep_inside_is_exact():
    # Target 20 is >= 3 sectors from both borders 10 and 30 -> steer = target exactly.
    S = 36
    tgt = angle_of_sector(20, S) + 0.03  # not a sector centre: exactness is visible
    res = select_steering(hist_from_free(range(10, 31), S), [tgt], [1.0], [6])
    assert res.steer_rel[0] == tgt
    assert res.k_c[0] == 20


def test_valley_wrapping_around_sector_zero():
    S = 36
    h = hist_from_free(list(range(30, 36)) + list(range(0, 4)), S)  # 30..35,0..3: 10 sectors
    # Target 20: nearest free sector is 30 (distance 10 vs 17 to sector 3); wide (10 > 4):
    # k_c = 30 + 2 = 32.
    res = steer(h, 20, s_max=4)
    assert (res.valley_lo[0], res.valley_hi[0]) == (30, 3)
    assert res.n_valleys[0] == 1
    assert res.k_c[0] == 32
    # Target 2 (unwrapped 38): inside, 1 from the border 3 (= 39) -> clamped to 37 = sector 1.
    assert steer(h, 2, s_max=4).k_c[0] == 1
    # Target 10: nearest free is 3 (distance 7 vs 16) -> hi border -> 3 - 2 = 1.
    assert steer(h, 10, s_max=4).k_c[0] == 1
    # Target 35: deep enough (5 and 4 from the borders) -> exact.
    r35 = steer(h, 35, s_max=4)
    assert r35.k_c[0] == 35 and r35.steer_rel[0] == angle_of_sector(35, S)
    # Narrow wrapping valley 34,35,0,1 with s_max = 10: centre (34 + 37)/2 = 35.5,
    # theta = (35.5 - 9) * 10 deg = 265 deg -> -95 deg.
    rn = steer(hist_from_free([34, 35, 0, 1], S), 9, s_max=10)
    assert (rn.valley_lo[0], rn.valley_hi[0]) == (34, 1)
    assert rn.k_c[0] == 35.5
    assert rn.steer_rel[0] == pytest.approx(np.deg2rad(-95.0))


def test_tie_goes_to_lower_sector():
    # Free sectors 5 and 15 (single-sector valleys), target 10: both 5 away -> lower index 5.
    res = steer(hist_from_free([5, 15], 36), 10, s_max=4)
    assert res.k_c[0] == 5
    assert res.n_valleys[0] == 2


def test_obstacle_density_ahead_picks_sector_s_over_4():
    h = np.arange(2 * 36, dtype=float).reshape(2, 36)
    np.testing.assert_array_equal(obstacle_density_ahead(h, 36), h[:, 9])
    # S = 10: S/4 = 2.5 rounds (half up) to sector 3, the sector containing angle 0.
    h10 = np.arange(10, dtype=float)[None]
    assert obstacle_density_ahead(h10, 10)[0] == 3.0
    assert sector_of_angle(0.0, 10) == 3


# ---------------------------------------------------------------- properties


def in_valley(k, lo, hi, S):
    return (k - lo) % S <= (hi - lo) % S


@st.composite
def histogram_cases(draw):
    n = draw(st.integers(1, 5))
    S = draw(st.sampled_from([4, 7, 12, 36, 90]))
    levels = st.sampled_from([0.0, 0.5, 1.0, 3.0, 10.0])
    h = draw(hnp.arrays(np.float64, (n, S), elements=levels))
    thr = draw(hnp.arrays(np.float64, (n,), elements=st.sampled_from([0.0, 0.7, 2.0, 20.0])))
    tgt = draw(hnp.arrays(np.float64, (n,), elements=st.floats(-PI, PI - 1e-9)))
    smax = draw(hnp.arrays(np.int64, (n,), elements=st.integers(1, 12)))
    return h, tgt, thr, smax


@settings(max_examples=200, deadline=None)
@given(histogram_cases())
def test_steering_properties(case):
    h, tgt, thr, smax = case
    n, S = h.shape
    res = select_steering(h, tgt, thr, smax)
    for f in (res.steer_rel, res.valley_lo, res.valley_hi, res.k_target, res.k_c, res.n_valleys):
        assert f.shape == (n,)
    assert res.free.shape == (n, S)
    any_free = res.free.any(axis=1)
    np.testing.assert_array_equal(np.isnan(res.steer_rel), ~any_free)
    for i in range(n):
        if not any_free[i]:
            continue
        lo, hi = res.valley_lo[i], res.valley_hi[i]
        # The chosen valley is a run of free sectors ...
        members = [k for k in range(S) if in_valley(k, lo, hi, S)]
        assert all(res.free[i, k] for k in members)
        # ... that is maximal (bounded by blocked sectors unless it is the whole circle).
        if len(members) < S:
            assert not res.free[i, (lo - 1) % S] and not res.free[i, (hi + 1) % S]
        # The steering direction lies in a free sector of that valley.
        ks = sector_of_angle(res.steer_rel[i], S)
        assert res.free[i, ks] and in_valley(ks, lo, hi, S)
        assert 0 <= res.k_c[i] < S
        if res.free.all(axis=1)[i]:
            assert res.steer_rel[i] == tgt[i]


@st.composite
def scan_cases(draw):
    n = draw(st.integers(1, 4))
    nb = draw(st.integers(1, 60))
    ranges = draw(hnp.arrays(np.float64, (n, nb), elements=st.floats(0.0, 9.0, allow_nan=False)))
    angles = draw(hnp.arrays(np.float64, (nb,), elements=st.floats(-PI, PI - 1e-9)))
    lane_f = lambda lo, hi: hnp.arrays(np.float64, (n,), elements=st.floats(lo, hi))  # noqa: E731
    return dict(
        ranges=ranges,
        angles_rel=angles,
        target_rel=draw(lane_f(-PI, PI - 1e-9)),
        range_max_m=draw(lane_f(1.0, 8.0)),
        a=draw(lane_f(0.5, 10.0)),
        d_max_m=draw(lane_f(0.5, 7.0)),
        cell_size_m=draw(lane_f(0.05, 0.5)),
        sectors=draw(st.sampled_from([8, 36, 72])),
        smoothing_window=draw(hnp.arrays(np.int64, (n,), elements=st.integers(0, 6))),
        valley_threshold=draw(lane_f(0.0, 5.0)),
        s_max=draw(hnp.arrays(np.int64, (n,), elements=st.integers(1, 12))),
    )


def _lane_kwargs(kw, i):
    out = {}
    for key, v in kw.items():
        if key in ("angles_rel", "sectors"):
            out[key] = v
        else:
            out[key] = v[i : i + 1]
    return out


@settings(max_examples=100, deadline=None)
@given(scan_cases())
def test_vfh_step_batch_equals_single_lanes(kw):
    res = vfh_step(kw["ranges"], kw["angles_rel"], kw["target_rel"], **_rest(kw))
    n, S = kw["ranges"].shape[0], kw["sectors"]
    assert res.h.shape == res.h_smooth.shape == res.free.shape == (n, S)
    assert res.steer_rel.shape == res.k_c.shape == (n,)
    np.testing.assert_array_equal(np.isnan(res.steer_rel), ~res.free.any(axis=1))
    assert np.all(res.h >= 0.0)
    for i in range(n):
        one = _lane_kwargs(kw, i)
        single = vfh_step(one["ranges"], one["angles_rel"], one["target_rel"], **_rest(one))
        for name, a, b in zip(res._fields, res, single, strict=True):
            np.testing.assert_array_equal(a[i], b[0], err_msg=name)


def _rest(kw):
    return {k: v for k, v in kw.items() if k not in ("ranges", "angles_rel", "target_rel")}
