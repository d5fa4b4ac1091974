"""Motion (purevfh.sim.motion.robot) for one lane: command limits and exact arc integration."""

from __future__ import annotations

import math

from purevfh.kernels.common import PI, TWO_PI, clip, jit, npmod
from purevfh.kernels.layout import P


@jit
def wrap_angle(a):
    """sim.motion.robot.wrap_angle: ``(a + pi) % (2 pi) - pi``."""
    return npmod(a + PI, TWO_PI) - PI


@jit
def sinc_np(u):
    """np.sinc(u) = sin(pi u) / (pi u), evaluated exactly as NumPy does (u = 0 -> 1e-20)."""
    a = math.pi * (u if u != 0.0 else 1.0e-20)
    return math.sin(a) / a


@jit
def limit_command(v_cmd, w_cmd, v_prev, w_prev, dt, p):
    """sim.motion.robot.limit_command for one lane (``p`` its parameter row): acceleration,
    angular-velocity and wheel-speed limits; returns the applied (v [m/s], omega [rad/s])."""
    dv = p[P.robot_max_accel_mps2] * dt
    dw = p[P.robot_max_angular_accel_radps2] * dt
    v_n = clip(v_cmd, v_prev - dv, v_prev + dv)
    w_n = clip(w_cmd, w_prev - dw, w_prev + dw)
    w_n = clip(w_n, -p[P.robot_max_omega_radps], p[P.robot_max_omega_radps])
    half_track = 0.5 * p[P.robot_track_width_m]
    wheel = max(abs(v_n + w_n * half_track), abs(v_n - w_n * half_track))
    wheel = wheel / p[P.robot_wheel_radius_m]
    if wheel > p[P.robot_max_wheel_speed_radps]:
        sc = p[P.robot_max_wheel_speed_radps] / max(wheel, 1e-300)
        v_n = v_n * sc
        w_n = w_n * sc
    return v_n, w_n


@jit
def integrate_arc(x, y, theta, v, omega, dt):
    """sim.motion.robot.integrate_arc for one lane: the chord v dt sinc(w dt / 2) along the
    mid-step heading; returns the new pose."""
    half = 0.5 * omega * dt
    chord = v * dt * sinc_np(half / math.pi)
    mid = theta + half
    return x + chord * math.cos(mid), y + chord * math.sin(mid), wrap_angle(theta + 2.0 * half)


@jit
def limit_batch(v_cmd, w_cmd, v_prev, w_prev, dt, fp, out):
    """:func:`limit_command` for N lanes (fp the (N, P) parameter matrix); out (N, 2)."""
    for i in range(fp.shape[0]):
        v, w = limit_command(v_cmd[i], w_cmd[i], v_prev[i], w_prev[i], dt, fp[i])
        out[i, 0] = v
        out[i, 1] = w


@jit
def integrate_batch(x, y, theta, v, omega, dt, out):
    """:func:`integrate_arc` for N lanes; out (N, 3) = x, y, theta."""
    for i in range(x.shape[0]):
        x1, y1, th1 = integrate_arc(x[i], y[i], theta[i], v[i], omega[i], dt)
        out[i, 0] = x1
        out[i, 1] = y1
        out[i, 2] = th1
