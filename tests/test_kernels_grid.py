"""The numba engine in occupancy-grid worlds against the NumPy reference
(purevfh.kernels.occupancy_geometry).

Same criteria as the geometric worlds in tests/test_kernels.py: whole runs give the same outcome
on >= 90 % of the lanes and the same states (1e-6) over the first 60 steps on >= 90 %; the stage
kernels on identical inputs give the reference's numbers exactly (the grid cast reproduces the
reference's step decisions and crossing quotients, the clearance its EDT window and hypot).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.engine.batching import make_batch
from purevfh.kernels import occupancy_geometry as kgrid
from purevfh.kernels.pack import grid_arrays
from purevfh.kernels.simulate import simulate_numba
from purevfh.model.interface import COLLISION, TRAJ_FIELDS
from purevfh.model.spec import RunSpec, run_id_of
from purevfh.sim import occupancy_geometry as gg
from purevfh.sim.simulate import simulate_reference
from purevfh.worlds import occupancy as oc
from purevfh.worlds.occupancy import resolve_grid_table

from .test_kernels import assert_lane_independent, random_spec
from .test_occupancy import _barn_specs, _brute_lane_ok


def _grid(occ, res, origin) -> oc.OccupancyGrid:
    return oc.OccupancyGrid(np.asarray(occ, dtype=bool), float(res), tuple(origin))


def _random_occ(rng, h, w, density):
    occ = rng.random((h, w)) < density
    for _ in range(int(rng.integers(0, 4))):  # a few solid blocks and wall runs
        r, c = int(rng.integers(0, h)), int(rng.integers(0, w))
        occ[r:r + int(rng.integers(1, 5)), c:c + int(rng.integers(1, 5))] = True
    return occ


# --------------------------------------------------------------------------------------------
# Random grid worlds, end to end
# --------------------------------------------------------------------------------------------


def grid_spec(rng, i: int, folder: Path, with_grid: bool = True) -> RunSpec:
    """One lane: random parameters (test_kernels.random_spec) in a random occupancy grid
    (optionally with circles and walls too), path through free cell centres."""
    base = random_spec(rng, i, max_time=10.0)
    if not with_grid:
        return base
    h, w = int(rng.integers(12, 36)), int(rng.integers(12, 36))
    res = float(rng.choice([0.1, 0.15, 0.2]))
    origin = [float(rng.uniform(-1.0, 1.0)), float(rng.uniform(-1.0, 1.0))]
    density = float(rng.uniform(0.03, 0.15))
    while True:  # enough free cell centres with room for the robot
        occ = _random_occ(rng, h, w, density)
        g = _grid(occ, res, origin)
        cx, cy = g.cell_center(np.arange(h)[:, None], np.arange(w)[None, :])
        cx, cy = np.broadcast_to(cx, (h, w)), np.broadcast_to(cy, (h, w))
        clear = gg.distance_grid(cx.ravel(), cy.ravel(), gg.make_grid_set([g]),
                                 np.zeros(h * w, np.int64)).reshape(h, w)
        free = np.argwhere(clear > 0.45)
        if len(free) >= 4:
            break
        density *= 0.5
    pick = free[rng.choice(len(free), size=int(rng.integers(2, 5)), replace=False)]
    wp = [[float(cx[r, c]), float(cy[r, c])] for r, c in pick]
    fname = folder / f"grid_{i}.npy"
    np.save(fname, occ.astype(np.uint8))
    table = resolve_grid_table({"file": fname.name, "format": "barn", "resolution_m": res,
                                "origin": origin}, folder, f"lane {i}")
    ext = g.extent
    pad = float(rng.uniform(0.2, 1.0))
    layout = {"bounds": [ext[0] - pad, ext[1] - pad, ext[2] + pad, ext[3] + pad], "grid": table}
    if rng.random() < 0.3:  # grid plus geometric obstacles
        layout["circles"] = [[float(rng.uniform(ext[0], ext[2])),
                              float(rng.uniform(ext[1], ext[3])), 0.2]]
        layout["walls"] = [[ext[0], ext[1] - 0.1, ext[2], ext[1] - 0.1]]
    p = dict(base.params)
    return RunSpec(run_id_of(p, wp, layout), p, wp, layout)


@pytest.fixture(scope="module")
def grid_folder(tmp_path_factory):
    return tmp_path_factory.mktemp("grids")


@pytest.fixture(scope="module")
def grid_engines(grid_folder):
    rng = np.random.default_rng(21)
    specs = [grid_spec(rng, i, grid_folder, with_grid=i % 6 != 5) for i in range(24)]
    batch = make_batch(specs)
    assert batch.world.has_grids and (batch.world.grid_index < 0).any()
    return specs, batch, simulate_reference(batch), simulate_numba(batch)


def test_engines_agree_on_random_grid_worlds(grid_engines):
    _, batch, ref, fast = grid_engines
    assert set(fast.traj) == set(ref.traj) == set(TRAJ_FIELDS)
    same = fast.outcome == ref.outcome
    assert same.mean() >= 0.9, (ref.outcome, fast.outcome)
    close = []
    for i in range(batch.n):
        k = min(60, int(ref.end_step[i]), int(fast.end_step[i])) + 1
        close.append(all(np.allclose(fast.traj[f][i, :k], ref.traj[f][i, :k], rtol=0,
                                     atol=1e-6, equal_nan=True)
                         for f in ("x", "y", "theta", "v", "omega", "clearance", "progress",
                                   "target")))
    assert np.mean(close) >= 0.9, close
    both = same & (fast.end_step == ref.end_step)
    assert both.mean() >= 0.8
    np.testing.assert_allclose(fast.recovery_time_s[both], ref.recovery_time_s[both], atol=1e-9)
    # the worlds are not trivial: some robots get far, some collide or stall
    assert len(set(ref.outcome.tolist())) >= 2


def test_numba_robots_never_inside_occupied_cells(grid_engines):
    specs, _, _, fast = grid_engines
    for i, spec in enumerate(specs):
        if "grid" in spec.layout:
            _brute_lane_ok(spec, fast.lane_traj(i), int(fast.end_step[i]),
                           fast.outcome[i] == COLLISION)


def test_engines_agree_on_the_barn_worlds():
    specs = _barn_specs()
    batch = make_batch(specs)
    ref, fast = simulate_reference(batch), simulate_numba(batch)
    assert np.array_equal(ref.outcome, fast.outcome)
    for i, spec in enumerate(specs):
        k = min(60, int(ref.end_step[i])) + 1
        for f in ("x", "y", "theta", "clearance"):
            np.testing.assert_allclose(fast.traj[f][i, :k], ref.traj[f][i, :k], atol=1e-9)
        _brute_lane_ok(spec, fast.lane_traj(i), int(fast.end_step[i]),
                       fast.outcome[i] == COLLISION)


def test_grid_lanes_are_independent(grid_folder):
    """Batch == single lanes == reversed batch, bit for bit, with several distinct grids and
    lanes without a grid in the same batch."""
    rng = np.random.default_rng(5)
    specs = [grid_spec(rng, 100 + i, grid_folder, with_grid=i % 3 != 1) for i in range(7)]
    specs = [RunSpec(s.run_id, {**s.params, "sim.max_time_s": 4.0}, s.waypoints, s.layout)
             for s in specs]
    full = simulate_numba(make_batch(specs))
    assert make_batch(specs).world.grids.n >= 3
    assert_lane_independent(specs, full)


# --------------------------------------------------------------------------------------------
# Stage kernels
# --------------------------------------------------------------------------------------------


def _grid_set(rng):
    grids = [_grid(_random_occ(rng, 17, 23, 0.12), 0.25, (-1.0, 0.5)),
             _grid(_random_occ(rng, 9, 40, 0.05), 0.1, (0.3, -0.2)),
             _grid(np.zeros((6, 5), bool), 0.5, (0.0, 0.0)),  # nothing occupied
             _grid(np.ones((4, 4), bool), 0.3, (2.0, 2.0))]
    return grids, gg.make_grid_set(grids)


def _poses(rng, grids, n):
    """Poses in, on the cell lines of, and outside each lane's grid."""
    index = rng.integers(-1, len(grids), n)
    x, y = np.zeros(n), np.zeros(n)
    for i, gi in enumerate(index):
        g = grids[max(gi, 0)]
        h, w = g.occupied.shape
        u, v = rng.uniform(-0.3, 1.3, 2)
        if i % 4 == 0:  # exactly on a cell corner
            u, v = rng.integers(0, w + 1) / w, rng.integers(0, h + 1) / h
        elif i % 4 == 1:  # exactly on a cell edge
            u = rng.integers(0, w + 1) / w
        x[i] = g.origin_xy[0] + u * w * g.resolution_m
        y[i] = g.origin_xy[1] + v * h * g.resolution_m
    return index, x, y


def test_grid_scan_kernel_matches_the_reference_exactly():
    rng = np.random.default_rng(8)
    grids, gs = _grid_set(rng)
    n, nb = 300, 96
    index, x, y = _poses(rng, grids, n)
    ang = rng.uniform(-math.pi, math.pi, n)[:, None] + np.linspace(-math.pi, math.pi, nb,
                                                                    endpoint=False)[None, :]
    c, s = np.cos(ang), np.sin(ang)
    # exact axis directions and diagonals (ties between x and y crossings)
    c[:, :6] = [1.0, -1.0, 0.0, 0.0, math.sqrt(0.5), -math.sqrt(0.5)]
    s[:, :6] = [0.0, 0.0, 1.0, -1.0, math.sqrt(0.5), math.sqrt(0.5)]
    rmax = rng.uniform(0.5, 8.0, n)
    rmax[:10] = np.inf
    ref = gg.grid_hits(x, y, c, s, gs, index, rmax)
    assert np.isfinite(ref).mean() > 0.2 and (ref == 0).any()
    gi, cells, gf, gm, _, _, _, _ = grid_arrays(gs, index)
    out = np.full((n, nb), np.inf)
    kgrid.cast_grid_batch(x, y, c, s, gi, cells, gf, gm, rmax, out)
    np.testing.assert_array_equal(out, ref)
    # without empty-space jumps: the same numbers
    plain = np.where(cells > 0, 0.0, cells).astype(np.float32)
    out2 = np.full((n, nb), np.inf)
    kgrid.cast_grid_batch(x, y, c, s, gi, plain, gf, gm, rmax, out2)
    np.testing.assert_array_equal(out2, ref)
    # minimum into existing returns (the scan's other obstacles): rays stop there early
    prior = np.where(rng.random((n, nb)) < 0.5, rng.uniform(0.0, 3.0, (n, nb)), np.inf)
    prior[:, 7] = 0.0
    out3 = prior.copy()
    kgrid.cast_grid_batch(x, y, c, s, gi, cells, gf, gm, rmax, out3)
    np.testing.assert_array_equal(out3, np.minimum(prior, ref))


def test_grid_clearance_kernel_matches_the_reference_exactly():
    rng = np.random.default_rng(9)
    grids, gs = _grid_set(rng)
    n = 2000
    index, x, y = _poses(rng, grids, n)
    far = rng.random(n) < 0.05  # well outside the arrays
    x[far] += rng.uniform(-20, 20, far.sum())
    ref = gg.distance_grid(x, y, gs, index)
    assert (ref < 0).any() and (ref == 0).any() and np.isinf(ref).any()
    gi, cells, gf, gm, dist, feat, _, _ = grid_arrays(gs, index)
    out = np.zeros(n)
    kgrid.grid_distance_batch(x, y, gi, cells, gf, gm, dist, feat, out)
    np.testing.assert_array_equal(out, ref)


def test_grid_arrays_without_grids_are_a_dummy():
    gi, cells, gf, gm, dist, feat, _, _ = grid_arrays(None, np.zeros(3))
    assert gi.tolist() == [-1, -1, -1] and cells.dtype == np.float32 and cells.shape[0] == 1


# --------------------------------------------------------------------------------------------
# The scan's grid cast by boundary cells (cast_grid_fan, the time loop's)
# --------------------------------------------------------------------------------------------


def _fan(nb, fov_rad, theta):
    """A scan's beams as pack.beam_layout lays them out: world unit vectors padded to 32
    beams (sim.sense.lidar's angles, then rotated by theta as geometry.ray_cast_fan does),
    the first angle, the spacing and the period [beams]."""
    if fov_rad >= 2.0 * math.pi - 1e-9:
        rel = -math.pi + np.arange(nb) * (2.0 * math.pi / nb)
        step = 2.0 * math.pi / nb
    else:
        rel = np.linspace(-fov_rad / 2.0, fov_rad / 2.0, nb)
        step = fov_rad / (nb - 1)
    cr, sr = np.cos(rel), np.sin(rel)
    nbp = (nb + 31) // 32 * 32
    c, s = np.zeros(nbp), np.zeros(nbp)
    ct, st = math.cos(theta), math.sin(theta)
    c[:nb] = ct * cr - st * sr
    s[:nb] = st * cr + ct * sr
    return c, s, float(rel[0]), step, 2.0 * math.pi / step


def _fan_cast(x, y, theta, fan, nb, gi, g, rmax, prior=None, cull=True):
    c, s, b0, step, period = fan
    raw = np.full(c.shape[0], np.inf) if prior is None else prior.copy()
    ws = kgrid.grid_scratch(c.shape[0], g.bnd.shape[2])
    kgrid.cast_grid_fan(x, y, theta, c, s, nb, b0, step if cull else 0.0, period, gi, g.cells,
                        g.gf, g.gm, g.bnd, g.nbnd, rmax, raw, ws)
    return raw[:nb]


def test_grid_fan_cast_matches_the_reference_exactly():
    """The loop's cast (boundary cells, the visiting criterion on the reference's quotients)
    gives grid_hits' distances bit for bit: poses inside, exactly on cell corners and edges,
    and outside the grids (random, empty and full ones), 360 and 270 deg fans of 90-720 beams
    with exact axis beams (theta 0 and pi/2: a zero component, cast by the traversal), finite
    and infinite ranges, minimum into earlier returns, and the unculled path (dbeam 0)."""
    rng = np.random.default_rng(21)
    grids, gs = _grid_set(rng)
    g = grid_arrays(gs, np.zeros(1, np.int64))
    n_hit = n_zero = 0
    for trial in range(400):
        gi, x, y = (int(v[0]) if k == 0 else float(v[0])
                    for k, v in enumerate(_poses(rng, grids, 1)))
        gi = max(gi, 0)
        nb = int(rng.choice([90, 180, 361, 720]))
        fov = float(rng.choice([2.0 * math.pi, math.radians(270.0)]))
        theta = float(rng.choice([0.0, math.pi / 2.0, rng.uniform(-math.pi, math.pi)]))
        rmax = float(rng.uniform(0.3, 8.0)) if trial % 5 else math.inf
        fan = _fan(nb, fov, theta)
        ref = gg.grid_hits(np.array([x]), np.array([y]), fan[0][None, :nb], fan[1][None, :nb],
                           gs, np.array([gi]), np.array([rmax]))[0]
        got = _fan_cast(x, y, theta, fan, nb, gi, g, rmax)
        np.testing.assert_array_equal(got, ref, err_msg=f"trial {trial}")
        n_hit += int(np.isfinite(ref).sum())
        n_zero += int((ref == 0).sum())
        if trial % 4 == 0:
            prior = np.where(rng.random(fan[0].shape[0]) < 0.5, rng.uniform(0, 3, fan[0].shape),
                             np.inf)
            np.testing.assert_array_equal(_fan_cast(x, y, theta, fan, nb, gi, g, rmax, prior),
                                          np.minimum(prior[:nb], ref))
        if trial % 8 == 1:
            np.testing.assert_array_equal(_fan_cast(x, y, theta, fan, nb, gi, g, rmax, cull=False),
                                          ref)
    assert n_hit > 10_000 and n_zero > 0  # the cases ran into cells, and from inside one


def test_grid_fan_cast_on_barn_worlds_matches_the_reference_exactly():
    """BARN's own grids (30 x 30 cells of 0.15 m) and laser (720 beams over 270 deg, 30 m):
    poses in the free cells of the field and in the pen before it, as the benchmark drives."""
    rng = np.random.default_rng(5)
    root = Path(__file__).resolve().parents[1] / "configs" / "maps" / "barn"
    worlds = [_grid(np.load(root / f"grid_{i}.npy").astype(bool), 0.15, (0.0, 0.0))
              for i in range(0, 300, 37)]
    gs = gg.make_grid_set(worlds)
    g = grid_arrays(gs, np.zeros(1, np.int64))
    for gi, w in enumerate(worlds):
        fr, fc = np.nonzero(~w.occupied)
        for k in range(12):
            if k < 9:
                j = rng.integers(len(fr))
                x, y = (fc[j] + rng.random()) * 0.15, (fr[j] + rng.random()) * 0.15
            else:
                x, y = rng.uniform(-2.5, -0.3), rng.uniform(0.3, 4.2)
            theta = float(rng.uniform(-math.pi, math.pi))
            fan = _fan(720, math.radians(270.0), theta)
            ref = gg.grid_hits(np.array([x]), np.array([y]), fan[0][None, :720],
                               fan[1][None, :720], gs, np.array([gi]), np.array([30.0]))[0]
            assert np.isfinite(ref).any()
            np.testing.assert_array_equal(_fan_cast(x, y, theta, fan, 720, gi, g, 30.0), ref)


def test_grid_fan_cast_with_a_nan_heading_reads_no_hit():
    """A NaN heading (a broken state) gives NaN beam directions: the reference's slab test fails
    for every ray (inf), and the cast must end (no span, no endless period loop)."""
    rng = np.random.default_rng(3)
    grids, gs = _grid_set(rng)
    g = grid_arrays(gs, np.zeros(1, np.int64))
    fan = _fan(180, 2.0 * math.pi, math.nan)
    x = grids[0].origin_xy[0] + 0.5 * grids[0].occupied.shape[1] * grids[0].resolution_m
    y = grids[0].origin_xy[1] + 0.5 * grids[0].occupied.shape[0] * grids[0].resolution_m
    ref = gg.grid_hits(np.array([x]), np.array([y]), fan[0][None, :180], fan[1][None, :180], gs,
                       np.array([0]), np.array([6.0]))[0]
    got = _fan_cast(x, y, math.nan, fan, 180, 0, g, 6.0)
    assert np.isinf(ref).all() and np.isinf(got).all()


@settings(max_examples=150, deadline=None)
@given(occ=st.lists(st.booleans(), min_size=20, max_size=20), u=st.floats(-0.5, 1.5),
       v=st.floats(-0.5, 1.5), theta=st.floats(-math.pi, math.pi),
       nb=st.integers(3, 400), full=st.booleans(), rmax=st.floats(0.05, 10.0))
def test_grid_fan_cast_property(occ, u, v, theta, nb, full, rmax):
    """Any 4 x 5 grid, pose and fan: the reference's distances."""
    grid = _grid(np.array(occ).reshape(4, 5), 0.2, (0.3, -0.1))
    gs = gg.make_grid_set([grid])
    g = grid_arrays(gs, np.zeros(1, np.int64))
    x, y = 0.3 + u * 1.0, -0.1 + v * 0.8
    fan = _fan(nb, 2.0 * math.pi if full or nb < 2 else math.radians(270.0), theta)
    ref = gg.grid_hits(np.array([x]), np.array([y]), fan[0][None, :nb], fan[1][None, :nb], gs,
                       np.array([0]), np.array([rmax]))[0]
    np.testing.assert_array_equal(_fan_cast(x, y, theta, fan, nb, 0, g, rmax), ref)


def test_boundary_cells_and_their_open_sides():
    """Hand-made 3 x 4 grid (row = y): the occupied cells with a free or outside neighbour,
    each with its open sides (lower x, higher x, lower y, higher y); the enclosed centre cell
    (1, 1) is not listed."""
    from purevfh.kernels.pack import boundary_cells
    occ = np.array([[1, 1, 1, 0],
                    [1, 1, 1, 0],
                    [1, 1, 1, 1]], dtype=bool)
    b = boundary_cells(occ)
    assert b.shape == (6, 9)
    got = {(int(col), int(row)): tuple(int(v) for v in sides)
           for col, row, *sides in b.T}
    assert (1, 1) not in got
    assert got[(0, 0)] == (1, 0, 1, 0)  # the grid's corner: outside below and to the left
    assert got[(2, 1)] == (0, 1, 0, 0)  # free cell (3, 1) on its right
    assert got[(2, 0)] == (0, 1, 1, 0)
    assert got[(3, 2)] == (0, 1, 1, 1)  # free (3, 1) below it, outside right and above
    assert got[(1, 2)] == (0, 0, 0, 1)


def test_half_span_bound_covers_asin():
    """cast_grid_fan culls a cell by its circumscribed circle's half-angle asin(q), q = r/d <=
    1/2, bounded by q (1 + q^2 / 5): asin's series q + q^3/6 + 3q^5/40 + ... stays below it up
    to q = 1/2 (0.5236 < 0.525); checked on a dense grid, with room left for the 2e-4 rad
    margin to absorb fast_atan2's ~1e-5 rad."""
    q = np.linspace(1e-9, 0.5, 200_001)
    assert np.all(q * (1.0 + 0.2 * q * q) - np.arcsin(q) >= 0.0)
