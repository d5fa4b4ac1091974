"""Localization and odometry error (purevfh.sim.localization) for one lane: whether a lane has
any, the pose the controller reads (odometry plus seeded white noise) and the odometry's step."""

from __future__ import annotations

import math

from purevfh.kernels.common import jit
from purevfh.kernels.layout import P
from purevfh.kernels.motion.robot import integrate_arc, wrap_angle
from purevfh.kernels.noise import normal
from purevfh.sim.localization import STREAM_POSE_NOISE


@jit
def enabled(p):
    """sim.localization.enabled for one lane (``p`` its parameter row)."""
    return (p[P.localization_pose_noise_xy_m] > 0.0
            or p[P.localization_pose_noise_heading_rad] > 0.0
            or p[P.localization_odom_scale_v] != 1.0 or p[P.localization_odom_scale_omega] != 1.0
            or p[P.localization_odom_bias_v_mps] != 0.0
            or p[P.localization_odom_bias_omega_radps] != 0.0)


@jit
def estimate(xo, yo, tho, seed, step, p):
    """sim.localization.estimate for a lane with error: the odometry pose plus the step's
    noise (indices 0, 1, 2 of STREAM_POSE_NOISE); returns (x, y, theta) [m, m, rad]."""
    sig_xy = p[P.localization_pose_noise_xy_m]
    sig_th = p[P.localization_pose_noise_heading_rad]
    xe = xo + sig_xy * normal(seed, step, 0, STREAM_POSE_NOISE)
    ye = yo + sig_xy * normal(seed, step, 1, STREAM_POSE_NOISE)
    the = wrap_angle(tho + sig_th * normal(seed, step, 2, STREAM_POSE_NOISE))
    return xe, ye, the


@jit
def odometry_step(xo, yo, tho, v, omega, dt, p):
    """sim.localization.odometry_step: the odometry pose after the applied (v, omega) measured
    with the lane's scale and bias errors."""
    return integrate_arc(xo, yo, tho,
                         p[P.localization_odom_scale_v] * v + p[P.localization_odom_bias_v_mps],
                         p[P.localization_odom_scale_omega] * omega
                         + p[P.localization_odom_bias_omega_radps], dt)


@jit
def estimate_error(xe, ye, the, x, y, theta):
    """sim.localization.estimate_error: position error [m] and wrapped heading error [rad]."""
    return math.hypot(xe - x, ye - y), wrap_angle(the - theta)
