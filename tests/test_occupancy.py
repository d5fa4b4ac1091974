"""Occupancy-grid worlds: loaders, DDA ray casts, clearances, simulation and run ids."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from purevfh.engine.batching import make_batch
from purevfh.engine.dispatch import simulate
from purevfh.model.errors import ConfigError
from purevfh.model.interface import COLLISION
from purevfh.sim import occupancy_geometry as gg
from purevfh.sim.sense import lidar
from purevfh.sim.simulate import simulate_reference
from purevfh.study import config, space
from purevfh.worlds import occupancy as oc

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
BARN_TOML = REPO / "configs" / "barn3.toml"


def _pgm(path: Path, rows: list[list[int]]) -> None:
    h, w = len(rows), len(rows[0])
    path.write_bytes(f"P5\n# a comment\n{w} {h}\n255\n".encode() + bytes(sum(rows, [])))


def _grid(occ, res=0.25, origin=(0.0, 0.0)) -> oc.OccupancyGrid:
    return oc.OccupancyGrid(np.asarray(occ, dtype=bool), res, origin)


def _set(*grids) -> gg.GridSet:
    return gg.make_grid_set(list(grids))


# --------------------------------------------------------------------------------------------
# Loaders
# --------------------------------------------------------------------------------------------


def test_ros_map_orientation_thresholds_and_unknown(tmp_path):
    # image rows top -> bottom; 0 = black = occupied, 254 = free, 205 = unknown (between)
    _pgm(tmp_path / "m.pgm", [[0, 254, 254, 254],
                              [254, 205, 254, 254],
                              [254, 254, 254, 0]])
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [1.0, -2.0, 0.0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    g = oc.load_ros_map(tmp_path / "m.yaml")
    assert g.shape == (3, 4) and g.resolution_m == 0.5 and g.origin_xy == (1.0, -2.0)
    # the image's top row is max y: it becomes the last row
    assert g.occupied[2].tolist() == [True, False, False, False]
    assert g.occupied[1].tolist() == [False, True, False, False]  # unknown -> occupied
    assert g.occupied[0].tolist() == [False, False, False, True]
    assert g.extent == [1.0, -2.0, 3.0, -0.5]


def test_ros_negate_and_errors(tmp_path):
    _pgm(tmp_path / "m.pgm", [[0, 255]])
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 1\n")
    assert oc.load_ros_map(tmp_path / "m.yaml").occupied.tolist() == [[False, True]]
    (tmp_path / "bad.pgm").write_bytes(b"P2\n2 1\n255\n0 0")
    with pytest.raises(ConfigError, match="bad.pgm"):
        oc.read_pgm(tmp_path / "bad.pgm")
    (tmp_path / "short.pgm").write_bytes(b"P5\n4 4\n255\n\x00\x00")
    with pytest.raises(ConfigError, match="short.pgm.*truncated"):
        oc.read_pgm(tmp_path / "short.pgm")
    (tmp_path / "noimg.yaml").write_text("resolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(ConfigError, match="noimg.yaml.*image"):
        oc.load_ros_map(tmp_path / "noimg.yaml")
    with pytest.raises(ConfigError, match="missing.yaml"):
        oc.load_ros_map(tmp_path / "missing.yaml")


def test_movingai_map_and_scen(tmp_path):
    (tmp_path / "m.map").write_text("type octile\nheight 4\nwidth 5\nmap\n"
                                    "@....\n.T...\n..G..\n....O\n")
    g = oc.load_movingai_map(tmp_path / "m.map", 0.5)
    assert g.shape == (4, 5)
    assert g.occupied[3, 0] and g.occupied[2, 1] and not g.occupied[1, 2] and g.occupied[0, 4]
    assert g.occupied.sum() == 3
    (tmp_path / "m.scen").write_text("version 1\n0\tm.map\t5\t4\t0\t3\t4\t0\t5.0\n")
    start, goal = oc.load_movingai_scen(tmp_path / "m.scen", 0, 0.5)
    assert start == [0.25, 0.25] and goal == [2.25, 1.75]
    with pytest.raises(ConfigError, match="m.scen.*row 1"):
        oc.load_movingai_scen(tmp_path / "m.scen", 1, 0.5)
    (tmp_path / "bad.map").write_text("type octile\nheight 4\nmap\n....\n")
    with pytest.raises(ConfigError, match="bad.map"):
        oc.load_movingai_map(tmp_path / "bad.map", 0.5)


def test_barn_grid_and_path(tmp_path):
    arr = np.zeros((30, 30), dtype=np.uint8)
    arr[0] = arr[29] = 1
    np.save(tmp_path / "grid_0.npy", arr)
    g = oc.load_barn_grid(tmp_path / "grid_0.npy")
    assert g.resolution_m == 0.15 and g.occupied[0].all() and not g.occupied[1].any()
    cells = np.array([[5, 0], [5, 0], [5, 1], [5, 2], [6, 3], [7, 4]], dtype=np.int64)
    np.save(tmp_path / "path_0.npy", cells)
    wps = oc.barn_path(tmp_path / "path_0.npy")
    assert wps[0] == pytest.approx([0.075, 0.825]) and wps[-1] == pytest.approx([0.675, 1.125])
    assert 2 <= len(wps) < 5
    (tmp_path / "junk.npy").write_text("not numpy")
    with pytest.raises(ConfigError, match="junk.npy"):
        oc.load_barn_grid(tmp_path / "junk.npy")


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared benchmark data not present")
def test_shared_data_loads():
    g = oc.load_barn_grid(SHARED / "barn" / "grid_files" / "grid_0.npy")
    assert g.shape == (30, 30) and g.occupied[0].all() and g.occupied[29].all()
    depot = oc.load_ros_map(SHARED / "ros_maps" / "depot.yaml")
    assert depot.shape == (307, 604) and depot.resolution_m == 0.05 and depot.origin_xy == (0, 0)
    tb3 = oc.load_ros_map(SHARED / "ros_maps" / "tb3_sandbox.yaml")
    assert tb3.shape == (384, 384) and tb3.origin_xy == (-10.0, -10.0)
    m = oc.load_movingai_map(SHARED / "movingai" / "maze-32-32-4.map", 0.5)
    assert m.shape == (32, 32)
    wps = oc.barn_path(SHARED / "barn" / "path_files" / "path_0.npy")
    assert wps[0][0] < 0.15 and wps[-1][0] > 4.35  # column 0 -> column 29


# --------------------------------------------------------------------------------------------
# Ray casts
# --------------------------------------------------------------------------------------------


def test_dda_axis_ray_hits_cell_boundary_exactly():
    occ = np.zeros((8, 8), dtype=bool)
    occ[:, 5] = True
    gs = _set(_grid(occ, 0.25, (1.0, 2.0)))
    ox, oy = np.array([1.0 + 2.5 * 0.25]), np.array([2.0 + 3.5 * 0.25])  # centre of cell (3, 2)
    d = gg.ray_cast_grid(ox, oy, np.array([[0.0, np.pi, np.pi / 2]]), gs, np.array([0]))
    assert d[0, 0] == 0.625  # from x = 2.5 cells to the wall's edge at 5 cells, exactly
    assert np.isinf(d[0, 1]) and np.isinf(d[0, 2])


def test_dda_corner_and_origin_inside():
    res = 0.25
    checker = _grid([[0, 1], [1, 0]], res)  # (0,1) and (1,0) occupied: they touch at (0.25, 0.25)
    diag = _grid([[0, 0], [0, 1]], res)  # only (1,1): its corner is (0.25, 0.25)
    gs = _set(checker, diag)
    ox = np.array([0.125, 0.125, 0.3])
    oy = np.array([0.125, 0.125, 0.05])
    d = gg.ray_cast_grid(ox, oy, np.full((3, 1), np.pi / 4), gs, np.array([0, 1, 0]))
    assert d[:2, 0] == pytest.approx([0.125 * math.sqrt(2)] * 2, abs=1e-15)
    assert d[2, 0] == 0.0  # origin inside occupied cell (0, 1)


def test_scan_ranges_with_grid_in_bounds():
    g = _grid(np.random.default_rng(0).random((20, 20)) < 0.2, 0.25)
    gs = _set(g)
    n = 6
    rng = np.random.default_rng(1)
    x, y, th = rng.uniform(0, 5, n), rng.uniform(0, 5, n), rng.uniform(-3, 3, n)
    rel = lidar.beam_angles(90, 2 * np.pi)
    r = lidar.scan(x, y, th, rel, np.full(n, 3.0), np.tile([[-1.0, -1.0, 6.0, 6.0]], (n, 1)),
                   None, None, None, grid=(gs, np.zeros(n, dtype=np.int64)))
    assert r.shape == (n, 90) and (r >= 0).all() and (r <= 3.0).all() and (r < 3.0).any()


def _exact_hits(occ, res, ox, oy, ang):
    """Exact entry distances of the ray into every occupied cell (slab method), as
    (nearest over all cells it touches, nearest over cells it crosses by more than 1e-7 m):
    a ray through a cell's corner may or may not count as a hit, a real crossing must."""
    c, s = math.cos(ang), math.sin(ang)
    loose = strict = math.inf
    for r, col in zip(*np.nonzero(occ), strict=True):
        t0, t1 = -math.inf, math.inf
        for o, dcomp, lo in ((ox, c, col * res), (oy, s, r * res)):
            if abs(dcomp) < 1e-15:
                if not (lo <= o <= lo + res):
                    t0, t1 = math.inf, -math.inf
                continue
            a, b = (lo - o) / dcomp, (lo + res - o) / dcomp
            t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t1 >= max(t0, 0.0):
            entry = max(t0, 0.0)
            loose = min(loose, entry)
            if t1 - entry > 1e-7:
                strict = min(strict, entry)
    return loose, strict


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), fx=st.floats(0.01, 0.99), fy=st.floats(0.01, 0.99),
       ang=st.floats(-math.pi, math.pi))
@example(seed=392, fx=0.26476552423624433, fy=0.26476552423624433, ang=-0.4854221647806427)
def test_dda_matches_brute_force_march(seed, fx, fy, ang):
    """The DDA's first hit equals the exact nearest ray/cell intersection (a brute-force slab
    test over every occupied cell; a fixed-step march misses corner grazes)."""
    rng = np.random.default_rng(seed)
    occ = rng.random((7, 9)) < 0.25
    res = 0.3
    ox, oy = fx * 9 * res, fy * 7 * res
    d = gg.ray_cast_grid(np.array([ox]), np.array([oy]), np.array([[ang]]), _set(_grid(occ, res)),
                         np.array([0]))[0, 0]
    loose, strict = _exact_hits(occ, res, ox, oy, ang)
    if math.isinf(strict) and math.isinf(d):
        return  # leaves the grid (at most grazing a corner)
    assert loose - 1e-9 <= d <= strict + 1e-9


# --------------------------------------------------------------------------------------------
# Clearance
# --------------------------------------------------------------------------------------------


def _brute_clearance(occ, res, origin, px, py):
    rows, cols = np.nonzero(occ)
    x0, y0 = origin[0] + cols * res, origin[1] + rows * res
    qx = np.maximum(np.maximum(x0 - px, px - (x0 + res)), 0.0)
    qy = np.maximum(np.maximum(y0 - py, py - (y0 + res)), 0.0)
    return float(np.min(np.hypot(qx, qy), initial=np.inf))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), res=st.sampled_from([0.1, 0.25, 0.5]))
def test_clearance_matches_brute_force(seed, res):
    rng = np.random.default_rng(seed)
    occ = rng.random((12, 14)) < rng.uniform(0.02, 0.3)
    origin = (-0.3, 0.7)
    gs = _set(_grid(occ, res, origin))
    n = 40
    px = origin[0] + rng.uniform(-1, 15, n) * res
    py = origin[1] + rng.uniform(-1, 13, n) * res
    d = gg.distance_grid(px, py, gs, np.zeros(n, dtype=np.int64))
    for i in range(n):
        b = _brute_clearance(occ, res, origin, px[i], py[i])
        if math.isinf(b):
            assert math.isinf(d[i])
        elif b == 0.0:
            assert d[i] <= 1e-12
        elif b <= gg.EXACT_RADIUS_M:
            assert d[i] == pytest.approx(b, abs=1e-9)
        else:  # documented bound: 1.62 cells, plus twice the distance outside the array
            gx, gy = (px[i] - origin[0]) / res, (py[i] - origin[1]) / res
            out = math.hypot(max(-gx, gx - 14, 0.0), max(-gy, gy - 12, 0.0))
            assert b - 1e-9 <= d[i] <= b + (1.62 + 2 * out) * res + 1e-9


def test_edt_is_exact():
    occ = np.random.default_rng(3).random((23, 17)) < 0.05
    occ[0, 0] = True
    d, feat = gg.edt_with_features(occ)
    pts = np.argwhere(occ)
    for r in range(23):
        for c in range(17):
            b = np.sqrt(((pts - [r, c]) ** 2).sum(1)).min()
            assert d[r, c] == pytest.approx(b, abs=1e-12)
            assert occ[tuple(feat[r, c])] and np.hypot(*(feat[r, c] - [r, c])) == pytest.approx(b)


def test_edt_ties_take_the_first_nearest_cell_in_row_major_order():
    # cell (1, 1) is 1 cell from each of its four occupied neighbours: the feature is the first
    # of them in row-major order, (0, 1); both algorithms agree
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = occ[1, 0] = occ[1, 2] = occ[2, 1] = True
    for edt in (gg.edt_envelope, gg.edt_nearest):
        d, feat = edt(occ)
        assert d[1, 1] == 1.0 and tuple(feat[1, 1]) == (0, 1)
        assert d[0, 0] == 1.0 and tuple(feat[0, 0]) == (0, 1)  # (0, 1) before (1, 0)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), h=st.integers(1, 45), w=st.integers(1, 45),
       p=st.sampled_from([0.0, 0.003, 0.02, 0.1, 0.4, 0.8, 1.0]))
def test_edt_nearest_equals_envelopes_bit_for_bit(seed, h, w, p):
    # edt_with_features switched from the envelopes to the direct comparison on small grids
    # (a 20x faster sweep start on BARN): distances and features must be the same numbers,
    # ties included (random grids tie often), or clearances and run results would change
    occ = np.random.default_rng(seed).random((h, w)) < p
    d0, f0 = gg.edt_envelope(occ)
    d1, f1 = gg.edt_nearest(occ)
    assert d0.dtype == d1.dtype and f0.dtype == f1.dtype
    assert np.array_equal(d0, d1) and np.array_equal(f0, f1)


def test_edt_nearest_equals_envelopes_on_barn_worlds():
    # the worlds the sweep's start and its workers transform (every 7th of the 300)
    from purevfh.worlds import barn
    from purevfh.worlds.occupancy import grid_from_table

    for i in range(0, barn.WORLDS, 7):
        occ = grid_from_table(barn.load_world(i).layout["grid"]).occupied
        assert occ.size * occ.sum() <= gg.BRUTE_PAIRS  # edt_with_features takes edt_nearest
        d0, f0 = gg.edt_envelope(occ)
        d1, f1 = gg.edt_with_features(occ)
        assert np.array_equal(d0, d1) and np.array_equal(f0, f1)


def test_edt_large_grid_uses_the_envelopes():
    # above BRUTE_PAIRS the envelopes run; still exact: (1999, 1) is 1000 rows below and one
    # column right of the last occupied cell (999, 0)
    occ = np.zeros((2100, 2), dtype=bool)
    occ[:1000, 0] = True
    assert occ.size * occ.sum() > gg.BRUTE_PAIRS
    d, feat = gg.edt_with_features(occ)
    assert d[1999, 1] == math.sqrt(1000**2 + 1) and tuple(feat[1999, 1]) == (999, 0)


# --------------------------------------------------------------------------------------------
# Configs, simulation, run ids
# --------------------------------------------------------------------------------------------


def _barn_doc(grid_file="grid.npy", **extra):
    return {
        "sim": {"max_time_s": 30.0},
        "pure_pursuit": {"goal_radius_m": 1.0},
        "paths": {"p": [[-0.5, 2.25], [5.0, 2.25]]},
        "layouts": {"w": {"bounds": [-1.0, 0.0, 5.5, 4.5],
                          "grid": {"file": grid_file, "format": "barn", **extra}}},
        "scenario": {"path": "p", "layout": "w"},
    }


def _barn_arr():
    arr = np.zeros((30, 30), dtype=np.uint8)
    arr[0] = arr[29] = 1
    arr[12:16, 10] = 1
    arr[5:9, 20] = 1
    return arr


def test_run_id_follows_grid_content_not_location(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    arr = _barn_arr()
    np.save(tmp_path / "a" / "grid.npy", arr)
    np.save(tmp_path / "b" / "grid.npy", arr)
    ids = [space.expand(config.parse(_barn_doc(), str(tmp_path / d / "c.toml")))[0][0].run_id
           for d in ("a", "b")]
    assert ids[0] == ids[1]
    arr[3, 3] = 1
    np.save(tmp_path / "b" / "grid.npy", arr)
    cfg_b = config.parse(_barn_doc(), str(tmp_path / "b" / "c.toml"))
    assert space.expand(cfg_b)[0][0].run_id != ids[0]
    # a manifest's raw doc re-parsed from elsewhere with base_dir resolves the same files
    again = config.parse(cfg_b.raw, "elsewhere.toml", base_dir=tmp_path / "b")
    assert space.expand(again)[0][0].run_id == space.expand(cfg_b)[0][0].run_id
    sha = cfg_b.layouts["w"]["grid"]["sha256"]
    config.parse(_barn_doc(sha256=sha), str(tmp_path / "b" / "c.toml"))
    with pytest.raises(ConfigError, match="sha256"):
        config.parse(_barn_doc(sha256="0" * 64), str(tmp_path / "b" / "c.toml"))


def test_grid_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="nothere.npy"):
        config.parse(_barn_doc("nothere.npy"), str(tmp_path / "c.toml"))
    np.save(tmp_path / "grid.npy", _barn_arr())
    with pytest.raises(ConfigError, match="unknown key colour"):
        config.parse(_barn_doc(colour=1), str(tmp_path / "c.toml"))
    doc = _barn_doc()
    del doc["layouts"]["w"]["bounds"]
    doc["paths"]["p"] = [[0.5, 2.25], [4.0, 2.25]]
    cfg = config.parse(doc, str(tmp_path / "c.toml"))
    assert cfg.layouts["w"]["bounds"] == [0.0, 0.0, 4.5, 4.5]


def _barn_specs():
    cfg = config.load(BARN_TOML)
    specs, _ = space.expand(cfg, {"vfh.d_max_m": 1.5, "vfh.valley_threshold": 2.0})
    return specs


def _brute_lane_ok(spec, traj, end, collided):
    g = oc.grid_from_table(spec.layout["grid"])
    r = spec.params["robot.radius_m"]
    last = end if collided else end + 1
    for k in range(last):
        b = _brute_clearance(g.occupied, g.resolution_m, g.origin_xy, traj["x"][k], traj["y"][k])
        assert b >= r - 1e-9, (spec.label, k, b)


def test_simulated_robot_never_inside_occupied_cells():
    specs = _barn_specs()
    res = simulate_reference(make_batch(specs))
    for i, spec in enumerate(specs):
        tr = res.lane_traj(i)
        _brute_lane_ok(spec, tr, int(res.end_step[i]), res.outcome[i] == COLLISION)
    # a robot too wide for the field collides, and its clearance says so
    wide = [space.RunSpec("w", {**specs[0].params, "robot.radius_m": 0.6}, specs[0].waypoints,
                         specs[0].layout)]
    r2 = simulate_reference(make_batch(wide))
    assert r2.outcome[0] == COLLISION and r2.traj["clearance"][0, r2.end_step[0]] < 0


def test_batch_equals_single_lanes_with_grids():
    specs = _barn_specs()[::2]
    cfg = config.parse({"paths": {"p": [[0.0, 0.0], [6.0, 0.0]]},
                        "layouts": {"c": {"bounds": [-2, -3, 8, 3], "circles": [[3, 0.3, 0.4]]}},
                        "scenario": {"path": "p", "layout": "c"}, "sim": {"max_time_s": 8.0}},
                       "x.toml")
    specs = specs + space.expand(cfg)[0]
    batch = make_batch(specs)
    assert batch.world.grids is not None and batch.world.grids.n == len({
        s.layout["grid"]["sha256"] for s in specs if "grid" in s.layout})
    assert batch.world.grid_index.tolist()[-1] == -1
    full = simulate_reference(batch)
    for i, s in enumerate(specs):
        one = simulate_reference(make_batch([s]))
        assert one.outcome[0] == full.outcome[i] and one.end_step[0] == full.end_step[i]
        for k, v in one.lane_traj(0).items():
            np.testing.assert_array_equal(v, full.lane_traj(i)[k], err_msg=f"{s.label} {k}")


def test_auto_engine_runs_grids_on_the_numba_kernels():
    from purevfh.kernels.simulate import simulate_numba

    specs = _barn_specs()[:1]
    fast = simulate_numba(make_batch(specs))
    auto = simulate(make_batch(specs), engine="auto")
    np.testing.assert_array_equal(auto.traj["x"], fast.traj["x"])
    ref = simulate_reference(make_batch(specs))
    assert auto.outcome[0] == ref.outcome[0]


def test_barn_config_path_files():
    cfg = config.load(BARN_TOML)
    assert set(cfg.paths) == {"barn20", "barn29", "barn171"}
    for name, wps in cfg.paths.items():
        g = oc.grid_from_table(cfg.layouts[name]["grid"])
        assert g.shape == (30, 30) and len(wps) >= 2
        assert wps[0][0] < 0.15 and wps[-1][0] > 4.35
