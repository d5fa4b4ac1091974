"""The navigator: turns Pure Pursuit's target and VFH's steering direction into (v, omega).

Wiring (one choice among those in use, written down because results depend on it):

* **Target direction** = robot-frame direction of the Pure Pursuit lookahead point,
  ``atan2(y_L, x_L)``; VFH receives it as its target.
* **Steering.** ``omega = v * 2 sin(theta_t) / L + k_s * (sin(theta_s) - sin(theta_t))`` with
  ``theta_t`` the target direction, ``theta_s`` VFH's steering direction, ``L`` the distance to
  the lookahead point and ``k_s = navigator.steer_gain_radps``. The first term is Pure Pursuit's
  ``v * kappa`` (``2 sin(alpha) / L = 2 y_L / L**2``); the second is the Simulink-style
  ``k_s sin(steer error)`` law applied only to the part of the steering that VFH changed. So in free
  space (VFH steers at the target) the robot drives exactly Pure Pursuit, and when an obstacle
  appears omega changes continuously - no switching between two control laws. Both angles are
  clipped to +-pi/2 so a direction behind the robot gives the tightest turn instead of a weak one.
* **Speed.** Cruise speed ``pure_pursuit.speed_mps``; on the last lookahead of the path it scales
  with the distance to the goal (``d_goal / L_d``, floored at ``min_speed_mps``) so the robot
  arrives without overshoot or oscillation; with ``navigator.speed_reduction`` it is also scaled by
  Borenstein & Koren's ``1 - min(h_c, h_m) / h_m`` with ``h_c`` the smoothed density straight
  ahead (again floored at ``min_speed_mps``, so the robot can still turn).
* **Recovery.** When VFH finds no valley (steering NaN) the robot stops and rotates in place toward
  the target at ``recovery_omega_radps``. A recovery lasting longer than ``recovery_timeout_s``,
  or no progress along the path for ``stall_timeout_s``, ends the lane as *stuck*.
"""

from __future__ import annotations

import numpy as np

from ._ufunc import clip


def navigate(
    target_rel: np.ndarray,
    lookahead_dist_m: np.ndarray,
    steer_rel: np.ndarray,
    density_ahead: np.ndarray,
    remaining_m: np.ndarray,
    goal_dist_m: np.ndarray,
    *,
    speed_mps: np.ndarray,
    lookahead_m: np.ndarray,
    min_speed_mps: np.ndarray,
    speed_reduction: np.ndarray,
    h_m: np.ndarray,
    recovery_omega_radps: np.ndarray,
    steer_gain_radps: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded (v [m/s], omega [rad/s]) and the recovering flag (N,) for one step."""
    recovering = ~np.isfinite(steer_rel)
    floor = np.minimum(min_speed_mps, speed_mps)
    final = remaining_m <= lookahead_m
    approach = clip(goal_dist_m / lookahead_m, 0.0, 1.0)
    v = speed_mps * np.where(final, approach, 1.0)
    reduce = np.where(speed_reduction, 1.0 - np.minimum(density_ahead, h_m) / h_m, 1.0)
    v = np.maximum(v * reduce, floor)
    half_pi = 0.5 * np.pi
    theta_t = clip(target_rel, -half_pi, half_pi)
    theta_s = clip(np.where(recovering, target_rel, steer_rel), -half_pi, half_pi)
    kappa = 2.0 * np.sin(theta_t) / np.maximum(lookahead_dist_m, 1e-6)
    omega = v * kappa + steer_gain_radps * (np.sin(theta_s) - np.sin(theta_t))
    turn = np.where(target_rel >= 0.0, 1.0, -1.0) * recovery_omega_radps
    return np.where(recovering, 0.0, v), np.where(recovering, turn, omega), recovering
