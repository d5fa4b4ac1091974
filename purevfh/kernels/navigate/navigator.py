"""Navigator laws (purevfh.sim.navigate.navigator) for one lane, chosen by the lane's
``navigator.law`` code (:data:`..layout.V`): :func:`navigate` is the stage's dispatch, one branch
per law (the reference's table purevfh.sim.navigate.navigator.VARIANTS), compiled as
common.stage."""

from __future__ import annotations

import math

from purevfh.kernels.common import HALF_PI, INF, clip, jit, stage
from purevfh.kernels.layout import P, V
from purevfh.sim.navigate.navigator import FADE_SIN, RATIO_EPS


@jit
def speed_command(v_cruise, density, p):
    """sim.navigate.navigator.speed_command for one lane (``p`` its parameter row) [m/s]."""
    speed = p[P.pure_pursuit_speed_mps]
    floor_v = min(p[P.pure_pursuit_min_speed_mps], speed)
    hm = p[P.navigator_h_m]
    reduce = 1.0 - min(density, hm) / hm if p[P.navigator_speed_reduction] != 0.0 else 1.0
    return max(v_cruise * reduce, floor_v)


@jit
def blend(v_cruise, theta_t, sin_t, kappa, target, steer, density, p):
    """sim.navigate.navigator.blend for one lane: (v [m/s], omega [rad/s], recovering)."""
    recovering = not (steer == steer and abs(steer) < INF)
    v_c = speed_command(v_cruise, density, p)
    theta_s = clip(target if recovering else steer, -HALF_PI, HALF_PI)
    sin_s = sin_t if theta_s == theta_t else math.sin(theta_s)  # steer = target
    w_c = v_c * kappa + p[P.navigator_steer_gain_radps] * (sin_s - sin_t)
    if recovering:
        v_c = 0.0
        w_c = (1.0 if target >= 0.0 else -1.0) * p[P.navigator_recovery_omega_radps]
    return v_c, w_c, recovering


@jit
def vfh_pursuit(target, sin_t, steer, density, v_cruise, turn_gain, goal_clear, p):
    """sim.navigate.navigator.vfh_pursuit for one lane: (v [m/s], omega [rad/s], recovering)."""
    if goal_clear:
        steer = target
    recovering = not (steer == steer and abs(steer) < INF)
    v_ref = speed_command(v_cruise, density, p)
    if recovering:
        return 0.0, (1.0 if target >= 0.0 else -1.0) * p[P.navigator_recovery_omega_radps], True
    x = math.sin(clip(steer, -HALF_PI, HALF_PI))
    c = p[P.navigator_follow_gain_radps] * (x - sin_t)
    omega = turn_gain * x
    if c * x > 0.0:  # the correction turns further toward theta_s: faded in over |x| < FADE
        omega += c * min(1.0, abs(x) / FADE_SIN)
    e = abs((steer - target + math.pi) % (2.0 * math.pi) - math.pi)
    ratio = min(1.0, (max(math.cos(steer), 0.0) + RATIO_EPS)
                / (max(math.cos(target), 0.0) + RATIO_EPS))
    return v_ref * max(math.cos(e), 0.0) * ratio, omega, False


@jit
def pure_pursuit_only(v_cruise, kappa, p):
    """sim.navigate.navigator.pure_pursuit_only for one lane: (v [m/s], omega [rad/s], False)."""
    v_c = max(v_cruise, min(p[P.pure_pursuit_min_speed_mps], p[P.pure_pursuit_speed_mps]))
    return v_c, v_c * kappa, False


@stage
def navigate(v_cruise, theta_t, sin_t, kappa, target, steer, density, turn_gain, goal_clear, p):
    """sim.navigate.navigator.navigate for one lane: the commanded (v [m/s], omega [rad/s])
    and the recovering flag by the lane's law. Inputs (sim.navigate.navigator.NavInputs):
    Pure Pursuit's cruise speed [m/s], clipped target direction theta_t [rad], sin(theta_t),
    curvature kappa [1/m], the target direction [rad], VFH's steering direction [rad] (NaN: no
    valley), the smoothed density ahead, the turn gain [rad/s] and whether the goal is clear
    (sim.navigate.navigator.goal_clear); ``p`` the lane's parameter row."""
    law = p[P.navigator_law]
    if law == V.navigator_law.vfh_pursuit:
        return vfh_pursuit(target, sin_t, steer, density, v_cruise, turn_gain, goal_clear, p)
    if law == V.navigator_law.blend:
        return blend(v_cruise, theta_t, sin_t, kappa, target, steer, density, p)
    if law == V.navigator_law.pure_pursuit_only:
        return pure_pursuit_only(v_cruise, kappa, p)
    raise ValueError("unknown navigator.law code")


@jit
def navigate_batch(v_cruise, theta_t, sin_t, kappa, target, steer, density, turn_gain,
                   goal_clear, fp, out):
    """:func:`navigate` for N lanes (inputs (N,), fp the (N, P) parameter matrix); out (N, 3)
    = v, omega, recovering (the per-stage benchmark, the tests)."""
    for i in range(fp.shape[0]):
        v, w, rec = navigate(v_cruise[i], theta_t[i], sin_t[i], kappa[i], target[i], steer[i],
                             density[i], turn_gain[i], goal_clear[i], fp[i])
        out[i, 0] = v
        out[i, 1] = w
        out[i, 2] = 1.0 if rec else 0.0
