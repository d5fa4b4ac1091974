"""Geometry of one lane (purevfh.sim.geometry): clearance of a point and ray casts of a beam
fan against the boundary, circles, rotated rectangles and wall segments (occupancy grids:
:mod:`.occupancy_geometry`).

Work that cannot change a result is skipped: circles, rectangles and walls are cast only on the
beams inside their angular span (cast_rect_culled, cast_wall_culled: corners or ends seen from
the origin) and not at all when beyond range_max, and the walls of the bounds only when they are
within range_max (a skipped beam would read >= range_max, which the scan clips to range_max
anyway), so the ranges are the reference's (tests/test_geometry_culling.py: bit for bit the
brute-force cast). The two walls of the bounds cost one division per beam (cast_bounds_both: the
nearer wall is picked by cross products, near-ties are redone with both divisions).
"""

from __future__ import annotations

import math

import numpy as np

from .common import HALF_PI, INF, PI, borrow, clip, jit, length


@borrow
def clearance(px, py, b, circ, nc, rects, walls):
    """Signed clearance of a point (before subtracting the robot radius); b = bounds row,
    circ[:3, :nc] the valid circles (rows x, y, r; row 3 is scratch), rects (Mr, 5) and walls
    (Mw, 4) with NaN padding rows."""
    out = INF
    xmin, ymin, xmax, ymax = b[0], b[1], b[2], b[3]
    if xmin == xmin and ymin == ymin and xmax == xmax and ymax == ymax:
        qx = abs(px - 0.5 * (xmin + xmax)) - 0.5 * (xmax - xmin)
        qy = abs(py - 0.5 * (ymin + ymax)) - 0.5 * (ymax - ymin)
        if qx <= 0.0 and qy <= 0.0:
            out = min(min(px - xmin, xmax - px), min(py - ymin, ymax - py))
        else:
            out = -math.hypot(max(qx, 0.0), max(qy, 0.0))
    if nc:
        cxs = circ[0]
        cys = circ[1]
        crs = circ[2]
        dd = circ[3]
        for j in range(nc):  # vectorizes (rows of circ are contiguous)
            dd[j] = length(px - cxs[j], py - cys[j]) - crs[j]
        for j in range(nc):
            out = min(out, dd[j])
    for j in range(rects.shape[0]):
        cx, cy, hw, hh, ang = rects[j, 0], rects[j, 1], rects[j, 2], rects[j, 3], rects[j, 4]
        if not (cx == cx and cy == cy and hw == hw and hh == hh and ang == ang):
            continue
        _, _, lx, ly = rect_frame(px, py, cx, cy, ang)
        qx = abs(lx) - hw
        qy = abs(ly) - hh
        d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
        if d < out:
            out = d
    for j in range(walls.shape[0]):
        x0, y0, x1, y1 = walls[j, 0], walls[j, 1], walls[j, 2], walls[j, 3]
        if not (x0 == x0 and y0 == y0 and x1 == x1 and y1 == y1):
            continue
        ex = x1 - x0
        ey = y1 - y0
        wx = px - x0
        wy = py - y0
        ee = ex * ex + ey * ey
        u = (wx * ex + wy * ey) / ee if ee > 0.0 else 0.0
        u = clip(u, 0.0, 1.0)
        d = math.hypot(wx - u * ex, wy - u * ey)
        if d < out:
            out = d
    return out


@jit
def fast_atan2(y, x):
    """atan2 within ~1e-5 rad (only used to find candidate beams; margins cover the error).
    Selects, no branches: inlined into a loop (occupancy_geometry._cell_spans) it vectorizes."""
    ax = abs(x)
    ay = abs(y)
    mx = ax if ax > ay else ay
    mn = ay if ax > ay else ax
    a = mn / mx if mx > 0.0 else 0.0
    s = a * a
    r = ((-0.0464964749 * s + 0.15931422) * s - 0.327622764) * s * a + a
    r = HALF_PI - r if ay > ax else r
    r = PI - r if x < 0.0 else r
    return -r if y < 0.0 else r


@borrow
def cast_circle(ox, oy, cx, cy, r, c, s, out, lo, hi):
    """Circle ray cast on beams lo..hi (inclusive), minimum into out (reference expressions).

    The span is widened to whole vectors of 8 beams inside the padded fan (casting more beams
    is exact: a beam the circle does not cross keeps its value, padded zero beams never hit),
    and the loop is branch-free, so it runs as vector square roots and divisions."""
    dx = cx - ox
    dy = cy - oy
    c0 = dx * dx + dy * dy - r * r
    nbp = c.shape[0]
    n = min((hi - lo + 8) // 8 * 8, nbp)
    lo = max(min(lo, nbp - n), 0)
    cv = c[lo:]
    sv = s[lo:]
    ov = out[lo:]
    for b in range(n):
        proj = cv[b] * dx + sv[b] * dy
        disc = proj * proj - c0
        t = c0 / (math.sqrt(disc) + proj)  # NaN for disc < 0, never stored
        o = ov[b]
        ov[b] = t if (disc >= 0.0 and proj > 0.0 and t < o) else o


@jit
def rect_frame(ox, oy, cx, cy, ang):
    """The rectangle's frame for cast_rect and cast_rect_culled: cos and sin of its angle [rad]
    and the origin (ox, oy) in its frame (lx, ly) [m], with the reference's expressions."""
    ca = math.cos(ang)
    sa = math.sin(ang)
    wx = ox - cx
    wy = oy - cy
    return ca, sa, ca * wx + sa * wy, -sa * wx + ca * wy


@borrow
def cast_rect(ox, oy, rect, c, s, out):
    """sim.geometry.ray_cast_rects for one rectangle row (cx, cy, half width, half height,
    angle [rad]) from (ox, oy) along the world unit vectors c, s; minimum into out (slab
    method; 0 on every beam when the origin is inside)."""
    cx, cy, hw, hh, ang = rect[0], rect[1], rect[2], rect[3], rect[4]
    ca, sa, lx, ly = rect_frame(ox, oy, cx, cy, ang)
    if abs(lx) <= hw and abs(ly) <= hh:
        for b in range(out.shape[0]):
            out[b] = 0.0
        return
    for b in range(out.shape[0]):
        dc = c[b] * ca + s[b] * sa
        ds = s[b] * ca - c[b] * sa
        t1 = (-hw - lx) / dc  # +-inf or NaN on a zero component, as in NumPy
        t2 = (hw - lx) / dc
        enter = _nanmin(t1, t2)
        leave = _nanmax(t1, t2)
        t1 = (-hh - ly) / ds
        t2 = (hh - ly) / ds
        enter = _nanmax(enter, _nanmin(t1, t2))
        leave = _nanmin(leave, _nanmax(t1, t2))
        if enter >= 0.0 and enter <= leave and enter < INF:
            if enter < out[b]:
                out[b] = enter


@borrow
def rect_beams(lx, ly, ca, sa, hw, hh, c, s, out, lo, hi):
    """cast_rect's slab test on beams lo..hi (inclusive) from (lx, ly) outside the rectangle
    (in its frame, rotated by ca, sa), branch-free so that it vectorizes: the same quotients,
    the same NaN-propagating minima and maxima (written as selects; any NaN quotient means a
    miss, as in cast_rect, where it makes enter NaN), the same hit test."""
    n = hi - lo + 1
    cv = c[lo:]
    sv = s[lo:]
    ov = out[lo:]
    for b in range(n):
        dc = cv[b] * ca + sv[b] * sa
        ds = sv[b] * ca - cv[b] * sa
        t1 = (-hw - lx) / dc
        t2 = (hw - lx) / dc
        t3 = (-hh - ly) / ds
        t4 = (hh - ly) / ds
        finite = (t1 == t1) & (t2 == t2) & (t3 == t3) & (t4 == t4)
        enter_x = t1 if t1 <= t2 else t2
        leave_x = t1 if t1 >= t2 else t2
        enter_y = t3 if t3 <= t4 else t4
        leave_y = t3 if t3 >= t4 else t4
        enter = enter_x if enter_x >= enter_y else enter_y
        leave = leave_x if leave_x <= leave_y else leave_y
        o = ov[b]
        hit = finite & (enter >= 0.0) & (enter <= leave) & (enter < INF) & (enter < o)
        ov[b] = enter if hit else o


@jit
def _nanmax(a, b):
    """np.maximum (NaN-propagating)."""
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@jit
def _nanmin(a, b):
    if a != a or b != b:
        return math.nan
    return a if a <= b else b


@borrow
def cast_wall(ox, oy, wall, c, s, out):
    """sim.geometry.ray_cast_segments for one wall row (x0, y0, x1, y1) from (ox, oy) along the
    world unit vectors c, s; minimum into out (a beam within 1e-12 of parallel to it misses)."""
    x0, y0, x1, y1 = wall[0], wall[1], wall[2], wall[3]
    ex = x1 - x0
    ey = y1 - y0
    wx = x0 - ox
    wy = y0 - oy
    elen = math.hypot(ex, ey)
    num_t = wx * ey - wy * ex
    tol = 1e-12 * elen
    for b in range(out.shape[0]):
        denom = c[b] * ey - s[b] * ex
        if abs(denom) > tol:
            t = num_t / denom
            u = (s[b] * wx - c[b] * wy) / denom
            if t >= 0.0 and u >= 0.0 and u <= 1.0 and t < out[b]:
                out[b] = t


@borrow
def wall_beams(ox, oy, wall, c, s, out, lo, hi):
    """cast_wall on beams lo..hi (inclusive), branch-free so that it vectorizes (the same
    quotients and tests; a quotient over a near-parallel denominator is computed and dropped)."""
    x0, y0, x1, y1 = wall[0], wall[1], wall[2], wall[3]
    ex = x1 - x0
    ey = y1 - y0
    wx = x0 - ox
    wy = y0 - oy
    elen = math.hypot(ex, ey)
    num_t = wx * ey - wy * ex
    tol = 1e-12 * elen
    n = hi - lo + 1
    cv = c[lo:]
    sv = s[lo:]
    ov = out[lo:]
    for b in range(n):
        denom = cv[b] * ey - sv[b] * ex
        t = num_t / denom
        u = (sv[b] * wx - cv[b] * wy) / denom
        o = ov[b]
        hit = (abs(denom) > tol) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0) & (t < o)
        ov[b] = t if hit else o


@borrow
def cast_bounds_axis(near, far, comp, out, nbp):
    """The two walls of one axis of the bounds (signed distances near > 0 > far along +axis),
    the reference's tx (or ty): near / comp for comp > 0, far / comp for comp < 0, nothing for
    comp == 0; minimum into out. One division per beam, branch-free (vectorizes)."""
    for b in range(nbp):
        cb = comp[b]
        t = (near if cb > 0.0 else far) / cb
        if cb != 0.0 and t < out[b]:
            out[b] = t


@borrow
def cast_bounds_culled(ox, oy, b4, c, s, out, max_range, nbp):
    """cast_bounds where an axis whose two walls are both farther than max_range is skipped:
    its beams would all read >= max_range, which the scan clips to max_range ("no return")
    exactly like the inf left here. Beams of the other axes get the reference's values."""
    xmin, ymin, xmax, ymax = b4[0], b4[1], b4[2], b4[3]
    if not (xmin == xmin and ymin == ymin and xmax == xmax and ymax == ymax):
        return
    if not (ox > xmin and ox < xmax and oy > ymin and oy < ymax):
        for b in range(nbp):
            out[b] = 0.0
        return
    # |direction component| <= 1 + 2 ulp, so a wall at distance > max_range (1 + 1e-12) is hit at
    # a distance > max_range by every beam
    lim = max_range * (1.0 + 1e-12)
    ax = xmax - ox
    bx = xmin - ox
    ay = ymax - oy
    by = ymin - oy
    use_x = not (ax > lim and -bx > lim)
    use_y = not (ay > lim and -by > lim)
    if use_x and use_y:
        cast_bounds_both(ax, bx, ay, by, c, s, out, nbp)
    elif use_x:
        cast_bounds_axis(ax, bx, c, out, nbp)
    elif use_y:
        cast_bounds_axis(ay, by, s, out, nbp)


#: Relative gap between the two cross products below which cast_bounds_both divides twice.
_TIE = 1.0 - 2.0**-50


@borrow
def cast_bounds_both(ax, bx, ay, by, c, s, out, nbp):
    """Both axes of the bounds with one division per beam: the reference's min(tx, ty), where
    tx = nx / c and ty = ny / s, is the quotient whose cross product |nx s| or |ny c| is the
    smaller (the two exact ratios compare as the exact products do, and rounding a quotient
    is monotone, so the smaller exact ratio gives the smaller rounded one). Products within
    2^-50 of each other (their rounding could flip the comparison) are redone with both
    divisions, so the result is the reference's bit for bit. A zero component gives a zero
    product and picks the other axis, as the reference's inf does."""
    nties = 0
    for b in range(nbp):
        cb = c[b]
        sb = s[b]
        nx = ax if cb > 0.0 else bx
        ny = ay if sb > 0.0 else by
        px = abs(nx * sb)
        py = abs(ny * cb)
        pick_x = px < py
        den = cb if pick_x else sb
        t = (nx if pick_x else ny) / den
        nties += (px >= py * _TIE) and (py >= px * _TIE) and px > 0.0
        if den != 0.0 and t < out[b]:
            out[b] = t
    if nties:
        for b in range(nbp):
            cb = c[b]
            sb = s[b]
            nx = ax if cb > 0.0 else bx
            ny = ay if sb > 0.0 else by
            px = abs(nx * sb)
            py = abs(ny * cb)
            if (px >= py * _TIE) and (py >= px * _TIE) and px > 0.0:
                t = min(nx / cb if cb != 0.0 else INF, ny / sb if sb != 0.0 else INF)
                if t < out[b]:
                    out[b] = t


@jit
def pad_beams(cr, sr):
    """Beam unit vectors padded with zero beams to a multiple of 32 (full vector loops, no
    scalar remainder); padded beams never hit anything and are never read back."""
    nb = cr.shape[0]
    nbp = max(32, (nb + 31) // 32 * 32)
    crp = np.zeros(nbp)
    srp = np.zeros(nbp)
    crp[:nb] = cr
    srp[:nb] = sr
    return crp, srp


@borrow
def ray_cast_fan(ox, oy, theta, ct, st, crp, srp, nb, beam0, dbeam, period, max_range, b4, circ, nc,
                 rects, walls, c, s, raw):
    """sim.geometry.ray_cast_fan for one pose, without grids (cast_grid_fan adds them): raw
    distances (inf or >= max_range = miss) of the beams into raw[:nb].

    (ox, oy, theta) the pose, ct, st its cos and sin; crp, srp the robot-frame beam unit vectors
    padded by pad_beams, nb the beam count and (beam0, dbeam, period) their angular layout
    (pack.beam_layout; dbeam 0 turns culling off); max_range the range; b4 the bounds row, circ[:3,
    :nc] the valid circles (x, y, r rows), rects and walls the obstacle rows (NaN padding); c,
    s, raw scratch of the padded length (the world-frame beam directions and the distances).

    Circles, rectangles and walls are cast only on the beams inside their angular span (plus
    margins) and skipped when farther than max_range, walls of the bounds only when within
    max_range: all exact for the scan, the skipped beams would miss or return a distance >=
    max_range, which the scan clips to max_range as "no return" anyway.
    """
    nbp = raw.shape[0]
    for b in range(nbp):
        c[b] = ct * crp[b] - st * srp[b]
        s[b] = st * crp[b] + ct * srp[b]
        raw[b] = INF
    cast_bounds_culled(ox, oy, b4, c, s, raw, max_range, nbp)
    if not _cast_circles(ox, oy, theta, nb, beam0, dbeam, period, max_range, circ, nc, c, s, raw):
        return  # inside a circle: every beam reads 0
    for j in range(rects.shape[0]):
        rr = rects[j]
        if rr[0] == rr[0] and rr[1] == rr[1] and rr[2] == rr[2] and rr[3] == rr[3] \
                and rr[4] == rr[4]:
            cast_rect_culled(ox, oy, theta, rr, nb, beam0, dbeam, period, max_range, c, s, raw)
    for j in range(walls.shape[0]):
        w = walls[j]
        if w[0] == w[0] and w[1] == w[1] and w[2] == w[2] and w[3] == w[3]:
            cast_wall_culled(ox, oy, theta, w, nb, beam0, dbeam, period, max_range, c, s, raw)


#: Angular margin [rad] of a candidate span (plus one beam on each side): fast_atan2's error
#: (~1e-5 rad) and the beam directions' rounding (~1e-15 rad) are far below it.
SPAN_MARGIN = 2e-4
#: Below this distance [m] of the origin from a rectangle or wall its angular span is not
#: computed (its corners' angles would lose precision): all beams are cast.
NEAR_M = 1e-6
#: Widest half-span [rad] (from the direction of the centre) still culled; wider: all beams.
MAX_HALF_SPAN = 3.0


@jit
def _rel_angle(dx, dy, vx, vy):
    """Angle [rad] of (vx, vy) from (dx, dy), within fast_atan2's error."""
    return fast_atan2(dx * vy - dy * vx, dx * vx + dy * vy)


@jit
def _span_bounds(a_lo, a_hi, nb, beam0, dbeam, period):
    """Fractional beam indices (u_lo, u_hi) of the fan angles a_lo..a_hi [rad] (robot frame)
    widened by SPAN_MARGIN and one beam, and the first beam shift m to try (one below the
    first: a product can round up past an integer; that shift's span ends before beam 0)."""
    inv_db = 1.0 / dbeam
    u_lo = (a_lo - SPAN_MARGIN - beam0) * inv_db - 1.0
    u_hi = (a_hi + SPAN_MARGIN - beam0) * inv_db + 1.0
    m = math.ceil(-u_hi * (1.0 / period)) - 1
    return u_lo, u_hi, m


@borrow
def cast_rect_culled(ox, oy, theta, rect, nb, beam0, dbeam, period, max_range, c, s, out):
    """cast_rect on the beams that can hit the rectangle, exact for the scan: a beam outside its
    angular span (corners seen from the origin, plus margins) misses it, and a rectangle whose
    nearer slab is farther than max_range is skipped (every hit t >= that slab distance
    qmax (1 - 4 ulp), the reference's own numerator over |direction component| <= 1 + 2 ulp;
    the scan clips t >= max_range to max_range anyway). Origin inside: every beam reads 0,
    as cast_rect. Degenerate rows (size <= 0, non-finite), an origin within NEAR_M of the
    rectangle or no beam layout (dbeam 0): cast_rect on every beam."""
    cx, cy, hw, hh, ang = rect[0], rect[1], rect[2], rect[3], rect[4]
    if not (hw > 0.0 and hh > 0.0 and hw < INF and hh < INF and abs(cx) < INF
            and abs(cy) < INF and abs(ang) < INF and dbeam > 0.0):
        cast_rect(ox, oy, rect, c, s, out)
        return
    ca, sa, lx, ly = rect_frame(ox, oy, cx, cy, ang)
    if abs(lx) <= hw and abs(ly) <= hh:
        for b in range(out.shape[0]):
            out[b] = 0.0
        return
    qmax = max(abs(lx) - hw, abs(ly) - hh)  # the kernel's own slab numerators
    if qmax * (1.0 - 1e-12) > max_range:
        return
    nbm = nb - 1
    if qmax < NEAR_M:
        rect_beams(lx, ly, ca, sa, hw, hh, c, s, out, 0, nbm)
        return
    dx = cx - ox
    dy = cy - oy
    ux = ca * hw  # half edge vectors
    uy = sa * hw
    vx = -sa * hh
    vy = ca * hh
    r1 = _rel_angle(dx, dy, dx + ux + vx, dy + uy + vy)
    r2 = _rel_angle(dx, dy, dx + ux - vx, dy + uy - vy)
    r3 = _rel_angle(dx, dy, dx - ux + vx, dy - uy + vy)
    r4 = _rel_angle(dx, dy, dx - ux - vx, dy - uy - vy)
    rlo = min(min(r1, r2), min(r3, r4))
    rhi = max(max(r1, r2), max(r3, r4))
    if rhi > MAX_HALF_SPAN or rlo < -MAX_HALF_SPAN:
        rect_beams(lx, ly, ca, sa, hw, hh, c, s, out, 0, nbm)
        return
    ac = fast_atan2(dy, dx) - theta
    u_lo, u_hi, m = _span_bounds(ac + rlo, ac + rhi, nb, beam0, dbeam, period)
    while True:
        lo = int(math.ceil(u_lo + m * period))
        if lo > nbm:
            break
        hi = min(int(math.floor(u_hi + m * period)), nbm)
        if max(lo, 0) <= hi:
            rect_beams(lx, ly, ca, sa, hw, hh, c, s, out, max(lo, 0), hi)
        m += 1


@borrow
def cast_wall_culled(ox, oy, theta, wall, nb, beam0, dbeam, period, max_range, c, s, out):
    """cast_wall on the beams that can hit the wall, exact for the scan: a beam outside its
    angular span (its ends seen from the origin, plus margins) misses it, a wall of zero length
    is never hit (cast_wall's parallel test), and a wall whose distance minus 1e-3 of (distance
    + length) is beyond max_range is skipped (the reference's t is within ~1e-4 of |w| even at
    its 1e-12 parallel tolerance; the scan clips t >= max_range anyway). Non-finite rows, an
    origin within NEAR_M of the wall or no beam layout: cast_wall on every beam."""
    x0, y0, x1, y1 = wall[0], wall[1], wall[2], wall[3]
    if not (abs(x0) < INF and abs(y0) < INF and abs(x1) < INF and abs(y1) < INF
            and dbeam > 0.0):
        cast_wall(ox, oy, wall, c, s, out)
        return
    ex = x1 - x0
    ey = y1 - y0
    if ex == 0.0 and ey == 0.0:
        return
    wx = x0 - ox
    wy = y0 - oy
    ee = ex * ex + ey * ey
    u = clip(-(wx * ex + wy * ey) / ee, 0.0, 1.0)
    d = math.hypot(wx + u * ex, wy + u * ey)  # distance of the origin from the wall
    if d - 1e-3 * (d + math.sqrt(ee)) > max_range:
        return
    nbm = nb - 1
    if d < NEAR_M:
        wall_beams(ox, oy, wall, c, s, out, 0, nbm)
        return
    dx = wx + 0.5 * ex  # the midpoint
    dy = wy + 0.5 * ey
    r1 = _rel_angle(dx, dy, wx, wy)
    r2 = _rel_angle(dx, dy, wx + ex, wy + ey)
    rlo = min(r1, r2)
    rhi = max(r1, r2)
    if rhi > MAX_HALF_SPAN or rlo < -MAX_HALF_SPAN:
        wall_beams(ox, oy, wall, c, s, out, 0, nbm)
        return
    ac = fast_atan2(dy, dx) - theta
    u_lo, u_hi, m = _span_bounds(ac + rlo, ac + rhi, nb, beam0, dbeam, period)
    while True:
        lo = int(math.ceil(u_lo + m * period))
        if lo > nbm:
            break
        hi = min(int(math.floor(u_hi + m * period)), nbm)
        if max(lo, 0) <= hi:
            wall_beams(ox, oy, wall, c, s, out, max(lo, 0), hi)
        m += 1


@borrow
def _cast_circles(ox, oy, theta, nb, beam0, dbeam, period, max_range, circ, nc, c, s, raw):
    """The circles of ray_cast_fan (minimum into raw), each on its candidate beams only; False
    (every beam set to 0) when the origin lies inside or on a circle."""
    cull = dbeam > 0.0
    # candidate spans only (margins of 2e-4 rad and a beam): reciprocals instead of divisions
    inv_db = 1.0 / dbeam if cull else 0.0
    inv_p = 1.0 / period if cull else 0.0
    for j in range(nc):
        cx = circ[0, j]
        cy = circ[1, j]
        r = circ[2, j]
        dx = cx - ox
        dy = cy - oy
        d2 = dx * dx + dy * dy
        if d2 - r * r <= 0.0:  # origin inside or on the circle: every beam reads 0
            for b in range(nb):
                raw[b] = 0.0
            return False
        lim = max_range + r
        if d2 >= lim * lim:
            continue
        if not cull:
            cast_circle(ox, oy, cx, cy, r, c, s, raw, 0, nb - 1)
            continue
        d = math.sqrt(d2)
        q = r / d
        hw = fast_atan2(q, math.sqrt(max(1.0 - q * q, 0.0))) + 2e-4
        ac = fast_atan2(dy, dx) - theta
        u_lo = (ac - hw - beam0) * inv_db - 1.0
        u_hi = (ac + hw - beam0) * inv_db + 1.0
        # one below the first shift (a product can round up past an integer): that shift's
        # span ends before beam 0 and is skipped
        m = math.ceil(-u_hi * inv_p) - 1
        while True:
            lo = int(math.ceil(u_lo + m * period))
            if lo > nb - 1:
                break
            hi = int(math.floor(u_hi + m * period))
            if lo < 0:
                lo = 0
            if hi > nb - 1:
                hi = nb - 1
            if lo <= hi:
                cast_circle(ox, oy, cx, cy, r, c, s, raw, lo, hi)
            m += 1
    return True
