"""The BARN benchmark: score, world family, difficulty measures, reference paths, run ids."""

from __future__ import annotations

import csv
import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from purevfh.engine.barn_score import BARN_MAX_SPEED_MPS, barn_columns, barn_score
from purevfh.model.errors import ConfigError
from purevfh.study import config, space
from purevfh.worlds import barn
from purevfh.worlds.occupancy import load_barn_grid

REPO = Path(__file__).resolve().parents[1]
MAPS = barn.DATA_DIR / barn.MAPS_SUBDIR  # package data (configs/maps/barn links to it)
SHARED = REPO.parent / "shared" / "data"
#: The shipped worlds checked by the slower tests: every 30th, from the emptiest to the fullest.
SAMPLE = list(range(0, 300, 30))
RES = 0.15


BARN_TOML = REPO / "configs" / "barn.toml"
#: configs/barn.toml's default configuration on the earlier "field" geometry with the earlier
#: sensor (180 beams over 360 deg, 4 m, at the robot's centre): this file tests that geometry,
#: tests/test_barn_course.py the challenge's course.
DEFAULT = {"pure_pursuit.speed_mps": 1.0, "vfh.d_max_m": 2.0, "navigator.recovery": "boundary",
           "scenario.barn_geometry": "field", "scenario.barn_rules": "v2024",
           "vfh.variant": "report", "sensor.fov_deg": 360.0, "sensor.beams": 180,
           "sensor.range_max_m": 4.0, "sensor.offset_x_m": 0.0,
           "vfh.beam_spacing_weight": False}


def _doc(**scenario):
    return {"sim": {"max_time_s": 100.0}, "scenario": {"barn_world": 20, **scenario}}


def _specs(**axes):
    """Runs of configs/barn.toml's default configuration on the given axes (default: world 20
    in mode path)."""
    over = {**DEFAULT, "scenario.barn_world": 20, "scenario.barn_mode": "path"}
    over.update({k.replace("__", "."): v for k, v in axes.items()})
    return space.expand(config.load(BARN_TOML), over)[0]


# --- the score ------------------------------------------------------------------------------
def test_score_against_hand_values():
    t_opt = 2.5  # s: a 5 m reference path at the benchmark's 2 m/s
    t = np.array([2 * t_opt, 8 * t_opt, 30 * t_opt, 4 * t_opt, 1.0, 2 * t_opt, np.nan])
    ok = np.array([True, True, True, True, True, False, False])
    # t_opt / 2 t_opt = 0.5; at and beyond 8 t_opt: 1/8; 4 t_opt: 1/4; faster than 2 t_opt is
    # clipped up to 2 t_opt (0.5); a failure scores 0 whatever its time (even none).
    np.testing.assert_allclose(barn_score(ok, t, t_opt), [0.5, 0.125, 0.125, 0.25, 0.5, 0, 0],
                               rtol=0, atol=1e-15)
    assert BARN_MAX_SPEED_MPS == 2.0  # the data README's t_opt = length / 2 m/s


def test_barn_columns_of_simulated_runs():
    from purevfh.engine.runner import run_batch

    specs = _specs(scenario__barn_world=[20, 171], scenario__barn_mode=["path", "goal"])
    out = run_batch(specs, trajectories="none").metrics
    assert len(out) == 4 and out["scenario.barn_world"].tolist() == [20, 20, 171, 171]
    for _, row in out.iterrows():
        cells = barn.distinct_cells(np.load(MAPS / f"path_{row['scenario.barn_world']}.npy"))
        steps = np.abs(np.diff(cells, axis=0)).sum(axis=1)  # 1 = straight, 2 = diagonal
        length = RES * (np.sum(steps == 1) + math.sqrt(2) * np.sum(steps == 2))
        assert set(steps) <= {1, 2}
        assert row["barn_path_length_m"] == pytest.approx(length, rel=1e-12)
        assert row["barn_t_opt_s"] == pytest.approx(length / 2.0, rel=1e-12)
        want = (row["barn_t_opt_s"] / min(max(row["time_to_goal_s"], 2 * row["barn_t_opt_s"]),
                                          8 * row["barn_t_opt_s"])) if row["success"] else 0.0
        assert row["barn_score"] == pytest.approx(want, rel=1e-12)
    # world 20 is the easiest of the three bundled before (9.4 % occupied): the reference path
    # at 1 m/s reaches the goal, and under 2 t_opt (the robot stops 1 m early), so it scores 0.5
    easy = out[(out["scenario.barn_world"] == 20) & (out["scenario.barn_mode"] == "path")]
    assert bool(easy["success"].iloc[0]) and easy["barn_score"].iloc[0] == 0.5
    # a batch without BARN runs adds no column (existing experiments keep their schema)
    plain = config.parse({"paths": {"p": [[0, 0], [2, 0]]}, "layouts": {"b": {"bounds":
                          [-3, -3, 5, 3]}}, "scenario": {"path": "p", "layout": "b"}}, "p.toml")
    assert barn_columns(space.expand(plain)[0], out.iloc[:1]).columns.empty


# --- worlds by index ------------------------------------------------------------------------
@pytest.mark.parametrize("index", [0, 171])
def test_world_index_and_cell_to_metre_against_the_data_readme(index):
    grid_file, path_file = barn.world_files(index)
    assert (grid_file.name, path_file.name) == (f"grid_{index}.npy", f"path_{index}.npy")
    # the shipped files are the source set's (checksums of its MANIFEST, copied beside them)
    rows = {r["file"]: r for r in csv.DictReader(open(MAPS / "MANIFEST.tsv"), delimiter="\t")}
    # the grid rebuilt from the benchmark's world file of that index, its own path file
    assert rows[grid_file.name]["origin_path"].endswith(f"/world_{index}.world")
    assert rows[path_file.name]["origin_path"].endswith(f"/path_files/path_{index}.npy")
    for f in (grid_file, path_file):
        assert hashlib.sha256(f.read_bytes()).hexdigest() == rows[f.name]["sha256"]
        if SHARED.is_dir():
            kind = f.name.split("_")[0]
            assert f.read_bytes() == (SHARED / "barn" / f"{kind}_files" / f.name).read_bytes()
    w = barn.load_world(index)
    # README: (30, 30) uint8, 1 = obstacle, rows 0 and 29 solid, 0.15 m cells -> 4.5 m x 4.5 m
    raw = np.load(grid_file)
    assert raw.shape == (30, 30) and raw.dtype == np.uint8
    assert w.occupied[0].all() and w.occupied[29].all()
    assert load_barn_grid(grid_file).extent == [0.0, 0.0, 4.5, 4.5]
    # README: the path runs from column 0 to column 29
    assert w.cells[0][1] == 0 and w.cells[-1][1] == 29
    # cell (r, c) centre at ((c + 0.5) 0.15, (r + 0.5) 0.15); in Gazebo -4.425 + 0.15 r,
    # 5.175 + 0.15 c (README)
    (r0, c0), (r1, c1) = w.cells[0], w.cells[-1]
    assert w.reference[0] == pytest.approx([(c0 + 0.5) * RES, (r0 + 0.5) * RES], abs=1e-12)
    assert w.reference[-1] == pytest.approx([(c1 + 0.5) * RES, (r1 + 0.5) * RES], abs=1e-12)
    gx, gy = barn.gazebo_xy(*w.reference[0])
    assert (gx, gy) == pytest.approx((-4.425 + 0.15 * r0, 5.175 + 0.15 * c0), abs=1e-12)
    # a run on the index uses exactly that grid and path
    (spec,) = _specs(scenario__barn_world=index)
    assert spec.layout["grid"]["sha256"] == load_barn_grid(grid_file).sha256
    assert spec.layout["bounds"] == [-1.0, 0.0, 5.5, 4.5]
    assert spec.waypoints == w.reference and spec.label == f"barn{index}/path"


def test_modes_share_the_world_and_differ_in_the_reference():
    path, goal = _specs(scenario__barn_mode=["path", "goal"])
    assert goal.waypoints == [path.waypoints[0], path.waypoints[-1]]  # the straight line
    assert len(path.waypoints) > 2 and goal.layout is path.layout
    assert path.run_id != goal.run_id and goal.label == "barn20/goal"
    # the model never reads the world index: it is not packed into the lane arrays
    from purevfh.engine.batching import make_batch

    assert "scenario.barn_world" not in make_batch([path, goal]).lanes


@pytest.mark.parametrize(("key", "value", "words"), [
    ("barn_world", 300, "scenario.barn_world: must be >= -1 and <= 299"),
    ("barn_mode", "goals", "scenario.barn_mode: must be one of path, goal, got 'goals'"),
])
def test_bad_barn_values_are_refused_with_key_and_limit(key, value, words):
    with pytest.raises(ConfigError) as e:
        space.expand(config.parse(_doc(**{key: value}), "x.toml"))
    assert words in str(e.value)
    with pytest.raises(ConfigError, match="missing"):  # no world files in that checkout
        barn.load_world(3, Path("/nonexistent"))


# --- reference paths ------------------------------------------------------------------------
def _dense(points: np.ndarray, step_m: float = 0.005) -> np.ndarray:
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:], strict=True):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / step_m)) + 1)
        out.append(a + (b - a) * np.linspace(0.0, 1.0, n)[1:, None])
    return np.concatenate(out)


@pytest.mark.parametrize("index", SAMPLE)
def test_reference_path_is_collision_free_at_the_footprint(index):
    w = barn.load_world(index)
    # the A* footprint: no occupied cell in the 5 x 5 cells around any path cell (all 300
    # worlds were checked when the data was added: none violates it)
    assert barn.footprint_violations(w.occupied, w.cells) == []
    assert not w.occupied[tuple(w.cells.T)].any()
    # the robot of configs/barn.toml (radius 0.267 m) fits along both references it follows:
    # the cell-centre polyline and the thinned waypoints (min over all worlds: 0.375 m and
    # 0.321 m to the nearest occupied square)
    radius = config.load(REPO / "configs" / "barn.toml").base["robot.radius_m"]
    for pts in (barn.cell_centres_m(w.cells), np.asarray(w.reference)):
        assert barn.closest_obstacle_m(_dense(pts), w.occupied).min() >= radius


def test_footprint_check_finds_a_path_beside_an_obstacle():
    occ = np.zeros((30, 30), dtype=bool)
    occ[10, 12] = True
    cells = np.array([[12, c] for c in range(30)])  # two rows above the obstacle
    assert barn.footprint_violations(occ, cells) == [(12, c) for c in range(10, 15)]
    assert barn.footprint_violations(occ, cells + [1, 0]) == []  # three rows: clear


# --- difficulty measures: tests/test_barn_difficulty.py --------------------------------------


# --- run ids and stored experiments ---------------------------------------------------------
def test_run_ids_of_shipped_configs_did_not_change():
    # the new parameters at their defaults are not hashed: these ids were taken before they
    # were added (sha256 of the sorted ids, first 16 hex digits; model version 5's ids: every
    # run id hashes the model version, bumped for the scan's paired-normal range noise; model
    # version 4 gave a6a0c032..., 2f968902..., af75d785... with these same configs)
    for name, want in (("seed", "79a91126a0e2a523"), ("forest", "0a40abc09d6f4edc"),
                       ("barn3", "4e2ba061a198e465")):
        specs, _ = space.expand(config.load(REPO / "configs" / f"{name}.toml"))
        ids = ",".join(sorted(s.run_id for s in specs))
        assert hashlib.sha256(ids.encode()).hexdigest()[:16] == want, name


def test_barn_config_runs_every_world_in_both_modes():
    specs, g = space.expand(config.load(REPO / "configs" / "barn.toml"))
    # 300 worlds x 2 modes x 2 VFH variants x 2 rules x 2 speeds, under the 10,000 runs
    # that need --yes
    assert len(specs) == 4800 and len({s.run_id for s in specs}) == 4800
    assert g.axes["scenario.barn_world"] == list(range(300))
    assert g.axes["scenario.barn_mode"] == ["path", "goal"]
