"""Capture in the compiled loop: the per-step arrays a recording needs
(:data:`purevfh.model.interface.CAPTURE_FIELDS`: scan ranges, smoothed histogram, candidate valley,
lookahead point, movers), written by :func:`capture_step` from the values the loop computed
anyway, so a captured run costs the same loop plus the writes.

Semantics are the reference's (``simulate_reference(batch, capture=True)``): step k of a lane
holds what its step k sensed and computed (the ending step included: the loop senses before it
checks the outcome), and after its end step a lane holds its last step's values, like the
recorded fields. The buffers (:class:`purevfh.kernels.layout.Capture`) are allocated with
``np.empty`` at one row per lane and step of the time grid and written only up to each lane's
end step, so the operating system backs only the rows a lane ran (a batch of 256 lanes of the
seed study reserves ~0.9 GB of address space and touches ~0.2 GB): :func:`lane_views` gives
those rows per lane without copying (what a sweep worker records from), :func:`held` the dense
reference-shaped arrays (tests, small re-simulations).
"""

from __future__ import annotations

import numpy as np

from purevfh.kernels.follow.pure_pursuit import point_at
from purevfh.model.interface import CAPTURE_FIELDS
from purevfh.sim.track.prediction import TRACK_COLUMNS

from .common import jit
from .layout import Capture, P, V


def empty_capture(n: int, rows: int, beams: int, sectors: int, movers: int,
                  on: bool, tracks: int = 0) -> Capture:
    """The Capture of a batch of n lanes and ``rows`` steps (``tracks`` track rows per step,
    purevfh.sim.simulate.track_capture_rows), or size-0 buffers when ``on`` is False (what the
    loop gets without capture)."""
    c = n * rows if on else 0
    f = {name: dtype for name, (_, dtype, _) in CAPTURE_FIELDS.items()}
    return Capture(np.empty((c, beams), f["ranges"]), np.empty((c, sectors), f["hist"]),
                   np.empty((c, 2), f["valley_lo"]), np.empty((c, 2), f["lookahead"]),
                   np.empty((c, movers, 3), f["movers"]),
                   np.empty((c, tracks, len(TRACK_COLUMNS)), f["tracks"]), rows)


@jit
def capture_hist(cap_hist, row, hist, S, div, shift, empty):
    """Write a step's histogram into row ``row`` of the capture's ``hist`` (C, S) float32:
    ``hist[(q + shift) % S] / div``, or 0 when ``empty`` (the avoidance variant's choice,
    kernels.avoid.avoidance: the report's VFH its window sums acc / (2 half_w + 1), 0 for an
    empty histogram whose window sums the loop skips; VFH+ its polar density rolled by S / 4
    into the report's sector order)."""
    if empty:
        for q in range(S):
            cap_hist[row, q] = 0.0
    else:
        for q in range(S):
            cap_hist[row, q] = hist[(q + shift) % S] / div


@jit
def capture_step(cap, i, k, ranges, nb, valley_lo, valley_hi, pts, seg_len, cum, total_m,
                 n_points, progress, lookahead_m, circ, circles, bounce, patrol):
    """Write lane i's captured values of step k (row ``i * cap.rows + k``) but the histogram
    (:func:`capture_hist`, written by the avoidance stage): the ranges (B,) as float32, the
    valley bounds, the lookahead point (the reference's lookahead_point: point_at(min(s + L,
    total)) with L the lane's lookahead distance) and the movers from the lane's circle rows
    ``circ`` (static circles first, then the valid mover rows in order; NaN rows as NaN)."""
    row = i * cap.rows + k
    for b in range(nb):
        cap.ranges[row, b] = ranges[b]
    cap.valley[row, 0] = valley_lo
    cap.valley[row, 1] = valley_hi
    lx, ly, _ = point_at(pts, seg_len, cum, total_m, n_points, min(progress + lookahead_m,
                                                                   total_m))
    cap.lookahead[row, 0] = lx
    cap.lookahead[row, 1] = ly
    if cap.movers.shape[1] == 0:
        return
    m = 0  # the next row of circ: after the lane's valid static circles
    for j in range(circles.shape[1]):
        if circles[i, j, 0] == circles[i, j, 0] and circles[i, j, 1] == circles[i, j, 1] and (
                circles[i, j, 2] == circles[i, j, 2]):
            m += 1
    q = 0
    for j in range(bounce.shape[1] + patrol.shape[1]):
        r = bounce[i, j, 4] if j < bounce.shape[1] else patrol[i, j - bounce.shape[1], 5]
        if r == r:
            for c in range(3):
                cap.movers[row, q, c] = circ[c, m]
            m += 1
        else:
            for c in range(3):
                cap.movers[row, q, c] = np.nan
        q += 1


@jit
def capture_tracks(cap, row, p, bufs, circ, n_static, bounce, patrol, dt):
    """Write the lane's prediction objects of this step into row ``row`` of ``cap.tracks``
    (purevfh.sim.track.prediction.track_rows): tracker lanes their tracks slot by slot (``bufs``
    of kernels.track.prediction.lane_buffers, after this step's update), oracle lanes the true
    movers in mover-slot order (``circ`` at t, the oracle's circles at t + dt in bufs), NaN
    elsewhere."""
    out = cap.tracks
    k = out.shape[1]
    if k == 0:
        return
    for j in range(k):
        for c in range(out.shape[2]):
            out[row, j, c] = np.nan
    mode = p[P.vfh_prediction]
    tf, ti, _, _, _, _, nxt = bufs
    min_speed = p[P.track_min_speed_mps]
    if mode == V.vfh_prediction.swept or mode == V.vfh_prediction.vo:
        for j in range(min(k, tf.shape[0])):
            if ti[j, 0] == 0:
                continue
            conf = ti[j, 0] >= p[P.track_confirm_hits]
            speed = np.sqrt(tf[j, 2] ** 2 + tf[j, 3] ** 2)
            for c in range(4):
                out[row, j, c] = tf[j, c]
            out[row, j, 4] = ti[j, 2]
            out[row, j, 5] = 1.0 if conf else 0.0
            out[row, j, 6] = 1.0 if conf and speed >= min_speed else 0.0
    elif mode == V.vfh_prediction.swept_oracle or mode == V.vfh_prediction.vo_oracle:
        m = n_static  # the next mover row of circ
        for j in range(bounce.shape[1] + patrol.shape[1]):
            r = bounce[row // cap.rows, j, 4] if j < bounce.shape[1] else patrol[
                row // cap.rows, j - bounce.shape[1], 5]
            if r != r:
                continue
            if j < k:
                vx = (nxt[0, m] - circ[0, m]) / dt
                vy = (nxt[1, m] - circ[1, m]) / dt
                out[row, j, 0] = circ[0, m]
                out[row, j, 1] = circ[1, m]
                out[row, j, 2] = vx
                out[row, j, 3] = vy
                out[row, j, 4] = j
                out[row, j, 5] = 1.0
                out[row, j, 6] = 1.0 if np.sqrt(vx * vx + vy * vy) >= min_speed else 0.0
            m += 1


def lane_views(cap: Capture, n: int, used: int) -> dict[str, np.ndarray]:
    """CAPTURE_FIELDS -> (n, used, ...) views of the buffers (no copy); lane i is valid up to
    its end step only (rows after it were never written)."""
    def v(a):
        return a.reshape(n, cap.rows, *a.shape[1:])[:, :used]

    return {"ranges": v(cap.ranges), "hist": v(cap.hist), "valley_lo": v(cap.valley)[..., 0],
            "valley_hi": v(cap.valley)[..., 1], "lookahead": v(cap.lookahead),
            "movers": v(cap.movers), "tracks": v(cap.tracks)}


def held(views: dict[str, np.ndarray], end_step: np.ndarray) -> dict[str, np.ndarray]:
    """Dense copies of :func:`lane_views` with every lane's values held after its end step (the
    reference's capture arrays, (N, T+1, ...) each)."""
    out = {}
    for name, a in views.items():
        rows = a.shape[1]
        hold = np.minimum(np.arange(rows)[None, :], end_step[:, None])  # (N, rows)
        idx = hold.reshape(hold.shape + (1,) * (a.ndim - 2))
        out[name] = np.ascontiguousarray(np.take_along_axis(a, idx, axis=1))
    return out
