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

The functions work on the lanes of one step, arrays (N,) and the scan (N, B).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from purevfh.model import algorithms
from purevfh.sim._ufunc import clip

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


def plan(follow, side, entry_s, blocked, stalled_s, progress_m, ranges, angles, target_rel,
         dist_m, p) -> Plan:
    """This step's recovery mode per lane (module docstring): enter boundary following when
    VFH found no valley last step (``blocked``) or no progress for ``trap_time_s``
    (``stalled_s``: time since the last progress [s]); leave it when the path progress passed
    the entry's and the target direction is clear. Lanes whose ``navigator.recovery`` is not
    ``boundary`` never follow."""
    boundary = np.asarray(p["navigator.recovery"]) == algorithms.code("navigator.recovery",
                                                                       "boundary")
    enter = boundary & ~follow & (blocked | (stalled_s > p["navigator.trap_time_s"]))
    side = np.where(enter, np.where(target_rel >= 0.0, 1.0, -1.0), side)
    entry_s = np.where(enter, progress_m, entry_s)
    # the scan tests only for the lanes that need them (most lanes follow no boundary)
    leave = follow & (progress_m > entry_s + p["navigator.stall_distance_m"])
    if leave.any():
        i = np.flatnonzero(leave)
        leave[i] = target_clear(ranges[i], angles, target_rel[i], dist_m[i],
                                at_lanes(p["robot.radius_m"], i),
                                at_lanes(p["sensor.range_max_m"], i))
    now = (follow | enter) & ~leave
    aim = np.array(target_rel, dtype=np.float64, copy=True)
    if now.any():
        i = np.flatnonzero(now)
        aim[i] = boundary_heading(ranges[i], angles, side[i],
                                  at_lanes(p["navigator.follow_distance_m"], i),
                                  at_lanes(p["navigator.follow_range_m"], i), aim[i])
    return Plan(now, side, entry_s, aim)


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


def recovery_limit_s(p):
    """The longest recovery [s] before a lane is stuck, per lane: ``follow_timeout_s`` for
    boundary following, ``recovery_timeout_s`` for rotating."""
    boundary = np.asarray(p["navigator.recovery"]) == algorithms.code("navigator.recovery",
                                                                       "boundary")
    return np.where(boundary, p["navigator.follow_timeout_s"], p["navigator.recovery_timeout_s"])
