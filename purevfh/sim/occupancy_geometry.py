"""Occupancy grids in the batched geometry: exact ray casts and clearances (NumPy reference).

Grids are stored once per distinct grid in a :class:`GridSet` (``G`` grids padded to a common
``(H, W)`` with free cells) and lanes point at them with a per-lane index (``-1`` = no grid), so
a thousand lanes on one map share one array. Cell ``(r, c)`` of grid ``g`` is the closed square
``[ox + c res, ox + (c + 1) res] x [oy + r res, oy + (r + 1) res]`` (row 0 = min y, see
:mod:`purevfh.worlds.occupancy`); outside its ``(H_g, W_g)`` cells a grid is free.

* :func:`ray_cast_grid` - Amanatides-Woo cell traversal, vectorized over all (lane, beam) rays
  (one NumPy step per cell crossed, on the rays still travelling). The distance is the exact
  ray parameter of the first boundary of an occupied cell (``t = (boundary - origin) / dir`` per
  crossing, never accumulated), 0 when the origin lies in or on an occupied cell, ``inf`` when the
  ray leaves the grid (or passes ``max_range``) without a hit. A ray through the common corner of
  occupied cells hits at the corner.
* :func:`distance_grid` - distance from a point to the union of occupied squares. Each grid
  carries an exact Euclidean distance transform between cell centres with the nearest occupied
  cell of every cell, the first in row-major order among equally near ones (Felzenszwalb-
  Huttenlocher lower envelopes, one 1-D pass along rows and one along columns; on small grids
  such as BARN's the same numbers by comparing every cell with every occupied cell). A query
  checks every occupied square within ``k_g = ceil(EXACT_RADIUS_M / res)``
  cells of its cell exactly (point-to-square distance) and also the square of its cell's nearest
  occupied cell; when the EDT proves that nothing lies within ``k_g`` cells the window is skipped.
  **Exactness:** the result is the exact point-to-square distance whenever that distance is at
  most ``k_g * res >= EXACT_RADIUS_M`` (so every collision test with a robot radius below
  ``EXACT_RADIUS_M`` is exact to the cell geometry); beyond it, it is an upper bound at most
  ``1.5 sqrt(2) - 0.5 ~ 1.62`` cells above the exact distance (for a point outside the grid's
  array, plus twice its distance to the array). Inside an occupied cell the value is
  negative: minus the distance to the nearest edge of that cell (a lower bound on the depth).

Both are pure functions of one lane's pose and grid, so lanes stay independent bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BRUTE_PAIRS", "EXACT_RADIUS_M", "GridSet", "distance_grid", "edt_envelope",
           "edt_nearest", "edt_with_features", "make_grid_set", "ray_cast_grid"]

#: Clearances up to (at least) this distance [m] are exact (module docstring).
EXACT_RADIUS_M = 0.75
_BIG = 1e12  # "no feature" in squared cell units; exact in float64 with the squares added to it
_SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True, eq=False)
class GridSet:
    """G occupancy grids padded to (Hm, Wm): occ (G,Hm,Wm) bool, res (G,), origin (G,2),
    size (G,2) int (H, W), dist (G,Hm,Wm) exact centre-to-centre distance [cells] to the nearest
    occupied cell (inf without any), feat (G,Hm,Wm,2) int (row, col) of that cell, k (G,) exact
    window half width [cells], sha (G,) content hashes."""

    occ: np.ndarray
    res: np.ndarray
    origin: np.ndarray
    size: np.ndarray
    dist: np.ndarray
    feat: np.ndarray
    k: np.ndarray
    sha: tuple[str, ...]

    @property
    def n(self) -> int:
        return self.occ.shape[0]


def _envelope_1d(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Felzenszwalb-Huttenlocher 1-D squared distance transform of every row of f (L, n):
    d[i, q] = min_p (q - p)^2 + f[i, p] and the argmin p; vectorized over rows (each row keeps
    its own lower envelope of parabolas)."""
    f = np.asarray(f, dtype=np.float64)
    nl, n = f.shape
    ar = np.arange(nl)
    v = np.zeros((nl, n), dtype=np.int64)  # parabola apexes of the envelope
    z = np.full((nl, n + 1), np.inf)  # boundaries between them
    z[:, 0] = -np.inf
    k = np.zeros(nl, dtype=np.int64)
    for q in range(1, n):
        fq = f[:, q] + q * q
        while True:
            vk = v[ar, k]
            s = (fq - (f[ar, vk] + vk * vk)) / (2.0 * (q - vk))
            pop = s <= z[ar, k]
            if not pop.any():
                break
            k = np.where(pop, k - 1, k)  # z[:, 0] = -inf: never below 0
        k = k + 1
        v[ar, k] = q
        z[ar, k] = s
        z[ar, k + 1] = np.inf
    d = np.empty((nl, n))
    arg = np.empty((nl, n), dtype=np.int64)
    k = np.zeros(nl, dtype=np.int64)
    for q in range(n):
        while True:
            adv = z[ar, k + 1] < q
            if not adv.any():
                break
            k = k + adv
        p = v[ar, k]
        d[:, q] = (q - p) ** 2 + f[ar, p]
        arg[:, q] = p
    return d, arg


def edt_envelope(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`edt_with_features` by two passes of Felzenszwalb-Huttenlocher lower envelopes
    (rows, then columns): O(H W) but a Python loop per row and column step."""
    occ = np.asarray(occ, dtype=bool)
    h, w = occ.shape
    feat = np.zeros((h, w, 2), dtype=np.int64)
    if not occ.any():
        return np.full((h, w), np.inf), feat
    f0 = np.where(occ, 0.0, _BIG)
    d1, col = _envelope_1d(f0)  # along each row: nearest occupied column
    d2, row = _envelope_1d(d1.T)  # along each column: combine rows
    d2, row = d2.T, row.T
    cc = np.arange(w)[None, :]
    feat[..., 0] = row
    feat[..., 1] = col[row, cc]
    return np.sqrt(d2), feat


#: Largest (cells x occupied cells) for which :func:`edt_with_features` compares every cell with
#: every occupied cell (:func:`edt_nearest`); above it the envelopes (:func:`edt_envelope`).
#: A BARN world is 900 cells x ~110 occupied = 1e5 pairs (~1 ms against ~20 ms of envelopes).
BRUTE_PAIRS = 4_000_000
_CHUNK_PAIRS = 1_000_000  # pairs per block of cells (8 MB of int64 squared distances)


def edt_nearest(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`edt_with_features` by comparing every cell centre with every occupied cell centre
    (in blocks of cells): the squared distances are exact integers, and of the nearest occupied
    cells the first in row-major order is taken (smallest row, then smallest column), which is
    the one :func:`edt_envelope` picks (a query on a breakpoint of an envelope takes the earlier
    parabola; tests/test_occupancy.py checks both agree bit for bit)."""
    occ = np.asarray(occ, dtype=bool)
    h, w = occ.shape
    feat = np.zeros((h, w, 2), dtype=np.int64)
    if not occ.any():
        return np.full((h, w), np.inf), feat
    pts = np.argwhere(occ)  # row-major: lexicographic (row, col)
    cells = np.indices((h, w)).reshape(2, -1).T
    d2 = np.empty(h * w, dtype=np.int64)
    arg = np.empty(h * w, dtype=np.int64)
    step = max(1, _CHUNK_PAIRS // len(pts))
    for a in range(0, h * w, step):
        q = cells[a:a + step]
        sq = (q[:, 0, None] - pts[None, :, 0]) ** 2 + (q[:, 1, None] - pts[None, :, 1]) ** 2
        arg[a:a + step] = sq.argmin(axis=1)  # the first minimum
        d2[a:a + step] = sq[np.arange(len(q)), arg[a:a + step]]
    feat[...] = pts[arg].reshape(h, w, 2)
    return np.sqrt(d2.astype(np.float64)).reshape(h, w), feat


def edt_with_features(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact Euclidean distance [cells] from every cell centre to the nearest occupied cell
    centre, and that cell's (row, col): (H, W) float (inf if nothing is occupied), (H, W, 2);
    of several nearest cells the first in row-major order. :func:`edt_nearest` on grids of up
    to :data:`BRUTE_PAIRS` (cell, occupied cell) pairs, else :func:`edt_envelope`: the same
    numbers bit for bit."""
    occ = np.asarray(occ, dtype=bool)
    if occ.size * int(occ.sum()) <= BRUTE_PAIRS:
        return edt_nearest(occ)
    return edt_envelope(occ)


_EDT_CACHE: dict[str, tuple[np.ndarray, np.ndarray]] = {}


def make_grid_set(grids: list) -> GridSet:
    """Stack distinct :class:`purevfh.worlds.occupancy.OccupancyGrid` objects into a GridSet."""
    g = len(grids)
    hm = max((q.occupied.shape[0] for q in grids), default=0)
    wm = max((q.occupied.shape[1] for q in grids), default=0)
    occ = np.zeros((g, hm, wm), dtype=bool)
    dist = np.full((g, hm, wm), np.inf)
    feat = np.zeros((g, hm, wm, 2), dtype=np.int64)
    for i, q in enumerate(grids):
        h, w = q.occupied.shape
        occ[i, :h, :w] = q.occupied
        key = q.sha256
        if key not in _EDT_CACHE:
            _EDT_CACHE[key] = edt_with_features(q.occupied)
        dist[i, :h, :w], feat[i, :h, :w] = _EDT_CACHE[key]
    res = np.array([q.resolution_m for q in grids], dtype=np.float64)
    return GridSet(
        occ=occ, res=res,
        origin=np.array([q.origin_xy for q in grids], dtype=np.float64).reshape(g, 2),
        size=np.array([q.occupied.shape for q in grids], dtype=np.int64).reshape(g, 2),
        dist=dist, feat=feat,
        k=np.ceil(EXACT_RADIUS_M / res - 1e-9).astype(np.int64),
        sha=tuple(q.sha256 for q in grids))


# --------------------------------------------------------------------------------------------
# Ray casts
# --------------------------------------------------------------------------------------------


def ray_cast_grid(ox, oy, angles, grids: GridSet, index, max_range=None) -> np.ndarray:
    """Distance [m] along each ray to the first occupied cell of its lane's grid -> (N, B).

    ``ox, oy`` (N,), ``angles`` (N, B) world-frame [rad], ``index`` (N,) grid of each lane (-1:
    none, gives ``inf``); with ``max_range`` (N,) [m] rays stop there (``inf`` beyond)."""
    angles = np.asarray(angles, dtype=np.float64)
    n = angles.shape[0]
    return grid_hits(np.asarray(ox, dtype=np.float64).reshape(n),
                     np.asarray(oy, dtype=np.float64).reshape(n),
                     np.cos(angles), np.sin(angles), grids, index, max_range)


def grid_hits(ox, oy, c, s, grids: GridSet, index, max_range=None) -> np.ndarray:
    """:func:`ray_cast_grid` for unit rays ``(c, s)`` (N, B) from ``(ox, oy)`` (N,)."""
    n, b = c.shape
    out = np.full(n * b, np.inf)
    index = np.asarray(index, dtype=np.int64).reshape(n)
    lanes = np.flatnonzero(index >= 0)
    if lanes.size == 0 or b == 0:
        return out.reshape(n, b)
    flat = (lanes[:, None] * b + np.arange(b)[None, :]).ravel()
    lane = np.repeat(lanes, b)
    g = index[lane]
    res = grids.res[g]
    hh = grids.size[g, 0].astype(np.float64)
    ww = grids.size[g, 1].astype(np.float64)
    gx = (ox[lane] - grids.origin[g, 0]) / res  # origin in cell units
    gy = (oy[lane] - grids.origin[g, 1]) / res
    cx = c.ravel()[flat]
    sy = s.ravel()[flat]
    tmax = np.full(flat.size, np.inf) if max_range is None else (
        np.broadcast_to(np.asarray(max_range, dtype=np.float64), (n,))[lane] / res)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # slab entry into the grid box [0, W] x [0, H] (cell units)
        ax0, ax1 = -gx / cx, (ww - gx) / cx
        ay0, ay1 = -gy / sy, (hh - gy) / sy
    zx = cx == 0.0
    inx = (gx >= 0.0) & (gx <= ww)
    ax0 = np.where(zx, np.where(inx, -np.inf, np.inf), ax0)
    ax1 = np.where(zx, np.where(inx, np.inf, -np.inf), ax1)
    zy = sy == 0.0
    iny = (gy >= 0.0) & (gy <= hh)
    ay0 = np.where(zy, np.where(iny, -np.inf, np.inf), ay0)
    ay1 = np.where(zy, np.where(iny, np.inf, -np.inf), ay1)
    t_in = np.maximum(np.maximum(np.minimum(ax0, ax1), np.minimum(ay0, ay1)), 0.0)
    t_out = np.minimum(np.maximum(ax0, ax1), np.maximum(ay0, ay1))
    live = (t_in <= t_out) & (t_in <= tmax)
    sel = np.flatnonzero(live)
    flat, g, res, gx, gy, cx, sy, tmax, t = (a[sel] for a in (flat, g, res, gx, gy, cx, sy, tmax,
                                                              t_in))
    hi_w = grids.size[g, 1] - 1
    hi_h = grids.size[g, 0] - 1
    ix = np.clip(np.floor(gx + t * cx), 0, hi_w).astype(np.int64)
    iy = np.clip(np.floor(gy + t * sy), 0, hi_h).astype(np.int64)
    stepx = np.where(cx > 0.0, 1, -1)
    stepy = np.where(sy > 0.0, 1, -1)
    offx = (cx > 0.0).astype(np.int64)  # the next x boundary is ix + offx
    offy = (sy > 0.0).astype(np.int64)
    hm, wm = grids.occ.shape[1:]
    occ = grids.occ.ravel()
    while flat.size:
        hit = occ[(g * hm + iy) * wm + ix]
        out[flat[hit]] = t[hit] * res[hit]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            tx = np.where(cx != 0.0, (ix + offx - gx) / cx, np.inf)
            ty = np.where(sy != 0.0, (iy + offy - gy) / sy, np.inf)
        alongx = tx <= ty
        t = np.maximum(t, np.where(alongx, tx, ty))
        ix = np.where(alongx, ix + stepx, ix)
        iy = np.where(alongx, iy, iy + stepy)
        go = ~hit & (ix >= 0) & (ix <= hi_w) & (iy >= 0) & (iy <= hi_h) & (t <= tmax)
        if not go.all():
            keep = np.flatnonzero(go)
            flat, g, res, gx, gy, cx, sy, tmax, t, ix, iy, stepx, stepy, offx, offy, hi_w, \
                hi_h = (a[keep] for a in (flat, g, res, gx, gy, cx, sy, tmax, t, ix, iy, stepx,
                                          stepy, offx, offy, hi_w, hi_h))
    return out.reshape(n, b)


# --------------------------------------------------------------------------------------------
# Distances
# --------------------------------------------------------------------------------------------


def _square_dist(gx, gy, r, c):
    """Distance [cells] from points (gx, gy) to the unit squares of cells (r, c)."""
    qx = np.maximum(np.maximum(c - gx, gx - (c + 1)), 0.0)
    qy = np.maximum(np.maximum(r - gy, gy - (r + 1)), 0.0)
    return np.hypot(qx, qy)


def distance_grid(px, py, grids: GridSet, index) -> np.ndarray:
    """Signed distance [m] from each point to its lane's occupied cells -> (N,) (module
    docstring for exactness); ``inf`` for lanes without a grid or without occupied cells."""
    px = np.asarray(px, dtype=np.float64).reshape(-1)
    py = np.asarray(py, dtype=np.float64).reshape(px.shape)
    n = px.shape[0]
    out = np.full(n, np.inf)
    index = np.asarray(index, dtype=np.int64).reshape(n)
    lanes = np.flatnonzero(index >= 0)
    if lanes.size == 0:
        return out
    g = index[lanes]
    res = grids.res[g]
    gx = (px[lanes] - grids.origin[g, 0]) / res
    gy = (py[lanes] - grids.origin[g, 1]) / res
    h, w = grids.size[g, 0], grids.size[g, 1]
    cc = np.clip(np.floor(gx), 0, w - 1).astype(np.int64)
    rr = np.clip(np.floor(gy), 0, h - 1).astype(np.int64)
    inside = (gx >= 0) & (gx < w) & (gy >= 0) & (gy < h)
    here = inside & grids.occ[g, rr, cc]
    d_edt = grids.dist[g, rr, cc]
    fr, fc = grids.feat[g, rr, cc, 0], grids.feat[g, rr, cc, 1]
    with np.errstate(invalid="ignore"):
        best = np.where(np.isfinite(d_edt), _square_dist(gx, gy, fr, fc), np.inf)
    k = grids.k[g]
    near = ~here & np.isfinite(d_edt) & ~(inside & (d_edt - _SQRT2 > k))
    sel = np.flatnonzero(near)
    if sel.size:
        kk = int(k[sel].max())
        off = np.arange(-kk, kk + 1)
        dr, dc = np.meshgrid(off, off, indexing="ij")
        dr, dc = dr.ravel(), dc.ravel()
        r2 = rr[sel, None] + dr[None, :]
        c2 = cc[sel, None] + dc[None, :]
        hm, wm = grids.occ.shape[1:]
        ok = ((r2 >= 0) & (r2 < hm) & (c2 >= 0) & (c2 < wm)
              & (np.maximum(np.abs(dr), np.abs(dc))[None, :] <= k[sel, None]))
        gs = g[sel, None]
        ok &= grids.occ.ravel()[(gs * hm + np.clip(r2, 0, hm - 1)) * wm + np.clip(c2, 0, wm - 1)]
        dw = np.where(ok, _square_dist(gx[sel, None], gy[sel, None], r2, c2), np.inf)
        best[sel] = np.minimum(best[sel], dw.min(axis=1))
    depth = np.minimum(np.minimum(gx - cc, cc + 1 - gx), np.minimum(gy - rr, rr + 1 - gy))
    out[lanes] = np.where(here, -depth, best) * res
    return out
