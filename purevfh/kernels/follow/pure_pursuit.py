"""Path following (purevfh.sim.follow.pure_pursuit, ``pure_pursuit.variant = "report"``) for one
lane: the forward-only projection, the lookahead target, Pure Pursuit's curvature and cruise
speed, the cross-track error."""

from __future__ import annotations

import math

from purevfh.kernels.common import HALF_PI, INF, clip, jit, length


@jit
def seg_t(px, py, pts, seg_len, j):
    """Unclamped projection parameter onto segment j (reference project_onto_segments)."""
    ax = pts[j, 0]
    ay = pts[j, 1]
    L = seg_len[j]
    len2 = L * L
    return ((px - ax) * (pts[j + 1, 0] - ax) + (py - ay) * (pts[j + 1, 1] - ay)) / (
        len2 if len2 > 0 else 1.0)


@jit
def seg_offset(px, py, pts, j, t):
    """(px - qx, py - qy) for the point at parameter t of segment j (reference distance_at)."""
    ax = pts[j, 0]
    ay = pts[j, 1]
    return px - (ax + t * (pts[j + 1, 0] - ax)), py - (ay + t * (pts[j + 1, 1] - ay))


@jit
def _pf_t(px, py, pts, seg_len, cum, s_prev, s_hi, j):
    """project_forward's parameter on segment j of the lane's path (pts, seg_len, cum) for the
    point (px, py), clamped to the part of the segment within arc lengths [s_prev, s_hi]; -1
    when the segment lies outside that window or has zero length."""
    c0 = cum[j]
    L = seg_len[j]
    if not (cum[j + 1] >= s_prev and c0 <= s_hi and L > 0.0):
        return -1.0
    safe = L if L > 0.0 else 1.0
    t_lo = clip((s_prev - c0) / safe, 0.0, 1.0)
    t_hi = clip((s_hi - c0) / safe, 0.0, 1.0)
    return clip(seg_t(px, py, pts, seg_len, j), t_lo, t_hi)


@jit
def project_forward(px, py, pts, seg_len, cum, s_prev, window_m):
    """purevfh.sim.follow.pure_pursuit.project_forward for one lane (argmin: the first nearest)."""
    s_hi = s_prev + window_m
    best = INF
    bj = -1
    bt = 0.0
    for j in range(seg_len.shape[0]):
        t = _pf_t(px, py, pts, seg_len, cum, s_prev, s_hi, j)
        if t >= 0.0:
            ox, oy = seg_offset(px, py, pts, j, t)
            d = length(ox, oy)
            if d < best:
                best = d
                bj = j
                bt = t
    if bj < 0:
        return s_prev
    return max(cum[bj] + bt * seg_len[bj], s_prev)


@jit
def distance_to_path(px, py, pts, seg_len):
    """purevfh.sim.follow.pure_pursuit.distance_to_path for one lane."""
    best = INF
    for j in range(seg_len.shape[0]):
        ox, oy = seg_offset(px, py, pts, j, clip(seg_t(px, py, pts, seg_len, j), 0.0, 1.0))
        best = min(best, length(ox, oy))
    return best


@jit
def segment_at(seg_len, cum, total, npts, s):
    """Index of the segment point_at uses for arc length s on the lane's path (seg_len, cum,
    total length, npts real waypoints): the last real segment carries the path's end."""
    s = clip(s, 0.0, total)
    nseg = seg_len.shape[0]
    j = 0
    for q in range(1, cum.shape[0] - 1):
        if cum[q] <= s:
            j += 1
    j = min(j, max(npts - 2, 0))
    return min(j, nseg - 1)


@jit
def segment_headings(pts, out):
    """Tangent heading of every segment (point_at's atan2, once per lane instead of per step)."""
    for j in range(pts.shape[0] - 1):
        out[j] = math.atan2(pts[j + 1, 1] - pts[j, 1], pts[j + 1, 0] - pts[j, 0])


@jit
def point_at(pts, seg_len, cum, total, npts, s):
    """(x, y, tangent heading) at arc length s, clamped (sim.follow.pure_pursuit.point_at)."""
    s = clip(s, 0.0, total)
    j = segment_at(seg_len, cum, total, npts, s)
    L = seg_len[j]
    t = clip((s - cum[j]) / (L if L > 0 else 1.0), 0.0, 1.0)
    ax = pts[j, 0]
    ay = pts[j, 1]
    dx = pts[j + 1, 0] - ax
    dy = pts[j + 1, 1] - ay
    return ax + t * dx, ay + t * dy, math.atan2(dy, dx)


@jit
def lookahead_target(x, y, ct, st, pts, seg_len, cum, total, npts, s, lookahead_m):
    """sim.follow.pure_pursuit.lookahead_target for one lane at pose (x, y) with heading cos
    and sin (ct, st), path arrays of the lane and progress s [m]: (target direction [rad],
    x_l, y_l [m]) of the lookahead point in the robot frame."""
    lx, ly, _ = point_at(pts, seg_len, cum, total, npts, min(s + lookahead_m, total))
    ddx = lx - x
    ddy = ly - y
    xl = ct * ddx + st * ddy
    yl = -st * ddx + ct * ddy
    return math.atan2(yl, xl), xl, yl


@jit
def pursuit_curvature(target, dist):
    """sim.follow.pure_pursuit.pursuit_curvature for one lane: (theta_t, sin(theta_t), kappa)."""
    theta_t = clip(target, -HALF_PI, HALF_PI)
    sin_t = math.sin(theta_t)
    return theta_t, sin_t, 2.0 * sin_t / max(dist, 1e-6)


@jit
def turn_gain(v_cruise, speed_mps, min_speed_mps, dist_m):
    """sim.follow.pure_pursuit.turn_gain for one lane [rad/s]."""
    return 2.0 * max(v_cruise, min(min_speed_mps, speed_mps)) / max(dist_m, 1e-6)


@jit
def cruise_speed(speed_mps, lookahead_m, remaining_m, goal_dist_m):
    """sim.follow.pure_pursuit.cruise_speed for one lane [m/s]."""
    approach = clip(goal_dist_m / lookahead_m, 0.0, 1.0)
    return speed_mps * (approach if remaining_m <= lookahead_m else 1.0)


@jit
def pursuit_batch(x, y, theta, points, seg_len, cum, total, npts, s, window_m, lookahead_m, out):
    """The loop's path-following stage for N lanes (the per-stage benchmark): progress by
    project_forward, then lookahead_target; out (N,) = target direction + progress."""
    for i in range(x.shape[0]):
        si = project_forward(x[i], y[i], points[i], seg_len[i], cum[i], s[i], window_m[i])
        target, _, _ = lookahead_target(x[i], y[i], math.cos(theta[i]), math.sin(theta[i]),
                                        points[i], seg_len[i], cum[i], total[i], npts[i], si,
                                        lookahead_m[i])
        out[i] = target + si
