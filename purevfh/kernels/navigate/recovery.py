"""Recovery (purevfh.sim.navigate.recovery) for one lane, by its ``navigator.recovery``:
boundary following's mode decision, boundary heading, target-clear test and command, and the
stage's three dispatches (:func:`plan`, :func:`command`, :func:`recovery_limit`: one branch per
variant each, the reference's table purevfh.sim.navigate.recovery.VARIANTS), compiled as
common.stage."""

from __future__ import annotations

import math

from purevfh.kernels.common import HALF_PI, INF, clip, jit, stage
from purevfh.kernels.layout import P, V
from purevfh.sim.navigate.recovery import ANGLE_MIN, CONE, K_DIST


@jit
def boundary_heading(ranges, angles, nb, side, follow_distance_m, follow_range_m, target):
    """sim.navigate.recovery.boundary_heading for one lane (``angles`` the beam angles [rad];
    the first of equal nearest returns in the cone, as argmin)."""
    j = 0
    r = INF
    for b in range(nb):
        off = abs((angles[b] - target + math.pi) % (2.0 * math.pi) - math.pi)
        if off <= CONE and ranges[b] < r:
            r = ranges[b]
            j = b
    if not r < follow_range_m:
        return target
    a = angles[j]
    turn = clip(HALF_PI - K_DIST * (r - follow_distance_m), ANGLE_MIN, math.pi - ANGLE_MIN)
    return (a + side * turn + math.pi) % (2.0 * math.pi) - math.pi


@jit
def target_clear(ranges, angles, nb, target, dist, radius_m, range_max_m):
    """sim.navigate.recovery.target_clear for one lane."""
    half = math.atan2(radius_m, max(dist, 1e-6))
    need = min(dist + radius_m, range_max_m)
    for b in range(nb):
        off = abs((angles[b] - target + math.pi) % (2.0 * math.pi) - math.pi)
        if off <= half and ranges[b] < need:
            return False
    return True


@jit
def boundary_plan(follow, side, entry_s, blocked, stalled_s, progress, ranges, angles, nb,
                  target, dist, p):
    """sim.navigate.recovery.boundary_plan for one lane: (follow, side, entry_s, aim [rad])."""
    enter = not follow and (blocked or stalled_s > p[P.navigator_trap_time_s])
    if enter:
        side = 1.0 if target >= 0.0 else -1.0
        entry_s = progress
    now = follow or enter
    if follow and progress > entry_s + p[P.navigator_stall_distance_m] and target_clear(
            ranges, angles, nb, target, dist, p[P.robot_radius_m], p[P.sensor_range_max_m]):
        now = False
    if not now:
        return False, side, entry_s, target
    return True, side, entry_s, boundary_heading(
        ranges, angles, nb, side, p[P.navigator_follow_distance_m],
        p[P.navigator_follow_range_m], target)


@jit
def follow_command(v_ref, turn_gain, steer, side, p):
    """sim.navigate.recovery.follow_command for one lane: (v [m/s], omega [rad/s])."""
    if not (steer == steer and abs(steer) < INF):
        return 0.0, side * p[P.navigator_recovery_omega_radps]
    v = v_ref * max(math.cos(steer), 0.0)
    return v, (turn_gain + p[P.navigator_follow_gain_radps]) * math.sin(
        clip(steer, -HALF_PI, HALF_PI))


@stage
def plan(follow, side, entry_s, blocked, stalled_s, progress, ranges, angles, nb, target, dist,
         p):
    """sim.navigate.recovery.plan for one lane, by its navigator.recovery: (follow, side,
    entry_s, aim [rad])."""
    variant = p[P.navigator_recovery]
    if variant == V.navigator_recovery.boundary:
        return boundary_plan(follow, side, entry_s, blocked, stalled_s, progress, ranges,
                             angles, nb, target, dist, p)
    if variant == V.navigator_recovery.rotate:  # never follows; VFH aims at the target
        return False, side, entry_s, target
    raise ValueError("unknown navigator.recovery code")


@stage
def command(v, omega, recovering, follow, side, v_ref, turn_gain, steer, p):
    """sim.navigate.recovery.command for one lane, by its navigator.recovery: (v [m/s], omega
    [rad/s], recovering) after the navigator law's (v, omega, recovering)."""
    if p[P.navigator_recovery] == V.navigator_recovery.boundary and follow:
        v, omega = follow_command(v_ref, turn_gain, steer, side, p)
        return v, omega, True
    return v, omega, recovering  # rotate: the law's command (its turn in place)


@stage
def recovery_limit(p):
    """sim.navigate.recovery.recovery_limit_s for one lane, by its navigator.recovery [s]."""
    if p[P.navigator_recovery] == V.navigator_recovery.boundary:
        return p[P.navigator_follow_timeout_s]
    return p[P.navigator_recovery_timeout_s]  # rotate
