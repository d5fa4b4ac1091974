"""Recovery (purevfh.sim.navigate.recovery) for one lane: boundary following's mode decision,
boundary heading, target-clear test and command."""

from __future__ import annotations

import math

from purevfh.kernels.common import HALF_PI, INF, clip, jit
from purevfh.kernels.layout import P, V
from purevfh.sim.navigate.recovery import ANGLE_MIN, CONE, K_DIST


@jit
def boundary_heading(ranges, angles, nb, side, follow_distance, follow_range, target):
    """sim.navigate.recovery.boundary_heading for one lane (``angles`` the beam angles [rad];
    the first of equal nearest returns in the cone, as argmin)."""
    j = 0
    r = INF
    for b in range(nb):
        off = abs((angles[b] - target + math.pi) % (2.0 * math.pi) - math.pi)
        if off <= CONE and ranges[b] < r:
            r = ranges[b]
            j = b
    if not r < follow_range:
        return target
    a = angles[j]
    turn = clip(HALF_PI - K_DIST * (r - follow_distance), ANGLE_MIN, math.pi - ANGLE_MIN)
    return (a + side * turn + math.pi) % (2.0 * math.pi) - math.pi


@jit
def target_clear(ranges, angles, nb, target, dist, radius, rmax):
    """sim.navigate.recovery.target_clear for one lane."""
    half = math.atan2(radius, max(dist, 1e-6))
    need = min(dist + radius, rmax)
    for b in range(nb):
        off = abs((angles[b] - target + math.pi) % (2.0 * math.pi) - math.pi)
        if off <= half and ranges[b] < need:
            return False
    return True


@jit
def is_boundary(p):
    """Whether the lane's navigator.recovery is boundary following."""
    return p[P.navigator_recovery] == V.navigator_recovery.boundary


@jit
def plan(follow, side, entry_s, blocked, stalled_s, progress, ranges, angles, nb, target, dist,
         p):
    """sim.navigate.recovery.plan for one lane: (follow, side, entry_s, aim [rad])."""
    enter = is_boundary(p) and not follow and (blocked or stalled_s > p[P.navigator_trap_time_s])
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


@jit
def recovery_limit(p):
    """sim.navigate.recovery.recovery_limit_s for one lane [s]."""
    if is_boundary(p):
        return p[P.navigator_follow_timeout_s]
    return p[P.navigator_recovery_timeout_s]
