"""Predictive avoidance (purevfh.sim.track.prediction) for one lane, by its ``vfh.prediction``.

:func:`predict` is the stage's dispatch, the time loop's one call per step between sensing
and the recovery mode: it updates the lane's tracks (``swept``) and shortens the scan's beams
in place to the swept discs (``swept``, ``swept_oracle``) or the velocity obstacles (``vo``,
``vo_oracle``) of the confirmed moving tracks or of the true movers. :func:`lane_buffers`
allocates a lane's track state and scratch once per lane (the dispatch cannot allocate:
common.stage).
"""

from __future__ import annotations

import math

import numpy as np

from purevfh.kernels.common import jit, stage
from purevfh.kernels.layout import P, V
from purevfh.kernels.world import lane_circles
from purevfh.sim.track.prediction import SWEEP_DISCS
from purevfh.sim.track.tracker import MAX_CLUSTERS, MAX_TRACKS

from .tracker import clusters, update


@jit
def lane_buffers(circles, bounce, patrol):
    """A lane's tracks and scratch, as one tuple the loop passes to :func:`predict` unopened:
    tracks ``tf`` (T, 4) and ``ti`` (T + 1, 3) (kernels.track.tracker), measurements (C, 2),
    distances (T, C), pairs (T,), used clusters (C,), and the circles of the oracle's step
    t + dt (4, circles + movers)."""
    mc = circles.shape[1] + bounce.shape[1] + patrol.shape[1]
    return (np.zeros((MAX_TRACKS, 4)), np.zeros((MAX_TRACKS + 1, 3), dtype=np.int64),
            np.zeros((MAX_CLUSTERS, 2)), np.zeros((MAX_TRACKS, MAX_CLUSTERS)),
            np.zeros(MAX_TRACKS, dtype=np.int64), np.zeros(MAX_CLUSTERS, dtype=np.bool_),
            np.empty((4, max(mc, 1))))


@jit
def sweep_disc(ranges, nb, x, y, theta, beam_angles, px, py, vx, vy, radius_m, horizon_s):
    """Shorten each beam to its first crossing of the disc (px, py, radius_m) swept along
    (vx, vy) over horizon_s (purevfh.sim.track.prediction.sweep_into)."""
    r2 = radius_m * radius_m
    for k in range(SWEEP_DISCS):
        tau = horizon_s * k / (SWEEP_DISCS - 1)
        wx = px + vx * tau - x
        wy = py + vy * tau - y
        c2 = wx * wx + wy * wy - r2
        if not c2 > 0.0:
            continue
        for j in range(nb):
            a = theta + beam_angles[j]
            b = math.cos(a) * wx + math.sin(a) * wy
            disc = b * b - c2
            if b > 0.0 and disc >= 0.0:
                d = b - math.sqrt(disc)
                if d < ranges[j]:
                    ranges[j] = d


@jit
def vo_disc(ranges, nb, x, y, theta, beam_angles, px, py, vx, vy, reach_m, horizon_s,
            speed_mps):
    """Shorten each beam to the distance the robot drives along it at speed_mps before it
    comes within reach_m of the object (px, py) moving at (vx, vy), within horizon_s
    (purevfh.sim.track.prediction.vo_into)."""
    wx = px - x
    wy = py - y
    c = wx * wx + wy * wy - reach_m * reach_m
    if not c > 0.0:
        return
    for j in range(nb):
        a = theta + beam_angles[j]
        gx = vx - speed_mps * math.cos(a)
        gy = vy - speed_mps * math.sin(a)
        aa = gx * gx + gy * gy
        b = wx * gx + wy * gy
        disc = b * b - aa * c
        if b < 0.0 and disc >= 0.0:
            tau = (-b - math.sqrt(disc)) / aa
            if tau <= horizon_s:
                d = speed_mps * tau
                if d < ranges[j]:
                    ranges[j] = d


@jit
def inflate(ranges, nb, x, y, theta, beam_angles, px, py, vx, vy, radius_m, horizon_s, vo, p):
    """One object into the scan: its swept disc or (``vo``) its velocity obstacle at the
    cruise speed with the robot's radius added."""
    if vo:
        vo_disc(ranges, nb, x, y, theta, beam_angles, px, py, vx, vy,
                radius_m + p[P.robot_radius_m], horizon_s, p[P.pure_pursuit_speed_mps])
    else:
        sweep_disc(ranges, nb, x, y, theta, beam_angles, px, py, vx, vy, radius_m, horizon_s)


@jit
def static_rows(i, circles):
    """The valid (non-NaN) static circles of lane i: the rows of lane_circles before its
    movers."""
    m = 0
    for j in range(circles.shape[1]):
        if circles[i, j, 0] == circles[i, j, 0] and circles[i, j, 2] == circles[i, j, 2]:
            m += 1
    return m


@stage
def predict(ranges, nb, x, y, theta, beam_angles, t, dt, p, bufs, i, bounds, circles, bounce,
            patrol, circ, n_circ, n_static):
    """The lane's prediction at one step: the tracks updated (``swept``) and the scan
    ``ranges`` (nb beams) shortened in place to the swept discs; ``circ`` (``n_circ`` rows, the
    first ``n_static`` static) the circles at t, the world arrays for those at t + dt."""
    mode = p[P.vfh_prediction]
    if mode == V.vfh_prediction.none:
        return
    tf, ti, z, dist, pair, used, nxt = bufs
    horizon_s = p[P.vfh_predict_horizon_s]
    min_speed_mps = p[P.track_min_speed_mps]
    vo = mode == V.vfh_prediction.vo or mode == V.vfh_prediction.vo_oracle
    if mode == V.vfh_prediction.swept or mode == V.vfh_prediction.vo:
        nz = clusters(ranges, nb, x, y, theta, beam_angles, p[P.sensor_range_max_m],
                      p[P.track_jump_m], p[P.track_max_cluster_m], p[P.track_min_points],
                      p[P.track_radius_m], z)
        update(tf, ti, z, nz, dt, p[P.track_gate_m], p[P.track_alpha], p[P.track_beta],
               p[P.track_max_misses], dist, pair, used)
        # the confirmed moving tracks, against the sensed scan (every object reads the
        # ranges already shortened: the minimum is the same in any order)
        for j in range(MAX_TRACKS):
            vx = tf[j, 2]
            vy = tf[j, 3]
            if ti[j, 0] >= p[P.track_confirm_hits] and math.sqrt(vx * vx + vy * vy) >= (
                    min_speed_mps):
                inflate(ranges, nb, x, y, theta, beam_angles, tf[j, 0], tf[j, 1], vx, vy,
                        p[P.track_radius_m], horizon_s, vo, p)
        return
    lane_circles(i, t + dt, bounds, circles, bounce, patrol, nxt)
    for m in range(n_static, n_circ):
        vx = (nxt[0, m] - circ[0, m]) / dt
        vy = (nxt[1, m] - circ[1, m]) / dt
        if math.sqrt(vx * vx + vy * vy) >= min_speed_mps:
            inflate(ranges, nb, x, y, theta, beam_angles, circ[0, m], circ[1, m], vx, vy,
                    circ[2, m], horizon_s, vo, p)
