"""Recovery: what the robot does when VFH finds no way or the robot stops progressing.

Chosen per lane by ``navigator.recovery`` (:mod:`purevfh.model.algorithms`):

* ``rotate`` (model versions 1-2): while VFH finds no valley the navigator law stops and turns
  in place toward the target (:mod:`.navigator`); that is all. In a U-shaped trap with a
  360-degree sensor turning reveals nothing new, so the robot dithers until it is stuck.
* ``boundary`` (the default): **Bug-style boundary following.** A lane *enters* boundary
  following when VFH found no valley at the previous step or the robot made no progress along
  the path (``navigator.stall_distance_m``) for ``navigator.trap_time_s``. It picks the side
  of the target (turn left when the target is on the left or straight ahead, keeping the
  obstacle on its right; mirrored otherwise) and remembers its path progress at entry. While
  following, VFH aims at the **boundary heading** instead of the lookahead point: the
  direction of the nearest return within ``navigator.follow_range_m`` and within 120 degrees
  of the target direction (the obstacle between the robot and its target), turned by 90 degrees
  toward the side, less ``K_DIST (r - d_f)`` to hold the distance ``d_f =
  navigator.follow_distance_m`` (clipped to 20-160 degrees from the obstacle; no return in
  range: the target direction). The robot turns first, then goes: ``v = v_ref max(cos
  theta_s, 0)``, ``omega = (g + k_f) sin(theta_s)`` (``g`` the follower's turn gain, ``k_f =
  navigator.follow_gain_radps``); with no valley it turns in place toward its side. It
  *leaves* (Bug's leave condition) when its path progress exceeds the progress at entry by
  ``stall_distance_m`` and the target direction is clear: every beam within
  ``atan2(R, L)`` of the target direction reads at least ``min(L + R, range_max)`` (``L`` the
  distance to the lookahead point, ``R`` the robot radius). Boundary following is bounded:
  longer than ``navigator.follow_timeout_s`` ends the lane as stuck; while it lasts, the stall
  clock is paused (leaving gives a fresh ``trap_time_s``).

:data:`VARIANTS` is the stage's table (:class:`purevfh.sim.variants.StageTable`): each
behaviour's :class:`Recovery`, the functions of the three points where the time loop consults
it (:func:`plan`, :func:`command`, :func:`recovery_limit_s`). The functions work on the lanes
of one step, arrays (N,) and the scan (N, B).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from purevfh.sim._ufunc import clip

from ..variants import StageTable

#: Only returns within this angle of the target direction are the boundary to follow [rad]
#: (120 degrees): the obstacle between the robot and its target, not one behind it.
CONE = 2.0 * np.pi / 3.0
#: Distance-keeping gain of the boundary heading [rad/m].
K_DIST = 1.0
#: The boundary heading's angle from the obstacle direction is clipped to [ANGLE_MIN, pi -
#: ANGLE_MIN] [rad] (20 degrees).
ANGLE_MIN = np.pi / 9.0


class Plan(NamedTuple):
    """Recovery state after this step's mode decision, per lane (N,): following (bool), side
    (+1 left / -1 right), path progress at entry [m], and the direction VFH aims at [rad,
    robot frame] (the lookahead point's, or the boundary heading while following)."""

    follow: np.ndarray
    side: np.ndarray
    entry_s: np.ndarray
    aim_rel: np.ndarray


def boundary_heading(ranges, angles, side, follow_distance_m, follow_range_m, target_rel):
    """The boundary heading [rad, robot frame] (N,) per the module docstring: from the nearest
    return within ``follow_range_m`` and within :data:`CONE` of the target direction (ranges
    (N, B), beam angles (B,)), turned toward ``side`` by ``pi/2 - K_DIST (r - d_f)`` clipped to
    [ANGLE_MIN, pi - ANGLE_MIN]; ``target_rel`` where nothing is in range."""
    off = np.abs((angles[None, :] - target_rel[:, None] + np.pi) % (2.0 * np.pi) - np.pi)
    toward = np.where(off <= CONE, ranges, np.inf)
    j = np.argmin(toward, axis=1)
    r = np.take_along_axis(toward, j[:, None], axis=1)[:, 0]
    a = angles[j]
    turn = clip(0.5 * np.pi - K_DIST * (r - follow_distance_m), ANGLE_MIN, np.pi - ANGLE_MIN)
    heading = (a + side * turn + np.pi) % (2.0 * np.pi) - np.pi
    return np.where(r < follow_range_m, heading, target_rel)


def target_clear(ranges, angles, target_rel, dist_m, radius_m, range_max_m):
    """Whether the target direction is clear (N,) bool: every beam within ``atan2(R, L)`` of
    it reads at least ``min(L + R, range_max)`` (module docstring)."""
    half = np.arctan2(radius_m, np.maximum(dist_m, 1e-6))
    off = np.abs((angles[None, :] - target_rel[:, None] + np.pi) % (2.0 * np.pi) - np.pi)
    need = np.minimum(dist_m + radius_m, range_max_m)
    short = (off <= half[:, None]) & (ranges < need[:, None])
    return ~np.any(short, axis=1)


class PlanInputs(NamedTuple):
    """What the recovery's mode decision sees, per lane: the state after the last step
    (following, side, path progress at entry [m], VFH found no valley), the time since the last
    progress [s], the path progress [m], the scan (N, B) [m] and the lookahead point's
    direction [rad] and distance [m]."""

    follow: np.ndarray
    side: np.ndarray
    entry_s: np.ndarray
    blocked: np.ndarray
    stalled_s: np.ndarray
    progress_m: np.ndarray
    ranges: np.ndarray
    target_rel: np.ndarray
    dist_m: np.ndarray


def boundary_plan(q: PlanInputs, p, angles) -> Plan:
    """``boundary``: this step's mode per lane (module docstring): enter boundary following
    when VFH found no valley last step (``blocked``) or no progress for ``trap_time_s``
    (``stalled_s``); leave it when the path progress passed the entry's and the target
    direction is clear; while following, VFH aims at the boundary heading."""
    follow, target_rel = q.follow, q.target_rel
    enter = ~follow & (q.blocked | (q.stalled_s > p["navigator.trap_time_s"]))
    side = np.where(enter, np.where(target_rel >= 0.0, 1.0, -1.0), q.side)
    entry_s = np.where(enter, q.progress_m, q.entry_s)
    # the scan tests only for the lanes that need them (most lanes follow no boundary)
    leave = follow & (q.progress_m > entry_s + p["navigator.stall_distance_m"])
    if leave.any():
        i = np.flatnonzero(leave)
        leave[i] = target_clear(q.ranges[i], angles, target_rel[i], q.dist_m[i],
                                at_lanes(p["robot.radius_m"], i),
                                at_lanes(p["sensor.range_max_m"], i))
    now = (follow | enter) & ~leave
    aim = np.array(target_rel, dtype=np.float64, copy=True)
    if now.any():
        i = np.flatnonzero(now)
        aim[i] = boundary_heading(q.ranges[i], angles, side[i],
                                  at_lanes(p["navigator.follow_distance_m"], i),
                                  at_lanes(p["navigator.follow_range_m"], i), aim[i])
    return Plan(now, side, entry_s, aim)


def rotate_plan(q: PlanInputs, p, angles) -> Plan:
    """``rotate``: never boundary following; VFH aims at the lookahead point (the turn in place
    while VFH finds no valley is the navigator law's)."""
    return Plan(np.zeros(np.shape(q.follow), dtype=bool), q.side, q.entry_s,
                np.array(q.target_rel, dtype=np.float64, copy=True))


def at_lanes(values, idx):
    """A lane parameter at the lanes ``idx`` (a scalar stays a scalar)."""
    return values[idx] if np.ndim(values) else values


def follow_command(v_ref, turn_gain, steer_rel, side, p):
    """The boundary-following command (v [m/s], omega [rad/s]) per lane: turn first, then go
    toward VFH's direction (``v = v_ref max(cos theta_s, 0)``, ``omega = (g + k_f)
    sin(theta_s)``); no valley: turn in place toward the side at ``recovery_omega_radps``."""
    blocked = ~np.isfinite(steer_rel)
    steer = clip(np.where(blocked, 0.0, steer_rel), -0.5 * np.pi, 0.5 * np.pi)
    v = v_ref * np.maximum(np.cos(np.where(blocked, 0.0, steer_rel)), 0.0)
    omega = (turn_gain + p["navigator.follow_gain_radps"]) * np.sin(steer)
    return (np.where(blocked, 0.0, v),
            np.where(blocked, side * p["navigator.recovery_omega_radps"], omega))


class CommandInputs(NamedTuple):
    """What the recovery's command sees after the navigator law, per lane: the law's command
    (v [m/s], omega [rad/s], recovering), this step's plan (following, side), the law's
    reference speed [m/s] (navigator.speed_command), the follower's turn gain [rad/s] and VFH's
    steering direction [rad] (NaN: none)."""

    v: np.ndarray
    omega: np.ndarray
    recovering: np.ndarray
    follow: np.ndarray
    side: np.ndarray
    v_ref: np.ndarray
    turn_gain_radps: np.ndarray
    steer_rel: np.ndarray


def boundary_command(q: CommandInputs, p):
    """``boundary``: the boundary-following command (:func:`follow_command`) where following,
    which counts as recovering; else the law's."""
    if not np.any(q.follow):
        return q.v, q.omega, q.recovering
    v_f, w_f = follow_command(q.v_ref, q.turn_gain_radps, q.steer_rel, q.side, p)
    return (np.where(q.follow, v_f, q.v), np.where(q.follow, w_f, q.omega),
            q.recovering | q.follow)


def rotate_command(q: CommandInputs, p):
    """``rotate``: the law's command (its turn in place is the recovery)."""
    return q.v, q.omega, q.recovering


class Recovery(NamedTuple):
    """A recovery behaviour's functions, at the three points where the time loop consults it:
    ``plan(q: PlanInputs, p, angles) -> Plan`` before avoidance, ``command(q: CommandInputs, p)
    -> (v, omega, recovering)`` after the navigator law and ``limit_s(q, p)`` the longest
    recovery [s] before a lane is stuck (``q`` unused: () )."""

    plan: Callable[..., Plan]
    command: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]]
    limit_s: Callable[..., np.ndarray]


def boundary_limit_s(q, p):
    """``boundary``: boundary following may last ``follow_timeout_s``."""
    return p["navigator.follow_timeout_s"]


def rotate_limit_s(q, p):
    """``rotate``: turning in place may last ``recovery_timeout_s``."""
    return p["navigator.recovery_timeout_s"]


#: navigator.recovery -> its Recovery (algorithms.REGISTRY["navigator.recovery"]).
VARIANTS = StageTable("navigator.recovery", {
    "boundary": Recovery(boundary_plan, boundary_command, boundary_limit_s),
    "rotate": Recovery(rotate_plan, rotate_command, rotate_limit_s),
})


def plan(q: PlanInputs, p, angles) -> Plan:
    """This step's recovery mode per lane by its ``navigator.recovery`` (Plan)."""
    return VARIANTS.run(p, q, angles, hook="plan")


def command(q: CommandInputs, p) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The command (v, omega, recovering) per lane after its ``navigator.recovery``."""
    return VARIANTS.run(p, q, hook="command")


def recovery_limit_s(p) -> np.ndarray:
    """The longest recovery [s] before a lane is stuck, per lane by its recovery."""
    return VARIANTS.run(p, (), hook="limit_s")
