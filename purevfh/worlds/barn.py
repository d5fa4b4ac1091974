"""The BARN benchmark as a world family: world ``i`` (0..299) by index, its two references, and
the difficulty measures of Perille et al. 2020 computed from its grid and A* path.

**Data.** ``configs/maps/barn/grid_<i>.npy`` ((30, 30) uint8, 1 = obstacle, 0.15 m cells, rows 0
and 29 solid) and ``path_<i>.npy`` ((n, 2) int (row, col) cells of the A* reference path from
column 0 to column 29), with their origin, licence and checksums beside them
(``configs/maps/README.md``, ``MANIFEST.tsv``). Frames as in :mod:`purevfh.worlds.occupancy`:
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

**Difficulty measures** (:func:`difficulty`), each averaged over the reference path's distinct
cells except tortuosity. They follow the paper's definitions but are computed on the occupancy
grid the robot drives in (not on a configuration space) with exact ray-square geometry, in
metres; obstacles are the occupied cells' squares, rays start at the path cell's centre and are
cast in :data:`RAYS` directions ``2 pi k / RAYS``:

* ``closest_obstacle_m`` - distance from the cell centre to the nearest occupied square;
* ``visibility_m`` - mean length of the rays that end on an occupied square inside the array
  (rays leaving it through the open ends, columns < 0 or > 29, are left out, as in the paper);
* ``dispersion`` [-] - how often, going round the :data:`RAYS` directions, a ray changes from
  reaching an obstacle within :data:`DISPERSION_RADIUS_M` (3 cells, the paper's radius) to not
  reaching one, or back (cyclic count): about twice the number of gaps around the cell;
* ``characteristic_dimension_m`` - the narrowest axis: the minimum over the RAYS / 2 axes of the
  free length along the axis in both directions (each ray ends on an obstacle or at the array's
  edge);
* ``tortuosity`` [-] - the reference path's arc length over the distance between its end cells.

The measures of a world are cached by the content hash of its grid and path, so a sweep
computes them once per world and process, not per run.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError

from .occupancy import BARN_RESOLUTION_M, barn_path, load_barn_grid, resolve_grid_table

#: The benchmark's worlds are 0..WORLDS-1.
WORLDS = 300
MODES = ("path", "goal")
#: ``configs/`` of this checkout; the world files are ``maps/barn/*.npy`` below it (the grid's
#: file name as written there enters the run id with the grid's content hash).
CONFIGS_DIR = Path(__file__).resolve().parents[2] / "configs"
MAPS_SUBDIR = "maps/barn"
#: The field's 30 x 30 cells of 0.15 m plus 1 m of open ground before and after it [m].
BOUNDS = [-1.0, 0.0, 5.5, 4.5]
#: Rays per path cell for the visibility, dispersion and characteristic-dimension measures.
RAYS = 64
#: Reach of a dispersion ray [m]: 3 cells of 0.15 m, the radius the paper uses.
DISPERSION_RADIUS_M = 3 * BARN_RESOLUTION_M
#: Half width [cells] of the square robot footprint the A* reference paths were planned for
#: (5 x 5 cells).
FOOTPRINT_HALF_CELLS = 2
#: Names of the measures returned by :func:`difficulty`, in column order.
MEASURES = ("closest_obstacle_m", "visibility_m", "dispersion", "characteristic_dimension_m",
            "tortuosity")


@dataclass(frozen=True)
class BarnWorld:
    """One BARN world: its occupancy array, reference path cells and the scenario tables."""

    index: int
    occupied: np.ndarray  # bool (30, 30), [row, col], row 0 = min y
    cells: np.ndarray  # int (n, 2) distinct consecutive (row, col) cells of the A* path
    layout: dict[str, Any]  # the resolved layout (bounds + grid table)
    reference: list[list[float]]  # mode "path": thinned cell centres [m]
    straight: list[list[float]]  # mode "goal": [start, goal] [m]
    resolution_m: float = BARN_RESOLUTION_M

    @property
    def content_hash(self) -> str:
        """sha256 of the grid's and the path's content (the difficulty cache key)."""
        h = hashlib.sha256()
        h.update(np.packbits(self.occupied).tobytes())
        h.update(self.cells.astype(np.int64).tobytes())
        return h.hexdigest()


def world_files(index: int, configs_dir: Path = CONFIGS_DIR) -> tuple[Path, Path]:
    """(grid file, path file) of world ``index``."""
    d = configs_dir / MAPS_SUBDIR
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
def load_world(index: int, configs_dir: Path = CONFIGS_DIR) -> BarnWorld:
    """World ``index`` read from ``configs_dir/maps/barn`` (cached: one read per process; the
    same layout and waypoint objects for every run on it)."""
    grid_file, path_file = world_files(index, configs_dir)
    for f in (grid_file, path_file):
        if not f.is_file():
            raise ConfigError(f"scenario.barn_world = {index}: {f} is missing (the 300 BARN "
                              f"worlds ship in configs/{MAPS_SUBDIR}/)")
    grid = load_barn_grid(grid_file)
    reference = barn_path(path_file)
    cells = distinct_cells(np.load(path_file, allow_pickle=False))
    table = resolve_grid_table({"file": f"{MAPS_SUBDIR}/{grid_file.name}", "format": "barn"},
                               configs_dir, f"scenario.barn_world = {index}: grid")
    return BarnWorld(index, grid.occupied, cells, {"bounds": list(BOUNDS), "grid": table},
                     reference, [reference[0], reference[-1]], grid.resolution_m)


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


def ray_lengths_m(points: np.ndarray, angles_rad: np.ndarray, occupied: np.ndarray,
                  resolution_m: float = BARN_RESOLUTION_M) -> tuple[np.ndarray, np.ndarray]:
    """(hit, edge): (n, K) distance [m] along each ray to the first occupied square (inf when
    it misses them all) and to the edge of the array (slab intersections, exact)."""
    sq = _squares(occupied, resolution_m)
    dx, dy = np.cos(angles_rad), np.sin(angles_rad)
    px, py = points[:, 0][:, None, None], points[:, 1][:, None, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        ix, iy = 1.0 / dx[None, :, None], 1.0 / dy[None, :, None]
        if len(sq):
            tx0, tx1 = (sq[None, None, :, 0] - px) * ix, (sq[None, None, :, 2] - px) * ix
            ty0, ty1 = (sq[None, None, :, 1] - py) * iy, (sq[None, None, :, 3] - py) * iy
            t_in = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
            t_out = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
            hits = (t_out >= np.maximum(t_in, 0.0)) & ~np.isnan(t_in) & ~np.isnan(t_out)
            hit = np.where(hits, np.maximum(t_in, 0.0), np.inf).min(axis=2)
        else:
            hit = np.full((len(points), len(angles_rad)), np.inf)
        h, w = occupied.shape
        ex = np.where(dx[None, :] > 0, (w * resolution_m - px[:, :, 0]) * ix[:, :, 0],
                      np.where(dx[None, :] < 0, -px[:, :, 0] * ix[:, :, 0], np.inf))
        ey = np.where(dy[None, :] > 0, (h * resolution_m - py[:, :, 0]) * iy[:, :, 0],
                      np.where(dy[None, :] < 0, -py[:, :, 0] * iy[:, :, 0], np.inf))
    return hit, np.minimum(ex, ey)


def difficulty(occupied: np.ndarray, cells: np.ndarray,
               resolution_m: float = BARN_RESOLUTION_M, rays: int = RAYS) -> dict[str, float]:
    """The five difficulty measures of a world (module docstring), keyed by :data:`MEASURES`."""
    occupied = np.asarray(occupied, dtype=bool)
    cells = distinct_cells(cells)
    pts = cell_centres_m(cells, resolution_m)
    angles = 2.0 * np.pi * np.arange(rays) / rays
    hit, edge = ray_lengths_m(pts, angles, occupied, resolution_m)
    inside = hit <= edge
    counted = inside.sum(axis=1)
    vis = np.where(counted > 0, np.where(inside, hit, 0.0).sum(axis=1) / np.maximum(counted, 1),
                   np.nan)
    blocked = hit <= DISPERSION_RADIUS_M
    changes = (blocked != np.roll(blocked, -1, axis=1)).sum(axis=1)
    free = np.minimum(hit, edge)
    half = rays // 2
    axis_len = free[:, :half] + free[:, half:2 * half]
    chord = float(np.hypot(*(pts[-1] - pts[0])))
    return {
        "closest_obstacle_m": float(closest_obstacle_m(pts, occupied, resolution_m).mean()),
        "visibility_m": float(np.nanmean(vis)),
        "dispersion": float(changes.mean()),
        "characteristic_dimension_m": float(axis_len.min(axis=1).mean()),
        "tortuosity": path_length_m(cells, resolution_m) / chord if chord > 0 else float("nan"),
    }


#: The measures of the shipped worlds, keyed by content hash (:func:`write_difficulty_table`).
DIFFICULTY_TABLE = CONFIGS_DIR / MAPS_SUBDIR / "difficulty.tsv"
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


def world_difficulty(world: BarnWorld, table: Path | None = DIFFICULTY_TABLE
                     ) -> dict[str, float]:
    """:func:`difficulty` of a world, cached by its content hash: from the shipped table when
    it holds that hash (computing all 300 takes several seconds), else computed once."""
    key = world.content_hash
    if key not in _DIFFICULTY and table is not None:
        _read_table(table)
    if key not in _DIFFICULTY:
        _DIFFICULTY[key] = difficulty(world.occupied, world.cells, world.resolution_m)
    return _DIFFICULTY[key]


def write_difficulty_table(path: Path = DIFFICULTY_TABLE) -> None:
    """Compute the measures of all shipped worlds into ``path`` (tab-separated: world, content
    hash, path length [m], the measures; 17 significant digits). After changing
    :func:`difficulty`, regenerate it: ``python -c "from purevfh.worlds.barn import *;
    write_difficulty_table()"``."""
    lines = ["\t".join(["world", "sha256", "path_length_m", *MEASURES])]
    for i in range(WORLDS):
        w = load_world(i)
        d = difficulty(w.occupied, w.cells, w.resolution_m)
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
