"""``pure_pursuit.variant = "matlab"`` for one lane (purevfh.sim.follow.matlab_pure_pursuit):
the projection searched forward from the last segment and MATLAB's command."""

from __future__ import annotations

import math

from purevfh.kernels.common import HALF_PI, INF, PI, clip, jit, length
from purevfh.kernels.layout import P

from .pure_pursuit import seg_offset, seg_t, segment_at

#: sim.follow.matlab_pure_pursuit.BEHIND_TOL_RAD and BEHIND_OMEGA_RADPS.
BEHIND_TOL_RAD = 1.4901161193847656e-08
BEHIND_OMEGA_RADPS = 1.0


@jit
def project_from_segment(px, py, pts, seg_len, cum, total, npts, s_prev, lookahead_m):
    """sim.follow.matlab_pure_pursuit.project_from_segment for one lane (the first nearest)."""
    s_hi = s_prev + lookahead_m
    best = INF
    bj = -1
    bt = 0.0
    for j in range(segment_at(seg_len, cum, total, npts, s_prev), seg_len.shape[0]):
        if cum[j] > s_hi:
            break
        if seg_len[j] > 0.0:
            t = clip(seg_t(px, py, pts, seg_len, j), 0.0, 1.0)
            ox, oy = seg_offset(px, py, pts, j, t)
            d = length(ox, oy)
            if d < best:
                best = d
                bj = j
                bt = t
    if bj < 0:
        return s_prev
    return cum[bj] + bt * seg_len[bj]


@jit
def matlab_command(target, speed_mps, lookahead_m, max_omega_radps):
    """sim.follow.matlab_pure_pursuit.matlab_command for one lane: (v, omega)."""
    omega = 2.0 * math.sin(target) / lookahead_m
    if abs(abs(target) - PI) < BEHIND_TOL_RAD:
        omega = (1.0 if target >= 0.0 else -1.0) * BEHIND_OMEGA_RADPS
    return speed_mps, clip(omega, -max_omega_radps, max_omega_radps)


@jit
def nav_fields(target, p):
    """sim.follow.matlab_pure_pursuit.nav_fields for one lane: (v_cruise, theta_t, sin_t,
    kappa, turn_gain)."""
    lookahead_m = p[P.pure_pursuit_lookahead_m]
    v, omega = matlab_command(target, p[P.pure_pursuit_speed_mps], lookahead_m,
                              p[P.pure_pursuit_matlab_max_omega_radps])
    theta_t = clip(target, -HALF_PI, HALF_PI)
    return v, theta_t, math.sin(theta_t), omega / v, 2.0 / lookahead_m
