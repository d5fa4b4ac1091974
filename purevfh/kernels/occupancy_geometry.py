"""numba kernels of the occupancy-grid geometry (mirrors :mod:`purevfh.sim.occupancy_geometry`).

One lane at a time, called from the time loop (:func:`purevfh.kernels.simulate.run_lane`):

* :func:`cast_grid_fan` - :func:`occupancy_geometry.grid_hits` for a scan of one pose, minimum
  into the raw ranges, by the grid's boundary cells: each is tested, with the reference's own
  crossing quotients, on the beams of its angular span for whether the reference's traversal
  visits it, and the least entry is the reference's distance, bit for bit (its docstring);
  ~3.4x faster than a traversal per beam on BARN's 720-beam scans.
* :func:`cast_grid` - the Amanatides-Woo traversal of :func:`occupancy_geometry.grid_hits` for
  given beams, minimum into the raw ranges: the reference's step decisions and hit distances
  (bit for bit with the same beam directions), with reciprocal crossing parameters, jumps
  through empty space and an early stop at the beam's current return (its docstring); the scan
  uses it for beams along an axis.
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
the EDT of the GridSet; ``bnd`` (G, 6, K) and ``nbnd`` (G,) the boundary cells
(:func:`purevfh.kernels.pack.boundary_cells`).
"""

from __future__ import annotations

import math

import numpy as np

from .common import INF, borrow, jit
from .geometry import fast_atan2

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


# ---------------------------------------------------------------------------------------------
# The scan's grid cast by candidate cells (the time loop)
# ---------------------------------------------------------------------------------------------

#: Rows of the scratch of :func:`cast_grid_fan` (grid_scratch): per beam the start cell's
#: column and row, the entry parameter t_in (inf: the beam is not cast here) and the least
#: entry; per boundary cell the fractional beam indices of its span (_U_LO > _U_HI: skipped),
#: a lower bound of its entry parameters and the cells in order of that bound (_ORDER).
_IXS, _IYS, _TIN, _BEST, _U_LO, _U_HI, _DMIN, _ORDER, _COUNT = range(9)
GRID_SCRATCH_ROWS = 9
#: Distance buckets [cells] of the near-to-far order of the boundary cells, and their number.
ORDER_BUCKET = 2.0
N_BUCKETS = 64
#: Margin [beams] of a cell's span beyond its 2e-4 rad (the circles' one beam is not needed:
#: fast_atan2's error is ~1e-5 rad, a beam's direction within ~1e-15 rad of its layout).
SPAN_BEAMS = 0.05
#: Rows of a grid's boundary-cell table (layout.Grids.bnd, pack.boundary_cells): column, row,
#: and the open-side flags (1.0: that 4-neighbour is free or outside) at lower x, higher x,
#: lower y, higher y.
B_COL, B_ROW, B_X0, B_X1, B_Y0, B_Y1 = range(6)
#: _U_LO of a cell cast on every beam (its span is not computed: the origin is too near).
ALL_BEAMS = -1e300


@jit
def grid_scratch(nbp, ncell):
    """Scratch of :func:`cast_grid_fan`: (GRID_SCRATCH_ROWS, max(nbp, ncell, N_BUCKETS + 1))
    for nbp (padded) beams and grids of up to ncell boundary cells."""
    return np.zeros((GRID_SCRATCH_ROWS, max(max(nbp, ncell), N_BUCKETS + 1)))


@borrow
def _cell_beams(col, row, gx, gy, tmax, lo, hi, c, s, ws):
    """Candidate cell (column col, row row, cell units) on beams lo..hi (world unit vectors
    c, s): where the reference's traversal of the beam visits the cell (cast_grid_fan), its
    entry parameter, the reference's quotients, is the beam's least so far. Branch-free on
    views starting at beam lo (no negative-index checks), so it runs as vector divisions."""
    c_a = c[lo:]
    s_a = s[lo:]
    ixs_a = ws[_IXS, lo:]
    iys_a = ws[_IYS, lo:]
    tin_a = ws[_TIN, lo:]
    best_a = ws[_BEST, lo:]
    for b in range(hi - lo + 1):
        cx = c_a[b]
        sy = s_a[b]
        ofx = 1.0 if cx > 0.0 else 0.0  # the reference's offx: its next x line is ix + offx
        ofy = 1.0 if sy > 0.0 else 0.0
        # the cell's entry (near) and exit (far) lines' crossing parameters, as the reference
        qxn = ((col + 1.0 - ofx) - gx) / cx
        qxf = ((col + ofx) - gx) / cx
        qyn = ((row + 1.0 - ofy) - gy) / sy
        qyf = ((row + ofy) - gy) / sy
        dcx = col - ixs_a[b]
        dcy = row - iys_a[b]
        # (bitwise & : no short-circuit branches) a cell ahead of the start cell on both axes
        ahead = (dcx * cx >= 0.0) & (dcy * sy >= 0.0)
        # the start cell's column (row) is entered by no x (y) crossing: Q_0 = -inf
        exn = -INF if dcx == 0.0 else qxn
        eyn = -INF if dcy == 0.0 else qyn
        e = exn if exn > eyn else eyn
        tin = tin_a[b]
        e = e if e > tin else tin
        visited = ahead & (exn <= qyf) & (eyn < qxf) & (e <= tmax)
        best = best_a[b]
        best_a[b] = e if (visited & (e < best)) else best


@borrow
def _span_max(a, lo, hi):
    """max(a[lo..hi]) (a view from lo: no negative-index checks, so it vectorizes)."""
    v = a[lo:]
    m = -INF
    for b in range(hi - lo + 1):
        x = v[b]
        m = x if x > m else m
    return m


@borrow
def _near_to_far(dmin_a, n, order_a, count_a):
    """order_a[:n] = the cells 0..n-1 by their distance bucket (dmin / ORDER_BUCKET, the last
    bucket holding everything beyond), nearest first (a counting sort; within a bucket in
    index order). The order only decides which cells the occlusion test can skip, never a
    distance: any order gives the same scan."""
    for q in range(N_BUCKETS + 1):
        count_a[q] = 0.0
    inv = 1.0 / ORDER_BUCKET
    top = float(N_BUCKETS - 1)
    for k in range(n):
        q = min(dmin_a[k] * inv, top)
        count_a[int(q) + 1] += 1.0
    for q in range(N_BUCKETS):
        count_a[q + 1] += count_a[q]
    for k in range(n):
        q = int(min(dmin_a[k] * inv, top))
        pos = int(count_a[q])
        order_a[pos] = float(k)
        count_a[q] = pos + 1.0


@borrow
def _cell_spans(col_a, row_a, x0_a, x1_a, y0_a, y1_a, n, rx, ry, gx, gy, res, theta, beam0, dbeam,
                max_range, u_lo_a, u_hi_a, dmin_a):
    """Each boundary cell's candidate beams as fractional indices u_lo..u_hi (before the
    period shifts; _cast_circles' construction: the direction of the cell's centre within
    fast_atan2's ~1e-5 rad, its circumscribed circle's half-angle asin(q) <= q (1 + q^2 / 5)
    for q = r / d <= 1/2, a 2e-4 rad margin and SPAN_BEAMS on each side). u_lo > u_hi: skipped
    (no open side faces the origin (rx, ry) [m, from the grid origin], (gx, gy) in cells, or
    every point of the cell beyond max_range); u_lo = ALL_BEAMS: every beam (the origin within
    two circle radii of the centre, or dbeam 0). dmin: a lower bound [cells] of every entry
    parameter into the cell (its circle's distance, less 1e-9 of it). Branch-free (selects),
    so it vectorizes."""
    rc = res * math.sqrt(0.5)
    ires = 1.0 / res
    inv_db = 1.0 / dbeam if dbeam > 0.0 else 0.0
    for k in range(n):
        col = col_a[k]
        row = row_a[k]
        faces = (((x0_a[k] != 0.0) & (gx <= col)) | ((x1_a[k] != 0.0) & (gx >= col + 1.0))
                 | ((y0_a[k] != 0.0) & (gy <= row)) | ((y1_a[k] != 0.0) & (gy >= row + 1.0)))
        dx = (col + 0.5) * res - rx
        dy = (row + 0.5) * res - ry
        d = math.sqrt(dx * dx + dy * dy)
        reach = (d - rc) * (1.0 - 1e-9) <= max_range
        q = rc / d
        hw = q * (1.0 + 0.2 * q * q) + 2e-4
        ac = fast_atan2(dy, dx) - theta
        lo = (ac - hw - beam0) * inv_db - SPAN_BEAMS
        hi = (ac + hw - beam0) * inv_db + SPAN_BEAMS
        every = (d <= 2.0 * rc) | (dbeam <= 0.0)
        live = faces & reach & ((lo <= hi) | every)  # (a NaN heading: no span)
        u_lo_a[k] = (ALL_BEAMS if every else lo) if live else 1.0
        u_hi_a[k] = (1e300 if every else hi) if live else 0.0
        dm = (d - rc) * ires * (1.0 - 1e-9)
        dmin_a[k] = dm if dm > 0.0 else 0.0


@jit
def cast_grid_fan(ox, oy, theta, c, s, nb, beam0, dbeam, period, g, cells, gf, gm, bnd, nbnd,
                  max_range, raw, ws):
    """:func:`cast_grid` of a scan (beams 0..nb-1, world unit vectors c, s, from (ox, oy),
    robot heading theta [rad], beam layout beam0, dbeam, period as pack.beam_layout; dbeam 0:
    no culling) into raw (minimum), by the grid's boundary cells instead of a traversal per
    beam; the reference's distances, bit for bit.

    The reference's traversal (occupancy_geometry.grid_hits) merges the ray's x crossings
    ``Qx_a = (X_a - gx) / cx`` and y crossings ``Qy_b`` in order (a tie goes to x) from its
    start cell, so it visits the cell a x and b y crossings from the start cell iff ``Qx_a <=
    Qy_(b+1)`` and ``Qy_b < Qx_(a+1)`` (``Q_0 = -inf``; the crossings visited before it form
    a prefix of the merged order), and reports the first occupied cell it visits at ``max(t_in,
    Qx_a, Qy_b)``, the cell's entry; entries do not decrease along the traversal, so that is
    the least entry of the occupied cells it visits. The first one has an open side (a free or
    outside 4-neighbour: the traversal's cell before it, or from outside the grid box the
    outside) facing the origin (the ray crosses that side's line outwards-in at t >= 0). So
    each such boundary cell (``bnd[g, :, :nbnd[g]]``: column, row, open sides; pack.
    boundary_cells) is tested on the beams within its angular span (its circumscribed circle
    with the circles' margins) with the reference's own quotients, and the least entry kept.
    A beam with a zero direction component is cast by cast_grid. Origin strictly inside the
    grid box in an occupied cell: every beam reads 0, as the reference's first cell is a hit at
    t = 0."""
    res = gf[g, 0]
    ox0 = gf[g, 1]
    oy0 = gf[g, 2]
    hh = float(gm[g, 0])
    ww = float(gm[g, 1])
    hi_h = gm[g, 0] - 1
    hi_w = gm[g, 1] - 1
    gx = (ox - ox0) / res
    gy = (oy - oy0) / res
    tmax = max_range / res
    inx = gx >= 0.0 and gx <= ww
    iny = gy >= 0.0 and gy <= hh
    inside = gx > 0.0 and gx < ww and gy > 0.0 and gy < hh
    ix0 = int(math.floor(gx)) if inside else 0
    iy0 = int(math.floor(gy)) if inside else 0
    if inside and cells[g, iy0 + 1, ix0 + 1] == OCCUPIED:
        if tmax >= 0.0:
            for b in range(nb):
                raw[b] = min(raw[b], 0.0)
        return
    ixs_a = ws[_IXS]
    iys_a = ws[_IYS]
    tin_a = ws[_TIN]
    best_a = ws[_BEST]
    n_live = 0
    n_axis = 0
    if inside:  # every ray starts in the origin's cell at t = 0
        fx0 = float(ix0)
        fy0 = float(iy0)
        for b in range(nb):
            axis = (c[b] == 0.0) | (s[b] == 0.0)
            n_axis += axis
            tin_a[b] = INF if axis else 0.0
            ixs_a[b] = fx0
            iys_a[b] = fy0
            best_a[b] = INF
        n_live = nb if tmax >= 0.0 else 0
    else:
        for b in range(nb):
            cx = c[b]
            sy = s[b]
            ax0, ax1 = _slab(gx, ww, cx, inx)
            ay0, ay1 = _slab(gy, hh, sy, iny)
            t = max(max(min(ax0, ax1), min(ay0, ay1)), 0.0)
            t_out = min(max(ax0, ax1), max(ay0, ay1))
            live = t <= t_out and t <= tmax
            axis = cx == 0.0 or sy == 0.0
            n_live += live
            n_axis += live and axis
            tin_a[b] = t if (live and not axis) else INF
            ixs_a[b] = min(max(math.floor(gx + t * cx), 0.0), float(hi_w)) if live else 0.0
            iys_a[b] = min(max(math.floor(gy + t * sy), 0.0), float(hi_h)) if live else 0.0
            best_a[b] = INF
    if n_live == 0:
        return
    cull = dbeam > 0.0
    n_cell = nbnd[g]
    _cell_spans(bnd[g, B_COL], bnd[g, B_ROW], bnd[g, B_X0], bnd[g, B_X1], bnd[g, B_Y0],
                bnd[g, B_Y1], n_cell, ox - ox0, oy - oy0, gx, gy, res, theta, beam0,
                dbeam if cull else 0.0, max_range, ws[_U_LO], ws[_U_HI], ws[_DMIN])
    _near_to_far(ws[_DMIN], n_cell, ws[_ORDER], ws[_COUNT])
    inv_p = 1.0 / period if cull else 0.0
    nbm = nb - 1
    u_lo_a = ws[_U_LO]
    u_hi_a = ws[_U_HI]
    col_a = bnd[g, B_COL]
    row_a = bnd[g, B_ROW]
    dmin_a = ws[_DMIN]
    order_a = ws[_ORDER]
    for j in range(n_cell):
        k = int(order_a[j])
        u_lo = u_lo_a[k]
        u_hi = u_hi_a[k]
        if u_lo > u_hi:
            continue  # no open side faces the origin, or beyond range
        col = col_a[k]
        row = row_a[k]
        if u_lo == ALL_BEAMS:
            _cell_beams(col, row, gx, gy, tmax, 0, nbm, c, s, ws)
            continue
        dmin = dmin_a[k]
        # one below the first shift (a product can round up past an integer): that shift's
        # span ends before beam 0 and is skipped
        m = math.ceil(-u_hi * inv_p) - 1
        while True:
            lo = int(math.ceil(u_lo + m * period))
            if lo > nbm:
                break
            hi = int(math.floor(u_hi + m * period))
            if lo < 0:
                lo = 0
            if hi > nbm:
                hi = nbm
            # skipped where every beam of the span already has a nearer hit (cells are taken
            # near to far): the cell's entries are all >= dmin
            if lo <= hi and _span_max(best_a, lo, hi) >= dmin:
                _cell_beams(col, row, gx, gy, tmax, lo, hi, c, s, ws)
            m += 1
    for b in range(nb):
        d = best_a[b] * res
        if d < raw[b]:
            raw[b] = d
    if n_axis:  # beams along an axis: the reference's traversal (cast_grid) on each
        for b in range(nb):
            if c[b] == 0.0 or s[b] == 0.0:
                cast_grid(ox, oy, c[b:b + 1], s[b:b + 1], 1, g, cells, gf, gm, max_range,
                          raw[b:b + 1])


@jit
def cast_grid_fan_batch(ox, oy, theta, crp, srp, nb, beam0, dbeam, period, index, cells, gf, gm,
                        bnd, nbnd, max_range, out):
    """:func:`cast_grid_fan` for N poses (ox, oy, theta (N,)) of one robot-frame fan (crp, srp
    padded by geometry.pad_beams, nb beams, layout beam0, dbeam, period), rotated as
    geometry.ray_cast_fan rotates it; minimum into out (N, padded beams) (tests and the
    benchmark)."""
    nbp = crp.shape[0]
    c = np.empty(nbp)
    s = np.empty(nbp)
    ws = grid_scratch(nbp, bnd.shape[2])
    for i in range(ox.shape[0]):
        if index[i] < 0:
            continue
        ct = math.cos(theta[i])
        st = math.sin(theta[i])
        for b in range(nbp):
            c[b] = ct * crp[b] - st * srp[b]
            s[b] = st * crp[b] + ct * srp[b]
        cast_grid_fan(ox[i], oy[i], theta[i], c, s, nb, beam0, dbeam, period, index[i], cells,
                      gf, gm, bnd, nbnd, max_range[i], out[i], ws)
