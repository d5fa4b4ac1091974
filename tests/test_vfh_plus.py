"""VFH+ (vfh.variant = "vfh_plus", purevfh.sim.avoid.vfh_plus and its kernel): each step on
hand-derived cases, the kernel's functions equal to the reference's bit for bit, the single-robot
object over a sequence, both engines on the seed scenarios, and the config's refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.kernels.avoid import vfh_plus as kp
from purevfh.model import algorithms
from purevfh.model.errors import ConfigError
from purevfh.sim.avoid import vfh_plus as vp

from .conftest import SEED_CONFIG, make_config

S = 180
DEG = math.pi / 180.0


def density(r, theta, rs=0.2, dmin=0.05, dmax=2.0, S=S):
    """The reference polar density of one lane's readings."""
    r = np.atleast_1d(np.asarray(r, dtype=float))
    th = np.broadcast_to(np.asarray(theta, dtype=float), r.shape)
    return vp.polar_density(r[None, :], th, np.inf, dmin, dmax, rs, S)[0]


def free_between(lo_k, hi_k, S=S):
    f = np.zeros((1, S), dtype=bool)
    f[0, lo_k:hi_k + 1] = True
    return f


def select(free, target, prev=0.0, nr=0.8, w=(5.0, 2.0, 2.0)):
    return float(vp.select_direction(free, target, prev, nr, *w)[0])


# ------------------------------------------------------------------ sectors, density


def test_sector_centres_and_sector_of():
    # MATLAB's linspace(-pi + pi/N, pi - pi/N, N); for N = 4 the centres are -3pi/4 .. 3pi/4
    np.testing.assert_allclose(vp.sector_centres(4), [-3 * math.pi / 4, -math.pi / 4,
                                                      math.pi / 4, 3 * math.pi / 4], atol=1e-15)
    np.testing.assert_allclose(vp.sector_centres(S), np.linspace(-math.pi + math.pi / S,
                                                                 math.pi - math.pi / S, S),
                               atol=1e-14)
    # (0 + pi) / (pi / 2) = 2 exactly: the heading is in the sector whose lower edge it is
    assert int(vp.sector_of(0.0, 4)) == 2 and kp.sector_of(0.0, 4) == 2
    assert int(vp.sector_of(-math.pi, S)) == 0 and int(vp.sector_of(math.pi - 1e-12, S)) == S - 1


def test_a_reading_dead_ahead_blocks_the_sectors_within_its_enlargement():
    # r = 1 m, R + S = 0.2 m: half-angle asin(0.2) = 11.54 deg; the 2-deg sectors centred at
    # +-1, +-3, ..., +-11 deg lie within it (12 sectors, k = 84..95), each gets d_max - r = 1
    h = density(1.0, 0.0)
    expect = np.zeros(S)
    expect[84:96] = 1.0
    np.testing.assert_array_equal(h, expect)
    assert math.asin(0.2) / DEG == pytest.approx(11.537, abs=1e-3)


def test_the_enlargement_is_clipped_at_a_ratio_of_one_and_limits_drop_readings():
    # r = 0.15 m < R + S = 0.2 m: asin(1) = pi/2, the 90 sectors of the front half (centres
    # within +-89 deg), weight 2 - 0.15 = 1.85
    h = density(0.15, 0.0)
    assert np.count_nonzero(h) == 90 and np.all(h[45:135] == 1.85)
    # outside the distance limits (0.05, 2) m nothing counts; at d_max the weight is 0
    assert not density([0.04, 2.5], [0.0, 0.0]).any()
    assert not density(2.0, 0.0).any()
    # readings add up per sector (two readings at the same place: twice the weight)
    np.testing.assert_array_equal(density([1.0, 1.0], [0.0, 0.0]), 2 * density(1.0, 0.0))


# ------------------------------------------------------------------ binary, masked


def test_hysteresis_keeps_the_previous_state_between_the_thresholds():
    h = np.array([[11.0, 5.0, 2.0, 10.0, 3.0]])
    # above 10 blocked, below 3 free, in [3, 10] the previous state
    was_free = vp.binary_histogram(h, np.zeros((1, 5), dtype=bool), 3.0, 10.0)
    was_blocked = vp.binary_histogram(h, np.ones((1, 5), dtype=bool), 3.0, 10.0)
    assert was_free.tolist() == [[True, False, False, False, False]]
    assert was_blocked.tolist() == [[True, True, False, True, True]]
    out = np.zeros(5, dtype=bool)
    kp.binary_histogram(h[0], 5, 3.0, 10.0, out)
    assert out.tolist() == was_free[0].tolist()


def test_a_reading_inside_a_turning_circle_masks_that_side():
    # R_min = 0.1, R + S = 0.2: a reading blocks a side within 0.3 m of (0, +-0.1). At 90 deg,
    # r = 0.35 it is 0.25 m from the left centre and 0.45 m from the right one: phi_l = pi/2,
    # phi_r = c_0 (none: MATLAB's first centre), so the sectors centred at or below 90 deg stay
    # free (k = 0..134; the bound itself would stay free too, tests/test_vfh_plus_matlab.py)
    c = vp.sector_centres(S)
    r = np.array([[0.35]])
    th = np.array([math.pi / 2])
    valid = vp.valid_readings(r, np.inf, 0.05, 2.0)
    phi_l, phi_r = vp.turning_limits(r, th, valid, 0.1, 0.2, S)
    assert phi_l[0] == math.pi / 2 and phi_r[0] == c[0]
    free = vp.masked_free(np.zeros((1, S), dtype=bool), phi_l, phi_r)
    assert free[0].tolist() == [k <= 134 for k in range(S)]
    # the same reading 1 m away is outside both circles; mirrored, it masks the right side
    far = vp.turning_limits(np.array([[1.0]]), th, np.array([[True]]), 0.1, 0.2, S)
    assert (far[0][0], far[1][0]) == (c[-1], c[0])
    right = vp.turning_limits(r, -th, valid, 0.1, 0.2, S)
    assert (right[0][0], right[1][0]) == (c[-1], -math.pi / 2)
    got = kp.turning_limits(r[0], th, np.cos(th), np.sin(th), 1, np.inf, 0.05, 2.0, 0.1, 0.2, S)
    assert got == (math.pi / 2, c[0])
    # scan order: the first left-blocking and the last right-blocking reading (for ascending
    # angles the ones nearest the heading): readings at 0.2 m, 60 then 30 deg -> phi_l = 60 deg
    r2, th2 = np.array([[0.2, 0.2]]), np.array([math.pi / 3, math.pi / 6])
    lim = vp.turning_limits(r2, th2, np.ones((1, 2), bool), 0.1, 0.2, S)
    assert lim[0][0] == math.pi / 3
    assert kp.turning_limits(r2[0], th2, np.cos(th2), np.sin(th2), 2, np.inf, 0.05, 2.0, 0.1,
                             0.2, S)[0] == math.pi / 3


# ------------------------------------------------------------------ direction selection


def test_a_free_target_wins_in_free_space():
    # all free: target 0.5 costs 2 |0.5| + 2 |0.5| = 2, the heading 0 costs 5 |0.5| = 2.5
    assert select(np.ones((1, S), dtype=bool), 0.5) == 0.5


def test_a_narrow_run_gives_its_bisector():
    # free k = 95..104 (centres 11..29 deg): width 18 deg < 0.8 rad, bisector 20 deg; the
    # target (-0.5 rad), the heading (k = 90) and the previous direction 0 are blocked
    assert select(free_between(95, 104), -0.5) == pytest.approx(20 * DEG, abs=1e-12)


def test_a_wide_run_gives_its_edges_moved_inward():
    # free k = 100..144 (centres 21..109 deg, width 88 deg > 0.8 rad): candidates 21 deg + 0.4
    # and 109 deg - 0.4; target -1 rad: 5 * 1.767 + 4 * 0.767 = 11.9 < 18.5 -> the low edge;
    # target 2.5 rad (blocked): 5 * 1.734 + 4 * 0.767 = 11.7 > 5 * 0.998 + 4 * 1.502 = 11.0
    free = free_between(100, 144)
    assert select(free, -1.0) == pytest.approx(21 * DEG + 0.4, abs=1e-12)
    assert select(free, 2.5) == pytest.approx(109 * DEG - 0.4, abs=1e-12)
    # a narrower threshold moves the edges less: 0.2 rad
    assert select(free, -1.0, nr=0.4) == pytest.approx(21 * DEG + 0.2, abs=1e-12)


def test_ties_go_to_the_smallest_angle_and_nothing_free_is_nan():
    # zero weights: every candidate costs 0. S = 4, free k = 1..3 (one run, width pi): the
    # edges -pi/4 + 0.4 and 3pi/4 - 0.4, the target 0.3 and the heading 0 (both k = 2):
    # the smallest angle is -pi/4 + 0.4
    free = np.array([[False, True, True, True]])
    assert select(free, 0.3, w=(0.0, 0.0, 0.0)) == -math.pi / 4 + 0.4
    assert math.isnan(select(np.zeros((1, S), dtype=bool), 0.0))


# ------------------------------------------------------------------ kernel = reference


def test_the_kernel_stages_equal_the_reference_bit_for_bit():
    rng = np.random.default_rng(5)
    n, nb = 40, 90
    angles = -math.pi + 2.0 * math.pi * np.arange(nb) / nb
    ranges = rng.uniform(0.0, 3.0, (n, nb))
    ranges[rng.random((n, nb)) < 0.3] = 6.0  # no return
    lane = {k: rng.uniform(lo, hi, n) for k, (lo, hi) in dict(
        radius_m=(0.05, 0.3), distance_min_m=(0.0, 0.2), distance_max_m=(1.0, 3.0),
        safety_distance_m=(0.0, 0.2), min_turning_radius_m=(0.0, 0.5),
        threshold_low=(0.0, 3.0), narrow_opening_rad=(0.2, 1.5), target_weight=(0.0, 5.0),
        current_weight=(0.0, 3.0), previous_weight=(0.0, 3.0)).items()}
    lane["threshold_high"] = lane["threshold_low"] + rng.uniform(0.0, 8.0, n)
    rmax = np.full(n, 6.0)
    target = rng.uniform(-math.pi, math.pi, n)
    prev = np.where(rng.random(n) < 0.3, 0.0, rng.uniform(-math.pi, math.pi, n))
    blocked_prev = rng.random((n, S)) < 0.2
    ref = vp.vfh_plus_step(ranges, angles, target, prev, blocked_prev, sectors=S,
                           range_max_m=rmax, **lane)
    steer, h = np.empty(n), np.empty((n, S))
    blocked, free = np.empty((n, S), dtype=bool), np.empty((n, S), dtype=bool)
    # the kernel takes the same parameters under the same names (one spelling, issue 23)
    kp.vfh_plus_batch(ranges, angles, np.cos(angles), np.sin(angles), target, prev,
                      blocked_prev, S, range_max_m=rmax, **lane, steer=steer, h=h,
                      blocked=blocked, free=free)
    np.testing.assert_array_equal(h, ref.h)
    np.testing.assert_array_equal(blocked, ref.blocked)
    np.testing.assert_array_equal(free, ref.free)
    np.testing.assert_array_equal(steer, ref.steer_rel)  # NaN where nothing is free
    # the cases are not trivial: some lanes blocked everywhere, some steering off the target
    assert np.isnan(steer).any() and np.isfinite(steer).sum() >= n // 2
    assert np.any(np.abs(steer[np.isfinite(steer)] - target[np.isfinite(steer)]) > 0.1)


@pytest.mark.parametrize("S", [3, 4, 8, 72, 180, 361])
def test_the_kernel_density_tests_only_nearby_sectors_and_still_equals_the_reference(S):
    """kp.polar_density tests only the sectors near a reading's angle (kp._enlarged): readings
    on the edges where that shortcut could go wrong - exactly at sector centres and at the
    centre +- the enlargement (the test's boundary), at +-pi (the wrap), enlargements up to
    asin(1 - EPS) ~ pi/2 (q capped) and S so small that the range covers the circle - give the
    reference's histogram bit for bit (the reference tests every sector)."""
    rng = np.random.default_rng(S)
    c = -math.pi + (2.0 * np.arange(S) + 1.0) * (math.pi / S)  # the sector centres
    rs = 0.3
    r = rng.uniform(0.3, 2.0, 400)  # q = rs / r up to 1: enlargements up to ~pi / 2
    enl = np.arcsin(np.minimum(rs / r, 1.0 - kp.EPS))
    pick = rng.integers(0, S, 400)
    th = np.concatenate([
        c[pick[:100]],  # on a centre
        c[pick[100:200]] + enl[100:200],  # a centre exactly at the enlargement's edge
        c[pick[200:300]] - enl[200:300],
        rng.uniform(-math.pi, math.pi, 60),
        np.full(20, -math.pi), np.full(20, np.nextafter(math.pi, 0.0)),
    ])
    th = (th + math.pi) % (2.0 * math.pi) - math.pi  # beam angles in [-pi, pi)
    r[:3] = [rs, rs * 0.999, 2.0]  # q = 1 and q > 1 (capped at 1 - EPS), the far limit
    h = np.empty(S)
    kp.polar_density(r, th, len(r), np.inf, 0.05, 2.0, rs, S, h)
    np.testing.assert_array_equal(h, density(r, th, rs=rs, S=S))
    assert (h > 0).all() if S <= 8 else (h > 0).sum() > S // 4  # not a vacuous histogram


# ------------------------------------------------------------------ density without libm


@njit
def _approx_error(q):
    """kp.asin_approx(q) - math.asin(q) on a grid (compiled: millions of points)."""
    out = np.empty(q.shape[0])
    for i in range(q.shape[0]):
        out[i] = kp.asin_approx(q[i]) - math.asin(q[i])
    return out


def _bound_on(err):
    """An upper bound of |error| over the grid's interval: the largest sampled |error| plus the
    largest change between neighbours (the error is smooth: its wiggles are ~0.05 wide, the grid
    ~1e-7, so between two points it cannot rise more than that change)."""
    return float(np.abs(err).max() + np.abs(np.diff(err)).max())


def test_the_arcsine_approximation_stays_within_its_stated_bound():
    """kp.asin_approx decides the density's sectors without libm (kp.sure_run), and only its
    bound kp.ASIN_APPROX_ERR_RAD (1e-8 rad) keeps that exact. Checked densely on each branch:
    q in [0, 1/2] (the polynomial; 2^21 intervals), and above 1/2 through t = sqrt((1 - q) / 2)
    in [0, 1/2] (q = 1 - 2 t^2: asin's slope is unbounded at q = 1, the error as a function of t
    is not), plus the cap 1 - EPS and the last 10^5 doubles below it. Measured: ~1.5e-9 on the
    lower branch, ~3.1e-9 on the upper (the identity doubles it); the bound asserted here is
    half the stated one, so the stated bound has a factor >= 2 over grid and interpolation, and
    the edge margin (kp.EDGE_MARGIN_RAD) 100 over the stated bound."""
    lower = np.linspace(0.0, 0.5, 2**21 + 1)
    t = np.linspace(0.0, 0.5, 2**21 + 1)
    upper = 1.0 - 2.0 * t * t
    upper = upper[upper > 0.5]  # q = 1/2 itself is the polynomial's
    near_one = 1.0 - kp.EPS * np.arange(1.0, 1e5)
    b_lower, b_upper = _bound_on(_approx_error(lower)), _bound_on(_approx_error(upper))
    assert b_lower <= kp.ASIN_APPROX_ERR_RAD / 2, b_lower
    assert b_upper <= kp.ASIN_APPROX_ERR_RAD / 2, b_upper
    assert np.abs(_approx_error(near_one)).max() <= kp.ASIN_APPROX_ERR_RAD / 2
    assert abs(kp.asin_approx(1.0 - kp.EPS) - math.asin(1.0 - kp.EPS)) < 1e-15
    # the branches meet at 1/2 (both sides within the bound), tiny q is q itself
    for q in (0.5, np.nextafter(0.5, 1.0)):
        assert abs(kp.asin_approx(q) - math.asin(q)) <= kp.ASIN_APPROX_ERR_RAD / 2
    assert kp.asin_approx(1e-300) == 1e-300 and kp.asin_approx(0.0) == 0.0
    # it is an approximation (not libm again) whose error the grid resolves: ~1e-9, not ~1e-16
    assert 1e-9 < b_lower < 2e-9 and 2.5e-9 < b_upper < 3.5e-9
    assert kp.EDGE_MARGIN_RAD >= 100.0 * kp.ASIN_APPROX_ERR_RAD


def _reference_sectors(th, q, S):
    """The sectors the reference's test passes for one reading (q already capped)."""
    c = vp.sector_centres(S)
    return set(np.flatnonzero(np.abs(vp.wrap(c - th)) <= math.asin(q)).tolist())


def _fallback_sectors(th, q, S):
    """The sectors the edge-testing path (kp._enlarged, libm's arcsine) adds to."""
    h = np.zeros(S)
    kp._enlarged(th, math.asin(q), 1.0, S, h)
    return set(np.flatnonzero(h).tolist())


def _adversarial(S, rng):
    """(theta, q, kind) of one reading each: kind "edge" when its enlargement edge falls on a
    sector centre or within 1e-15 rad of one, "near" within 0.1 % of the decision margin
    (either way: the approximation's error is ~0.3 % of it), "clear" twice the margin off,
    "special" on a centre or at +-pi (for some S and q both edges then fall on centres, e.g.
    q = 1/2: 30 degrees), "plain" at random; q tiny, at 1/2, near 1 and at the cap."""
    c = vp.sector_centres(S)
    qs = [1e-300, 1e-12, 1e-3, 0.2, 0.5, float(np.nextafter(0.5, 1.0)), 0.9, 1.0 - 1e-9,
          1.0 - 4 * kp.EPS, 1.0 - kp.EPS]
    m = kp.EDGE_MARGIN_RAD
    offsets = {"edge": [0.0, 1e-15, -1e-15, 4e-16, -4e-16, 2e-16, -2e-16],
               "near": [0.999 * m, -0.999 * m, 1.001 * m, -1.001 * m],
               "clear": [2 * m, -2 * m]}
    out = []
    for q in qs:
        enl = math.asin(q)
        for k in rng.choice(S, size=min(S, 6), replace=False):
            out.append((float(c[k]), q, "edge" if q < 1e-6 else "special"))  # on a centre
            for sign in (1.0, -1.0):
                for kind, ds in offsets.items():
                    for d in ds:
                        th = c[k] + sign * enl + d  # an edge at (or near) centre k
                        if -math.pi <= th <= math.pi:
                            out.append((float(th), q, kind))
        for th in (-math.pi, math.pi, float(np.nextafter(math.pi, 0.0)),
                   float(np.nextafter(-math.pi, 0.0)), 0.0):
            out.append((th, q, "special"))
        out += [(float(th), q, "plain") for th in rng.uniform(-math.pi, math.pi, 20)]
    return out


@pytest.mark.parametrize("S", [3, 4, 5, 7, 8, 72, 179, 180, 361])
def test_a_run_decided_without_libm_is_the_reference_sets_sectors(S):
    """kp.sure_run, when it decides, names exactly the sectors the reference's test passes (and
    that the edge-testing path, kp._enlarged, adds to), on readings built to break it: edges on
    a centre, within 1e-15 rad of one, on either side of the margin, +-pi, q from 1e-300 to the
    cap. An edge within the margin is undecided (libm's arcsine decides it); most edges just
    clear of it, and nearly all random readings, are decided."""
    rng = np.random.default_rng(1000 + S)
    scale = S / (2.0 * math.pi)
    margin = kp.EDGE_MARGIN_RAD * scale
    kinds = ("edge", "near", "clear", "special", "plain")
    count = {(kind, sure): 0 for kind in kinds for sure in (False, True)}
    for th, q, kind in _adversarial(S, rng):
        j0, j1, sure = kp.sure_run(th, q, scale, margin)
        count[kind, sure] += 1
        ref = _reference_sectors(th, q, S)
        assert _fallback_sectors(th, q, S) == ref
        if sure:
            run = [j % S for j in range(j0, j1 + 1)]
            assert len(run) == len(set(run)) and set(run) == ref, (th, q, j0, j1, sorted(ref))
    # an edge on a centre is never decided here; most others are (an edge of a random reading
    # falls within the margin of a centre with probability ~4e-6 S / (2 pi))
    assert count["edge", True] == 0 and count["edge", False] > 100
    assert count["clear", True] > count["clear", False]
    assert count["plain", False] <= 0.05 * count["plain", True]
    if S == 180:  # the headline case: centre k + asin(0.2) is the edge itself
        c = vp.sector_centres(S)
        for k in (0, 45, 90):
            for th in (c[k] + math.asin(0.2), c[k] - math.asin(0.2)):
                assert not kp.sure_run(th, 0.2, scale, margin)[2]
        assert kp.sure_run(0.3, 0.2, scale, margin)[2]


def _edge_readings(S, rs, rng, n=300):
    """Ranges r and angles of readings whose edge asin(rs / r) falls on, or within 1e-15 rad
    of, a sector centre, at +-pi, with q near 1 and at the cap (r <= rs)."""
    c = -math.pi + (2.0 * np.arange(S) + 1.0) * (math.pi / S)
    r = np.concatenate([rng.uniform(rs, 2.0, n - 8), [rs, rs * 0.999, rs * (1 + 1e-12),
                                                      rs * (1 + 4 * kp.EPS), 0.06, 2.0, 1.0,
                                                      rs * 2.0]])
    enl = np.array([math.asin(min(rs / v, 1.0 - kp.EPS)) for v in r])
    k = rng.integers(0, S, r.size)
    d = rng.choice([0.0, 1e-15, -1e-15, 4e-16, -4e-16], r.size)
    sign = rng.choice([1.0, -1.0], r.size)
    th = c[k] + sign * enl + d
    th = np.where(np.abs(th) <= math.pi, th, c[k] - sign * enl - d)
    th[:10] = [-math.pi, math.pi, np.nextafter(math.pi, 0.0), -math.pi, math.pi, 0.0,
               c[0], c[-1], c[0] - 1e-15, c[-1] + 1e-15]
    return r, np.clip(th, -math.pi, math.pi)


@pytest.mark.parametrize("S", [3, 4, 5, 8, 72, 179, 180, 361])
@pytest.mark.parametrize("rs", [0.3, 1e-9])
def test_the_density_equals_the_reference_on_readings_at_the_edges(S, rs):
    """The kernel's density on edge readings (_edge_readings; rs = 1e-9 m: q tiny, every
    enlargement far below a sector) is the reference's bit for bit, readings one at a time
    (each reading's own sectors) and all together (the sums in beam order)."""
    rng = np.random.default_rng(S)
    r, th = _edge_readings(S, rs, rng)
    h = np.empty(S)
    for i in range(r.size):
        kp.polar_density(r[i:i + 1], th[i:i + 1], 1, np.inf, 0.05, 2.0, rs, S, h)
        np.testing.assert_array_equal(h, density(r[i], th[i], rs=rs, S=S), err_msg=str(i))
    kp.polar_density(r, th, r.size, np.inf, 0.05, 2.0, rs, S, h)
    np.testing.assert_array_equal(h, density(r, th, rs=rs, S=S))
    assert h.any()


@st.composite
def _scans(draw):
    """A random scan: S, rs, and readings at random angles or with an edge on a centre (maybe
    a few ulps off), ranges from below rs (capped) to beyond the distance limits, some NaN."""
    S = draw(st.integers(3, 361))
    rs = draw(st.sampled_from([0.0, 1e-9, 0.05, 0.367, 1.0]) | st.floats(1e-6, 1.5))
    c = -math.pi + (2.0 * np.arange(S) + 1.0) * (math.pi / S)
    n = draw(st.integers(1, 40))
    r, th = [], []
    for _ in range(n):
        ri = draw(st.sampled_from([math.nan, 0.04, rs, 2.0, 3.0]) | st.floats(0.0, 2.5))
        if draw(st.booleans()) and rs > 0.0 and ri > 0.0 and not math.isnan(ri):
            enl = math.asin(min(rs / ri, 1.0 - kp.EPS))
            k = draw(st.integers(0, S - 1))
            a = c[k] + draw(st.sampled_from([1.0, -1.0])) * enl
            for _ in range(draw(st.integers(-3, 3)) % 4):
                a = float(np.nextafter(a, draw(st.sampled_from([math.inf, -math.inf]))))
            a = min(max(a, -math.pi), math.pi)
        else:
            a = draw(st.sampled_from([-math.pi, math.pi, 0.0]) | st.floats(-math.pi, math.pi))
        r.append(ri)
        th.append(a)
    return S, rs, np.array(r), np.array(th)


@settings(max_examples=200, deadline=None)
@given(_scans())
def test_the_density_equals_the_reference_on_random_scans(scan):
    """Property: the kernel's density is the reference's bit for bit on any scan (random S,
    rs including 0, the primary histogram, readings with edges on sector centres)."""
    S, rs, r, th = scan
    h = np.empty(S)
    kp.polar_density(r, th, r.size, np.inf, 0.05, 2.0, rs, S, h)
    np.testing.assert_array_equal(h, density(r, th, rs=rs, S=S))


# ------------------------------------------------------------------ single robot


def test_the_single_robot_object_keeps_its_histogram_and_direction_between_calls():
    obj = vp.VFHPlus()  # MATLAB's defaults: R = S = R_min = 0.1 m, thresholds (3, 10)
    ahead = np.zeros(11)
    # 11 readings at 1 m dead ahead: density 11 > 10 in k = 84..95 (13 deg = 0.2269 rad is
    # the first free centre each side); the edges of the one wide free run are +-(13 deg + 0.4)
    s1 = obj(np.ones(11), ahead, 0.0)
    assert abs(s1) == pytest.approx(13 * DEG + 0.4, abs=1e-12)
    assert np.flatnonzero(obj.blocked).tolist() == list(range(84, 96))
    # 5 readings: density 5, between the thresholds: still blocked, the same side again (the
    # previous-direction term now prefers it)
    s2 = obj(np.ones(5), ahead[:5], 0.0)
    assert s2 == s1 and obj.previous_direction == s1
    # 2 readings: density 2 < 3 frees them; the target 0 is free again
    assert obj(np.ones(2), ahead[:2], 0.0) == 0.0
    # after reset the histogram starts free, so density 5 leaves the target free
    obj(np.ones(11), ahead, 0.0)
    obj.reset()
    assert obj.previous_direction == 0.0 and not obj.blocked.any()
    assert obj(np.ones(5), ahead[:5], 0.0) == 0.0
    # surrounded at 0.15 m (enlarged to +-90 deg, 6 x 1.85 = 11.1 per reading direction):
    # nothing free -> NaN, and the previous direction resets to 0
    obj.previous_direction = 1.0
    ring = np.repeat([0.0, math.pi / 2, -math.pi, -math.pi / 2], 6)
    assert math.isnan(obj(np.full(ring.size, 0.15), ring, 0.0))
    assert obj.previous_direction == 0.0
    with pytest.raises(ValueError, match="vfh_plus.threshold_low: must be <="):
        vp.VFHPlus(**{"vfh_plus.threshold_low": 10.0, "vfh_plus.threshold_high": 3.0})
    with pytest.raises(KeyError, match="distance_limits"):
        vp.VFHPlus(distance_limits=(0.05, 2.0))  # MATLAB's spelling: the schema's names only


# ------------------------------------------------------------------ both engines, config


def test_both_engines_agree_with_vfh_plus_on_the_seed_scenarios(seed_specs):
    from purevfh.engine.batching import make_batch
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.sim.simulate import simulate_reference

    from .test_algorithms import _with
    from .test_kernels import assert_engines_agree

    specs = [_with(s, **{"vfh.variant": "vfh_plus", "sim.max_time_s": 12.0})
             for s in seed_specs if s.params["scenario.layout"] != "open"]
    assert len(specs) == 8  # 4 paths x the static and dynamic layouts
    b = make_batch(specs)
    ref, fast = simulate_reference(b), simulate_numba(b)
    assert_engines_agree(ref, fast, recovery=False)
    # VFH+ steered away from the target somewhere (the variant is in use, not a no-op)
    assert np.nanmax(np.abs(ref.traj["steer"] - ref.traj["target"])) > 0.3


def test_thresholds_out_of_order_are_refused_naming_the_key():
    from purevfh.study import space

    cfg = make_config(vfh_plus={"threshold_low": 12.0})
    with pytest.raises(ConfigError) as e:
        space.expand(cfg)
    msg = str(e.value)
    assert "vfh_plus.threshold_low: must be <= vfh_plus.threshold_high = 10" in msg
    assert "closest valid value 10" in msg and "\n" not in msg
    with pytest.raises(ConfigError, match="vfh_plus.distance_min_m: must be <"):
        space.expand(make_config(vfh_plus={"distance_min_m": 3.0}))


@pytest.mark.parametrize("setting,needle", [
    ("vfh.variant=vfhplus", "vfh.variant: unknown variant 'vfhplus' (did you mean vfh_plus?)"),
    ("vfh_plus.threshold_low=11", "vfh_plus.threshold_low: must be <= vfh_plus.threshold_high"),
])
def test_the_cli_refuses_bad_vfh_plus_settings_in_one_line(setting, needle):
    r = CliRunner().invoke(app, ["run", str(SEED_CONFIG), "--set", setting])
    assert r.exit_code == 2, r.output
    assert len(r.output.strip().splitlines()) == 1 and needle in r.output, r.output
    assert "Traceback" not in r.output


def test_the_loop_gets_density_ahead_and_a_histogram_in_the_report_sector_order():
    from purevfh.sim.avoid import avoidance
    from purevfh.study import config

    p = {k: np.array([v.default]) for k, v in config.PARAMS.items() if v.kind is float}
    p["robot.radius_m"] = np.array([0.1])  # R + S = 0.2 m as in the hand-derived case
    p["vfh.variant"] = np.array([algorithms.code("vfh.variant", "vfh_plus")])
    out = avoidance.avoid(avoidance.AvoidInputs(
        np.array([[1.0]]), np.array([0.0]), np.array([np.nan]),
        avoidance.AvoidState(np.array([0.0]), np.zeros((1, S), dtype=bool))),
        p, np.array([0.0]), S)
    steer, ahead, hist = out.steer_rel, out.density_ahead, out.hist
    prev, blocked = out.state
    # one reading at 1 m dead ahead: VFH+ sectors 84..95 hold 1 (the heading's sector 90 too);
    # rolled by S/4 they are the report's sectors 39..50, around its straight-ahead sector 45
    assert ahead[0] == 1.0 and np.flatnonzero(hist[0]).tolist() == list(range(39, 51))
    assert not blocked.any() and prev[0] == steer[0] == 0.0  # 1 < 3: free, target ahead
