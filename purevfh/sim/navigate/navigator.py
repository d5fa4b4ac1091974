"""The navigator: turns Pure Pursuit's target and VFH's steering direction into (v, omega).

The law is chosen per lane by ``navigator.law`` (:mod:`purevfh.algorithms`); :func:`navigate`
evaluates each law for the lanes that use it. ``pure_pursuit_only`` is Pure Pursuit alone
(:func:`pure_pursuit_only`); ``blend`` is the wiring below (one choice among those in use,
written down because results depend on it):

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

from typing import NamedTuple

import numpy as np

from ... import algorithms
from .._ufunc import clip


class NavInputs(NamedTuple):
    """What a navigator law sees of one step, per lane (N,): Pure Pursuit's cruise speed
    [m/s] (:func:`~purevfh.sim.follow.pure_pursuit.cruise_speed`), its clipped target direction
    ``theta_t`` [rad], ``sin(theta_t)`` and curvature ``kappa`` [1/m]
    (:func:`~purevfh.sim.follow.pure_pursuit.pursuit_curvature`), the unclipped target
    direction, VFH's steering direction (NaN: no valley) [rad], the smoothed obstacle
    density straight ahead and the path follower's *turn gain* [rad/s]: its angular rate
    toward a direction ``theta`` is ``turn_gain * sin(theta)`` (the report's Pure Pursuit:
    ``2 v_cruise / L``; each ``pure_pursuit.variant`` states its own), so a law can steer the
    follower toward another direction than its target."""

    v_cruise: np.ndarray
    theta_t: np.ndarray
    sin_t: np.ndarray
    kappa: np.ndarray
    target_rel: np.ndarray
    steer_rel: np.ndarray
    density_ahead: np.ndarray
    turn_gain_radps: np.ndarray


def speed_command(v_cruise, density_ahead, p) -> np.ndarray:
    """Cruise speed after the optional density reduction ``1 - min(h_c, h_m) / h_m``
    (``navigator.speed_reduction``), floored at ``min(min_speed_mps, speed_mps)`` [m/s]."""
    floor = np.minimum(p["pure_pursuit.min_speed_mps"], p["pure_pursuit.speed_mps"])
    h_m = p["navigator.h_m"]
    reduce = np.where(p["navigator.speed_reduction"],
                      1.0 - np.minimum(density_ahead, h_m) / h_m, 1.0)
    return np.maximum(v_cruise * reduce, floor)


def blend(q: NavInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``navigator.law = "blend"``: (v [m/s], omega [rad/s], recovering) per the module
    docstring."""
    recovering = ~np.isfinite(q.steer_rel)
    v = speed_command(q.v_cruise, q.density_ahead, p)
    half_pi = 0.5 * np.pi
    theta_s = clip(np.where(recovering, q.target_rel, q.steer_rel), -half_pi, half_pi)
    omega = v * q.kappa + p["navigator.steer_gain_radps"] * (np.sin(theta_s) - q.sin_t)
    turn = np.where(q.target_rel >= 0.0, 1.0, -1.0) * p["navigator.recovery_omega_radps"]
    return np.where(recovering, 0.0, v), np.where(recovering, turn, omega), recovering


def pure_pursuit_only(q: NavInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``navigator.law = "pure_pursuit_only"``: Pure Pursuit alone, VFH's output unused (no
    avoidance, no speed reduction, never recovering): ``v`` = the cruise speed floored at
    ``min(min_speed_mps, speed_mps)``, ``omega = v kappa``. VFH still runs and its steering
    direction is recorded, so runs of both laws compare step by step."""
    floor = np.minimum(p["pure_pursuit.min_speed_mps"], p["pure_pursuit.speed_mps"])
    v = np.maximum(q.v_cruise, floor)
    return v, v * q.kappa, np.zeros(v.shape, dtype=bool)


#: The reference implementation of each registered law (algorithms.REGISTRY["navigator.law"]).
LAWS = {"blend": blend, "pure_pursuit_only": pure_pursuit_only}
assert set(LAWS) == set(algorithms.names("navigator.law"))


def navigate(q: NavInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded (v [m/s], omega [rad/s]) and the recovering flag (N,) for one step, each lane
    by its own law (``p["navigator.law"]``: codes; ``p``: the lanes' parameters by dotted
    name). Each law runs on the lanes that use it only, so a lane's numbers do not depend on
    the laws of the others."""
    code = np.asarray(p["navigator.law"])
    codes = algorithms.codes("navigator.law")
    used = [name for name in LAWS if np.any(code == codes[name])]
    if len(used) == 1:
        return LAWS[used[0]](q, p)
    v = np.zeros(code.shape)
    omega = np.zeros(code.shape)
    recovering = np.zeros(code.shape, dtype=bool)
    for name in used:
        idx = np.flatnonzero(code == codes[name])
        sub_q = NavInputs(*(np.asarray(a)[idx] for a in q))
        sub_p = {k: np.asarray(a)[idx] if np.ndim(a) else a for k, a in p.items()}
        v[idx], omega[idx], recovering[idx] = LAWS[name](sub_q, sub_p)
    return v, omega, recovering
