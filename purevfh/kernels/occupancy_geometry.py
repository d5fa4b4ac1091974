"""numba kernels of the occupancy-grid geometry (mirrors :mod:`purevfh.sim.occupancy_geometry`).

One lane at a time, called from the time loop (:func:`purevfh.kernels.simulate.run_lane`):

* :func:`cast_grid` - the Amanatides-Woo traversal of :func:`occupancy_geometry.grid_hits` for every
  beam of one pose, minimum into the raw ranges: the reference's step decisions and hit
  distances (bit for bit with the same beam directions), with reciprocal crossing parameters,
  jumps through empty space and an early stop at the beam's current return (its docstring).
* :func:`grid_distance` - :func:`occupancy_geometry.distance_grid` for one point: the EDT feature
  cell's square, the exact ``(2k+1)^2`` window of occupied squares unless the EDT rules it out,
  minus the depth inside an occupied cell. Square distances are screened with ``sqrt`` and only
  the candidates within rounding of the minimum are evaluated with the reference's ``hypot``,
  so the value is the reference's (the minimum of hypot values is order independent).

Grid arrays (layout.Grids, built by :func:`purevfh.kernels.pack.grid_arrays` from a ``GridSet``):
``cells`` (G, Hm+2, Wm+2) float32, cell (r, c) of grid g at ``[g, r+1, c+1]``: :data:`OCCUPIED`,
:data:`OUTSIDE` (a one-cell border and the padding beyond each grid's own size, so leaving the
grid needs no bounds test) or, for a free cell, its jump length [cells]: ``EDT - sqrt(2) -``
:data:`JUMP_MARGIN` when that is at least :data:`MIN_JUMP`, else 0 (every point of the cell is
at least ``EDT - sqrt(2)`` from every occupied square); ``gf`` (G, 3) float64 ``res, origin x,
origin y``; ``gm`` (G, 3) int64 ``H, W, k``; ``dist`` (G, Hm, Wm) and ``feat`` (G, Hm, Wm, 2)
the EDT of the GridSet.
"""

from __future__ import annotations

import math

from .common import INF, jit

SQRT2 = math.sqrt(2.0)
BIG = 1e300  # a crossing parameter never reached
#: Cell codes of the ``cells`` array: occupied, outside the grid; free cells hold their jump.
OCCUPIED, OUTSIDE = -1.0, -2.0
#: Safety margin [cells] of a jump through empty space, and the shortest jump taken.
JUMP_MARGIN = 0.05
MIN_JUMP = 4.0  # a jump costs about as much as 3-4 cell steps (latency of the landing)


@jit
def _slab(g, size, comp, within):
    """Ray parameters (t0, t1) where a ray from grid coordinate g with direction component
    comp crosses the box's lines 0 and size on one axis; a ray parallel to the axis gets
    (-inf, inf) when g lies within [0, size] (the slab never limits it) and (inf, -inf)
    otherwise (the ray misses the box)."""
    if comp == 0.0:
        return (-INF, INF) if within else (INF, -INF)
    return -g / comp, (size - g) / comp

@jit
def cast_grid(ox, oy, c, s, nb, g, cells, gf, gm, max_range, raw):
    """Grid ray cast of beams 0..nb-1 (world unit vectors c, s) from (ox, oy) in grid g;
    ``raw[b] = min(raw[b], distance)``, rays stop at max_range (occupancy_geometry.grid_hits).

    Same cells visited, same distance as the reference, computed faster:

    * crossing parameters are compared in reciprocal form (a multiply per cell instead of a
      division); when the two are within 1e-14 of each other (the reciprocal form is within
      1e-15 of the quotient) the reference's quotients decide, so every step is the
      reference's. A hit's distance is the reference's running maximum ``max(t_in, last x
      crossing, last y crossing)`` with each crossing the reference's quotient.
    * empty space is skipped: from a free cell whose EDT value allows it (``cells`` > 0: that
      many cells around the cell are free of occupied squares) the ray jumps that far and the
      traversal resumes in the cell it lands in. No occupied square lies within the jump, so
      the first occupied cell - entered by a crossing after the landing point - and its
      crossing parameters are the ones the full traversal finds; a landing point outside the
      grid box means the ray left it (a ray never re-enters a box).
    * a ray stops once its parameter passes the beam's current return (bounds, circles, ...):
      a farther grid hit cannot lower the minimum.
    """
    res = gf[g, 0]
    hh = float(gm[g, 0])
    ww = float(gm[g, 1])
    hi_h = gm[g, 0] - 1
    hi_w = gm[g, 1] - 1
    gx = (ox - gf[g, 1]) / res
    gy = (oy - gf[g, 2]) / res
    tmax = max_range / res
    stride = cells.shape[2]
    cg = cells[g].ravel()
    inx = gx >= 0.0 and gx <= ww
    iny = gy >= 0.0 and gy <= hh
    # strictly inside the grid box every ray enters at t = 0 (slab minima < 0 <= maxima)
    inside = gx > 0.0 and gx < ww and gy > 0.0 and gy < hh
    ires = 1.0 / res
    ix0 = int(math.floor(gx)) if inside else 0  # the first cell of every ray from inside
    iy0 = int(math.floor(gy)) if inside else 0
    nx1 = (ix0 + 1) - gx  # numerators of the first crossings, (ix + offx - gx)
    nx0 = ix0 - gx
    ny1 = (iy0 + 1) - gy
    ny0 = iy0 - gy
    for b in range(nb):
        cx = c[b]
        sy = s[b]
        if inside:
            t = 0.0
        else:
            ax0, ax1 = _slab(gx, ww, cx, inx)
            ay0, ay1 = _slab(gy, hh, sy, iny)
            t = max(max(min(ax0, ax1), min(ay0, ay1)), 0.0)
            t_out = min(max(ax0, ax1), max(ay0, ay1))
            if not (t <= t_out and t <= tmax):
                continue
        if not t <= tmax:
            continue
        # a grid hit beyond the beam's current return cannot lower it: stop there
        t_stop = min(tmax, raw[b] * ires) * (1.0 + 1e-12)
        if t > t_stop:
            continue
        t_in = t
        stepx = 1 if cx > 0.0 else -1
        stepy = 1 if sy > 0.0 else -1
        offx = 1 if cx > 0.0 else 0
        offy = 1 if sy > 0.0 else 0
        icx = 1.0 / cx
        isy = 1.0 / sy
        # approximate crossing parameters; BIG (finite) on an axis the ray never crosses
        if inside:
            ix = ix0
            iy = iy0
            tx = (nx1 if cx > 0.0 else nx0) * icx if cx != 0.0 else BIG
            ty = (ny1 if sy > 0.0 else ny0) * isy if sy != 0.0 else BIG
        else:
            ix = int(min(max(math.floor(gx + t * cx), 0.0), float(hi_w)))
            iy = int(min(max(math.floor(gy + t * sy), 0.0), float(hi_h)))
            tx = (ix + offx - gx) * icx if cx != 0.0 else BIG
            ty = (iy + offy - gy) * isy if sy != 0.0 else BIG
        idx = (iy + 1) * stride + ix + 1
        dstep_y = stepy * stride
        bx = -1  # last x boundary crossed (-1: none since t_in), likewise y
        by = -1
        t_cell = t  # (approximate) entry parameter of the current cell
        while True:
            v = cg[idx]
            if v < 0.0:
                if v == OCCUPIED:
                    th = t_in
                    if bx >= 0:
                        th = max(th, (bx - gx) / cx)
                    if by >= 0:
                        th = max(th, (by - gy) / sy)
                    if th <= tmax:
                        d = th * res
                        if d < raw[b]:
                            raw[b] = d
                break
            if v > 0.0:  # jump through empty space
                t_l = t_cell + v
                if t_l > t_stop:
                    break
                xl = gx + t_l * cx
                yl = gy + t_l * sy
                if xl < 0.0 or xl > ww or yl < 0.0 or yl > hh:
                    break
                ix = int(min(math.floor(xl), float(hi_w)))
                iy = int(min(math.floor(yl), float(hi_h)))
                tx = (ix + offx - gx) * icx if cx != 0.0 else BIG
                ty = (iy + offy - gy) * isy if sy != 0.0 else BIG
                idx = (iy + 1) * stride + ix + 1
                t_in = t_l
                t_cell = t_l
                bx = -1
                by = -1
                continue  # the landing cell (free) decides: jump again or step
            if tx < ty * (1.0 - 1e-14):
                alongx = True
            elif ty < tx * (1.0 - 1e-14):
                alongx = False
            else:  # near tie: the reference's quotients decide
                alongx = ((ix + offx - gx) / cx if cx != 0.0 else INF) <= (
                    (iy + offy - gy) / sy if sy != 0.0 else INF)
            if alongx:
                if tx > t_stop:
                    break
                t_cell = tx
                bx = ix + offx
                ix += stepx
                idx += stepx
                tx = (ix + offx - gx) * icx
            else:
                if ty > t_stop:
                    break
                t_cell = ty
                by = iy + offy
                iy += stepy
                idx += dstep_y
                ty = (iy + offy - gy) * isy


@jit
def _sq(gx, gy, r, c):
    """Squared distance [cells^2] from (gx, gy) to the unit square of cell (r, c), and its
    components (occupancy_geometry._square_dist before the hypot)."""
    qx = max(max(c - gx, gx - (c + 1)), 0.0)
    qy = max(max(r - gy, gy - (r + 1)), 0.0)
    return qx * qx + qy * qy, qx, qy


@jit
def grid_distance(px, py, g, cells, gf, gm, dist, feat):
    """Signed distance [m] from (px, py) to the occupied cells of grid g
    (occupancy_geometry.distance_grid for one point); inf without occupied cells."""
    res = gf[g, 0]
    h = gm[g, 0]
    w = gm[g, 1]
    k = gm[g, 2]
    gx = (px - gf[g, 1]) / res
    gy = (py - gf[g, 2]) / res
    cc = int(min(max(math.floor(gx), 0.0), float(w - 1)))
    rr = int(min(max(math.floor(gy), 0.0), float(h - 1)))
    inside = gx >= 0 and gx < w and gy >= 0 and gy < h
    stride = cells.shape[2]
    if inside and cells[g, rr + 1, cc + 1] == OCCUPIED:
        depth = min(min(gx - cc, cc + 1 - gx), min(gy - rr, rr + 1 - gy))
        return -depth * res
    d_edt = dist[g, rr, cc]
    if not abs(d_edt) < INF:
        return INF
    fr = feat[g, rr, cc, 0]
    fc = feat[g, rr, cc, 1]
    _, qx, qy = _sq(gx, gy, fr, fc)
    best = math.hypot(qx, qy)
    if not (inside and d_edt - SQRT2 > k):
        # one pass over the window: squared distances screen, hypot (the reference's value)
        # only for cells within rounding of the smallest squared distance seen so far
        r0 = max(rr - k, 0)
        r1 = min(rr + k, h - 1)
        c0 = max(cc - k, 0)
        c1 = min(cc + k, w - 1)
        cg = cells[g].ravel()
        b2 = INF
        for r in range(r0, r1 + 1):
            base = (r + 1) * stride + 1
            for c in range(c0, c1 + 1):
                if cg[base + c] == OCCUPIED:
                    d2, qx, qy = _sq(gx, gy, r, c)
                    if d2 <= b2 * (1.0 + 1e-12):
                        d = math.hypot(qx, qy)
                        if d < best:
                            best = d
                        if d2 < b2:
                            b2 = d2
    return best * res


# ---------------------------------------------------------------------------------------------
# Batched stage kernels (tests and the benchmark)
# ---------------------------------------------------------------------------------------------


@jit
def cast_grid_batch(ox, oy, c, s, index, cells, gf, gm, max_range, out):
    """occupancy_geometry.grid_hits for N lanes: unit rays c, s (N, B); minimum into out (N, B)
    (fill it with inf for the plain cast; inf = miss)."""
    n, nb = c.shape
    for i in range(n):
        if index[i] >= 0:
            cast_grid(ox[i], oy[i], c[i], s[i], nb, index[i], cells, gf, gm, max_range[i], out[i])


@jit
def grid_distance_batch(px, py, index, cells, gf, gm, dist, feat, out):
    """occupancy_geometry.distance_grid for N points (px, py) in the grids index (N,) (-1:
    none) of the grid arrays (layout.Grids); out (N,)."""
    for i in range(px.shape[0]):
        out[i] = INF
        if index[i] >= 0:
            out[i] = grid_distance(px[i], py[i], index[i], cells, gf, gm, dist, feat)
