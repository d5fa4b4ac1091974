"""Localization and odometry error: the pose the controller believes it has.

The report's controller assumes it knows its pose exactly. Here the path follower, the
recovery, VFH's previous direction and the navigator see an *estimated* pose instead (docs/
localization.md):

* **odometry** (dead reckoning): from the true start pose the estimate integrates the applied
  command as the wheel encoders would measure it, ``v_odom = odom_scale_v v + odom_bias_v_mps``
  and ``omega_odom = odom_scale_omega omega + odom_bias_omega_radps``, with the same exact arc
  (:func:`purevfh.sim.motion.robot.integrate_arc`) as the true motion; scale and bias errors
  accumulate into drift;
* **pose noise**: at each step the controller reads the odometry pose plus white Gaussian noise,
  std ``pose_noise_xy_m`` on x and on y and ``pose_noise_heading_rad`` on the heading, drawn
  from :mod:`purevfh.sim.noise` with the lane's seed, the step and the index 0 (x), 1 (y),
  2 (heading) in the stream :data:`STREAM_POSE_NOISE`, so the noise is the same whichever
  engine or batch runs the lane. The noise does not enter the odometry (it is a measurement
  of the pose, not a motion).

The scan is cast from the true pose (the world is real) and interpreted in the estimated frame;
collisions, the goal test's distance and every metric use the true pose. A lane with every
``localization.*`` key at its default (:func:`enabled` False) sees the true pose itself, so
its numbers are bit for bit those of a simulation without this module.
"""

from __future__ import annotations

import numpy as np

from purevfh.sim import noise
from purevfh.sim.motion.robot import integrate_arc, wrap_angle

__all__ = ["STREAM_POSE_NOISE", "advance", "enabled", "estimate", "estimate_error",
           "odometry_step"]

#: noise.py stream number of the pose noise (the scan uses 1 and 2, purevfh.sim.sense.lidar).
STREAM_POSE_NOISE = 3


def enabled(p: dict[str, np.ndarray]) -> np.ndarray:
    """Per lane (N,) bool: whether any localization.* key differs from its no-error default
    (noise 0, scale 1, bias 0)."""
    return ((p["localization.pose_noise_xy_m"] > 0) | (p["localization.pose_noise_heading_rad"] > 0)
            | (p["localization.odom_scale_v"] != 1) | (p["localization.odom_scale_omega"] != 1)
            | (p["localization.odom_bias_v_mps"] != 0)
            | (p["localization.odom_bias_omega_radps"] != 0))


def estimate(xo, yo, tho, on, seed, step: int, pose_noise_xy_m, pose_noise_heading_rad):
    """The pose the controller reads at ``step``: the odometry pose ``(xo, yo, tho)`` (N,) plus
    the seeded white noise (module docstring) on the lanes ``on`` (N,) bool; the other lanes
    get the odometry pose unchanged (their true pose). Returns ``(x, y, theta)`` [m, m, rad]."""
    if not np.any(on):
        return xo, yo, tho
    z = noise.normal(np.asarray(seed, dtype=np.uint64), step, np.arange(3, dtype=np.int64),
                     STREAM_POSE_NOISE)  # (N, 3)
    xe = xo + pose_noise_xy_m * z[:, 0]
    ye = yo + pose_noise_xy_m * z[:, 1]
    the = wrap_angle(tho + pose_noise_heading_rad * z[:, 2])
    return np.where(on, xe, xo), np.where(on, ye, yo), np.where(on, the, tho)


def odometry_step(xo, yo, tho, v, omega, dt_s, odom_scale_v, odom_scale_omega,
                  odom_bias_v_mps, odom_bias_omega_radps):
    """The odometry pose after one step of the applied command ``v`` [m/s], ``omega`` [rad/s]
    (N,), measured with scale and bias errors (module docstring)."""
    return integrate_arc(xo, yo, tho, odom_scale_v * v + odom_bias_v_mps,
                         odom_scale_omega * omega + odom_bias_omega_radps, dt_s)


def advance(odom, true_next, v, omega, running, on, dt_s, p):
    """The odometry poses ``(xo, yo, tho)`` after a step: on the lanes ``on`` (N,) bool the
    odometry ``odom`` (a pose tuple) integrated with the applied ``v``, ``omega`` where
    ``running`` (else held); on the others the true next pose ``true_next`` itself, so they
    never drift."""
    if not np.any(on):
        return true_next
    odo = odometry_step(*odom, v, omega, dt_s, p["localization.odom_scale_v"],
                        p["localization.odom_scale_omega"], p["localization.odom_bias_v_mps"],
                        p["localization.odom_bias_omega_radps"])
    return tuple(np.where(on, np.where(running, a, b), c)
                 for a, b, c in zip(odo, odom, true_next, strict=True))


def estimate_error(xe, ye, the, x, y, theta):
    """``(est_err_xy_m, est_err_heading_rad)``: distance [m] from the estimated to the true
    position and the estimated minus the true heading, wrapped [rad]."""
    return np.hypot(xe - x, ye - y), wrap_angle(the - theta)
