"""Sensing (purevfh.sim.sense.lidar): one lane's range scan, bit for bit with the reference's
ranges: the casts (geometry.ray_cast_fan, occupancy_geometry.cast_grid), then
:func:`ranges_from_raw` (clip, noise on returns, dropout). The time loop and :func:`scan_batch`
call these in that order (a composing function costs the loop ~8 %: kernels.simulate)."""

from __future__ import annotations

import math

import numpy as np

from purevfh.kernels.common import jit
from purevfh.kernels.geometry import pad_beams, ray_cast_fan
from purevfh.kernels.noise import fill_paired_normal, hash_prefix, unit_from
from purevfh.kernels.world import lane_circles
from purevfh.sim.sense.lidar import STREAM_DROPOUT, STREAM_RANGE_NOISE


@jit
def ranges_from_raw(raw, range_max_m, noise_std_m, dropout_prob, seed, step, ranges):
    """purevfh.sim.sense.lidar.scan after the cast: clip, noise on returns, dropout. Each loop is
    branch-free (selects), so LLVM vectorises the hashing and the normals over the beams; the
    noise of every beam is drawn (the reference's too) and ``ranges`` holds it before use."""
    nb = raw.shape[0]
    if noise_std_m > 0.0:
        p1 = hash_prefix(seed, step, (STREAM_RANGE_NOISE << 2) | 1)
        p2 = hash_prefix(seed, step, (STREAM_RANGE_NOISE << 2) | 2)
        fill_paired_normal(p1, p2, ranges[:nb])
        for b in range(nb):
            d = min(max(raw[b], 0.0), range_max_m)
            noisy = min(max(d + noise_std_m * ranges[b], 0.0), range_max_m)
            ranges[b] = noisy if raw[b] < range_max_m else d
    else:
        for b in range(nb):
            ranges[b] = min(max(raw[b], 0.0), range_max_m)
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
