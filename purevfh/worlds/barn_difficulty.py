"""The BARN difficulty measures (Perille et al. 2020), computed as the paper's code does.

Source read: dperille/jackal-map-creation at commit 295ca5cc7b9b0ecea93013f0c49c5a1ca4352151
(``c_space.py``, ``gen_world_ca.py`` ``JackalMap``, ``difficulty_quant.py``
``DifficultyMetrics.avg_all_metrics`` with ``disp_radius = 3``). This module re-expresses it with
NumPy; tests/barn_difficulty_port.py is a loop-for-loop port that the tests hold it equal to.

**Configuration space.** A cell is blocked when the grid has an obstacle in the 5 x 5 cells
around it (:data:`ROBOT_RADIUS_CELLS` = 2 on each side, the Jackal's footprint; cells of the
square outside the array count as free). All measures are taken on that C-space, in cells,
and reported in metres (x :data:`~purevfh.worlds.occupancy.BARN_RESOLUTION_M`, 0.15 m) where
they are lengths.

**Measures** (:func:`difficulty`), the first four averaged over every point of the published
path (which repeats its start point: it counts twice, as in the paper):

* ``closest_obstacle_m`` - Euclidean distance between the cell's centre and the nearest blocked
  cell's centre (the paper's best-first search over 8-neighbours returns exactly that);
* ``visibility_m`` - mean over the 8 king-move directions of the free run starting at the cell
  itself (counted) up to the first blocked cell or the array's edge, a diagonal cell worth
  sqrt 2; rays leaving through the open ends count too;
* ``dispersion`` [-] - along the 16 directions of :data:`DISPERSION_MOVES`, in the paper's list
  order, whether a blocked cell lies within the first :data:`DISPERSION_STEPS` steps; the
  cyclic number of changes of that flag. The step counts are the paper's: 3 cells of the
  radius 3 for the 8 king moves, and for the knight moves 2 steps when a component is +2 but 3
  when it is -2 (its loop counts a step as 2 only for a component equal to 2);
* ``characteristic_dimension_m`` - the minimum over 4 axes (horizontal, vertical, 2 diagonals)
  of the free run both ways from the cell, the cell itself not counted;
* ``tortuosity`` [-] - the path's arc length through its points over the distance between its
  first and last point.

On a blocked path cell the paper's functions give closest 0, visibility 0, dispersion -1 and
characteristic dimension -1; so do these (no shipped path has one). The measures of a world are
cached by its content hash; the shipped worlds' are in :data:`DIFFICULTY_TABLE`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .occupancy import BARN_RESOLUTION_M
from .package_data import BARN_SUBDIR, DATA_DIR

#: Cells the robot covers on each side of its centre cell (5 x 5 footprint), c_space.py.
ROBOT_RADIUS_CELLS = 2
#: The paper's dispersion radius [cells] (difficulty_quant.main: disp_radius = 3).
DISPERSION_RADIUS_CELLS = 3
#: The 16 dispersion directions (row step, col step) in the paper's list order (its third
#: quadrant runs 180, 243, 225, 207 degrees; the changes are counted in this order).
DISPERSION_MOVES = ((0, 1), (1, 2), (1, 1), (2, 1), (1, 0), (2, -1), (1, -1), (1, -2), (0, -1),
                    (-2, -1), (-1, -1), (-1, -2), (-1, 0), (-2, 1), (-1, 1), (-1, 2))
#: Steps taken along each dispersion move: the paper adds 2 per step when a component equals
#: +2, else 1, and walks while that count is below the radius.
DISPERSION_STEPS = tuple(-(-DISPERSION_RADIUS_CELLS // (2 if 2 in m else 1))
                         for m in DISPERSION_MOVES)
#: The 8 visibility directions.
KING_MOVES = tuple((dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1) if (dr, dc) != (0, 0))
#: The characteristic dimension's axes (each walked both ways).
AXES = ((0, 1), (1, 1), (1, 0), (1, -1))
#: Names of the measures returned by :func:`difficulty`, in column order.
MEASURES = ("closest_obstacle_m", "visibility_m", "dispersion", "characteristic_dimension_m",
            "tortuosity")
#: The shipped worlds' measures, keyed by content hash (:func:`write_difficulty_table`).
DIFFICULTY_TABLE = DATA_DIR / BARN_SUBDIR / "difficulty.tsv"


def c_space(occupied: np.ndarray, radius_cells: int = ROBOT_RADIUS_CELLS) -> np.ndarray:
    """bool (rows, cols): blocked where the (2 radius + 1)^2 square holds an obstacle."""
    occ = np.asarray(occupied, dtype=bool)
    k = 2 * radius_cells + 1
    pad = np.pad(occ, radius_cells, constant_values=False)
    out = np.zeros_like(occ)
    for dr in range(k):
        for dc in range(k):
            out |= pad[dr:dr + occ.shape[0], dc:dc + occ.shape[1]]
    return out


def _ray(blocked: np.ndarray, cells: np.ndarray, move: tuple[int, int], first: int, steps: int
         ) -> tuple[np.ndarray, np.ndarray]:
    """(inside, hit): (n, steps) bool, whether the cell ``k`` moves from each path cell
    (k = first .. first + steps - 1) lies in the array, and whether it is blocked there."""
    k = np.arange(first, first + steps)
    r = cells[:, :1] + k * move[0]
    c = cells[:, 1:] + k * move[1]
    rows, cols = blocked.shape
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    hit = np.zeros(r.shape, dtype=bool)
    hit[inside] = blocked[r[inside], c[inside]]
    return inside, hit


def _free_run(blocked: np.ndarray, cells: np.ndarray, move: tuple[int, int], first: int
              ) -> np.ndarray:
    """(n,) number of consecutive free cells in the array from step ``first`` on."""
    inside, hit = _ray(blocked, cells, move, first, max(blocked.shape) + 1)
    return np.cumprod(inside & ~hit, axis=1).sum(axis=1)


def closest_obstacle_cells(blocked: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(n,) distance [cells] from each cell to the nearest blocked cell (centre to centre);
    the paper's (rows - 1) // 2 when nothing is blocked."""
    br, bc = np.nonzero(blocked)
    if not len(br):
        return np.full(len(cells), float((blocked.shape[0] - 1) // 2))
    d2 = (cells[:, :1] - br) ** 2 + (cells[:, 1:] - bc) ** 2
    return np.sqrt(d2.min(axis=1).astype(np.float64))


def visibility_cells(blocked: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(n,) mean over :data:`KING_MOVES` of the free run from the cell itself [cells]."""
    runs = [_free_run(blocked, cells, m, 0) * math.hypot(*m) for m in KING_MOVES]
    return np.sum(runs, axis=0) / len(KING_MOVES)


def dispersion_changes(blocked: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(n,) cyclic count of changes of 'blocked within reach' over :data:`DISPERSION_MOVES`
    (-1 on a blocked cell)."""
    walls = np.stack([np.any(np.logical_and(*_ray(blocked, cells, m, 1, s)), axis=1)
                      for m, s in zip(DISPERSION_MOVES, DISPERSION_STEPS, strict=True)], axis=1)
    changes = (walls != np.roll(walls, -1, axis=1)).sum(axis=1)
    return np.where(blocked[cells[:, 0], cells[:, 1]], -1, changes)


def characteristic_dimension_cells(blocked: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(n,) minimum over :data:`AXES` of the free run both ways, the cell not counted
    [cells] (-1 on a blocked cell)."""
    lengths = [(_free_run(blocked, cells, a, 1) + _free_run(blocked, cells, (-a[0], -a[1]), 1))
               * math.hypot(*a) for a in AXES]
    best = np.minimum(np.min(lengths, axis=0), float(sum(blocked.shape)))
    return np.where(blocked[cells[:, 0], cells[:, 1]], -1.0, best)


def tortuosity(points: np.ndarray) -> float:
    """Arc length through the points over the distance between the first and the last [-]."""
    p = np.asarray(points, dtype=np.float64)
    return float(np.hypot(*np.diff(p, axis=0).T).sum() / np.hypot(*(p[-1] - p[0])))


def difficulty(occupied: np.ndarray, path: np.ndarray, resolution_m: float = BARN_RESOLUTION_M
               ) -> dict[str, float]:
    """The five measures (module docstring) of a grid and its published path (int (m, 2)
    (row, col) points, repeats kept), keyed by :data:`MEASURES`; lengths in metres."""
    blocked = c_space(occupied)
    cells = np.asarray(path, dtype=np.int64).reshape(-1, 2)
    return {
        "closest_obstacle_m": float(closest_obstacle_cells(blocked, cells).mean()) * resolution_m,
        "visibility_m": float(visibility_cells(blocked, cells).mean()) * resolution_m,
        "dispersion": float(dispersion_changes(blocked, cells).mean()),
        "characteristic_dimension_m":
            float(characteristic_dimension_cells(blocked, cells).mean()) * resolution_m,
        "tortuosity": tortuosity(cells),
    }


_DIFFICULTY: dict[str, dict[str, float]] = {}
_TABLE_READ: list[Path] = []


def _read_table(path: Path) -> None:
    """Put the rows of a difficulty table into the cache (each under its content hash)."""
    if path in _TABLE_READ or not path.is_file():
        return
    _TABLE_READ.append(path)
    lines = path.read_text().splitlines()
    head = lines[0].split("\t")
    for line in lines[1:]:
        row = dict(zip(head, line.split("\t"), strict=True))
        _DIFFICULTY[row["sha256"]] = {m: float(row[m]) for m in MEASURES}


def world_difficulty(world, table: Path | None = DIFFICULTY_TABLE) -> dict[str, float]:
    """:func:`difficulty` of a :class:`~purevfh.worlds.barn.BarnWorld`, cached by its content
    hash: from the shipped table when it holds that hash, else computed once."""
    key = world.content_hash
    if key not in _DIFFICULTY and table is not None:
        _read_table(table)
    if key not in _DIFFICULTY:
        _DIFFICULTY[key] = difficulty(world.occupied, world.path_points, world.resolution_m)
    return _DIFFICULTY[key]

