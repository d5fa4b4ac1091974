"""The numba engine against the NumPy reference, stage by stage and end to end.

Agreement criterion for whole runs (``test_engines_agree_on_random_worlds``): the kernels follow
the reference expression by expression, except that beam directions come from rotating
precomputed unit vectors and libm trig differs from NumPy's SIMD trig in the last ulp. So the
two engines agree to ~1e-12 until some discrete decision (a free/blocked sector at the threshold,
a cell boundary hit by a range, an argmin tie) falls on the other side; after such a near-tie the
closed loop may diverge chaotically, which is expected and not a bug. Hence we require

* the same outcome on at least 90 % of the lanes (in practice: all of them),
* for at least 90 % of the lanes, pose/command/clearance within 1e-6 over the first 60 steps
  (or to the end of the lane), where a real semantic difference shows up immediately,
* every stage kernel on identical inputs: histograms, smoothing and steering bit-identical,
  ranges within 1e-12 m (the heading's trig, last bits).

Whole runs that take the same decisions agree much more closely: the seed runs to their end and
random worlds for every registered variant (tests/test_algorithms.py) must give the same outcomes
and end steps and every recorded value within :data:`ENGINE_ATOL`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.engine.batching import make_batch
from purevfh.engine.dispatch import simulate
from purevfh.engine.runner import run_batch
from purevfh.kernels import geometry as kgeom
from purevfh.kernels import noise as knoise
from purevfh.kernels.avoid import vfh as kvfh
from purevfh.kernels.pack import _tables, beam_layout
from purevfh.kernels.sense import lidar as klidar
from purevfh.kernels.simulate import simulate_numba
from purevfh.model.interface import TRAJ_FIELDS
from purevfh.model.params import PARAMS
from purevfh.model.spec import RunSpec, run_id_of
from purevfh.sim.avoid import vfh
from purevfh.sim.sense import lidar
from purevfh.sim.simulate import simulate_reference

BOUNDS = [0.0, 0.0, 14.0, 12.0]

#: How closely the engines' recorded values agree on whole runs that take the same decisions
#: [m, rad, m/s, s]: the kernels follow the reference expression by expression and differ only
#: where libm's sin/cos/atan2 and NumPy's SIMD versions differ in the last ulp (the heading's
#: cos/sin that rotate the beam fan, the initial heading's and the target's atan2); the closed
#: loop carries such a difference along, up to 4.6e-14 over the 60 s seed runs on the project
#: machine. 1e-10 leaves room for another machine's NumPy trig. (README, "Speed".)
ENGINE_ATOL = 1e-10


def random_spec(rng: np.random.Generator, i: int, sectors: int = 90, beams: int = 90,
                max_time: float = 12.0) -> RunSpec:
    """One lane: random circles, rectangles, walls, movers, path and parameters."""
    def free_point():
        return [float(rng.uniform(1.0, 13.0)), float(rng.uniform(1.0, 11.0))]

    wp = [[1.5, 1.5]] + [free_point() for _ in range(int(rng.integers(1, 4)))]
    def far_from_start(x, y, r):
        return math.hypot(x - 1.5, y - 1.5) > r + 0.8

    circles = []
    for _ in range(int(rng.integers(0, 8))):
        x, y = free_point()
        r = float(rng.uniform(0.15, 0.7))
        if far_from_start(x, y, r):
            circles.append([x, y, r])
    rects = []
    for _ in range(int(rng.integers(0, 3))):
        x, y = free_point()
        if far_from_start(x, y, 1.0):
            rects.append([x, y, float(rng.uniform(0.2, 1.2)), float(rng.uniform(0.2, 1.2)),
                          float(rng.uniform(0, 180))])
    walls = []
    for _ in range(int(rng.integers(0, 3))):
        a, b = free_point(), free_point()
        if far_from_start(*a, 0.5) and far_from_start(*b, 0.5):
            walls.append(a + b)
    movers = []
    for _ in range(int(rng.integers(0, 3))):
        if rng.random() < 0.5:
            movers.append({"kind": "bounce", "radius": 0.3, "position": [10.0, 8.0],
                           "velocity": [float(rng.uniform(-0.4, 0.4)),
                                        float(rng.uniform(-0.4, 0.4))]})
        else:
            movers.append({"kind": "patrol", "radius": 0.25, "a": free_point(),
                           "b": free_point(), "speed_mps": float(rng.uniform(0.1, 0.5)),
                           "phase": float(rng.uniform(0, 1))})
    p = {k: v.default for k, v in PARAMS.items()}
    p.update({
        "sim.dt_s": 0.05, "sim.max_time_s": max_time, "sensor.beams": beams,
        "vfh.sectors": sectors, "scenario.seed": i,
        "sensor.fov_deg": 360.0,
        "sensor.range_max_m": float(rng.uniform(3.0, 7.0)),
        "sensor.noise_std_m": float(rng.choice([0.0, 0.02])),
        "sensor.dropout_prob": float(rng.choice([0.0, 0.05])),
        "pure_pursuit.lookahead_m": float(rng.uniform(0.5, 1.5)),
        "pure_pursuit.speed_mps": float(rng.uniform(0.3, 0.9)),
        "vfh.d_max_m": float(rng.uniform(2.0, 6.0)),
        "vfh.cell_size_m": float(rng.choice([0.1, 0.15])),
        "vfh.valley_threshold": float(rng.uniform(1.0, 3.0)),
        "vfh.s_max": int(rng.integers(4, 16)),
        "vfh.smoothing_window": int(rng.integers(0, 8)),
        "vfh.prev_direction_weight": float(rng.choice([0.0, 0.5])),
        "navigator.speed_reduction": bool(rng.random() < 0.3),
        "navigator.stall_timeout_s": float(rng.uniform(4.0, 10.0)),
        "navigator.recovery_timeout_s": float(rng.uniform(2.0, 5.0)),
    })
    layout = {"bounds": BOUNDS, "circles": circles, "rectangles": rects, "walls": walls,
              "movers": movers}
    from purevfh.sim.world import _rows  # the layout must be valid for make_worlds

    _rows(layout)
    return RunSpec(run_id_of(p, wp, layout), p, wp, layout)


def random_specs(n: int, seed: int, **kw) -> list[RunSpec]:
    rng = np.random.default_rng(seed)
    return [random_spec(rng, i, **kw) for i in range(n)]


@pytest.fixture(scope="module")
def engines():
    batch = make_batch(random_specs(24, seed=3))
    return batch, simulate_reference(batch), simulate_numba(batch)


def test_engines_agree_on_random_worlds(engines):
    batch, ref, fast = engines
    assert set(fast.traj) == set(ref.traj) == set(TRAJ_FIELDS)
    assert fast.traj["x"].shape == ref.traj["x"].shape
    same = fast.outcome == ref.outcome
    assert same.mean() >= 0.9, (ref.outcome, fast.outcome)
    close = []
    for i in range(batch.n):
        k = min(60, int(ref.end_step[i]), int(fast.end_step[i])) + 1
        ok = all(np.allclose(fast.traj[f][i, :k], ref.traj[f][i, :k], rtol=0, atol=1e-6,
                             equal_nan=True)
                 for f in ("x", "y", "theta", "v", "omega", "clearance", "progress", "target"))
        close.append(ok)
    assert np.mean(close) >= 0.9, close
    # lanes with the same outcome and end step: the recovery accounting matches too
    both = same & (fast.end_step == ref.end_step)
    assert both.mean() >= 0.8
    np.testing.assert_allclose(fast.recovery_time_s[both], ref.recovery_time_s[both], atol=1e-9)


def test_engines_agree_with_windows_wider_than_the_circle():
    """The kernel writes each histogram into the middle of its smoothing pad buffer unless the
    window is wider than the circle (w > S), when it pads a separate copy: lanes of both kinds
    (and w = 0) in one batch of S = 8 sectors must follow the reference step for step (same
    criterion as on random worlds: 1e-6 over the first 40 steps, same outcome)."""
    rng = np.random.default_rng(21)
    specs = []
    for i, w in enumerate([10, 3, 25, 0, 8]):
        s = random_spec(rng, i, sectors=8, beams=60, max_time=4.0)
        p = dict(s.params)
        p["vfh.smoothing_window"] = w
        specs.append(RunSpec(run_id_of(p, s.waypoints, s.layout), p, s.waypoints, s.layout))
    batch = make_batch(specs)
    ref, fast = simulate_reference(batch), simulate_numba(batch)
    np.testing.assert_array_equal(fast.outcome, ref.outcome)
    for i in range(batch.n):
        k = min(40, int(ref.end_step[i]), int(fast.end_step[i])) + 1
        for f in ("x", "y", "theta", "v", "omega", "steer", "target"):
            np.testing.assert_allclose(fast.traj[f][i, :k], ref.traj[f][i, :k], rtol=0,
                                       atol=1e-6, equal_nan=True, err_msg=f"{f} lane {i}")


def test_engines_agree_on_the_seed_study():
    from purevfh.study import config as cfgmod
    from purevfh.study.space import expand

    # the 12 seed runs to their end (60 s): the same outcomes and end steps, every recorded
    # value within ENGINE_ATOL, the recovery times equal (sums of dt in the same order)
    specs, _ = expand(cfgmod.load("configs/seed.toml"))
    batch = make_batch(specs)
    ref, fast = simulate_reference(batch), simulate_numba(batch)
    assert_engines_agree(ref, fast)


def assert_engines_agree(ref, fast, recovery=True):
    """The compiled result ``fast`` agrees with the reference's ``ref``: the same outcomes and
    end steps, every recorded value within ENGINE_ATOL and (``recovery``) equal recovery
    times (sums of dt in the same order)."""
    np.testing.assert_array_equal(fast.outcome, ref.outcome)
    np.testing.assert_array_equal(fast.end_step, ref.end_step)
    for f in ref.traj:
        np.testing.assert_allclose(fast.traj[f], ref.traj[f], rtol=0, atol=ENGINE_ATOL,
                                   equal_nan=True, err_msg=f)
    if recovery:
        np.testing.assert_array_equal(fast.recovery_time_s, ref.recovery_time_s)


def assert_lane_independent(specs, full, simulate_fn=simulate_numba):
    """Every lane of ``full`` (the batch of ``specs``) equals that run alone and in the reversed
    batch, bit for bit, with the engine ``simulate_fn``."""
    rev = simulate_fn(make_batch(specs[::-1]))
    for i, s in enumerate(specs):
        alone = simulate_fn(make_batch([s]))
        j = len(specs) - 1 - i
        assert full.outcome[i] == alone.outcome[0] == rev.outcome[j]
        assert full.end_step[i] == alone.end_step[0] == rev.end_step[j]
        n = int(alone.end_step[0]) + 1
        for f in full.traj:
            assert np.array_equal(full.traj[f][i, :n], alone.traj[f][0, :n], equal_nan=True), f
            assert np.array_equal(rev.traj[f][j, :n], alone.traj[f][0, :n], equal_nan=True), f
        assert full.recovery_time_s[i] == alone.recovery_time_s[0]


def test_numba_engine_is_deterministic_and_batch_independent():
    specs = random_specs(8, seed=11)
    full = simulate_numba(make_batch(specs))
    again = simulate_numba(make_batch(specs))
    for f in full.traj:
        assert np.array_equal(full.traj[f], again.traj[f], equal_nan=True)
    assert_lane_independent(specs, full)


def test_dispatch_and_runner(engines):
    batch, ref, _ = engines
    small = make_batch(random_specs(2, seed=5, max_time=2.0))
    r_np = simulate(small, engine="numpy")
    r_ref = simulate_reference(small)
    for f in r_ref.traj:
        assert np.array_equal(r_np.traj[f], r_ref.traj[f], equal_nan=True)
    cap = simulate(small, capture=True, engine="numba")  # the kernel captures (test_capture)
    assert "ranges" in cap.capture
    with pytest.raises(ValueError):
        simulate(small, engine="cuda")
    out = run_batch(random_specs(2, seed=5, max_time=2.0), trajectories="none", engine="numba")
    assert len(out.metrics) == 2 and out.trajectories is None


# ---------------------------------------------------------------------------------------------
# Stage kernels against the reference functions
# ---------------------------------------------------------------------------------------------


def _scan_inputs(rng, n, fov_deg):
    ang = lidar.beam_angles(72, math.radians(fov_deg))
    bounds = np.tile(np.array([BOUNDS]), (n, 1))
    bounds[0] = np.nan  # a lane without outer wall
    circles = np.column_stack([rng.uniform(0, 14, 9 * n), rng.uniform(0, 12, 9 * n),
                               rng.uniform(0.1, 1.0, 9 * n)]).reshape(n, 9, 3)
    circles[:, -2:] = np.nan  # padding rows
    rects = np.column_stack([rng.uniform(0, 14, 2 * n), rng.uniform(0, 12, 2 * n),
                             rng.uniform(0.1, 1, 2 * n), rng.uniform(0.1, 1, 2 * n),
                             rng.uniform(-3, 3, 2 * n)]).reshape(n, 2, 5)
    rects[1, 0] = [3.0, 3.0, 0.5, 0.5, 0.0]  # axis-aligned: zero direction components
    walls = np.column_stack([rng.uniform(0, 14, 2 * n), rng.uniform(0, 12, 2 * n),
                             rng.uniform(0, 14, 2 * n), rng.uniform(0, 12, 2 * n)]
                            ).reshape(n, 2, 4)
    x = rng.uniform(-1, 15, n)
    y = rng.uniform(-1, 13, n)
    x[1], y[1] = 3.0, 5.0
    th = rng.uniform(-math.pi, math.pi, n)
    th[2] = math.pi  # heading exactly at the wrap
    return ang, bounds, circles, rects, walls, x, y, th


@pytest.mark.parametrize("fov_deg", [360.0, 270.0, 90.0])
def test_scan_kernel_matches_reference(fov_deg):
    rng = np.random.default_rng(int(fov_deg))
    n = 64
    ang, bounds, circles, rects, walls, x, y, th = _scan_inputs(rng, n, fov_deg)
    rmax = rng.uniform(2.0, 8.0, n)
    std = np.where(rng.random(n) < 0.5, 0.03, 0.0)
    drop = np.where(rng.random(n) < 0.5, 0.1, 0.0)
    seeds = rng.integers(0, 2**63, n).astype(np.uint64)
    ref = lidar.scan(x, y, th, ang, rmax, bounds, circles, rects, walls, noise_std_m=std,
                     dropout_prob=drop, seed=seeds, step=7)
    b0, db, per = beam_layout(ang, math.radians(fov_deg))
    out = np.zeros((n, ang.shape[0]))
    klidar.scan_batch(x, y, th, np.cos(ang), np.sin(ang), b0, db, per, rmax, bounds, circles,
                    rects, walls, std, drop, seeds, 7, out)
    # the beam directions rotate by the heading's libm cos/sin (the reference: NumPy's), so a
    # range may differ in its last bits (4.4e-16 m seen); 1e-12 m bounds that on ranges <= 8 m
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12)
    # the angular culling of circles changes nothing
    out2 = np.zeros_like(out)
    klidar.scan_batch(x, y, th, np.cos(ang), np.sin(ang), b0, 0.0, 0.0, rmax, bounds, circles,
                    rects, walls, std, drop, seeds, 7, out2)
    np.testing.assert_array_equal(out, out2)


def test_bounds_cast_with_one_division_is_bit_identical():
    """cast_bounds_both picks the nearer wall by cross products and divides once; it must give
    the reference's min(tx, ty) bit for bit, including exact ties (45-degree beams from points
    on the box's diagonal, where both walls are hit at the same distance) and beams along an
    axis (a zero component)."""
    from purevfh.sim.geometry import _bounds_hits

    rng = np.random.default_rng(11)
    nb = 180
    crp, srp = kgeom.pad_beams(np.cos(np.arange(nb) * 2 * np.pi / nb),
                              np.sin(np.arange(nb) * 2 * np.pi / nb))
    box = np.array([0.0, 0.0, 20.0, 20.0])
    poses = [(float(v), float(v), 0.0) for v in (1.0, 2.0, 2.5, 3.0, 4.0)]  # diagonal: ties
    poses += [(float(v), float(v), math.pi / 4) for v in (1.5, 3.0)]
    poses += [(*rng.uniform(0.1, 5.0, 2), float(rng.uniform(-math.pi, math.pi)))
              for _ in range(300)]
    h = math.sqrt(0.5)
    diag_c = np.zeros(crp.shape[0])  # exact diagonal beams: |c| == |s| (ties), plus axes
    diag_s = np.zeros(crp.shape[0])
    diag_c[:8] = [h, -h, h, -h, 1.0, -1.0, 0.0, 0.0]
    diag_s[:8] = [h, h, -h, -h, 0.0, 0.0, 1.0, -1.0]
    compared = ties = 0
    for q, (ox, oy, th) in enumerate(poses):
        c = math.cos(th) * crp - math.sin(th) * srp
        s = math.sin(th) * crp + math.cos(th) * srp
        if q < 7:
            c, s = diag_c, diag_s
        out = np.full(crp.shape[0], np.inf)
        kgeom.cast_bounds_culled(ox, oy, box, c, s, out, 6.0, crp.shape[0])
        ref = _bounds_hits(np.array([ox]), np.array([oy]), c[None, :nb], s[None, :nb],
                           box[None])[0]
        if q < 7:
            ref[8:] = np.inf  # zero padding beams: no wall
        within = ref < 6.0  # beyond range_max the kernel may skip a wall (clipped anyway)
        np.testing.assert_array_equal(out[:nb][within], ref[within])
        assert np.all(out[:nb][~within] >= 6.0)
        compared += int(within.sum())
        ties += int(np.sum((np.abs(c[:nb]) == np.abs(s[:nb])) & (c[:nb] != 0) & within))
    assert compared > 10_000 and ties >= 5


def test_noise_kernels_are_bit_identical():
    from purevfh.sim import noise

    seeds = np.array([0, 1, 2**63 + 5], dtype=np.uint64)
    idx = np.arange(5)
    u = noise.uniform01(seeds, 3, idx, 2)
    z = noise.normal(seeds, 3, idx, 1)
    for i in range(3):
        for b in range(5):
            assert knoise.uniform01(seeds[i], 3, b, 2) == u[i, b]
            assert knoise.normal(seeds[i], 3, b, 1) == pytest.approx(z[i, b], abs=1e-15)


@pytest.mark.parametrize("nb", [1, 2, 7, 180, 181])
def test_ranges_from_raw_is_the_references_noise_bit_for_bit(nb):
    # the reference's post-cast steps (purevfh.sim.sense.lidar.scan: clip, paired_normal noise
    # on the returns, uniform01 dropout) on raw ranges with no-return runs, isolated returns,
    # pairs with one return and (odd nb) a last beam that is half a pair; the kernel draws only
    # the pairs with a return, which must give the same numbers
    from purevfh.sim import noise

    rng = np.random.default_rng(nb)
    rmax, std, drop, step = 6.0, 0.05, 0.2, 11
    for trial in range(20):
        raw = rng.uniform(-0.1, 5.9, nb)
        raw[rng.random(nb) < [0.0, 0.3, 0.7, 1.0][trial % 4]] = np.inf  # no return
        if trial % 5 == 0:
            raw[-1] = 2.0  # the last beam returns
        seed = np.uint64(rng.integers(0, 2**63))
        ranges = np.clip(raw, 0.0, rmax)
        z = noise.paired_normal(np.array([seed]), step, np.arange(nb), 1)[0]
        want = np.where(raw < rmax, np.clip(ranges + std * z, 0.0, rmax), ranges)
        u = noise.uniform01(np.array([seed]), step, np.arange(nb), 2)[0]
        for d in (0.0, drop):
            out = np.full(nb, np.nan)
            klidar.ranges_from_raw(raw, rmax, std, d, seed, step, out)
            np.testing.assert_array_equal(out, np.where(u < d, rmax, want))


@pytest.mark.parametrize("nb", [1, 180, 181])
def test_paired_normal_kernels_are_bit_identical(nb):
    # the scan's normals use integer and IEEE float64 operations only (no libm), in the order
    # of purevfh.sim.noise.paired_normal, so the kernel's per-index and vectorised per-pair
    # forms give the reference's bits (odd nb: the last index is half of a pair)
    from purevfh.sim import noise

    seeds = np.array([0, 1, 2**63 + 5, 2**64 - 1], dtype=np.uint64)
    for step in (0, 7, -1):
        z = noise.paired_normal(seeds, step, np.arange(nb), 1)
        for i in range(seeds.shape[0]):
            p1 = np.uint64(knoise.hash_prefix(seeds[i], step, (1 << 2) | 1))  # boxed as int
            p2 = np.uint64(knoise.hash_prefix(seeds[i], step, (1 << 2) | 2))
            pairs = np.arange((nb + 1) // 2)
            out = np.empty(2 * pairs.shape[0])
            knoise.fill_pairs(p1, p2, pairs, out)
            np.testing.assert_array_equal(out[:nb], z[i])
            sub = pairs[::3]  # a subset of the pairs: the same numbers, packed
            packed = np.empty(2 * sub.shape[0])
            knoise.fill_pairs(p1, p2, sub, packed)
            want = np.stack([out[0::2][sub], out[1::2][sub]], axis=1).ravel()
            np.testing.assert_array_equal(packed, want)
            for b in (0, nb - 1, nb // 2):
                assert knoise.paired_normal(seeds[i], step, b, 1) == z[i, b]


@pytest.mark.parametrize("cell", [0.1, 0.07, 0.001])
def test_histogram_kernel_is_bit_identical(cell):
    rng = np.random.default_rng(1)
    n, S = 40, 90
    ang = lidar.beam_angles(120, 2 * math.pi)
    r = rng.uniform(0.0, 7.0, (n, 120))
    r[:, 10:30] = rng.uniform(1.0, 1.05, (n, 1))  # an arc: many beams per cell
    r[rng.random(r.shape) < 0.2] = 6.0  # no return
    r[0, 3] = np.nan
    rmax = np.full(n, 6.0)
    a = rng.uniform(1, 10, n)
    dmax = rng.uniform(2, 6, n)
    cs = np.full(n, cell)
    cs[::2] = 0.1
    ref = vfh.certainty_histogram(r, ang, rmax, a, dmax, cs, S)
    lane_tab, td, ts, te = _tables(cs, dmax, S)
    out = np.zeros((n, S))
    kvfh.histogram_batch(r, np.cos(ang), np.sin(ang), rmax, a, dmax, cs, S, td, ts, te,
                         lane_tab, 256, out)
    np.testing.assert_array_equal(out, ref)


def test_smoothing_kernel_is_bit_identical():
    rng = np.random.default_rng(2)
    h = rng.uniform(0, 5, (30, 36)) * (rng.random((30, 36)) < 0.4)
    w = rng.integers(0, 25, 30)  # includes windows wider than the circle
    out = np.zeros_like(h)
    kvfh.smooth_batch(h, w, out)
    np.testing.assert_array_equal(out, vfh.smooth_histogram(h, w))


def test_free_sector_kernel_matches_the_reference_exactly():
    """The simulation decides free sectors from window sums written into its padding buffer
    (kvfh.window_sums + free_from_sums): the decisions must equal the reference's
    vfh.free_sectors (W < threshold * (2w + 1)), also at thresholds taken from h~ itself and
    one ulp either side of them, with tiny negative weights in h and windows wider than the
    circle; and they may differ from h~ < threshold only where h~ is within a rounding
    (2 ulp) of the threshold."""
    rng = np.random.default_rng(7)
    for trial in range(60):
        n, S = 30, int(rng.choice([36, 90, 180]))
        h = rng.uniform(0, 5, (n, S)) * (rng.random((n, S)) < 0.5)
        if trial % 3 == 0:
            h[:, :3] = -1e-15
        w = rng.integers(0, 40, n)  # includes w = 0 and windows wider than the circle
        ws = vfh.window_sums(h, w)
        thr = (ws / (2 * w + 1)[:, None])[np.arange(n), rng.integers(0, S, n)]  # near ties
        if trial % 2:
            thr[::2] = np.nextafter(thr[::2], np.inf)
        else:
            thr[::2] = np.nextafter(thr[::2], -np.inf)
        thr[thr <= 0] = 1.0
        out = np.zeros((n, S), np.uint8)
        kvfh.free_batch(h, w, thr, out)
        np.testing.assert_array_equal(out.astype(bool), vfh.free_sectors(ws, w, thr))
        # the product test is h~ < threshold except within a rounding of the threshold
        hs = vfh.smooth_histogram(h, w)
        off = out.astype(bool) != (hs < thr[:, None])
        assert np.all(np.abs(hs[off] - np.broadcast_to(thr[:, None], hs.shape)[off])
                      <= 4e-16 * np.abs(hs[off]) + 1e-300)


@pytest.mark.parametrize("S", [72, 37, 180, 5])
def test_steering_kernel_is_bit_identical(S):
    """Against vfh.select_steering (argmin over all sectors); the kernel searches outwards
    from the target sector and measures valleys 8 sectors at a time. Odd and even S, mu = 0.5
    makes cost ties between sectors at different distances (lowest index must win); lanes
    with one to three blocked sectors have valleys that are long, wrap around sector 0 and
    cross the 8-sector words at every offset."""
    rng = np.random.default_rng(4 + S)
    n = 800
    hs = rng.uniform(0, 4, (n, S))
    for i in range(n):  # a few blocked runs, some lanes all free / none free
        kind = i % 8
        if kind == 0:
            hs[i] = 0.0
        elif kind == 1:
            hs[i] = 5.0
        elif kind in (2, 3):
            hs[i] = 0.0
            hs[i, rng.integers(0, S, rng.integers(1, 4))] = 5.0
        else:
            hs[i, rng.integers(0, S, rng.integers(1, 40))] = 0.0
    tgt = rng.uniform(-math.pi, math.pi, n)
    tgt[:4] = [math.pi, -math.pi, 0.0, math.pi / 2]
    thr = np.full(n, 2.0)
    smax = rng.integers(1, 20, n)
    prev = np.where(rng.random(n) < 0.5, np.nan, rng.uniform(-3.5, 3.5, n))
    mu = rng.choice([0.0, 0.3, 0.5, 0.9], n)
    ref = vfh.select_steering(hs, tgt, thr, smax, prev, mu)
    steer = np.zeros(n)
    lo = np.zeros(n, np.int64)
    hi = lo.copy()
    kc = steer.copy()
    kvfh.steer_batch(hs, tgt, thr, smax, prev, mu, steer, lo, hi, kc)
    np.testing.assert_array_equal(steer, ref.steer_rel)
    np.testing.assert_array_equal(lo, ref.valley_lo)
    np.testing.assert_array_equal(hi, ref.valley_hi)
    np.testing.assert_array_equal(kc, ref.k_c)


def test_bench_grid_world_reports_both_engines():
    import json

    from typer.testing import CliRunner

    from purevfh.cli.app import app

    res = CliRunner().invoke(app, ["bench", "--world", "grid", "--lanes", "2", "--steps", "10"])
    assert res.exit_code == 0, res.output
    assert "numba" in res.output and "ratio" in res.output
    res = CliRunner().invoke(app, ["bench", "--world", "grid", "--lanes", "2", "--steps", "10",
                                   "--json"])
    assert res.exit_code == 0, res.output
    row = json.loads(res.output.strip().splitlines()[-1])["lanes"][0]
    assert row["robot_steps_per_s"] > 0 and row["numpy_robot_steps_per_s"] > 0
    assert row["ratio_numba_numpy"] > 0 and row["numba_scan_rays_per_s"] > 0


def test_bench_standard_scenario_json_and_bad_repeats():
    """`purevfh bench` on the standard scenario: one JSON entry per lane count with the
    robot-steps actually simulated (each lane runs at most steps + 1 steps) and positive rates
    for both engines; a bad --repeats is a one-line error with exit code 2."""
    import json

    from typer.testing import CliRunner

    from purevfh.cli.app import app

    res = CliRunner().invoke(app, ["bench", "--lanes", "2,3", "--steps", "5", "--no-e2e",
                                   "--repeats", "1", "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output.strip().splitlines()[-1])
    rows = doc["lanes"]
    assert [r["lanes"] for r in rows] == [2, 3]
    # stage shares (study.bench.stage_shares and its helpers): the same stages for both
    # engines, each a positive time, and the shares are fractions of their sum, so they add to 1
    stages = doc["stages"]
    names = ["sensing", "vfh histogram", "smoothing", "valley search", "pursuit", "navigator",
             "limits", "integration", "metrics", "other"]
    for eng in ("numba", "numpy"):
        st = {k: v for k, v in stages[eng].items() if k != "step_us"}
        assert list(st) == names and stages[eng]["step_us"] > 0
        assert all(v["us"] > 0 for k, v in st.items() if k != "other")
        assert sum(v["share"] for v in st.values()) == pytest.approx(1.0, abs=1e-12)
    for r in rows:
        assert 0 < r["robot_steps"] <= r["lanes"] * 6
        assert r["robot_steps_per_s"] > 0 and r["numpy_robot_steps_per_s"] > 0
        assert r["memory"]["bytes_per_lane_per_step"] > 0
    res = CliRunner().invoke(app, ["bench", "--repeats", "0", "--no-e2e"])
    assert res.exit_code == 2 and "--repeats" in res.output and "Traceback" not in res.output
