"""The navigator: turns Pure Pursuit's target and VFH's steering direction into (v, omega).

The law is chosen per lane by ``navigator.law`` (:mod:`purevfh.model.algorithms`): the stage's
table :data:`VARIANTS`, run by :func:`navigate` (each law on the lanes that use it). Notation:
``theta_t`` the target direction (robot frame, of the Pure Pursuit lookahead point,
``atan2(y_L, x_L)``; VFH receives it as its target), ``theta_s`` VFH's steering direction,
``L`` the distance to the lookahead point, ``g`` the path follower's *turn gain* (its angular
rate toward a direction ``theta`` is ``g sin(theta)``; the report's Pure Pursuit:
``g = 2 v / L``, so ``g sin(theta_t) = v kappa``).
Angles entering a sine are clipped to +-pi/2, so a direction behind the robot gives the tightest
turn instead of a weak one.

* ``vfh_pursuit`` (the default, :func:`vfh_pursuit`): **Pure Pursuit toward VFH's direction.**
  ``omega = g sin(theta_s) + C``: the follower steers at a virtual lookahead point at distance
  L in VFH's direction, plus blend's correction ``C = k_f (sin(theta_s) - sin(theta_t))``
  (``k_f = navigator.follow_gain_radps``) *only where it turns further toward theta_s* (``C
  sin(theta_s) > 0``: VFH steers sharper than the target or to the other side of it; dropped
  when VFH steers to the target's side but less sharply), faded in over ``|sin(theta_s)| <
  0.2`` (:data:`FADE_SIN`). Pure Pursuit's own gain ``2 v / L`` (1 rad/s at the report's 0.5
  m/s and 1 m) is too weak to execute VFH's swerves before the obstacle arrives; the one-sided
  correction adds the authority without ever turning away from theta_s. So omega turns toward
  ``theta_s`` whenever it is defined (sign agreement: both terms have its sign), grows with
  ``theta_s`` (monotone: each term does), is continuous (the correction is 0 where it switches
  on, at ``theta_s = theta_t``, and faded to 0 at ``theta_s = 0``), and equals Pure Pursuit
  exactly when VFH steers at the target (``C = 0``). *Final approach:* when the lookahead
  point is the goal and the straight line to it is clear (:func:`goal_clear`), the law steers at
  the goal whatever VFH says: the report's histogram has no notion of the goal's distance, so a
  wall a few metres beyond the goal blocks the goal's sectors and VFH would send the robot away
  from a goal it can see. *Turn first, then go:* the speed is scaled by
  ``max(cos(e), 0)`` with ``e = |theta_s - theta_t|`` (wrapped) the turn VFH adds to Pure
  Pursuit's, so the robot slows while it turns away from its path and stops to turn in place
  when VFH points more than 90 deg away from the target; ``e = 0`` leaves the speed alone. The
  turn gain uses the cruise speed *before* the density reduction, so with
  ``navigator.speed_reduction`` the robot still turns at full rate while it slows (Borenstein &
  Koren's reduction then buys time to turn instead of freezing the turn).
* ``blend`` (the law of model versions 1-2, kept so old experiments compare):
  ``omega = v kappa + k_s (sin(theta_s) - sin(theta_t))`` (``k_s =
  navigator.steer_gain_radps``): Pure Pursuit plus a Simulink-style correction by the part of
  the steering that VFH changed. Its fixed point is ``k_s sin(theta_s) = (k_s - 2v/L)
  sin(theta_t)``, not ``theta_s``: with ``theta_t = 90 deg``, ``theta_s = 20 deg``, ``L = 1 m``,
  ``v = 0.5 m/s`` it turns right (omega = -0.316 rad/s) while both directions are on the left.
* ``pure_pursuit_only`` (:func:`pure_pursuit_only`): Pure Pursuit alone, VFH unused.

Common to all: **speed** = cruise speed ``pure_pursuit.speed_mps``, scaled on the last lookahead
of the path by ``d_goal / L_d`` (floored at ``min_speed_mps``) so the robot arrives without
overshoot; with ``navigator.speed_reduction`` also by Borenstein & Koren's
``1 - min(h_c, h_m) / h_m`` with ``h_c`` the smoothed density straight ahead (floored at
``min_speed_mps``). **No valley** (steering NaN): the laws stop and rotate in place toward the
target at ``recovery_omega_radps`` (``recovering``); what happens next is the recovery behaviour
(:mod:`.recovery`, ``navigator.recovery``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from purevfh.sim._ufunc import clip

from ..variants import StageTable
from .recovery import at_lanes, target_clear

#: ``|sin(theta_s)|`` over which :func:`vfh_pursuit` fades its correction in, so omega stays
#: continuous when VFH's direction crosses the heading (0.2: ~11.5 deg).
FADE_SIN = 0.2
#: Added to both cosines of :func:`vfh_pursuit`'s heading-error ratio, so the speed stays
#: continuous when the target passes 90 degrees off the heading.
RATIO_EPS = 0.05


class NavInputs(NamedTuple):
    """What a navigator law sees of one step, per lane (N,): Pure Pursuit's cruise speed
    [m/s] (:func:`~purevfh.sim.follow.pure_pursuit.cruise_speed`), its clipped target direction
    ``theta_t`` [rad], ``sin(theta_t)`` and curvature ``kappa`` [1/m]
    (:func:`~purevfh.sim.follow.pure_pursuit.pursuit_curvature`), the unclipped target
    direction, VFH's steering direction (NaN: no valley) [rad], the smoothed obstacle
    density straight ahead and the path follower's *turn gain* [rad/s]: its angular rate
    toward a direction ``theta`` is ``turn_gain * sin(theta)`` (the report's Pure Pursuit:
    ``2 v_cruise / L``; each ``pure_pursuit.variant`` states its own), so a law can steer the
    follower toward another direction than its target; and whether the lookahead point is
    the goal with a clear line to it (:func:`goal_clear`)."""

    v_cruise: np.ndarray
    theta_t: np.ndarray
    sin_t: np.ndarray
    kappa: np.ndarray
    target_rel: np.ndarray
    steer_rel: np.ndarray
    density_ahead: np.ndarray
    turn_gain_radps: np.ndarray
    goal_clear: np.ndarray


def speed_command(v_cruise, density_ahead, p) -> np.ndarray:
    """Cruise speed after the optional density reduction ``1 - min(h_c, h_m) / h_m``
    (``navigator.speed_reduction``), floored at ``min(min_speed_mps, speed_mps)`` [m/s]."""
    floor = np.minimum(p["pure_pursuit.min_speed_mps"], p["pure_pursuit.speed_mps"])
    h_m = p["navigator.h_m"]
    reduce = np.where(p["navigator.speed_reduction"],
                      1.0 - np.minimum(density_ahead, h_m) / h_m, 1.0)
    return np.maximum(v_cruise * reduce, floor)


def blend(q: NavInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``navigator.law = "blend"``: (v [m/s], omega [rad/s], recovering): ``omega = v kappa +
    k_s (sin(theta_s) - sin(theta_t))`` (module docstring)."""
    recovering = ~np.isfinite(q.steer_rel)
    v = speed_command(q.v_cruise, q.density_ahead, p)
    half_pi = 0.5 * np.pi
    theta_s = clip(np.where(recovering, q.target_rel, q.steer_rel), -half_pi, half_pi)
    omega = v * q.kappa + p["navigator.steer_gain_radps"] * (np.sin(theta_s) - q.sin_t)
    turn = np.where(q.target_rel >= 0.0, 1.0, -1.0) * p["navigator.recovery_omega_radps"]
    return np.where(recovering, 0.0, v), np.where(recovering, turn, omega), recovering


def goal_clear(remaining_m, lookahead_m, ranges, angles, target_rel, dist_m, radius_m,
               range_max_m):
    """Whether the lookahead point is the goal (the remaining path within one lookahead) and
    the straight line to it is clear (:func:`.recovery.target_clear`), per lane (N,)."""
    final = np.asarray(remaining_m <= lookahead_m).copy()
    if final.any():  # the scan test only on the final approach
        i = np.flatnonzero(final)
        final[i] = target_clear(ranges[i], angles, target_rel[i], dist_m[i],
                                at_lanes(radius_m, i), at_lanes(range_max_m, i))
    return final


def vfh_pursuit(q: NavInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``navigator.law = "vfh_pursuit"``: (v [m/s], omega [rad/s], recovering) per the module
    docstring: ``omega = g sin(theta_s) + k_f (sin(theta_s) - sin(theta_t)) * fade`` when that
    correction turns further toward ``theta_s`` (else ``g sin(theta_s)``), ``v = speed_command
    * max(cos(e), 0) * min(1, (max(cos(theta_s), 0) + 0.05) / (max(cos(theta_t), 0) + 0.05))``."""
    steer_rel = np.where(q.goal_clear, q.target_rel, q.steer_rel)
    recovering = ~np.isfinite(steer_rel)
    v_ref = speed_command(q.v_cruise, q.density_ahead, p)
    half_pi = 0.5 * np.pi
    steer = np.where(recovering, q.target_rel, steer_rel)
    x = np.sin(clip(steer, -half_pi, half_pi))
    c = p["navigator.follow_gain_radps"] * (x - q.sin_t)
    fade = np.minimum(1.0, np.abs(x) / FADE_SIN)
    omega = q.turn_gain_radps * x + np.where(c * x > 0.0, c * fade, 0.0)
    e = np.abs((steer - q.target_rel + np.pi) % (2.0 * np.pi) - np.pi)
    ratio = np.minimum(1.0, (np.maximum(np.cos(steer), 0.0) + RATIO_EPS)
                       / (np.maximum(np.cos(q.target_rel), 0.0) + RATIO_EPS))
    v = v_ref * np.maximum(np.cos(e), 0.0) * ratio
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


#: navigator.law -> its law (algorithms.REGISTRY["navigator.law"]), each ``(q: NavInputs, p) ->
#: (v [m/s], omega [rad/s], recovering)`` over the lanes that use it.
VARIANTS = StageTable("navigator.law", {"vfh_pursuit": vfh_pursuit, "blend": blend,
                                        "pure_pursuit_only": pure_pursuit_only})


def navigate(q: NavInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Commanded (v [m/s], omega [rad/s]) and the recovering flag (N,) for one step, each lane
    by its own law (``p["navigator.law"]``: codes; ``p``: the lanes' parameters by dotted
    name). Each law runs on the lanes that use it only, so a lane's numbers do not depend on
    the laws of the others."""
    return VARIANTS.run(p, q)
