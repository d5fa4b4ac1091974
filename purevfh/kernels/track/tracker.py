"""Mover tracking (purevfh.sim.track.tracker) for one lane: clusters, association, alpha-beta
filter, the same steps and tie rules as the reference (its docstring says what each does).

A lane's tracks live in two arrays: ``tf`` (T, 4) float64 (x, y, vx, vy) and ``ti`` (T + 1, 3)
int64 (hits, misses, id per track; row T holds the next id), T = MAX_TRACKS. Scratch: ``z``
(C, 2) measurements, ``dist`` (T, C), ``pair`` (T,) int64, ``used`` (C,) bool.
"""

from __future__ import annotations

import math

from purevfh.kernels.common import jit
from purevfh.sim.track.tracker import CENTROID_SHIFT, MAX_CLUSTERS, MAX_TRACKS


@jit
def _close_cluster(z, nz, cnt, sx, sy, fx, fy, lx, ly, x, y, max_cluster_m, min_points,
                   radius_m):
    """Append the finished cluster (its count, sums, first and last points) to z when it is a
    measurement; returns the measurement count."""
    if cnt < min_points or nz >= MAX_CLUSTERS:
        return nz
    if math.sqrt((lx - fx) ** 2 + (ly - fy) ** 2) > max_cluster_m:
        return nz
    mx = sx / cnt
    my = sy / cnt
    dx = mx - x
    dy = my - y
    shift = CENTROID_SHIFT * radius_m / math.sqrt(dx * dx + dy * dy)
    z[nz, 0] = mx + shift * dx
    z[nz, 1] = my + shift * dy
    return nz + 1


@jit
def clusters(ranges, nb, x, y, theta, beam_angles, range_max_m, jump_m, max_cluster_m,
             min_points, radius_m, z):
    """The scan's measurements into z (C, 2), in beam order; returns their count."""
    nz = 0
    cnt = 0
    sx = sy = fx = fy = lx = ly = 0.0
    prev_hit = False
    prev_r = 0.0
    for j in range(nb):
        r = ranges[j]
        hit = r < range_max_m
        if hit:
            a = theta + beam_angles[j]
            px = x + r * math.cos(a)
            py = y + r * math.sin(a)
            if not prev_hit or abs(r - prev_r) > jump_m:
                if cnt > 0:
                    nz = _close_cluster(z, nz, cnt, sx, sy, fx, fy, lx, ly, x, y, max_cluster_m,
                                        min_points, radius_m)
                cnt = 0
                sx = 0.0
                sy = 0.0
                fx = px
                fy = py
            cnt += 1
            sx += px
            sy += py
            lx = px
            ly = py
        elif cnt > 0:
            nz = _close_cluster(z, nz, cnt, sx, sy, fx, fy, lx, ly, x, y, max_cluster_m,
                                min_points, radius_m)
            cnt = 0
        prev_hit = hit
        prev_r = r
    if cnt > 0:
        nz = _close_cluster(z, nz, cnt, sx, sy, fx, fy, lx, ly, x, y, max_cluster_m, min_points,
                            radius_m)
    return nz


@jit
def associate(tf, ti, z, nz, dt, gate_m, dist, pair):
    """Greedy global nearest neighbour: pair[j] the cluster of track j (-1: none)."""
    for j in range(MAX_TRACKS):
        pair[j] = -1
        px = tf[j, 0] + tf[j, 2] * dt
        py = tf[j, 1] + tf[j, 3] * dt
        for c in range(MAX_CLUSTERS):
            d = math.inf
            if ti[j, 0] > 0 and c < nz:
                dx = z[c, 0] - px
                dy = z[c, 1] - py
                d = math.sqrt(dx * dx + dy * dy)
                if not d <= gate_m:
                    d = math.inf
            dist[j, c] = d
    for _ in range(min(MAX_TRACKS, MAX_CLUSTERS)):
        best = math.inf
        bj = -1
        bc = -1
        for j in range(MAX_TRACKS):
            for c in range(MAX_CLUSTERS):
                if dist[j, c] < best:
                    best = dist[j, c]
                    bj = j
                    bc = c
        if bj < 0:
            break
        pair[bj] = bc
        for c in range(MAX_CLUSTERS):
            dist[bj, c] = math.inf
        for j in range(MAX_TRACKS):
            dist[j, bc] = math.inf


@jit
def update(tf, ti, z, nz, dt, gate_m, alpha, beta, max_misses, dist, pair, used):
    """The lane's tracks after one scan's measurements (purevfh.sim.track.tracker.update)."""
    associate(tf, ti, z, nz, dt, gate_m, dist, pair)
    for c in range(MAX_CLUSTERS):
        used[c] = False
    for j in range(MAX_TRACKS):
        if ti[j, 0] == 0:
            continue
        px = tf[j, 0] + tf[j, 2] * dt
        py = tf[j, 1] + tf[j, 3] * dt
        c = pair[j]
        if c >= 0:
            used[c] = True
            ex = z[c, 0] - px
            ey = z[c, 1] - py
            tf[j, 0] = px + alpha * ex
            tf[j, 1] = py + alpha * ey
            tf[j, 2] = tf[j, 2] + beta * ex / dt
            tf[j, 3] = tf[j, 3] + beta * ey / dt
            ti[j, 0] += 1
            ti[j, 1] = 0
        else:
            tf[j, 0] = px
            tf[j, 1] = py
            ti[j, 1] += 1
            if ti[j, 1] > max_misses:
                for q in range(4):
                    tf[j, q] = 0.0
                ti[j, 0] = 0
                ti[j, 1] = 0
                ti[j, 2] = 0
    c = 0
    for j in range(MAX_TRACKS):
        if ti[j, 0] != 0:
            continue
        while c < nz and used[c]:
            c += 1
        if c >= nz:
            break
        tf[j, 0] = z[c, 0]
        tf[j, 1] = z[c, 1]
        tf[j, 2] = 0.0
        tf[j, 3] = 0.0
        ti[j, 0] = 1
        ti[j, 1] = 0
        ti[j, 2] = ti[MAX_TRACKS, 0]
        ti[MAX_TRACKS, 0] += 1
        c += 1
