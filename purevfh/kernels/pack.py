"""Pack a Batch into the kernels' inputs (the NamedTuples of :mod:`purevfh.kernels.layout`):
parameter matrix, obstacle and path arrays, the beam fan, VFH cell tables, occupancy grids."""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from purevfh.sim.avoid import vfh
from purevfh.sim.batch import Batch
from purevfh.sim.simulate import beam_angles, max_steps_of

from . import occupancy_geometry as kgrid
from .geometry import pad_beams
from .layout import Beams, CellTables, Grids, Lanes, Paths, World, pack_params

#: Largest cell table side (cells); finer grids compute cell geometry in the kernel instead.
MAX_TABLE_SIDE = 2049


@functools.lru_cache(maxsize=32)
def cell_table(cell_size_m: float, d_max_m: float, sectors: int):
    """Distance and sector of every certainty-grid cell within d_max (plus a margin), computed
    with the reference expressions of vfh.certainty_histogram (so the kernel's values match it
    bit for bit). Returns (dist (side, side), sector (side, side) int32, extent E) where index
    [i + E, j + E] is the cell (i, j); E = -1 when the table would be too large.

    Cached and read-only (a sweep's batches share their cell sizes; building a table takes
    longer than simulating one lane for 200 steps); _tables copies them into the batch's."""
    e = int(math.ceil(d_max_m / cell_size_m)) + 2
    if 2 * e + 1 > MAX_TABLE_SIDE:
        return np.full((1, 1), np.inf), np.zeros((1, 1), np.int32), -1
    f = np.arange(-e, e + 1, dtype=np.float64)
    xc = (f + 0.5) * cell_size_m
    xx = np.broadcast_to(xc[:, None], (2 * e + 1, 2 * e + 1))
    yy = np.broadcast_to(xc[None, :], (2 * e + 1, 2 * e + 1))
    d = np.hypot(xx, yy)
    sec = vfh.sector_of_angle(np.arctan2(yy, xx), sectors)
    d = np.ascontiguousarray(d)
    sec = np.ascontiguousarray(sec, dtype=np.int32)
    d.flags.writeable = False
    sec.flags.writeable = False
    return d, sec, e


def _tables(cell_size_m: np.ndarray, d_max_m: np.ndarray, sectors: int):
    """One table per distinct cell size (sized for the largest d_max using it)."""
    uniq = sorted(set(cell_size_m.tolist()))
    lane_tab = np.searchsorted(np.asarray(uniq), cell_size_m)
    built = [cell_table(c, float(d_max_m[cell_size_m == c].max()), sectors) for c in uniq]
    side = max(t[0].shape[0] for t in built)
    tab_d = np.full((len(built), side, side), np.inf)
    tab_s = np.zeros((len(built), side, side), np.int32)
    tab_e = np.zeros(len(built), np.int64)
    for q, (d, s, e) in enumerate(built):
        tab_d[q, : d.shape[0], : d.shape[1]] = d
        tab_s[q, : s.shape[0], : s.shape[1]] = s
        tab_e[q] = e
    return lane_tab, tab_d, tab_s, tab_e


def beam_layout(angles: np.ndarray, fov_rad: float) -> tuple[float, float, float]:
    """(first angle, spacing, period in beams) of the uniformly spaced beams; spacing 0 turns
    angular culling off."""
    b = angles.shape[0]
    if b < 2:
        return float(angles[0]) if b else 0.0, 0.0, 0.0
    step = (2.0 * math.pi / b) if fov_rad >= 2.0 * math.pi - 1e-9 else fov_rad / (b - 1)
    return float(angles[0]), float(step), float(2.0 * math.pi / step)


def grid_arrays(grids, index=None) -> Grids:
    """Kernel form of a GridSet (purevfh.kernels.occupancy_geometry): layout.Grids (index (N,)
    int64, cells (G, Hm+2, Wm+2) float32, gf (G, 3), gm (G, 3) int64, dist (G, Hm, Wm), feat
    (G, Hm, Wm, 2) int64, bnd (G, 6, K) float64 and nbnd (G,) int64: boundary_cells).
    ``grids=None`` gives one dummy grid that no lane uses (same types, one compiled kernel)."""
    n = 0 if index is None else len(index)
    idx = np.full(n, -1, np.int64) if index is None or grids is None else np.ascontiguousarray(
        index, dtype=np.int64)
    if grids is None or grids.n == 0:
        return Grids(idx, np.full((1, 3, 3), kgrid.OUTSIDE, np.float32), np.ones((1, 3)),
                     np.ones((1, 3), np.int64), np.full((1, 1, 1), np.inf),
                     np.zeros((1, 1, 1, 2), np.int64), np.zeros((1, 6, 1)),
                     np.zeros(1, np.int64))
    g, hm, wm = grids.occ.shape
    cells = np.full((g, hm + 2, wm + 2), kgrid.OUTSIDE, np.float32)
    with np.errstate(invalid="ignore"):
        jump = grids.dist - math.sqrt(2.0) - kgrid.JUMP_MARGIN
    jump = np.where(jump >= kgrid.MIN_JUMP, jump, 0.0)  # inf (no occupied cell) stays inf
    for q in range(g):
        h, w = (int(v) for v in grids.size[q])
        cells[q, 1:h + 1, 1:w + 1] = np.where(grids.occ[q, :h, :w], kgrid.OCCUPIED,
                                              jump[q, :h, :w])
    gf = np.column_stack([grids.res, grids.origin[:, 0], grids.origin[:, 1]])
    gm = np.column_stack([grids.size[:, 0], grids.size[:, 1], grids.k]).astype(np.int64)
    found = [boundary_cells(grids.occ[q, :int(grids.size[q, 0]), :int(grids.size[q, 1])])
             for q in range(g)]
    bnd = np.zeros((g, 6, max(1, max(f.shape[1] for f in found))))
    for q, f in enumerate(found):
        bnd[q, :, :f.shape[1]] = f
    c = np.ascontiguousarray
    return Grids(idx, cells, c(gf, dtype=np.float64), c(gm), c(grids.dist, dtype=np.float64),
                 c(grids.feat, dtype=np.int64), bnd,
                 np.array([f.shape[1] for f in found], dtype=np.int64))


def boundary_cells(occ: np.ndarray) -> np.ndarray:
    """(6, K) float64 of the occupied cells of ``occ`` (H, W, row = y) with a free or outside
    4-neighbour, row-major: column, row, and 1.0 where the side at lower x, higher x, lower y,
    higher y is open (that neighbour free or outside the grid), else 0.0. The only cells a ray
    from outside them can hit first, through an open side facing it
    (kernels.occupancy_geometry.cast_grid_fan)."""
    occ = np.asarray(occ, dtype=bool)
    p = np.pad(occ, 1, constant_values=False)
    open_sides = [~p[1:-1, :-2], ~p[1:-1, 2:], ~p[:-2, 1:-1], ~p[2:, 1:-1]]
    rows, cols = np.nonzero(occ & np.logical_or.reduce(open_sides))
    return np.array([cols, rows] + [o[rows, cols] for o in open_sides], dtype=np.float64)


class Packed(NamedTuple):
    """A batch in the kernels' form (the inputs of kernels.simulate.simulate_lanes)."""

    lanes: Lanes
    world: World
    grids: Grids
    paths: Paths
    beams: Beams
    tables: CellTables
    sectors: int
    dt_s: float
    max_steps: int


def pack(batch: Batch) -> Packed:
    """Flat, contiguous kernel inputs of a batch."""
    n = batch.n
    p = batch.lanes
    lane_tab, tab_d, tab_s, tab_e = _tables(p["vfh.cell_size_m"].astype(np.float64),
                                            p["vfh.d_max_m"].astype(np.float64), batch.sectors)
    angles = beam_angles(batch)
    beam0, dbeam, period = beam_layout(angles, math.radians(float(p["sensor.fov_deg"][0])))
    crp, srp = pad_beams(np.cos(angles), np.sin(angles))
    w = batch.world
    path = batch.paths
    c = np.ascontiguousarray
    return Packed(
        lanes=Lanes(pack_params(p, n), c(batch.seeds.astype(np.uint64)),
                    c(lane_tab.astype(np.int64))),
        world=World(c(w.bounds), c(w.circles), c(w.rects), c(w.walls), c(w.bounce),
                    c(w.patrol)),
        grids=grid_arrays(w.grids if w.has_grids else None,
                          w.grid_index if w.has_grids else np.full(n, -1)),
        paths=Paths(c(path.points), c(path.seg_len), c(path.cum), c(path.total),
                    c(path.n_points.astype(np.int64))),
        beams=Beams(crp, srp, int(batch.beams), beam0, dbeam, period,
                    np.ascontiguousarray(angles, dtype=np.float64)),
        tables=CellTables(tab_d, tab_s, tab_e,
                          1 << max(6, int(math.ceil(math.log2(2 * batch.beams + 1))))),
        sectors=int(batch.sectors), dt_s=float(batch.dt_s), max_steps=max_steps_of(batch))
