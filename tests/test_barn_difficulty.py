"""The BARN difficulty measures against a straight port of the paper's code
(tests/barn_difficulty_port.py, dperille/jackal-map-creation 295ca5c) and hand-derived cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.worlds import barn
from purevfh.worlds import barn_difficulty as bd

from . import barn_difficulty_port as port

RES = 0.15
#: The port's measures are in cells; purevfh's lengths are in metres (x 0.15 m).
SCALE = (RES, RES, 1.0, RES, 1.0)


def _ours(occupied, path):
    d = bd.difficulty(occupied, path)
    return [d[m] for m in bd.MEASURES]


def _port(occupied, path):
    return [v * s for v, s in zip(port.avg_all_metrics(occupied.astype(int).tolist(), path),
                                  SCALE, strict=True)]


@pytest.mark.parametrize("index", [0, 171, 299])
def test_shipped_worlds_equal_the_port_of_the_paper(index):
    # the acceptance of issue 24: the published grid and path (start point repeated, as the
    # paper's generator saved it), the paper's functions loop for loop vs the NumPy version
    grid_file, path_file = barn.world_files(index)
    grid, path = np.load(grid_file), np.load(path_file)
    assert _ours(grid, path) == pytest.approx(_port(grid, path), rel=0, abs=1e-9)
    # world_difficulty (the table lookup the runs use) gives the same numbers
    w = barn.load_world(index)
    assert [barn.world_difficulty(w)[m] for m in bd.MEASURES] == pytest.approx(
        _port(grid, path), rel=0, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.integers(6, 14), st.integers(6, 14), st.floats(0.0, 0.25), st.randoms())
def test_random_grids_equal_the_port(rows, cols, fill, rnd):
    # any grid and any path points (free or blocked in the C-space, repeats allowed): the
    # quirks on blocked cells (0, 0, -1, -1) and an empty C-space ((rows - 1) // 2) included
    grid = np.array([[rnd.random() < fill for _ in range(cols)] for _ in range(rows)])
    n = rnd.randint(2, 6)
    path = np.array([[rnd.randrange(rows), rnd.randrange(cols)] for _ in range(n)])
    if (path[0] == path[-1]).all():
        path[-1] = [(path[0][0] + 1) % rows, path[0][1]]  # tortuosity needs distinct ends
    assert _ours(grid, path) == pytest.approx(_port(grid, path), rel=0, abs=1e-9)


def test_c_space_is_the_5x5_footprint():
    # one obstacle blocks the 5 x 5 cells around it, clipped at the array's edge
    occ = np.zeros((8, 8), dtype=bool)
    occ[1, 5] = True
    want = np.zeros((8, 8), dtype=bool)
    want[0:4, 3:8] = True
    np.testing.assert_array_equal(bd.c_space(occ), want)
    assert np.array_equal(np.array(port.c_space(occ.astype(int).tolist()), dtype=bool), want)


def test_measures_of_a_corridor():
    # BARN's solid rows 0 and 29 only: the C-space blocks rows 0-2 and 27-29. From (14, 14):
    # nearest blocked cell row 2, 12 cells; visibility runs (the cell itself counted): right
    # 16, left 15, up 12 (rows 14..3), down 13 (14..26), diagonals 12, 12, 13, 13 steps of
    # sqrt 2 -> (56 + 50 sqrt 2) / 8 cells; narrowest axis the vertical one, 11 + 12 = 23 cells
    # (horizontal 14 + 15, diagonals 23 sqrt 2); nothing blocked within 3 steps: dispersion 0
    occ = np.zeros((30, 30), dtype=bool)
    occ[[0, 29]] = True
    path = np.array([[14, 14], [14, 14], [14, 15]])
    d = bd.difficulty(occ, path)
    blocked = bd.c_space(occ)
    cells = path[:1]
    assert bd.closest_obstacle_cells(blocked, cells)[0] == 12.0
    assert bd.visibility_cells(blocked, cells)[0] == pytest.approx((56 + 50 * math.sqrt(2)) / 8,
                                                                   abs=1e-12)
    assert bd.characteristic_dimension_cells(blocked, cells)[0] == 23.0
    assert d["dispersion"] == 0.0 and d["tortuosity"] == pytest.approx(1.0, abs=1e-15)
    # (14, 15): 12 cells too; lengths in metres, the mean over the three points
    assert d["closest_obstacle_m"] == pytest.approx(12 * RES, abs=1e-12)
    assert d["characteristic_dimension_m"] == pytest.approx(23 * RES, abs=1e-12)


def _dispersion(blocked_cells, shape=(20, 20), at=(10, 10)):
    """Dispersion at ``at`` of a C-space with just ``blocked_cells`` blocked (both versions)."""
    blocked = np.zeros(shape, dtype=bool)
    for rc in blocked_cells:
        blocked[rc] = True
    ours = int(bd.dispersion_changes(blocked, np.array([at]))[0])
    assert ours == port.dispersion(blocked.astype(int).tolist(), *at)
    return ours


def test_dispersion_keeps_the_papers_step_counts():
    # one blocked cell three knight moves (1, -2) away, at (13, 4): only that direction sees
    # it (the paper walks 3 steps when the 2 is negative) -> one arc, 2 changes; its mirror
    # image (-1, 2) x 3 = (7, 16) is beyond that direction's 2 steps (a +2 counts double): 0
    assert _dispersion([(13, 4)]) == 2
    assert _dispersion([(7, 16)]) == 0
    assert bd.DISPERSION_STEPS == (3, 2, 3, 2, 3, 2, 3, 3, 3, 3, 3, 3, 3, 3, 3, 2)


def test_dispersion_counts_in_the_papers_list_order():
    # (10, 7) is seen by (0, -1) only (180 deg), (4, 7) by (-2, -1) only (243 deg): adjacent in
    # the paper's list (indices 8, 9) -> one arc, 2 changes; in angle order 207 and 225 deg lie
    # between them and it would be 4
    assert _dispersion([(10, 7), (4, 7)]) == 2


def test_shipped_table_holds_the_measures_of_the_shipped_worlds():
    lines = bd.DIFFICULTY_TABLE.read_text().splitlines()
    head = lines[0].split("\t")
    assert head == ["world", "sha256", "path_length_m", *bd.MEASURES]
    rows = [dict(zip(head, ln.split("\t"), strict=True)) for ln in lines[1:]]
    assert [int(r["world"]) for r in rows] == list(range(barn.WORLDS))
    for r in rows:  # each row is keyed by the content of the world it describes
        assert r["sha256"] == barn.load_world(int(r["world"])).content_hash
    for i in (0, 171, 299):  # and holds what difficulty() computes from it (repr round-trips)
        w = barn.load_world(i)
        fresh = bd.difficulty(w.occupied, w.path_points)
        assert {m: float(rows[i][m]) for m in bd.MEASURES} == fresh
        assert float(rows[i]["path_length_m"]) == barn.path_length_m(w.cells)
