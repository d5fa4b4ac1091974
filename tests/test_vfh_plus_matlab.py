"""VFH+ against MATLAB controllerVFH's semantics (issue 25): a naive oracle written from the
semantics (plain loops, one sector at a time), the issue's five numbered cases and the
``R + S_d = 0`` case each with MATLAB's value, the recorded MATLAB output of
hubernikus/fast_obstacle_avoidance ``comparison/test_vfh_python_matlab.py`` (commit
4c4f84ec9abf63e8f1250ceb62c727187daebf1a), and random scans on which the oracle, the NumPy
reference and the numba kernel agree on every scan, NaN exactly where the oracle is NaN.

The semantics (docs/vfh_plus.md, the module docstring of purevfh.sim.avoid.vfh_plus):
enlargement ``asin(min(rs / r, 1 - eps))``; ``rs = 0``: the primary histogram (``histc`` over
the sector centres); the turning mask with ``theta <= 0`` right, ``theta >= 0`` left, the first
left / last right blocking reading in scan order and bounds that stay free; runs not wrapping
around +-pi; a candidate free when every nearest sector (within ``sqrt(eps)``) is free; cost
``(...) / 3 * total`` with ``sqrt(eps)`` ties to the smallest angle; NaN when nothing is free.

Before this change purevfh gave, on the cases below (run on the tree at c0055f8): case 1 0.0,
case 2 3.1402, case 3 -1.9882, case 4 -0.4175, case 5 0.0, ``rs = 0`` 0.0 (density
identically 0) -- the issue's purevfh numbers where it gives them."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest

from purevfh.kernels.avoid import vfh_plus as kp
from purevfh.sim.avoid import vfh_plus as vp

EPS = 2.220446049250313e-16  # float64 eps, MATLAB's eps
TOL = math.sqrt(EPS)
DEG = math.pi / 180.0


# ------------------------------------------------------------------ the naive oracle


def _wrap(a):
    """[-pi, pi) by one 2 pi, as the implementation's wrap (inputs within [-3 pi, 3 pi))."""
    if a >= math.pi:
        return a - 2.0 * math.pi
    if a < -math.pi:
        return a + 2.0 * math.pi
    return a


def oracle(ranges, angles, target, prev, blocked_prev, p):
    """One controllerVFH step straight from the semantics: (steering direction or NaN, the
    binary histogram after the step). ``p`` holds the dotted parameter names of
    vp.DEFAULTS."""
    S = int(p["vfh.sectors"])
    c = [-math.pi + (2.0 * k + 1.0) * (math.pi / S) for k in range(S)]
    rs = p["robot.radius_m"] + p["vfh_plus.safety_distance_m"]
    dmin, dmax = p["vfh_plus.distance_min_m"], p["vfh_plus.distance_max_m"]
    cos_b, sin_b = np.cos(np.asarray(angles, float)), np.sin(np.asarray(angles, float))
    readings = [(float(r), float(th), float(cb), float(sb))
                for r, th, cb, sb in zip(ranges, angles, cos_b, sin_b, strict=True)
                if r < p["sensor.range_max_m"] and dmin <= r <= dmax]
    # 1. polar obstacle density
    h = [0.0] * S
    for r, th, _, _ in readings:
        if rs == 0.0:  # the primary histogram: c_k <= theta < c_(k+1); outside: no sector
            k = None
            for j in range(S):
                if c[j] <= th:
                    k = j
            if k is not None and th <= c[S - 1]:
                h[k] += dmax - r
            continue
        q = rs / r
        if q >= 1.0:
            q = 1.0 - EPS
        enl = math.asin(q)
        for k in range(S):
            if abs(_wrap(c[k] - th)) <= enl:
                h[k] += dmax - r
    # 2. binary histogram with hysteresis
    blocked = []
    for k in range(S):
        if h[k] > p["vfh_plus.threshold_high"]:
            blocked.append(True)
        elif h[k] < p["vfh_plus.threshold_low"]:
            blocked.append(False)
        else:
            blocked.append(bool(blocked_prev[k]))
    # 3. masked histogram: the turning circles
    rmin = p["vfh_plus.min_turning_radius_m"]
    reach = rmin + rs
    phi_l, phi_r, seen_l = c[S - 1], c[0], False
    for r, th, cb, sb in readings:
        x, y = r * cb, r * sb
        if th >= 0.0 and not seen_l and math.sqrt(x * x + (y - rmin) * (y - rmin)) < reach:
            phi_l, seen_l = th, True
        if th <= 0.0 and math.sqrt(x * x + (y + rmin) * (y + rmin)) < reach:
            phi_r = th  # the last one in scan order
    free = [not blocked[k] and phi_r <= c[k] <= phi_l for k in range(S)]
    if not any(free):
        return math.nan, blocked
    # 4. candidates: runs in index order (no wrap), then target, heading, previous
    nr = p["vfh_plus.narrow_opening_rad"]
    cands = []
    k = 0
    while k < S:
        if free[k]:
            j = k
            while j + 1 < S and free[j + 1]:
                j += 1
            lo, hi = c[k], c[j]
            if (j - k) * (2.0 * math.pi / S) < nr:
                cands.append(lo + (hi - lo) * 0.5)
            else:
                cands += [lo + nr * 0.5, hi - nr * 0.5]
            k = j + 1
        else:
            k += 1
    t, pv = _wrap(target), _wrap(prev)
    cands += [t, 0.0, pv]

    def counts(a):
        d = [abs(_wrap(c[k] - a)) for k in range(S)]
        m = min(d)
        return all(free[k] for k in range(S) if d[k] - m < TOL)

    tw, cw, pw = (p["vfh_plus.target_weight"], p["vfh_plus.current_weight"],
                  p["vfh_plus.previous_weight"])

    def cost(a):
        return ((tw * abs(_wrap(a - t)) + cw * abs(_wrap(a - 0.0)) + pw * abs(_wrap(a - pv)))
                / 3.0) * ((tw + cw) + pw)

    ok = [a for a in cands if counts(a)]
    if not ok:
        return math.nan, blocked
    best = min(cost(a) for a in ok)
    return min(a for a in ok if cost(a) - best < TOL), blocked


def params(**over):
    return {**vp.DEFAULTS, **over}


def engines(ranges, angles, target, prev, blocked_prev, p):
    """(NumPy reference, numba kernel) steering direction and binary histogram for one scan."""
    S = int(p["vfh.sectors"])
    r = np.asarray(ranges, float)[None, :]
    th = np.asarray(angles, float)
    ref = vp.vfh_plus_step(r, th, np.array([target]), np.array([prev]),
                           np.asarray(blocked_prev, bool)[None, :], sectors=S,
                           range_max_m=p["sensor.range_max_m"], radius_m=p["robot.radius_m"],
                           **{k: p[f"vfh_plus.{k}"] for k in vp.PARAMS})
    lane = {k: np.array([float(p[f"vfh_plus.{k}"])]) for k in vp.PARAMS}
    steer, h = np.empty(1), np.empty((1, S))
    blocked, free = np.empty((1, S), dtype=bool), np.empty((1, S), dtype=bool)
    kp.vfh_plus_batch(r, th, np.cos(th), np.sin(th), np.array([target]), np.array([prev]),
                      np.asarray(blocked_prev, bool)[None, :], S,
                      range_max_m=np.array([float(p["sensor.range_max_m"])]),
                      radius_m=np.array([float(p["robot.radius_m"])]), **lane, steer=steer,
                      h=h, blocked=blocked, free=free)
    np.testing.assert_array_equal(h, ref.h)
    np.testing.assert_array_equal(free, ref.free)
    return (float(ref.steer_rel[0]), ref.blocked[0]), (float(steer[0]), blocked[0])


def all_three(ranges, angles, target, p, prev=0.0, blocked_prev=None):
    """The oracle's, the reference's and the kernel's direction, asserted equal (NaN
    together); returns the oracle's."""
    S = int(p["vfh.sectors"])
    bp = np.zeros(S, bool) if blocked_prev is None else blocked_prev
    want, _ = oracle(ranges, angles, target, prev, bp, p)
    (ref, _), (fast, _) = engines(ranges, angles, target, prev, bp, p)
    for got in (ref, fast):
        assert (math.isnan(got) and math.isnan(want)) or got == want, (got, want)
    return want


C180 = vp.sector_centres(180)
#: rs = 0.01 m (enlargement asin(0.01) = 0.57 deg < half a 2-deg sector: a reading at a centre
#: covers its own sector only) and thresholds (0.5, 0.9): one reading at 1 m (weight 1) blocks.
SHARP = params(**{"robot.radius_m": 0.01, "vfh_plus.safety_distance_m": 0.0,
                  "vfh_plus.threshold_low": 0.5, "vfh_plus.threshold_high": 0.9})


# ------------------------------------------------------------------ the numbered cases


def test_case_1_a_candidate_on_a_sector_boundary_needs_both_neighbours_free():
    # S = 180: the heading 0 is the boundary of sectors 89 (centre -1 deg) and 90 (+1 deg).
    # Readings at the centres of sectors 0..89 block exactly those. The target and the
    # previous direction (both 0) touch the blocked sector 89, so they do not count; the one
    # free run, sectors 90..179, is wide: its low edge +1 deg + 0.8 / 2 = 0.4175 rad wins.
    # purevfh before (sector by floor: 90, free) steered 0.0, along the blocked sector.
    got = all_three(np.ones(90), C180[:90], 0.0, SHARP)
    assert got == pytest.approx(1 * DEG + 0.4, abs=1e-12) and round(got, 4) == 0.4175


def test_case_2_free_runs_do_not_wrap_around_pi():
    # A wall of readings at the centres -155..155 deg (sectors 12..167): free are 157..179 and
    # -179..-157 deg, two runs of 22 deg < 0.8 rad each, since runs stop at +-pi. Target pi/2
    # (blocked): the upper run's bisector 168 deg = 2.9322 rad (cost 5 * 78 + 2 * 168 + 2 *
    # 168 deg) beats the lower one's -168 deg (5 * 102 + ...). purevfh before joined them into
    # one run of 46 deg >= 0.8 rad and steered at its edge 157 deg + 0.4 rad = 3.1402.
    got = all_three(np.ones(156), C180[12:168], math.pi / 2, SHARP)
    assert got == pytest.approx(168 * DEG, abs=1e-12) and round(got, 4) == 2.9322


def test_case_3_a_reading_nearer_than_rs_covers_less_than_a_half_turn():
    # MATLAB's defaults (rs = 0.2 m); 6 readings at 0.15 m < rs, a quarter turn above the
    # centre -89 deg (theta = c_45 + pi/2 in float64, 1 deg - 2.2e-16). MATLAB caps the sine at
    # 1 - eps: enlargement pi/2 - 2.1e-8, so the sectors at -89 and 91 deg stay out; density
    # 6 x 1.85 = 11.1 > 10 on -87..89 deg. The reading is inside the left turning circle
    # (0.18 m < 0.3 m from (0, 0.1)): phi_l = theta, so the free run is -179..-89 deg (wide),
    # its high edge -89 deg - 0.4 = -1.9533 rad. purevfh before (enlargement asin(1) = pi/2
    # exactly, |c_45 - theta| = pi/2 in float64) blocked -89 deg too: -91 deg - 0.4 = -1.9882.
    th = np.full(6, C180[45] + math.pi / 2)
    got = all_three(np.full(6, 0.15), th, 0.0, params())
    assert got == pytest.approx(-89 * DEG - 0.4, abs=1e-12) and round(got, 4) == -1.9533
    h = vp.polar_density(np.full((1, 6), 0.15), th, np.inf, 0.05, 2.0, 0.2, 180)[0]
    assert abs(C180[45] - th[0]) == math.pi / 2 == math.asin(1.0)
    assert h[45] == 0.0 and h[135] == 0.0 and h[46] == h[134] == pytest.approx(11.1)
    assert np.count_nonzero(h) == 89  # -87..89 deg


def test_case_4_a_reading_at_exactly_0_deg_masks_both_sides():
    # One reading at 0 rad, 0.1 m: density 1.9 < 3 blocks nothing, but it is 0.141 m < 0.3 m
    # from both turning-circle centres and theta = 0 counts as left (>= 0) and right (<= 0):
    # phi_l = phi_r = 0, no centre of an even sector count lies in [0, 0]: NaN. purevfh before
    # counted it on the left only and steered into the right half, -1 deg - 0.4 = -0.4175.
    assert math.isnan(all_three([0.1], [0.0], 0.0, params()))


def test_case_5_the_turning_mask_bound_stays_free():
    # One reading at 0.1 m on the centre of sector 100 (21 deg), inside the left circle
    # (0.113 m < 0.3 m from (0, 0.1)): phi_l = 21 deg, and MATLAB masks only c > phi_l, so
    # sector 100 stays free. Target 21 deg: free, cost (2 + 2) * 0.3665 < the heading's
    # 5 * 0.3665: steer 21 deg = 0.3665 rad. purevfh before masked c >= phi_l, lost the target
    # and steered 0.0.
    got = all_three([0.1], [C180[100]], float(C180[100]), params())
    assert got == float(C180[100]) and round(got, 4) == 0.3665


def test_rs_zero_uses_the_primary_histogram():
    # R + S_d = 0: each reading goes to the sector with c_k <= theta < c_(k+1). Readings at
    # c_k + 0.3 deg for k = 80..100 block sectors 80..100 (-19..21 deg); target 0: the free
    # runs end at -21 deg and start at 23 deg, the nearer edge -21 deg - 0.4 = -0.7665 wins.
    # purevfh before: enlargement asin(0) = 0 covered no centre, density 0, steer 0.0 into
    # the wall.
    p = params(**{"robot.radius_m": 0.0, "vfh_plus.safety_distance_m": 0.0,
                  "vfh_plus.threshold_low": 0.5, "vfh_plus.threshold_high": 0.9})
    got = all_three(np.ones(21), C180[80:101] + 0.3 * DEG, 0.0, p)
    assert got == pytest.approx(-21 * DEG - 0.4, abs=1e-12)
    # the bins: a centre is its own sector's start; beyond the last centre no sector (MATLAB's
    # histc bin 0)
    k = vp.primary_sector(np.array([C180[5], C180[5] - 1e-9, C180[179], C180[179] + 1e-9,
                                    C180[0] - 1e-9]), 180)
    assert k.tolist() == [5, 4, 179, -1, -1]
    assert [kp.primary_sector(float(a), 180) for a in (C180[5], C180[179] + 1e-9)] == [5, -1]


def test_the_recorded_matlab_output_of_fast_obstacle_avoidance():
    # comparison/test_vfh_python_matlab.py (hubernikus/fast_obstacle_avoidance at 4c4f84ec):
    # 10 beams linspace(-pi/2, pi/2), ranges 0.5 (2 - cos), target 0.1, NumAngularSectors 20,
    # HistogramThresholds [1 2], the rest MATLAB's defaults; "real MATLAB output" 2.1279
    a = np.linspace(-math.pi / 2, math.pi / 2, 10)
    r = 0.5 * (2.0 - np.cos(a))
    p = {"vfh.sectors": 20, "vfh_plus.threshold_low": 1.0, "vfh_plus.threshold_high": 2.0}
    assert round(vp.controller_vfh(r, a, 0.1, **p), 4) == 2.1279
    assert round(all_three(r, a, 0.1, params(**p)), 4) == 2.1279
    assert round(vp.VFHPlus(**p)(r, a, 0.1), 4) == 2.1279


def test_the_one_scan_call_refuses_bad_input_naming_it():
    with pytest.raises(ValueError, match="ranges and angles differ"):
        vp.controller_vfh([1.0, 2.0], [0.0], 0.0)
    with pytest.raises(ValueError, match="vfh.sectors"):
        vp.controller_vfh([1.0], [0.0], 0.0, **{"vfh.sectors": 2})
    with pytest.raises(ValueError, match="blocked: expected 180"):
        vp.controller_vfh([1.0], [0.0], 0.0, blocked=np.zeros(4))
    with pytest.raises(KeyError, match="DistanceLimits"):
        vp.controller_vfh([1.0], [0.0], 0.0, DistanceLimits=(0.05, 2.0))
    # a fresh object's call and the one-scan call agree; the state can be handed over
    r, a = np.full(6, 0.15), np.full(6, C180[90])
    obj = vp.VFHPlus()
    first = obj(r, a, 0.0)
    assert first == vp.controller_vfh(r, a, 0.0)
    state = obj.blocked.copy()
    second = obj(r[:3], a[:3], 0.0)  # density 5.55: between the thresholds, still blocked
    assert second == vp.controller_vfh(r[:3], a[:3], 0.0, previous_dir=first, blocked=state)
    assert second != vp.controller_vfh(r[:3], a[:3], 0.0)  # fresh: 5.55 < 10 blocks nothing


# ------------------------------------------------------------------ random scans


LAYOUTS = {
    # purevfh's 360-deg lidar: -pi + 2 pi k / B
    "ring180": -math.pi + 2.0 * math.pi * np.arange(180) / 180,
    # a 270-deg scan
    "fov270": np.linspace(-0.75 * math.pi, 0.75 * math.pi, 90),
    # MATLAB's doc example layout: linspace(-pi, pi, B) (both ends, -pi and pi)
    "linspace": np.linspace(-math.pi, math.pi, 120),
}
PARAM_SETS = {
    "matlab_defaults": params(),
    # the recorded MATLAB test's sectors and thresholds, a wider turning radius
    "s20": params(**{"vfh.sectors": 20, "vfh_plus.threshold_low": 1.0,
                     "vfh_plus.threshold_high": 2.0, "vfh_plus.min_turning_radius_m": 0.3}),
    # odd S, rs = 0 (the primary histogram), a narrow-opening threshold, unequal weights
    "s45_rs0": params(**{"vfh.sectors": 45, "robot.radius_m": 0.0,
                         "vfh_plus.safety_distance_m": 0.0, "vfh_plus.threshold_low": 0.8,
                         "vfh_plus.threshold_high": 1.5, "vfh_plus.narrow_opening_rad": 0.4,
                         "vfh_plus.target_weight": 5.0, "vfh_plus.current_weight": 0.0,
                         "vfh_plus.previous_weight": 3.0}),
}


def random_scan(rng, angles):
    """Ranges (B,): no return (inf, NaN) with walls of 1..4 arcs at 0.03..2.5 m, noise, and
    now and then a reading at 0 rad or nearer than rs."""
    b = angles.size
    r = np.full(b, np.inf)
    r[rng.random(b) < 0.05] = np.nan
    for _ in range(rng.integers(1, 5)):
        lo = rng.integers(0, b)
        n = rng.integers(1, b // 2)
        idx = (lo + np.arange(n)) % b
        r[idx] = rng.uniform(0.03, 2.5) + rng.normal(0.0, 0.02, n)
    if rng.random() < 0.3:
        r[rng.integers(0, b)] = rng.uniform(0.03, 0.3)
    return r


def _target(rng, S):
    u = rng.random()
    if u < 0.15:
        return 0.0
    if u < 0.3:  # a sector boundary or centre
        return float(-math.pi + rng.integers(0, 2 * S) * (math.pi / S))
    return float(rng.uniform(-math.pi, math.pi))


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("pset", sorted(PARAM_SETS))
def test_random_fresh_scans_agree_with_the_oracle_everywhere(layout, pset):
    # 60 fresh scans per layout and parameter set (540 in all): the oracle, the reference and
    # the kernel give the same direction (exactly; NaN together)
    rng = np.random.default_rng(zlib.crc32(f"{layout}/{pset}".encode()))
    angles, p = LAYOUTS[layout], PARAM_SETS[pset]
    S = int(p["vfh.sectors"])
    nans = 0
    for _ in range(60):
        got = all_three(random_scan(rng, angles), angles, _target(rng, S), p)
        nans += math.isnan(got)
    assert nans < 60  # not every scan blocked


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("pset", sorted(PARAM_SETS))
def test_random_scan_sequences_agree_with_the_oracle_with_state(layout, pset):
    # 6 sequences of 6 scans per layout and parameter set (324 steps in all), each
    # implementation carrying its own state (previous direction: the last direction, 0 after
    # NaN; the binary histogram): equal at every step
    rng = np.random.default_rng(zlib.crc32(f"{pset}/{layout}/seq".encode()))
    angles, p = LAYOUTS[layout], PARAM_SETS[pset]
    S = int(p["vfh.sectors"])
    for _ in range(6):
        st = {name: (0.0, np.zeros(S, bool)) for name in ("oracle", "ref", "fast")}
        base = random_scan(rng, angles)
        for _ in range(6):
            scan = np.where(rng.random(angles.size) < 0.8, base,
                            base + rng.normal(0.0, 0.3, angles.size))
            tgt = _target(rng, S)
            want, ob = oracle(scan, angles, tgt, *st["oracle"], p)
            (ref, rb), _ = engines(scan, angles, tgt, *st["ref"], p)
            _, (fast, fb) = engines(scan, angles, tgt, *st["fast"], p)
            for got, b in ((ref, rb), (fast, fb)):
                assert (math.isnan(got) and math.isnan(want)) or got == want, (got, want)
                assert b.tolist() == list(ob)
            st = {"oracle": (0.0 if math.isnan(want) else want, np.array(ob)),
                  "ref": (float(vp.next_prev(ref)), rb.copy()),
                  "fast": (float(vp.next_prev(fast)), fb.copy())}
