"""The BARN benchmark as a world family: world ``i`` (0..299) by index, its two references, and
the difficulty measures of Perille et al. 2020 computed from its grid and A* path.

**Data.** ``grid_<i>.npy`` ((30, 30) uint8, 1 = obstacle, 0.15 m cells, rows 0 and 29 solid)
and ``path_<i>.npy`` ((n, 2) int (row, col) cells of the A* reference path from column 0 to
column 29) ship inside the package, in ``purevfh/worlds/data/maps/barn/`` (:data:`DATA_DIR` /
:data:`MAPS_SUBDIR`, package data: a wheel install has them), with their origin, licence and
checksums beside them (``README.md``, ``MANIFEST.tsv``); ``configs/maps/barn`` is a link to
that folder, so configs can name the files as ``maps/barn/...``. Frames as in
:mod:`purevfh.worlds.occupancy`:
x along increasing column, y along increasing row, cell (r, c) centred at
``((c + 0.5) * 0.15, (r + 0.5) * 0.15)`` [m].

**A run on world i** (``scenario.barn_world = i``) ignores ``scenario.path`` and
``scenario.layout`` and uses

* the layout ``{bounds = [-1, 0, 5.5, 4.5], grid = maps/barn/grid_<i>.npy}`` (the field plus 1 m
  of open ground before and after it, closed by the bounds);
* in mode ``path`` (``scenario.barn_mode``) the reference path: its cell centres thinned as
  :func:`purevfh.worlds.occupancy.barn_path` does; in mode ``goal`` the straight line from the
  path's first cell centre (the start) to its last (the goal), so that VFH alone finds the way,
  as BARN scores local planners.

**Difficulty measures**: :mod:`purevfh.worlds.barn_difficulty` (computed as the paper's code
does, on the 5 x 5 configuration space; re-exported here).
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError

from .barn_difficulty import (  # noqa: F401 - re-exported: the measures' former home
    DIFFICULTY_TABLE,
    MEASURES,
    difficulty,
    world_difficulty,
)
from .occupancy import BARN_RESOLUTION_M, barn_path, load_barn_grid, resolve_grid_table
from .package_data import BARN_SUBDIR as MAPS_SUBDIR
from .package_data import DATA_DIR

#: The benchmark's worlds are 0..WORLDS-1.
WORLDS = 300
MODES = ("path", "goal")
#: ``configs/`` of this checkout (not in a wheel install).
CONFIGS_DIR = Path(__file__).resolve().parents[2] / "configs"
# The world files are DATA_DIR / MAPS_SUBDIR / *.npy (package data, :mod:`.package_data`); the
# grid's file name as written there, ``maps/barn/grid_<i>.npy``, enters the run id with its
# content hash.
#: The field's 30 x 30 cells of 0.15 m plus 1 m of open ground before and after it [m].
BOUNDS = [-1.0, 0.0, 5.5, 4.5]
#: Half width [cells] of the square robot footprint the A* reference paths were planned for
#: (5 x 5 cells).
FOOTPRINT_HALF_CELLS = 2


@dataclass(frozen=True)
class BarnWorld:
    """One BARN world: its occupancy array, reference path cells and the scenario tables."""

    index: int
    occupied: np.ndarray  # bool (30, 30), [row, col], row 0 = min y
    cells: np.ndarray  # int (n, 2) distinct consecutive (row, col) cells of the A* path
    path_points: np.ndarray  # int (m, 2) the path file's points as published (start repeated)
    layout: dict[str, Any]  # the resolved layout (bounds + grid table)
    reference: list[list[float]]  # mode "path": thinned cell centres [m]
    straight: list[list[float]]  # mode "goal": [start, goal] [m]
    resolution_m: float = BARN_RESOLUTION_M

    @property
    def content_hash(self) -> str:
        """sha256 of the grid's and the published path's content (the difficulty cache key)."""
        h = hashlib.sha256()
        h.update(np.packbits(self.occupied).tobytes())
        h.update(self.path_points.astype(np.int64).tobytes())
        return h.hexdigest()


def world_files(index: int, data_dir: Path = DATA_DIR) -> tuple[Path, Path]:
    """(grid file, path file) of world ``index``."""
    d = data_dir / MAPS_SUBDIR
    return d / f"grid_{index}.npy", d / f"path_{index}.npy"


def check_index(index: Any, where: str = "") -> int:
    """The world index, or ConfigError naming ``scenario.barn_world`` and its range."""
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < WORLDS:
        raise ConfigError(f"{where}scenario.barn_world: must be a BARN world 0..{WORLDS - 1} "
                          f"(or -1 for none), got {index!r}")
    return index


def check_mode(mode: Any, where: str = "") -> str:
    """The mode, or ConfigError naming ``scenario.barn_mode`` and its values."""
    if mode not in MODES:
        raise ConfigError(f"{where}scenario.barn_mode: must be one of {', '.join(MODES)}, got "
                          f"{mode!r}")
    return mode


def distinct_cells(cells: np.ndarray) -> np.ndarray:
    """The path's cells with consecutive repeats dropped (the files repeat the start cell)."""
    cells = np.asarray(cells)
    keep = np.ones(len(cells), dtype=bool)
    keep[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    return cells[keep]


@functools.lru_cache(maxsize=WORLDS)
def load_world(index: int, data_dir: Path = DATA_DIR) -> BarnWorld:
    """World ``index`` read from ``data_dir/maps/barn`` (cached: one read per process; the
    same layout and waypoint objects for every run on it)."""
    grid_file, path_file = world_files(index, data_dir)
    for f in (grid_file, path_file):
        if not f.is_file():
            raise ConfigError(f"scenario.barn_world = {index}: {f} is missing (the 300 BARN "
                              f"worlds ship in the package, purevfh/worlds/data/{MAPS_SUBDIR}/)")
    grid = load_barn_grid(grid_file)
    reference = barn_path(path_file)
    points = np.load(path_file, allow_pickle=False)
    table = resolve_grid_table({"file": f"{MAPS_SUBDIR}/{grid_file.name}", "format": "barn"},
                               data_dir, f"scenario.barn_world = {index}: grid")
    return BarnWorld(index, grid.occupied, distinct_cells(points), points,
                     {"bounds": list(BOUNDS), "grid": table}, reference,
                     [reference[0], reference[-1]], grid.resolution_m)


def barn_scenario(index: int, mode: str, where: str = ""
                  ) -> tuple[list[list[float]], dict[str, Any]]:
    """(waypoints, layout) of a run on world ``index`` in ``mode`` (module docstring)."""
    w = load_world(check_index(index, where))
    return (w.reference if check_mode(mode, where) == "path" else w.straight), w.layout


# --------------------------------------------------------------------------------------------
# Geometry of the measures (pure functions of the occupancy array and the path cells)
# --------------------------------------------------------------------------------------------


def cell_centres_m(cells: np.ndarray, resolution_m: float = BARN_RESOLUTION_M) -> np.ndarray:
    """(n, 2) [x, y] centres [m] of (row, col) cells: x = (col + 0.5) res, y = (row + 0.5) res."""
    cells = np.asarray(cells, dtype=np.float64)
    return np.stack([(cells[:, 1] + 0.5) * resolution_m, (cells[:, 0] + 0.5) * resolution_m],
                    axis=1)


def gazebo_xy(x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
    """The benchmark's Gazebo coordinates [m] of a point of this frame: the data README puts
    cell (r, c) at Gazebo (-4.425 + 0.15 r, 5.175 + 0.15 c), i.e. Gazebo x = y - 4.5 and
    Gazebo y = x + 5.1 (the axes swap; the frames are otherwise parallel)."""
    return np.asarray(y_m) - 4.5, np.asarray(x_m) + 5.1


def path_length_m(cells: np.ndarray, resolution_m: float = BARN_RESOLUTION_M) -> float:
    """Length [m] of the polyline through the path's cell centres (a diagonal step is sqrt(2)
    cells): the reference length of the BARN score's t_opt."""
    xy = cell_centres_m(distinct_cells(cells), resolution_m)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _squares(occupied: np.ndarray, resolution_m: float) -> np.ndarray:
    """(N, 4) [x0, y0, x1, y1] of the occupied cells' squares [m]."""
    r, c = np.nonzero(occupied)
    return np.stack([c * resolution_m, r * resolution_m, (c + 1) * resolution_m,
                     (r + 1) * resolution_m], axis=1).astype(np.float64)


def closest_obstacle_m(points: np.ndarray, occupied: np.ndarray,
                       resolution_m: float = BARN_RESOLUTION_M) -> np.ndarray:
    """(n,) distance [m] from each point to the nearest occupied square (inf if none)."""
    sq = _squares(occupied, resolution_m)
    if not len(sq):
        return np.full(len(points), np.inf)
    px, py = points[:, 0:1], points[:, 1:2]
    dx = np.maximum(np.maximum(sq[None, :, 0] - px, px - sq[None, :, 2]), 0.0)
    dy = np.maximum(np.maximum(sq[None, :, 1] - py, py - sq[None, :, 3]), 0.0)
    return np.hypot(dx, dy).min(axis=1)


def write_difficulty_table(path: Path = DIFFICULTY_TABLE) -> None:
    """Compute the measures of all shipped worlds into ``path`` (tab-separated: world, content
    hash, path length [m], the measures; 17 significant digits). After changing
    :func:`~purevfh.worlds.barn_difficulty.difficulty`, regenerate it: ``python -c "from
    purevfh.worlds.barn import write_difficulty_table as w; w()"``."""
    lines = ["\t".join(["world", "sha256", "path_length_m", *MEASURES])]
    for i in range(WORLDS):
        w = load_world(i)
        d = difficulty(w.occupied, w.path_points, w.resolution_m)
        lines.append("\t".join([str(i), w.content_hash, repr(path_length_m(w.cells)),
                                *(repr(d[m]) for m in MEASURES)]))
    path.write_text("\n".join(lines) + "\n")


def footprint_violations(occupied: np.ndarray, cells: np.ndarray,
                         half_cells: int = FOOTPRINT_HALF_CELLS) -> list[tuple[int, int]]:
    """The path cells whose (2 half_cells + 1)^2 square footprint holds an occupied cell
    (cells outside the array are free): empty for a path planned for that footprint."""
    occupied = np.asarray(occupied, dtype=bool)
    pad = np.pad(occupied, half_cells, constant_values=False)
    k = 2 * half_cells + 1
    return [(int(r), int(c)) for r, c in distinct_cells(cells) if pad[r:r + k, c:c + k].any()]
