"""VFH (purevfh.sim.avoid.vfh, ``vfh.variant = "report"``) for one lane: the polar histogram,
its smoothing and free sectors, the valley and steering direction, bit for bit.

* the polar histogram counts returns on a dense per-lane cell grid (a window table) instead of
  sorting them; cells are summed into their sectors in order of their first return, the order
  the reference defines (histogram_grid; certainty_histogram without a table);
* the smoothed histogram's window sums follow the reference's binary summation order
  (window_sums, O(S log w) vectorized additions), written straight into the padding buffer;
* a blocked target's nearest free sector is searched outwards from it (nearest_free) and
  valley borders are found 8 sectors at a time (_free_run_up / _free_run_down), with the
  reference's result.

sim.avoid.vfh.vfh_step's three stages are the histogram (:func:`histogram_grid` on a window
table, else :func:`certainty_histogram`), the free sectors (wrap_pad or pad_circular,
:func:`window_sums`, :func:`free_from_sums`; :func:`density_ahead` reads the sums) and
:func:`select_steering_free`; ``*_batch`` run a stage for N lanes (tests, the per-stage
benchmark) with the calls of the time loop.
"""

from __future__ import annotations

import math

import numpy as np
from numba.cpython.unsafe.numbers import leading_zeros, trailing_zeros

from purevfh.kernels.common import INF, PI, TWO_PI, clip, jit, npmod

_KEY_OFF = 1 << 30
_KEY_STRIDE = 1 << 31
_KEY_LIM = float(_KEY_OFF - 1)


@jit
def wrap_vfh(a):
    """purevfh.sim.avoid.vfh._wrap (with the guard at +pi)."""
    r = npmod(a + PI, TWO_PI) - PI
    if r >= PI:
        r -= TWO_PI
    return r


@jit
def sector_of_angle(angle, S):
    """purevfh.sim.avoid.vfh.sector_of_angle for one angle."""
    alpha = TWO_PI / S
    a = wrap_vfh(angle)
    k = int(math.floor(a / alpha + S / 4.0 + 0.5))
    while k < 0:
        k += S
    while k >= S:
        k -= S
    return k


@jit
def angle_of_sector(k, S):
    """purevfh.sim.avoid.vfh.angle_of_sector for one (fractional) sector."""
    alpha = TWO_PI / S
    return wrap_vfh((k - S / 4.0) * alpha)


@jit
def make_scratch(nb, S, hsize):
    """Scratch arrays of certainty_histogram (the hashed path), for one lane at a time."""
    hkey = np.zeros(hsize, dtype=np.int64)
    hstamp = np.zeros(hsize, dtype=np.int64)
    hslot = np.zeros(hsize, dtype=np.int64)
    slot_cnt = np.zeros(nb + 1, dtype=np.int64)
    slot_sec = np.zeros(nb + 1, dtype=np.int64)
    slot_d = np.zeros(nb + 1)
    return hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d


#: Cell word of the per-lane window table: (sector + 1) << _CNT_BITS | beam count, 0 outside.
_CNT_BITS = 16
_CNT_MASK = (1 << _CNT_BITS) - 1
#: Most beams the window table's count field holds (more beams use certainty_histogram).
MAX_WIN_BEAMS = _CNT_MASK


@jit
def window_table(tab_d, tab_sec, d_max_m, out):
    """The lane's active window as one int32 word per table cell (out, flat index
    i * side + j): (sector + 1) << _CNT_BITS where the cell is within d_max (the reference's
    ``dist <= d_max``), 0 elsewhere; the low bits count the cell's beams (zero between
    histograms). 4 bytes per cell instead of a float64 distance and a sector per cell."""
    side, side2 = tab_d.shape
    for i in range(side):
        for j in range(side2):
            out[i * side2 + j] = (tab_sec[i, j] + 1) << _CNT_BITS if tab_d[i, j] <= d_max_m else 0


#: The beam spacing [rad] the report's threshold is tied to (sim.avoid.vfh).
_REFERENCE_SPACING_RAD = 2.0 * math.pi / 180.0


@jit
def return_weight(spacing_rad, on):
    """What one return adds to its cell's c_ij (sim.avoid.vfh.return_weight): 1.0, or
    spacing / (2 pi / 180) when ``on`` (vfh.beam_spacing_weight) and the spacing is known."""
    if on != 0.0 and spacing_rad > 0.0:
        return spacing_rad / _REFERENCE_SPACING_RAD
    return 1.0


@jit
def certainty_histogram(ranges, cr, sr, range_max_m, a, d_max_m, cell_size_m, S, tab_d,
                        tab_sec, tab_e, stamp, hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d,
                        h, wgt):
    """One lane's polar histogram h (S,) (purevfh.sim.avoid.vfh.certainty_histogram) for lanes
    without a window table (very fine cells or more than MAX_WIN_BEAMS beams).

    Distinct cells are found with a stamped open-addressing hash (no sort), numbered in order
    of their first return, and summed into their sector in that order (the reference's
    order); the per-cell distance and sector come from a table computed by the reference
    NumPy expressions, or are computed here when tab_e < 0. Each return adds ``wgt`` to its
    cell's c_ij (return_weight; 1.0 = the report's count, an exact product). Returns the number
    of cells."""
    nb = ranges.shape[0]
    hmask = hkey.shape[0] - 1
    for k in range(S):
        h[k] = 0.0
    ns = 0
    pfi = math.nan  # previous beam's cell: consecutive beams usually share a cell
    pfj = math.nan
    pslot = -1  # its slot, -1 when that cell is outside the active window
    inv_cs = 1.0 / cell_size_m
    for b in range(nb):
        r = ranges[b]
        if not (r < range_max_m and r >= 0.0):  # NaN fails both
            continue
        fi = math.floor(r * cr[b] * inv_cs)
        fj = math.floor(r * sr[b] * inv_cs)
        if fi == pfi and fj == pfj:
            if pslot >= 0:
                slot_cnt[pslot] += 1
            continue
        pfi = fi
        pfj = fj
        pslot = -1
        if tab_e >= 0:
            if abs(fi) > tab_e or abs(fj) > tab_e:
                continue
            ii = int(fi) + tab_e
            jj = int(fj) + tab_e
            d_cell = tab_d[ii, jj]
            if not d_cell <= d_max_m:
                continue
            sec = tab_sec[ii, jj]
        else:
            xc = (fi + 0.5) * cell_size_m
            yc = (fj + 0.5) * cell_size_m
            d_cell = math.hypot(xc, yc)
            if not d_cell <= d_max_m:
                continue
            sec = sector_of_angle(math.atan2(yc, xc), S)
        ki = int(min(max(fi, -_KEY_LIM), _KEY_LIM))
        kj = int(min(max(fj, -_KEY_LIM), _KEY_LIM))
        key = (ki + _KEY_OFF) * _KEY_STRIDE + (kj + _KEY_OFF)
        hh = ((ki * 73856093) ^ (kj * 19349663)) & hmask
        while True:
            if hstamp[hh] != stamp:
                hstamp[hh] = stamp
                hkey[hh] = key
                hslot[hh] = ns
                slot_cnt[ns] = 1
                slot_sec[ns] = sec
                slot_d[ns] = d_cell
                pslot = ns
                ns += 1
                break
            if hkey[hh] == key:
                pslot = hslot[hh]
                slot_cnt[pslot] += 1
                break
            hh = (hh + 1) & hmask
    bw = a / d_max_m
    for q in range(ns):
        c = float(slot_cnt[q]) * wgt
        h[slot_sec[q]] += c * c * (a - bw * slot_d[q])
    return ns


@jit
def histogram_grid(ranges, cr, sr, range_max_m, a, d_max_m, cell_size_m, E, stride, td, win,
                   cell, tl, h, wgt):
    """One lane's polar histogram h (S,) (purevfh.sim.avoid.vfh.certainty_histogram) when the lane
    has a cell table (E >= 0): td (flat) holds the table's distance of cell (i, j) at
    q = (i + E) * stride + j + E, win the lane's window table (window_table: sector and beam
    count in one int32 word, 0 outside d_max), so the per-beam pass reads 4 bytes per cell
    (a table that mostly stays in L1) and the distance is read once per distinct cell.

    The touched cells are listed in tl in order of their first return and summed into their
    sectors in that order (the reference's order); their counts in win are zero on entry and
    reset on return. ``cell`` (B,) and tl (B + 1,) int64 are scratch. Needs B <=
    MAX_WIN_BEAMS. Each return adds ``wgt`` to c_ij (return_weight). Returns the number of
    cells."""
    nb = ranges.shape[0]
    S = h.shape[0]
    for k in range(S):
        h[k] = 0.0
    fe = float(E)
    inv_cs = 1.0 / cell_size_m
    # beam -> flat cell index or -1 (no branches: vectorizes)
    for b in range(nb):
        r = ranges[b]
        fi = math.floor(r * cr[b] * inv_cs)
        fj = math.floor(r * sr[b] * inv_cs)
        ok = (r < range_max_m) and (r >= 0.0) and abs(fi) <= fe and abs(fj) <= fe  # NaN fails
        cell[b] = (int(fi) + E) * stride + (int(fj) + E) if ok else -1
    nt = 0
    for b in range(nb):
        idx = cell[b]
        if idx < 0:
            continue
        v = win[idx]
        if v <= _CNT_MASK:  # outside d_max
            continue
        tl[nt] = idx
        nt += (v & _CNT_MASK) == 0
        win[idx] = v + 1
    bw = a / d_max_m
    for q in range(nt):
        idx = tl[q]
        v = win[idx]
        c = float(v & _CNT_MASK) * wgt
        h[(v >> _CNT_BITS) - 1] += c * c * (a - bw * td[idx])
        win[idx] = v & ~_CNT_MASK
    return nt


@jit
def pad_circular(h, smoothing_window, hp):
    """hp[j] = h[(j - w) mod S] for j < S + 2w (the circularly padded histogram)."""
    w = smoothing_window  # the half-width w
    S = h.shape[0]
    if w <= S:
        for j in range(w):
            hp[j] = h[S - w + j]
        for j in range(S):
            hp[w + j] = h[j]
        for j in range(w):
            hp[w + S + j] = h[j]
        return
    idx = -w
    while idx < 0:
        idx += S
    for j in range(S + 2 * w):
        hp[j] = h[idx]
        idx += 1
        if idx == S:
            idx = 0


@jit
def wrap_pad(hp, S, smoothing_window):
    """Complete the circular padding of a histogram already written to hp[w:w + S]
    (pad_circular without copying the middle, for w <= S)."""
    w = smoothing_window  # the half-width w
    for j in range(w):
        hp[j] = hp[S + j]
        hp[w + S + j] = hp[w + j]


@jit
def window_sums(hp, S, smoothing_window, pa, pb, acc):
    """acc[k] = sum of hp[k .. k + 2w] for k < S, summed in the reference's binary order
    (purevfh.sim.avoid.vfh.window_sums): pair sums of spans 1, 2, 4, ... (sum of span 2s =
    span-s sum + the span-s sum s further on), and the spans of the set bits of 2w + 1, lowest
    first, added left to right. O(S log w) vectorized additions. hp holds the circularly
    padded histogram (length >= S + 2w); pa, pb, acc: scratch of length >= S + 2w + 64."""
    w = smoothing_window  # the half-width w
    L = 2 * w + 1
    n = S + 2 * w
    Sp = (S + 31) // 32 * 32
    src = hp
    dst = pa
    to_b = True
    span = 1
    done = 0
    have = False
    rem = L
    while True:
        # (shifted views instead of a[k + offset]: numba's negative-index wrap-around check on
        # a runtime offset would stop the loops from vectorizing)
        if rem & 1:
            sh = src[done:]
            if have:
                for k in range(Sp):
                    acc[k] = acc[k] + sh[k]
            else:
                for k in range(Sp):
                    acc[k] = sh[k]
                have = True
            done += span
        rem >>= 1
        if rem == 0:
            break
        m = (max(n - 2 * span + 1, 1) + 31) // 32 * 32
        sh = src[span:]
        for i in range(m):
            dst[i] = src[i] + sh[i]
        src = dst
        dst = pb if to_b else pa
        to_b = not to_b
        span *= 2


@jit
def free_from_sums(acc, S, smoothing_window, valley_threshold, free):
    """free[k] = (acc[k] < valley_threshold * (2w + 1)): h~ < valley_threshold decided on the
    window sums acc (purevfh.sim.avoid.vfh.free_sectors)."""
    w = smoothing_window  # the half-width w
    lim = valley_threshold * float(2 * w + 1)
    for k in range(S):
        free[k] = acc[k] < lim


@jit
def vfh_scratch(S, smoothing_window):
    """Scratch of window_sums, padded for the batch's widest smoothing_window."""
    wmax = 0
    for i in range(smoothing_window.shape[0]):
        wmax = max(wmax, smoothing_window[i])
    na = S + 2 * wmax + 96
    return np.zeros(na), np.zeros(na), np.zeros(na), np.zeros(na)


@jit
def density_ahead(acc, k0, smoothing_window, ncell):
    """sim.avoid.vfh.obstacle_density_ahead for one lane from its window sums acc: h~ in the
    sector k0 straight ahead (0 for an empty histogram)."""
    w = smoothing_window  # the half-width w
    if ncell == 0:
        return 0.0
    return acc[k0] / float(2 * w + 1)


@jit
def smooth_batch(h, smoothing_window, out):
    """purevfh.sim.avoid.vfh.smooth_histogram for N lanes (out (N, S))."""
    n, S = h.shape
    hp, pa, pb, acc = vfh_scratch(S, smoothing_window)
    for i in range(n):
        w = smoothing_window[i]
        pad_circular(h[i], w, hp)
        window_sums(hp, S, w, pa, pb, acc)
        div = float(2 * w + 1)
        for k in range(S):
            out[i, k] = acc[k] / div


@jit
def free_batch(h, smoothing_window, valley_threshold, out):
    """Free sectors h~ < threshold for N lanes (out (N, S) uint8)."""
    n, S = h.shape
    hp, pa, pb, acc = vfh_scratch(S, smoothing_window)
    for i in range(n):
        pad_circular(h[i], smoothing_window[i], hp)
        window_sums(hp, S, smoothing_window[i], pa, pb, acc)
        free_from_sums(acc, S, smoothing_window[i], valley_threshold[i], out[i])


@jit
def _circ_dist(k, kt, S):
    d = k - kt
    if d < 0:
        d += S
    return min(d, S - d)


@jit
def _first_free(free, S, k, step):
    """The first free sector within half a turn from k in direction step (+1 or -1), or -1."""
    j = k
    for _ in range(S // 2):
        j += step
        if j == S:
            j = 0
        elif j < 0:
            j = S - 1
        if free[j] != 0:
            return j
    return -1


@jit
def nearest_free(free, S, k_t, k_p, mu):
    """The first free sector of least cost d(k, k_t) + mu d(k, k_p), for 0 <= mu < 1 and at
    least one free sector: the cost grows by at least 1 - mu per sector walked away from k_t
    (d(k, k_t) by 1, d(k, k_p) by at most 1) up to half a turn, so the optimum is the first
    free sector on one of the two sides; equal costs go to the lower index, as the full
    argmin does. Costs are small integers plus mu times one, so rounding cannot reorder
    costs that differ by 1 - mu > 1e-9."""
    kr = _first_free(free, S, k_t, 1)
    kl = _first_free(free, S, k_t, -1)
    if kl < 0:
        return kr
    if kr < 0:
        return kl
    cr = float(_circ_dist(kr, k_t, S)) + mu * _circ_dist(kr, k_p, S)
    cl = float(_circ_dist(kl, k_t, S)) + mu * _circ_dist(kl, k_p, S)
    if cr < cl:
        return kr
    if cl < cr:
        return kl
    return min(kr, kl)


_ONES = np.uint64(0x0101010101010101)
_ALL = np.uint64(0xFFFFFFFFFFFFFFFF)
_U8 = np.uint64(8)
_U0 = np.uint64(0)


@jit
def free_buffer(S):
    """Scratch for a lane's free sectors: S bytes (0 or 1) plus zero padding to whole 8-byte
    words with at least one zero byte after sector S - 1 (what _free_run_up stops at)."""
    return np.zeros((S // 8 + 1) * 8, dtype=np.uint8)


@jit
def _free_run_up(words, j):
    """Number of consecutive nonzero bytes from byte j upwards (words: the bytes as uint64,
    little-endian); a zero byte must follow."""
    total = 0
    q = j >> 3
    r = j & 7
    while True:
        x = words[q] >> (_U8 * np.uint64(r))
        if r:  # the r bytes shifted in at the top count as free
            x |= ~(_ALL >> (_U8 * np.uint64(r))) & _ONES
        y = ~x & _ONES  # bit 8i set where byte i is zero
        if y != _U0:
            return total + int(trailing_zeros(y)) // 8
        total += 8 - r
        q += 1
        r = 0


@jit
def _free_run_down(words, j):
    """(number of consecutive nonzero bytes from byte j downwards, whether they reach byte 0)."""
    total = 0
    q = j >> 3
    r = j & 7
    while True:
        x = words[q] << (_U8 * np.uint64(7 - r))
        if r != 7:  # the 7 - r bytes shifted in at the bottom count as free
            x |= ((np.uint64(1) << (_U8 * np.uint64(7 - r))) - np.uint64(1)) & _ONES
        y = ~x & _ONES
        if y != _U0:
            return total + int(leading_zeros(y)) // 8, False
        total += r + 1
        if q == 0:
            return total, True
        q -= 1
        r = 7


@jit
def select_steering_free(free, S, target, s_max, prev, prev_direction_weight):
    """purevfh.sim.avoid.vfh.select_steering for one lane, given free[k] = (h_smooth[k] < threshold)
    for k < S in a free_buffer (zero padding after sector S - 1).

    Returns (steer_rel, valley_lo, valley_hi, k_c); steer NaN and valleys -1 when nothing is free.
    """
    n_free = 0
    for k in range(S):
        if free[k] != 0:
            n_free += 1
    k_t = sector_of_angle(target, S)
    if n_free == S:
        return target, 0, S - 1, float(k_t)
    if n_free == 0:
        return math.nan, -1, -1, math.nan
    fin = prev == prev and abs(prev) < INF
    mu = prev_direction_weight if fin else 0.0
    k_p = sector_of_angle(prev if fin else 0.0, S)
    target_in = free[k_t] != 0
    if target_in and mu < 1.0 - 1e-9:
        k_n = k_t  # a free target sector is the unique minimum of d(k, k_t) + mu d(k, k_p)
    elif 0.0 <= mu < 1.0 - 1e-9:
        k_n = nearest_free(free, S, k_t, k_p, mu)
    else:
        best = INF
        k_n = 0
        for k in range(S):
            if free[k] != 0:
                cst = float(_circ_dist(k, k_t, S)) + mu * _circ_dist(k, k_p, S)
                if cst < best:
                    best = cst
                    k_n = k
    # the valley around k_n: free sectors on either side, 8 at a time (free is zero-padded)
    words = free.view(np.uint64)
    j = k_n + 1 if k_n + 1 < S else 0
    hi_off = _free_run_up(words, j)
    if j + hi_off == S:  # ran into the padding after sector S - 1: go on from sector 0
        hi_off += _free_run_up(words, 0)
    j = k_n - 1 if k_n > 0 else S - 1
    lo_off, at_start = _free_run_down(words, j)
    if at_start:  # free down to sector 0: go on from sector S - 1
        more, _ = _free_run_down(words, S - 1)
        lo_off += more
    lo_u = k_n - lo_off
    hi_u = k_n + hi_off
    width = hi_u - lo_u + 1
    half = s_max / 2.0
    kn_f = float(k_n)
    wide = width > s_max
    if wide:
        kc = clip(kn_f, lo_u + half, max(hi_u - half, lo_u + half))
    else:
        kc = (lo_u + hi_u) / 2.0
    vlo = lo_u
    if vlo < 0:
        vlo += S
    vhi = hi_u
    if vhi >= S:
        vhi -= S
    if target_in and wide and (kn_f - lo_u >= half) and (hi_u - kn_f >= half):
        return target, vlo, vhi, float(k_t)
    kc = npmod(kc, float(S))
    return angle_of_sector(kc, S), vlo, vhi, kc


@jit
def select_steering(hs, target, valley_threshold, s_max, prev, prev_direction_weight, free):
    """purevfh.sim.avoid.vfh.select_steering for one lane (free: a free_buffer(S) scratch)."""
    S = hs.shape[0]
    for k in range(S):
        free[k] = hs[k] < valley_threshold
    return select_steering_free(free, S, target, s_max, prev, prev_direction_weight)


@jit
def histogram_batch(ranges, cr, sr, range_max_m, a, d_max_m, cell_size_m, S, tab_d, tab_sec,
                    tab_e, lane_tab, hsize, out, wgt=None):
    """The histogram for N lanes as the time loop computes it (histogram_grid on a window table,
    else certainty_histogram): ranges (N, B), per-lane range_max_m, a, d_max_m, cell_size_m
    (N,), the cell tables (layout.CellTables fields) and each lane's table lane_tab (N,); out
    (N, S); wgt (N,) the
    return weights (return_weight; omitted = 1, the report's count). The tests and the
    per-stage benchmark call it."""
    n, nb = ranges.shape
    hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d = make_scratch(nb, S, hsize)
    stride = tab_d.shape[2]
    tdf = tab_d.reshape(tab_d.shape[0], tab_d.shape[1] * stride)
    win = np.zeros(tab_d.shape[1] * stride, dtype=np.int32)
    win_tab = -1
    win_d_max_m = math.nan
    cell = np.zeros(nb + 1, dtype=np.int64)
    tl = np.zeros(nb + 1, dtype=np.int64)
    for i in range(n):
        w_i = 1.0 if wgt is None else wgt[i]
        q = lane_tab[i]
        e = tab_e[q] if nb <= MAX_WIN_BEAMS else -1
        if e >= 0:
            if not (q == win_tab and d_max_m[i] == win_d_max_m):
                window_table(tab_d[q], tab_sec[q], d_max_m[i], win)
                win_tab = q
                win_d_max_m = d_max_m[i]
            histogram_grid(ranges[i], cr, sr, range_max_m[i], a[i], d_max_m[i], cell_size_m[i], e,
                           stride, tdf[q], win, cell, tl, out[i], w_i)
        else:
            certainty_histogram(ranges[i], cr, sr, range_max_m[i], a[i], d_max_m[i],
                                cell_size_m[i], S, tab_d[q], tab_sec[q], e, i + 1, hkey, hstamp,
                                hslot, slot_cnt, slot_sec, slot_d, out[i], w_i)


@jit
def steer_batch(hs, target, valley_threshold, s_max, prev, prev_direction_weight, steer, lo, hi,
                kc):
    """purevfh.sim.avoid.vfh.select_steering for N lanes: smoothed histograms hs (N, S),
    per-lane target direction [rad], threshold, s_max, previous steering direction [rad] (NaN:
    none) and hysteresis weight prev_direction_weight (N,); writes steer [rad], valley lo / hi
    and k_c (N,)."""
    free = free_buffer(hs.shape[1])
    for i in range(hs.shape[0]):
        st, a, b, c = select_steering(hs[i], target[i], valley_threshold[i], float(s_max[i]),
                                      prev[i], prev_direction_weight[i], free)
        steer[i] = st
        lo[i] = a
        hi[i] = b
        kc[i] = c
