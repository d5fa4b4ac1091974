"""Vector Field Histogram (VFH) obstacle avoidance, batched over lanes.

What and why
------------
VFH turns one range scan per robot into a steering direction that avoids obstacles while heading
as directly as possible towards a target direction (supplied by Pure Pursuit). This module
implements VFH as the lab report (section 6.2) defines it, with the interpretations fixed below,
as pure functions over NumPy arrays. Every function handles ``N`` lanes at once; nothing loops
over lanes in Python (a few loops run over a small fixed number of smoothing-window offsets).

Pipeline (``vfh_step``)
-----------------------
1. ``certainty_histogram``: the returns of the scan are binned into a robot-centred Cartesian
   certainty grid (square cells of side ``cell_size_m``, aligned with the robot frame, cell index
   ``floor(coordinate * (1 / cell_size_m))``, the reciprocal computed once per lane).
   ``c_ij`` = number of returns in cell ``(i, j)`` (the report's count; with
   ``vfh.beam_spacing_weight`` each return counts ``w = spacing / (2 pi / 180)`` instead, see
   :func:`return_weight`, so ``c_ij = w * count``). Cells whose centre is farther than
   ``d_max_m`` from the robot lie outside the active window and are ignored. Each cell has
   magnitude ``m_ij = c_ij**2 * (a - b * d_ij)`` with ``b = a / d_max_m`` (so
   ``a - b * d_max = 0``) and ``d_ij`` the distance robot -> cell centre. The polar histogram
   ``h_k`` is the sum of ``m_ij`` over the cells whose centre direction falls in sector ``k``.
2. ``smooth_histogram``: circular moving average ``h~_k = 1/(2w+1) * sum_{i=-w..w} h_{k+i}``
   (the window sums in a fixed binary order: ``window_sums``).
3. ``select_steering``: free sectors are ``h~_k < threshold``, decided as
   ``W_k < threshold * (2w+1)`` on the window sums (``free_sectors``: no division per
   sector); valleys are maximal circular runs of free sectors; the candidate valley is the one
   containing the free sector ``k_n`` nearest to the target sector ``k_t`` and the steering
   sector ``k_c`` is chosen in it (rules below).

Sector convention
-----------------
``alpha = 2*pi/S`` [rad per sector]. Sector ``k`` (0-based, ``k = 0..S-1``) is centred on the
robot-frame angle ``k*alpha - pi/2`` and covers ``[k*alpha - pi/2 - alpha/2,
k*alpha - pi/2 + alpha/2)``. Hence ``k = 0`` points to the robot's right, ``k = S/4`` straight
ahead and ``k = S/2`` to the left, and the report's steering formula
``theta = k_c * alpha - pi/2`` (wrapped to ``[-pi, pi)``) is directly the robot-frame steering
angle; ``k_c`` may be a half-integer. Internally the angle is computed as
``(k - S/4) * alpha``, which is the same number but exactly ``0`` for ``k = S/4``.

Steering rules (report section 6.2, interpretation fixed here)
--------------------------------------------------------------
Let the candidate valley span ``lo..hi`` (inclusive, counter-clockwise, possibly wrapping past
sector 0), ``sector_count = hi - lo + 1`` (circular) and ``h = s_max / 2``.

* No free sector: ``steer = NaN``, ``k_c = NaN``, ``valley_lo = valley_hi = -1``.
* All ``S`` sectors free: one valley covering the circle, ``steer = target_rel`` exactly.
* Wide valley (``sector_count > s_max``): ``k_c = clamp(k_n, lo + h, hi - h)`` (in unwrapped
  sector coordinates). If the target lies outside the valley, ``k_n`` is the valley border
  nearest to it and this is exactly the report's rule: ``k_f = k_n + s_max`` when that lies inside
  the valley (``k_n = lo``), else ``k_f = k_n - s_max`` (``k_n = hi``), ``k_c = (k_n + k_f)/2``.
  (The report tests "inside" with strict inequalities; we use inclusive bounds, otherwise a
  valley of exactly ``s_max + 1`` sectors would send ``k_f`` outside it.) If the target lies in
  the valley (``k_n = k_t``) the same clamp applies: when the target is at least ``h`` sectors
  from both borders the clamp is inactive and ``steer = target_rel`` exactly (Borenstein &
  Koren: already heading into safe free space, so a clear scan steers straight at the target);
  otherwise the direction is pushed to ``h`` sectors from the near border. The clamp form is
  continuous in the target and keeps every chosen direction at least ``h`` sectors inside the
  valley.
* Narrow valley (``sector_count <= s_max``): ``k_f`` is the far border of the valley as seen from
  ``k_n``, so ``k_c = (k_n + k_f)/2`` is the valley's centre ``(lo + hi)/2``. (Taken literally,
  the report's ``k_n +- sector_count`` always lands outside the valley; the centre is what it
  intends.)
* ``steer_rel = wrap(k_c * alpha - pi/2)`` unless a rule above gives ``target_rel`` exactly.
  The reported ``k_c`` is reduced modulo ``S`` to ``[0, S)``; when ``steer = target_rel``
  exactly it is the target sector ``k_t``.

Ties for the nearest free sector (equal circular distance) go to the lower sector index.

Units and shapes
----------------
SI units (metres, radians). ``N`` lanes, ``B`` beams, ``S`` sectors (common to a batch). Ranges
``(N, B)``; beam angles ``(N, B)`` or ``(B,)`` in the robot frame; every other parameter is a
per-lane array of shape ``(N,)`` (a scalar is broadcast). A beam with range ``>= range_max_m``
(or non-finite) is "no return". Histograms are ``(N, S)`` float64; sector indices int64.

Batch invariance: every lane's result is bit-identical to a single-lane call with that lane's
parameters (sums run in an order that does not depend on the other lanes). The summation orders
(cells in order of first return, window sums in binary order) are part of the definition: the
compiled kernels follow them, so both engines give the same bits.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from purevfh.sim._ufunc import clip

__all__ = [
    "SteeringResult",
    "VFHResult",
    "angle_of_sector",
    "certainty_histogram",
    "free_sectors",
    "beam_spacing_rad",
    "obstacle_density_ahead",
    "return_weight",
    "sector_of_angle",
    "select_steering",
    "smooth_histogram",
    "vfh_step",
    "window_sums",
]

_TWO_PI = 2.0 * np.pi
#: Largest side [cells] of a cached cell table (certainty_histogram); cells smaller than about
#: d_max / 500 get their geometry computed per return instead.
_MAX_TABLE_SIDE = 1025


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to ``[-pi, pi)`` (guarding the floating-point edge at ``+pi``)."""
    r = np.mod(np.asarray(angle, dtype=np.float64) + np.pi, _TWO_PI) - np.pi
    return np.where(r >= np.pi, r - _TWO_PI, r)


def _lane(x, n: int, dtype) -> np.ndarray:
    """Broadcast a per-lane parameter (scalar or ``(N,)``) to a contiguous ``(N,)`` array."""
    arr = np.asarray(x, dtype=dtype)
    if arr.shape == (n,) and arr.flags.c_contiguous:
        return arr
    if arr.ndim > 1 or (arr.ndim == 1 and arr.shape[0] not in (1, n)):
        raise ValueError(f"per-lane parameter must be scalar or shape ({n},), got {arr.shape}")
    return np.ascontiguousarray(np.broadcast_to(arr, (n,)))


def _check_sectors(S) -> int:
    S_int = int(S)
    if S_int != S or S_int < 1:
        raise ValueError(f"number of sectors must be a positive integer, got {S!r}")
    return S_int


def sector_of_angle(angle_rel, S: int) -> np.ndarray:
    """Sector index (int64, ``0..S-1``) containing each robot-frame angle ``angle_rel`` [rad].

    Sector ``k`` covers ``[k*alpha - pi/2 - alpha/2, k*alpha - pi/2 + alpha/2)``, modulo ``2*pi``.
    """
    S = _check_sectors(S)
    alpha = _TWO_PI / S
    a = _wrap(angle_rel)
    k = np.floor(a / alpha + S / 4.0 + 0.5).astype(np.int64)
    return np.mod(k, S)


def angle_of_sector(k, S: int) -> np.ndarray:
    """Robot-frame angle [rad] of the centre of sector ``k`` (may be fractional), wrapped.

    ``theta = k*alpha - pi/2``, computed as ``(k - S/4)*alpha`` so that ``k = S/4`` is exactly 0.
    """
    S = _check_sectors(S)
    alpha = _TWO_PI / S
    return _wrap((np.asarray(k, dtype=np.float64) - S / 4.0) * alpha)


def _cell_geometry(fi, fj, cell_size_m, S: int):
    """Centre distance ``d_ij`` [m] and sector (int64) of the cells with float indices
    ``(fi, fj)`` and side ``c = cell_size_m`` [m]: ``d_ij = hypot((i + 1/2) c, (j + 1/2) c)``
    and the sector
    of the centre's direction. The one place these expressions are written."""
    xc = (fi + 0.5) * cell_size_m
    yc = (fj + 0.5) * cell_size_m
    return np.hypot(xc, yc), sector_of_angle(np.arctan2(yc, xc), S)


@functools.lru_cache(maxsize=32)
def _cell_table(cell_size_m: float, e: int, S: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_cell_geometry` of every cell ``(i, j)`` with ``|i|, |j| <= e`` for cells of
    side ``cell_size_m``, flat at ``(i + e) * (2e + 1) + (j + e)`` (so the flat index orders
    cells by
    ``(i, j)``), plus a last entry with ``d = inf`` (outside every window) that stands for "no
    return". Read-only ``(d, sector)``, sectors as int16 when they fit; cached, since a batch
    keeps its cell sizes."""
    f = np.arange(-e, e + 1, dtype=np.float64)
    side = f.size
    d = np.full(side * side + 1, np.inf)
    sector = np.zeros(side * side + 1, dtype=np.int16 if S <= 2**15 else np.int64)  # compact
    d[:-1], sector[:-1] = _cell_geometry(np.repeat(f, side), np.tile(f, side), cell_size_m, S)
    d.flags.writeable = False
    sector.flags.writeable = False
    return d, sector


@functools.lru_cache(maxsize=32)
def _weight_table(cell_size_m: float, e: int, S: int, a: float, d_max_m: float) -> np.ndarray:
    """``a - (a / d_max_m) * d_ij`` for the cells of :func:`_cell_table` inside the window
    ``d_ij <= d_max_m``, else 0.0 (read-only, cached): the cells' weights when all lanes share
    the cell size, ``a`` and ``d_max_m``."""
    d = _cell_table(cell_size_m, e, S)[0]
    with np.errstate(invalid="ignore"):
        w = np.where(d <= d_max_m, a - (a / d_max_m) * d, 0.0)
    w.flags.writeable = False
    return w


@functools.lru_cache(maxsize=32)
def _joined_tables(sizes: tuple[float, ...], e: int, S: int) -> tuple[np.ndarray, np.ndarray]:
    """The cell tables (:func:`_cell_table`) of the cell sizes ``sizes``, end to end."""
    tables = [_cell_table(cs, e, S) for cs in sizes]
    if len(tables) == 1:
        return tables[0]
    return np.concatenate([t[0] for t in tables]), np.concatenate([t[1] for t in tables])


def _lane_tables(cell_size_m: np.ndarray, d_max_m: np.ndarray, range_max_m: np.ndarray, S: int):
    """Cell tables for the lanes, or ``None`` when a table would be too large (cells small
    against ``d_max``) or a parameter is not finite.

    Returns ``(d, sector, e, base, beyond)``: lane ``l``'s cell ``(i, j)``, ``|i|, |j| <= e``, is
    entry ``base[l] + (i + e) * (2e + 1) + (j + e)`` of the flat tables ``d`` and ``sector``,
    and its "no return" entry is ``base[l] + (2e + 1)**2`` (``base`` is ``0`` or (N, 1)). One
    table per distinct cell size, all reaching ``e = ceil(d_max_m / cell_size_m) + 2`` cells out
    for the
    largest ratio in the batch: a cell beyond that lies outside every window by more than two
    cells, so a cell index clipped to ``[-e, e]`` is still outside. ``beyond`` tells whether a
    return can lie beyond the table (range_max beyond it), so that indices need clipping. The
    values of a lane do not depend on the other lanes, only which table entries they come from.
    """
    lo, hi = cell_size_m.min(), cell_size_m.max()
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        reach = float(np.max(d_max_m / cell_size_m))
        far = float(np.max(range_max_m / cell_size_m))
    if not (lo > 0.0 and reach <= (_MAX_TABLE_SIDE - 1) // 2 - 3):  # False for NaN too
        return None
    e = math.ceil(reach) + 2
    if lo == hi:  # one cell size (the common case)
        d, sector = _joined_tables((float(lo),), e, S)
        base = 0
    else:
        sizes, group = np.unique(cell_size_m, return_inverse=True)
        d, sector = _joined_tables(tuple(sizes.tolist()), e, S)
        base = (group * ((2 * e + 1) ** 2 + 1))[:, None]
    return d, sector, e, base, not far + 2.0 <= e


#: The beam spacing [rad] the report's threshold is tied to: 180 beams over 360 degrees.
REFERENCE_BEAM_SPACING_RAD = 2.0 * math.pi / 180.0


def beam_spacing_rad(beams: int, fov_rad: float) -> float:
    """Angle [rad] between neighbouring beams of :func:`purevfh.sim.sense.lidar.beam_angles`:
    ``2 pi / B`` over the full circle, else ``fov / (B - 1)``; 0 for fewer than 2 beams (the
    expression of purevfh.kernels.pack.beam_layout, which the kernels read)."""
    b = int(beams)
    if b < 2:
        return 0.0
    return (2.0 * math.pi / b) if fov_rad >= 2.0 * math.pi - 1e-9 else fov_rad / (b - 1)


def return_weight(beams: int, fov_deg, spacing_weight) -> np.ndarray:
    """What one return adds to its cell's certainty ``c_ij``, per lane (N,): 1.0 (the report's
    count, ``vfh.beam_spacing_weight = false``), or ``spacing / (2 pi / 180)`` when on, so that
    a scan of B beams over 360 degrees weighs 180 / B per return and the histogram of a surface
    does not grow with the beam density (720 beams: 1/4 each; 1.0 at the report's 180). With
    fewer than 2 beams the weight stays 1.0."""
    on = np.asarray(spacing_weight) != 0
    if not on.any():
        return np.ones(on.shape)
    fov = np.asarray(fov_deg, dtype=np.float64).reshape(-1)
    spacing = beam_spacing_rad(beams, math.radians(float(fov[0]))) if fov.size else 0.0
    w = spacing / REFERENCE_BEAM_SPACING_RAD if spacing > 0.0 else 1.0
    return np.where(on, w, 1.0)


def certainty_histogram(ranges, angles_rel, range_max_m, a, d_max_m, cell_size_m, S: int,
                        return_weight=None):
    """Polar obstacle-density histogram ``h`` (N, S) from a range scan via a certainty grid.

    ``ranges`` (N, B) [m]; ``angles_rel`` (N, B) or (B,) beam angles [rad, robot frame];
    ``range_max_m``, ``a``, ``d_max_m``, ``cell_size_m``: per lane (N,); ``return_weight``
    (N,), optional: what each return adds to ``c_ij`` (:func:`return_weight`; None = 1, the
    report's count). See the module docstring.
    Never a dense grid: each beam's cell becomes one integer key (carrying the beam index in
    its low digits), each lane's keys are sorted (one row sort per lane) and run-length
    counted, and each distinct cell is put back at its first return: each sector's sum runs
    over its cells in the order of their first return (lowest beam index), the order in which
    a single pass over the scan meets them, which the compiled kernel follows without sorting.
    The key is the cell's entry in a cached table of cell distances and sectors
    (:func:`_cell_table`, the same expressions as per cell); cells too small for a table take
    :func:`_histogram_per_return` instead.
    """
    S = _check_sectors(S)
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        raise ValueError(f"ranges must have shape (N, B), got {r.shape}")
    n, nb = r.shape
    th = np.asarray(angles_rel, dtype=np.float64)
    if th.shape not in (r.shape, (nb,)):
        th = np.broadcast_to(th, r.shape)
    rmax = _lane(range_max_m, n, np.float64)
    a_l = _lane(a, n, np.float64)
    dmax = _lane(d_max_m, n, np.float64)
    cs = _lane(cell_size_m, n, np.float64)
    if nb == 0 or n == 0:
        return np.zeros((n, S))
    wgt = None if return_weight is None else _lane(return_weight, n, np.float64)
    if wgt is not None and (wgt == 1.0).all():
        wgt = None  # the report's count: no product, the same bits
    tables = _lane_tables(cs, dmax, rmax, S)
    if tables is None:
        return _histogram_per_return(r, th, rmax, a_l, dmax, cs, S, wgt)
    tab_d, tab_sector, e, base, beyond = tables
    side = 2 * e + 1

    # one key per beam: the table entry of its cell, or the lane's "no return" entry
    with np.errstate(invalid="ignore"):
        hit = r < rmax[:, None]  # finite ranges in [0, rmax)
        hit &= r >= 0.0
        if th.ndim == 2 or not np.isfinite(th).all():
            hit &= np.isfinite(th)
        fi = r * np.cos(th)  # x, y [m] of the return in the robot frame
        fj = r * np.sin(th)
        inv_cs = (1.0 / cs)[:, None]  # cell index = floor(coordinate * (1 / cell size))
        np.floor(np.multiply(fi, inv_cs, out=fi), out=fi)  # cell indices i, j (float)
        np.floor(np.multiply(fj, inv_cs, out=fj), out=fj)
        if beyond:
            np.clip(fi, -e, e, out=fi)
            np.clip(fj, -e, e, out=fj)
        key = np.multiply(fi, side, out=fi)
        key += fj
    key += base + e * (side + 1)
    np.copyto(key, base + side * side, where=np.logical_not(hit, out=hit))
    # the beam index in the low bits: a cell's beams sort in beam order
    shift = max(nb - 1, 1).bit_length()
    key = key.astype(np.int32 if (tab_d.size << shift) < 2**31 else np.int64)
    key <<= shift
    key |= np.arange(nb, dtype=key.dtype)
    key.sort(axis=1)

    # each lane's distinct cells and their counts c_ij; the first entry of a cell's run is its
    # first return
    cell_key = key >> shift
    new = np.empty(key.shape, dtype=bool)
    new[:, 0] = True
    np.not_equal(cell_key[:, 1:], cell_key[:, :-1], out=new[:, 1:])
    first = np.flatnonzero(new)
    count = np.empty(first.size)
    np.subtract(first[1:], first[:-1], out=count[:-1])
    count[-1] = key.size - first[-1]
    runs = np.diff(np.searchsorted(first, np.arange(n + 1) * nb))  # cells per lane
    cell = cell_key.ravel().take(first).astype(np.intp)
    first_beam = key.ravel().take(first) & ((1 << shift) - 1)
    if wgt is not None:
        count *= np.repeat(wgt, runs)  # c_ij = w * returns
    # m_ij = c_ij^2 * (a - b d_ij) with b = a/d_max; cells outside the active window (and "no
    # return") get m = +0.0, which leaves a sum unchanged
    if np.ndim(base) == 0 and a_l.min() == a_l.max() and dmax.min() == dmax.max():
        m = count * count * _weight_table(float(cs[0]), e, S, float(a_l[0]), float(dmax[0]))[cell]
    else:
        d_cell = tab_d.take(cell)
        m = count * count * (np.repeat(a_l, runs) - np.repeat(a_l / dmax, runs) * d_cell)
        np.copyto(m, 0.0, where=~(d_cell <= np.repeat(dmax, runs)))
    lane = np.repeat(np.arange(n), runs)
    return _sum_in_first_return_order(lane, first_beam, tab_sector.take(cell), m, n, nb, S)


def _sum_in_first_return_order(lane, first_beam, sector, m, n: int, nb: int, S: int):
    """The polar histogram (N, S): the sum of the cell magnitudes ``m`` into their sectors,
    each sector's cells in the order of their first return. Every cell is put at its first
    return (lane, beam), a slot of an (N, B) array that is unique per cell, and the slots are
    summed in row-major order, i.e. lane by lane in beam order (empty slots add +0.0, which
    leaves a sum unchanged)."""
    slot = lane * nb + first_beam
    weight = np.zeros(n * nb)
    weight[slot] = m
    bins = np.zeros((n, nb), dtype=np.intp)
    bins.ravel()[slot] = sector
    bins += (np.arange(n) * S)[:, None]
    return np.bincount(bins.ravel(), weights=weight, minlength=n * S).reshape(n, S)


def _histogram_per_return(r, th, range_max_m, a_l, d_max_m, cell_size_m, S: int,
                          wgt=None) -> np.ndarray:
    """:func:`certainty_histogram` computing the cell geometry for every return (no table):
    the returns are gathered to flat arrays and sorted by (lane, i, j) together (stably, so a
    cell's first entry is its first return)."""
    n = r.shape[0]
    with np.errstate(invalid="ignore"):
        hit = (r < range_max_m[:, None]) & (r >= 0.0)
        hit &= np.isfinite(th)
    lane, beam = np.nonzero(hit)  # lane-major then beam order
    rr = r[lane, beam]
    if th.ndim == 1:  # the same beam angles in every lane: trig once per beam
        x = rr * np.cos(th)[beam]
        y = rr * np.sin(th)[beam]
    else:
        x = rr * np.cos(th[lane, beam])
        y = rr * np.sin(th[lane, beam])
    cs_e = cell_size_m[lane]
    inv_cs = (1.0 / cell_size_m)[lane]  # cell index = floor(coordinate * (1 / cell size))
    fi = np.floor(x * inv_cs)
    fj = np.floor(y * inv_cs)
    d_cell, sector = _cell_geometry(fi, fj, cs_e, S)
    valid = d_cell <= d_max_m[lane]  # cells in the active window
    lane, beam, fi, fj, d_cell, sector = (q[valid] for q in (lane, beam, fi, fj, d_cell,
                                                             sector))
    if lane.size == 0:
        return np.zeros((n, S))
    a_e = a_l[lane]
    weight = a_e - (a_e / d_max_m[lane]) * d_cell  # a - b*d_ij with b = a/d_max

    # sort the returns by (lane, i, j), stably: equal keys = one occupied cell, its first
    # entry is its first return
    order = np.lexsort((fj, fi, lane))
    lane, beam, fi, fj, weight, sector = (q[order] for q in (lane, beam, fi, fj, weight,
                                                             sector))
    start = np.ones(lane.size, dtype=bool)
    start[1:] = (lane[1:] != lane[:-1]) | (fi[1:] != fi[:-1]) | (fj[1:] != fj[:-1])
    first = np.flatnonzero(start)
    c = np.diff(first, append=lane.size).astype(np.float64)  # c_ij of each occupied cell
    if wgt is not None:
        c *= wgt[lane[first]]  # c_ij = w * returns
    m = c * c * weight[first]  # m_ij = c_ij^2 * (a - b d_ij)
    return _sum_in_first_return_order(lane[first], beam[first], sector[first], m, n,
                                      r.shape[1], S)


def window_sums(h, smoothing_window) -> np.ndarray:
    """Sums ``W_k = sum_{i=-w..w} h_{(k+i) mod S}`` (N, S) for per-lane half-widths ``w =
    smoothing_window``.

    Summation order (fixed, so that both engines produce the same bits): with ``hp`` the
    circularly padded row (``hp[j] = h[(j - w) mod S]``), pair sums are formed level by level,
    ``P_1 = hp`` and ``P_2s[j] = P_s[j] + P_s[j + s]`` (the sum of 2s consecutive sectors), and
    ``W`` adds the ``P_s`` of the set bits of ``2w + 1``, lowest bit first, each starting where the
    previous ones end: ``W_k = ((P_1[k] + P_4[k + 1]) + P_16[k + 5])`` for ``w = 10``. This
    takes O(S log w) additions instead of O(S w), and is a pairwise-style sum (rounding error
    O(log w) ulp). Lanes with different windows are computed separately, so every lane's
    numbers are those of a single-lane call.
    """
    h = np.asarray(h, dtype=np.float64)
    if h.ndim != 2:
        raise ValueError(f"h must have shape (N, S), got {h.shape}")
    n, S = h.shape
    w = _lane(smoothing_window, n, np.int64)
    if np.any(w < 0):
        raise ValueError("smoothing window must be >= 0")
    out = np.empty((n, S))
    if n == 0 or S == 0:
        return out
    for wv in np.unique(w):
        rows = np.flatnonzero(w == wv)
        hr = h if rows.size == n else h[rows]
        hp = hr[:, (np.arange(S + 2 * int(wv)) - int(wv)) % S]  # circular padding
        acc = None
        src, span, done, rem = hp, 1, 0, 2 * int(wv) + 1
        while True:
            if rem & 1:
                term = src[:, done:done + S]
                acc = term.copy() if acc is None else acc + term
                done += span
            rem >>= 1
            if rem == 0:
                break
            src = src[:, :-span] + src[:, span:]
            span *= 2
        if rows.size == n:
            out = acc
        else:
            out[rows] = acc
    return out


def smooth_histogram(h, smoothing_window) -> np.ndarray:
    """Circular moving average of ``h`` (N, S) with per-lane half-width ``w =
    smoothing_window`` (N,) int.

    ``h~_k = 1/(2w+1) * sum_{i=-w..w} h_{(k+i) mod S}``; ``w = 0`` is the identity. The sums
    are :func:`window_sums` (a fixed binary summation order, O(S log w)), divided by ``2w + 1``.
    """
    h = np.asarray(h, dtype=np.float64)
    if h.ndim != 2:
        raise ValueError(f"h must have shape (N, S), got {h.shape}")
    w = _lane(smoothing_window, h.shape[0], np.int64)
    return window_sums(h, w) / (2 * w + 1)[:, None].astype(np.float64)


@functools.lru_cache(maxsize=16)
def _circular_rows(S: int, dtype) -> tuple[np.ndarray, np.ndarray]:
    """Circular offsets and distances on ``S`` sectors as rows to index by ``S - k``
    (``k = 0..S-1``): row ``S - k`` of ``offset`` is ``(j - k) mod S`` for ``j = 0..S-1``
    (integers of ``dtype``) and of ``dist`` the circular distance
    ``min((j - k) mod S, S - (j - k) mod S)`` as float64. Both are read-only sliding-window
    views of doubled ramps (``O(S)`` memory)."""
    q = np.arange(2 * S) % S
    dist = np.minimum(q, S - q).astype(np.float64)
    return sliding_window_view(q.astype(dtype), S), sliding_window_view(dist, S)


class SteeringResult(NamedTuple):
    """Output of :func:`select_steering` (see the module docstring for the rules)."""

    steer_rel: np.ndarray  # (N,) float64, robot-frame steering angle [rad], NaN if no valley
    free: np.ndarray  # (N, S) bool, h_smooth < threshold
    valley_lo: np.ndarray  # (N,) int64, first sector of the candidate valley (ccw), -1 if none
    valley_hi: np.ndarray  # (N,) int64, last sector of the candidate valley (ccw), -1 if none
    k_target: np.ndarray  # (N,) int64, sector containing the target direction
    k_c: np.ndarray  # (N,) float64 in [0, S), chosen sector (may be half-integer), NaN if none
    n_valleys: np.ndarray  # (N,) int64, number of valleys (maximal circular free runs)


def free_sectors(window_sum, smoothing_window, valley_threshold) -> np.ndarray:
    """Free sectors (N, S) bool: ``h~_k < valley_threshold``, decided on the window sums ``W``
    (:func:`window_sums`) as ``W_k < valley_threshold * (2w + 1)``, one product per lane
    instead of a division per sector (the two tests agree except within a rounding of the
    threshold)."""
    ws = np.asarray(window_sum, dtype=np.float64)
    n = ws.shape[0]
    lim = (_lane(valley_threshold, n, np.float64)
           * (2 * _lane(smoothing_window, n, np.int64) + 1))
    return ws < lim[:, None]


def select_steering(h_smooth, target_rel, valley_threshold, s_max, prev_rel=None,
                    prev_direction_weight=0.0, free=None) -> SteeringResult:
    """Choose the steering direction from a smoothed polar histogram ``h_smooth`` (N, S).

    ``target_rel`` (N,) robot-frame target direction [rad]; ``valley_threshold`` (N,)
    free-sector threshold on ``h_smooth``; ``s_max`` (N,) wide-valley width [sectors].

    Optional hysteresis: ``prev_rel`` (N,) is the previous step's steering direction in the
    current robot frame (NaN = none) and ``prev_direction_weight`` (N,) in [0, 1) a weight
    mu. ``k_n`` is
    then the free sector minimising ``d(k, k_t) + mu * d(k, k_prev)`` instead of ``d(k, k_t)``
    (the previous-direction term of VFH+'s cost). With mu < 1 a free target sector still wins
    (so free-space behaviour is unchanged); when the target is blocked the robot keeps passing an
    obstacle on the side it chose instead of flipping sides as the two borders' distances to the
    target trade places. ``prev_direction_weight = 0`` is the report's rule exactly.

    ``free`` (N, S) bool, optional: the free sectors when already decided (:func:`vfh_step`
    passes :func:`free_sectors`); by default ``h_smooth < valley_threshold``.
    """
    hs = np.asarray(h_smooth, dtype=np.float64)
    if hs.ndim != 2:
        raise ValueError(f"h_smooth must have shape (N, S), got {hs.shape}")
    n, S = hs.shape
    S = _check_sectors(S)
    tgt = _lane(target_rel, n, np.float64)
    thr = _lane(valley_threshold, n, np.float64)
    smax = _lane(s_max, n, np.float64)

    free = hs < thr[:, None] if free is None else np.asarray(free, dtype=bool)
    small = np.int16 if S < 2**14 else np.int64  # holds 2 S: sector counts and offsets
    n_free = free.sum(axis=1, dtype=small)
    any_free = n_free > 0
    all_free = n_free == S
    offset, dist = _circular_rows(S, small)

    # Nearest free sector to k_t (circular distance; argmin's first hit = lower index on ties).
    if prev_rel is None:
        k_t = sector_of_angle(tgt, S)
        cost = dist[S - k_t]  # (N, S) float64: circular distance of each sector to k_t
    else:
        prev = _lane(prev_rel, n, np.float64)
        known = np.isfinite(prev)
        mu = np.where(known, _lane(prev_direction_weight, n, np.float64), 0.0)
        k_both = sector_of_angle(np.concatenate([tgt, np.where(known, prev, 0.0)]), S)
        k_t, k_p = k_both[:n], k_both[n:]
        cost = dist[S - k_t]
        cost += mu[:, None] * dist[S - k_p]
    np.copyto(cost, np.inf, where=~free)
    k_n = np.argmin(cost, axis=1)

    # Extent of the run of free sectors containing k_n: the blocked sectors nearest to it
    # counter-clockwise and clockwise, from the ccw offsets (k - k_n) mod S of all sectors k
    # (k_n itself, offset 0, is not searched: it counts as free here).
    rows = np.arange(n)
    ccw = offset[S - k_n]  # (N, S)
    free_n = free.copy()
    free_n[rows, k_n] = True
    near_ccw = (ccw + free_n * small(S)).min(axis=1).astype(np.int64)  # >= S: none
    far_ccw = (ccw * ~free_n).max(axis=1).astype(np.int64)  # 0: none
    hi_off = np.where(near_ccw < S, near_ccw - 1, 0)
    lo_off = np.where(far_ccw > 0, S - far_ccw - 1, 0)  # cw offset of a sector: S - ccw
    lo_u = k_n - lo_off  # unwrapped sector coordinates: lo_u <= k_n <= hi_u
    hi_u = k_n + hi_off
    width = hi_u - lo_u + 1

    half = smax / 2.0
    kn_f = k_n.astype(np.float64)
    wide = width > smax
    kc_wide = clip(kn_f, lo_u + half, np.maximum(hi_u - half, lo_u + half))
    kc_narrow = (lo_u + hi_u) / 2.0
    k_c = np.where(wide, kc_wide, kc_narrow)
    target_in = free[rows, k_t]  # then k_n == k_t
    exact = all_free | (target_in & wide & (kn_f - lo_u >= half) & (hi_u - kn_f >= half))
    k_c = np.where(exact, k_t.astype(np.float64), np.mod(k_c, S))
    steer = np.where(exact, tgt, angle_of_sector(k_c, S))

    valley_lo = np.mod(lo_u, S)
    valley_hi = np.mod(hi_u, S)
    valley_lo = np.where(all_free, 0, valley_lo)
    valley_hi = np.where(all_free, S - 1, valley_hi)

    # valleys = free sectors whose clockwise neighbour is blocked
    starts = (free[:, 1:] > free[:, :-1]).sum(axis=1, dtype=small) + (free[:, 0] > free[:, -1])
    n_valleys = np.where(all_free, 1, starts).astype(np.int64)

    none = ~any_free
    return SteeringResult(
        steer_rel=np.where(none, np.nan, steer),
        free=free,
        valley_lo=np.where(none, -1, valley_lo).astype(np.int64),
        valley_hi=np.where(none, -1, valley_hi).astype(np.int64),
        k_target=k_t,
        k_c=np.where(none, np.nan, k_c),
        n_valleys=n_valleys,
    )


class VFHResult(NamedTuple):
    """Output of :func:`vfh_step`: the steering result plus both histograms."""

    steer_rel: np.ndarray  # (N,) float64 [rad], NaN when no valley
    h: np.ndarray  # (N, S) raw polar histogram
    h_smooth: np.ndarray  # (N, S) smoothed polar histogram
    free: np.ndarray  # (N, S) bool
    valley_lo: np.ndarray  # (N,) int64
    valley_hi: np.ndarray  # (N,) int64
    k_target: np.ndarray  # (N,) int64
    k_c: np.ndarray  # (N,) float64
    n_valleys: np.ndarray  # (N,) int64


def vfh_step(
    ranges,
    angles_rel,
    target_rel,
    *,
    range_max_m,
    a,
    d_max_m,
    cell_size_m,
    sectors: int,
    smoothing_window,
    valley_threshold,
    s_max,
    prev_rel=None,
    prev_direction_weight=0.0,
    return_weight=None,
) -> VFHResult:
    """One VFH step for ``N`` lanes: histogram -> smoothing -> valley/steering selection. The
    parameters are named as in the schema (``vfh.*``, ``sensor.range_max_m``); ``prev_rel`` is
    the previous steering direction [rad, robot frame] and ``return_weight`` the per-return
    weight of :func:`return_weight`."""
    h = certainty_histogram(ranges, angles_rel, range_max_m, a, d_max_m, cell_size_m, sectors,
                            return_weight)
    w = _lane(smoothing_window, h.shape[0], np.int64)
    ws = window_sums(h, w)
    hs = ws / (2 * w + 1)[:, None].astype(np.float64)  # = smooth_histogram(h, w)
    st = select_steering(hs, target_rel, valley_threshold, s_max, prev_rel, prev_direction_weight,
                         free=free_sectors(ws, w, valley_threshold))
    return VFHResult(
        steer_rel=st.steer_rel,
        h=h,
        h_smooth=hs,
        free=st.free,
        valley_lo=st.valley_lo,
        valley_hi=st.valley_hi,
        k_target=st.k_target,
        k_c=st.k_c,
        n_valleys=st.n_valleys,
    )


def obstacle_density_ahead(h_smooth, S: int) -> np.ndarray:
    """Smoothed density ``h_c`` (N,) in the sector straight ahead (``k = S/4`` rounded half up,
    i.e. the sector containing the angle 0), for the speed reduction
    ``V' = V_max * (1 - min(h_c, h_m)/h_m)`` applied elsewhere."""
    hs = np.asarray(h_smooth, dtype=np.float64)
    S = _check_sectors(S)
    if hs.ndim != 2 or hs.shape[1] != S:
        raise ValueError(f"h_smooth must have shape (N, {S}), got {hs.shape}")
    return hs[:, _ahead_sector(S)].copy()


@functools.lru_cache(maxsize=16)
def _ahead_sector(S: int) -> int:
    """The sector containing the robot-frame angle 0 (straight ahead)."""
    return int(sector_of_angle(0.0, S))
