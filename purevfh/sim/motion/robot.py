"""Differential-drive (unicycle) kinematics with wheel-speed and acceleration limits.

State per lane: pose ``(x, y, theta)`` [m, m, rad] and the applied command ``(v, omega)``
[m/s, rad/s]. A commanded ``(v, omega)`` is limited in two stages:

1. acceleration: ``|v - v_prev| <= max_accel_mps2 * dt`` and
   ``|omega - omega_prev| <= max_angular_accel_radps2 * dt``, plus ``|omega| <= max_omega``;
2. wheel speed: the wheel angular speeds ``(v +- omega * track / 2) / wheel_radius`` must not exceed
   ``max_wheel_speed_radps``; if one does, *both* v and omega are scaled by the same factor so the
   path curvature ``omega / v`` is kept (the robot slows down instead of leaving its arc).

Integration is exact for constant (v, omega) over a step: the robot moves along a circular arc
(a straight line when omega is 0), so there is no Euler drift even for large steps.
"""

from __future__ import annotations

import numpy as np

from purevfh.sim._ufunc import clip


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles [rad] to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def limit_command(
    v_cmd: np.ndarray,
    omega_cmd: np.ndarray,
    v_prev: np.ndarray,
    omega_prev: np.ndarray,
    dt_s: float | np.ndarray,
    *,
    max_accel_mps2: np.ndarray,
    max_angular_accel_radps2: np.ndarray,
    max_omega_radps: np.ndarray,
    max_wheel_speed_radps: np.ndarray,
    track_width_m: np.ndarray,
    wheel_radius_m: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply acceleration, angular-velocity and wheel-speed limits; returns (v, omega)."""
    dv = max_accel_mps2 * dt_s
    dw = max_angular_accel_radps2 * dt_s
    v = clip(v_cmd, v_prev - dv, v_prev + dv)
    omega = clip(omega_cmd, omega_prev - dw, omega_prev + dw)
    omega = clip(omega, -max_omega_radps, max_omega_radps)
    half_track = 0.5 * track_width_m
    wheel_max = np.maximum(np.abs(v + omega * half_track), np.abs(v - omega * half_track))
    wheel_max = wheel_max / wheel_radius_m  # [rad/s]
    scale = np.where(wheel_max > max_wheel_speed_radps,
                     max_wheel_speed_radps / np.maximum(wheel_max, 1e-300), 1.0)
    return v * scale, omega * scale


def integrate_arc(
    x: np.ndarray, y: np.ndarray, theta: np.ndarray, v: np.ndarray, omega: np.ndarray,
    dt_s: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact unicycle motion over ``dt_s`` with constant (v, omega); returns the new pose.

    The arc's chord has length ``v dt sinc(omega dt / 2)`` and points along the mid-step heading
    ``theta + omega dt / 2``. This form is exact for every omega and, unlike
    ``v / omega * (sin(theta + omega dt) - sin(theta))``, has no cancellation as omega -> 0.
    """
    half = 0.5 * omega * dt_s
    chord = v * dt_s * np.sinc(half / np.pi)  # np.sinc(u) = sin(pi u) / (pi u)
    mid = theta + half
    return x + chord * np.cos(mid), y + chord * np.sin(mid), wrap_angle(theta + 2.0 * half)
