"""Sensing (purevfh.sim.sense.lidar): one lane's range scan, bit for bit with the reference's
ranges: the casts (geometry.ray_cast_fan, occupancy_geometry.cast_grid_fan), then
:func:`ranges_from_raw` (clip, noise on returns, dropout). The time loop and :func:`scan_batch`
call these in that order (a composing function costs the loop ~8 %: kernels.simulate)."""

from __future__ import annotations

import math

import numpy as np

from purevfh.kernels.common import jit
from purevfh.kernels.geometry import pad_beams, ray_cast_fan
from purevfh.kernels.noise import fill_pairs, hash_prefix, unit_from
from purevfh.kernels.world import lane_circles
from purevfh.sim.sense.lidar import STREAM_DROPOUT, STREAM_RANGE_NOISE


@jit
def ranges_from_raw(raw, range_max_m, noise_std_m, dropout_prob, seed, step, ranges):
    """purevfh.sim.sense.lidar.scan after the cast: clip, noise on returns, dropout. The noise
    is drawn only for the Box-Muller pairs (beams 2j, 2j + 1) with a return, listed first, in
    one branch-free loop that LLVM vectorises (fill_pairs); dropout is a branch-free loop too."""
    nb = raw.shape[0]
    for b in range(nb):
        ranges[b] = min(max(raw[b], 0.0), range_max_m)
    if noise_std_m > 0.0:
        npair = (nb + 1) >> 1
        pairs = np.empty(npair, dtype=np.int64)
        m = 0
        for j in range(nb >> 1):  # the pairs with a return (branch-free)
            pairs[m] = j
            m += (raw[2 * j] < range_max_m) | (raw[2 * j + 1] < range_max_m)
        if nb & 1 and raw[nb - 1] < range_max_m:  # the last beam, half of a pair
            pairs[m] = npair - 1
            m += 1
        z = np.empty(2 * m)
        fill_pairs(hash_prefix(seed, step, (STREAM_RANGE_NOISE << 2) | 1),
                   hash_prefix(seed, step, (STREAM_RANGE_NOISE << 2) | 2), pairs[:m], z)
        for t in range(m):
            for b in range(2 * pairs[t], min(2 * pairs[t] + 2, nb)):
                if raw[b] < range_max_m:
                    noisy = ranges[b] + noise_std_m * z[2 * t + (b & 1)]
                    ranges[b] = min(max(noisy, 0.0), range_max_m)
    if dropout_prob > 0.0:
        p = hash_prefix(seed, step, STREAM_DROPOUT << 2)
        for b in range(nb):
            ranges[b] = range_max_m if unit_from(p, b) < dropout_prob else ranges[b]


@jit
def scan_batch(x, y, theta, cr, sr, beam0, dbeam, period, range_max_m, bounds, circles, rects,
               walls, noise_std_m, dropout_prob, seeds, step, out):
    """The scan for N poses (N,) with per-lane range_max_m, noise_std_m, dropout_prob, seeds
    (N,) and obstacle arrays (N, M, k); cr, sr (B,) the beam unit vectors, beam0, dbeam,
    period their layout (pack.beam_layout); static circles only (movers are extra circles), no
    grids; ranges into out (N, B). The tests and the per-stage benchmark call it."""
    n = x.shape[0]
    nb = cr.shape[0]
    crp, srp = pad_beams(cr, sr)
    c = np.empty_like(crp)
    s = np.empty_like(crp)
    raw = np.empty_like(crp)
    circ = np.empty((4, max(circles.shape[1], 1)))
    empty = np.zeros((0, 0, 0))
    for i in range(n):
        nc = lane_circles(i, 0.0, bounds, circles, empty[:, :, :5], empty[:, :, :7], circ)
        th = theta[i]
        ray_cast_fan(x[i], y[i], th, math.cos(th), math.sin(th), crp, srp, nb, beam0, dbeam,
                     period, range_max_m[i], bounds[i], circ, nc, rects[i], walls[i], c, s, raw)
        ranges_from_raw(raw[:nb], range_max_m[i], noise_std_m[i], dropout_prob[i], seeds[i], step,
                        out[i])
