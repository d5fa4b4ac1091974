"""Smoothness metrics not dominated by start-up (issue 14, point 4), on analytic trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.engine import batching as batchmod
from purevfh.engine.metrics import KAPPA_MIN_SPEED_MPS, compute_metrics
from purevfh.model.interface import GOAL, TRAJ_FIELDS, SimResult
from purevfh.study import space

from .conftest import make_config

DT = 0.05  # the report's step [s]
V_CMD = 0.5  # pure_pursuit.speed_mps's default, the report's cruise speed [m/s]
A_MAX = 1.0  # robot.max_accel_mps2's default [m/s^2]


def _metrics(v, omega, dt=DT):
    """Metrics of one run whose commands are v [m/s], omega [rad/s] (k = 0..E-1), integrated
    exactly as arcs from (0, 0) heading 0; step E records the stop (0, 0)."""
    v = np.append(np.asarray(v, dtype=np.float64), 0.0)
    w = np.append(np.asarray(omega, dtype=np.float64), 0.0)
    n = v.size
    theta = np.concatenate([[0.0], np.cumsum(w[:-1] * dt)])
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(theta[:-1]) * dt)])
    y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(theta[:-1]) * dt)])
    traj = {k: np.zeros((1, n)) for k in TRAJ_FIELDS}
    for k, a in {"x": x, "y": y, "theta": theta, "v": v, "omega": w,
                 "t": np.arange(n) * dt, "progress": x}.items():
        traj[k] = a[None, :]
    specs, _ = space.expand(make_config())
    res = SimResult(outcome=np.array([GOAL], dtype=np.int8), end_step=np.array([n - 1]),
                    traj=traj, recovery_time_s=np.array([0.0]), dt_s=dt)
    return compute_metrics(batchmod.make_batch(specs), res).iloc[0]


def _ramp(steps):
    """The start-up: v rises by A_MAX * DT per step to V_CMD (exactly V_CMD from step 9 on)."""
    return np.minimum(A_MAX * DT * (np.arange(steps) + 1), V_CMD)


def test_straight_line_at_constant_speed_scores_zero_on_every_smoothness_measure():
    m = _metrics(np.full(200, V_CMD), np.zeros(200))
    # no speed change, no turn: every difference is exactly 0
    assert m.jerk_rms_mps3 == 0.0 and m.jerk_rms_tracking_mps3 == 0.0
    assert m.curvature_rate_rms_pm_s == 0.0 and m.curvature_integral_rad == 0.0


def test_startup_ramp_dominates_the_old_jerk_but_not_the_tracking_jerk():
    # Point 4 reproduced: a straight run from rest has one jerk sample of -A_MAX / DT = -20 m/s^3
    # (the ramp's end, v: 0.45, 0.5, 0.5) among E - 2 samples, so jerk_rms_mps3 = 20 / sqrt(E - 2).
    straight = _metrics(_ramp(400), np.zeros(400))
    assert straight.jerk_rms_mps3 == pytest.approx(20.0 / math.sqrt(398), rel=1e-9)
    # A longer run that swerves (omega = 0.5 sin(2 pi t / 4 s)) and slows in its turns
    # (v = V_CMD - c (1 - cos(2 pi t / 4 s))) after the same ramp.
    t = np.arange(800) * DT  # 10 periods of 4 s
    c, om = 0.05, 2 * math.pi / 4.0
    swerve_v = np.concatenate([_ramp(10), V_CMD - c * (1 - np.cos(om * t))])
    swerve_w = np.concatenate([np.zeros(10), 0.5 * np.sin(om * t)])
    swerve = _metrics(swerve_v, swerve_w)
    # the old measure calls the straight run the rougher one (the 1.105 vs 0.739) ...
    assert straight.jerk_rms_mps3 > swerve.jerk_rms_mps3
    # ... the tracking phase starts at the first step at V_CMD (k = 9, v exactly 0.5), so the
    # straight run's tracking jerk is exactly 0 and the swerve's is the RMS of
    # v'' = -c om^2 cos(om t) over whole periods, c om^2 / sqrt(2) (finite differences: O(dt^2))
    assert straight.jerk_rms_tracking_mps3 == 0.0
    assert swerve.jerk_rms_tracking_mps3 == pytest.approx(c * om**2 / math.sqrt(2), rel=1e-2)
    assert swerve.curvature_rate_rms_pm_s > straight.curvature_rate_rms_pm_s == 0.0
    assert swerve.curvature_integral_rad > straight.curvature_integral_rad == 0.0


def test_tracking_starts_at_the_top_speed_when_the_command_is_never_reached():
    # v ramps 0.05, 0.10, 0.15 and holds 0.15 < V_CMD: the ramp ends at k_r = 2 (the top speed),
    # so only samples k >= 4 count; a step down by 0.05 at k = 20 gives two samples of
    # -+0.05 / DT^2 = -+20 m/s^3.
    # v ends at the top speed again (0.15 for k = 30..31), so k_e = 31 and the samples k = 4..31
    # (28) count: -+20 m/s^3 at k = 20, 21 and +-20 m/s^3 at k = 30, 31.
    v = np.concatenate([[0.05, 0.10], np.full(18, 0.15), np.full(10, 0.10), [0.15, 0.15]])
    m = _metrics(v, np.zeros(32))
    assert m.jerk_rms_tracking_mps3 == pytest.approx(20.0 * math.sqrt(4 / 28), rel=1e-9)


def test_tracking_ends_at_the_last_step_at_the_command():
    # ramp, 100 steps at V_CMD, then the goal slow-down: v falls by 0.01 per step from
    # 0.49 to 0.05 (45 steps). Its start (0.49 after 0.5, 0.5) is a jerk of -0.01 / DT^2 = -4
    # m/s^3 that jerk_rms_mps3 counts; the tracking phase ends at the last step at V_CMD.
    v = np.concatenate([_ramp(110), 0.5 - 0.01 * np.arange(1, 46)])
    m = _metrics(v, np.zeros(v.size))
    assert m.jerk_rms_tracking_mps3 == 0.0
    assert m.jerk_rms_mps3 > 0.0


def test_circle_has_constant_curvature_zero_rate_and_two_pi_per_lap():
    # v = 0.5 m/s, omega = 0.5 rad/s: kappa = 1 /m at every step; dt chosen so that one lap
    # (4 pi s) is exactly 250 steps, so the headings advance 2 pi / 250 per step.
    dt = 4 * math.pi / 250
    one = _metrics(np.full(250, 0.5), np.full(250, 0.5), dt=dt)
    assert one.curvature_rate_rms_pm_s == 0.0
    assert one.curvature_integral_rad == pytest.approx(2 * math.pi, rel=1e-12)
    two = _metrics(np.full(500, 0.5), np.full(500, 0.5), dt=dt)
    assert two.curvature_integral_rad == pytest.approx(4 * math.pi, rel=1e-12)
    assert two.jerk_rms_tracking_mps3 == 0.0


def test_curvature_rate_of_one_step_in_curvature():
    # kappa = 0 for k < 5 and 1 /m from k = 5 (omega 0.5 at v 0.5): of the 9 pairs (k-1, k),
    # k = 1..9, one changes by 1 /m in DT, so the RMS rate is (1 / DT) / sqrt(9) = 20 / 3.
    m = _metrics(np.full(10, 0.5), np.r_[np.zeros(5), np.full(5, 0.5)])
    assert m.curvature_rate_rms_pm_s == pytest.approx(20.0 / 3.0, rel=1e-12)
    # and the heading turned 5 steps x 0.5 rad/s x DT = 0.125 rad while driving
    assert m.curvature_integral_rad == pytest.approx(0.125, rel=1e-12)


def test_turning_in_place_adds_no_curvature():
    # 20 steps turning at 1 rad/s with v = 0 (below the guard), then 20 straight at V_CMD:
    # heading changed by 1 rad, but along no path: integral and rate are 0.
    m = _metrics(np.r_[np.zeros(20), np.full(20, V_CMD)], np.r_[np.ones(20), np.zeros(20)])
    assert m.curvature_integral_rad == 0.0 and m.curvature_rate_rms_pm_s == 0.0
    assert KAPPA_MIN_SPEED_MPS > 0.0


def test_oscillation_and_overshoot_columns_of_a_metrics_row():
    # The same weave as above without the ramp: kappa = omega / v = sin(2 pi t / 4 s), 5
    # periods, 2 * 5 - 1 = 9 sign changes (the last sample, 0, is in the band) over the path
    # driven, which at constant speed is v * 20 s = 10 m (Euler steps of v dt each).
    t = np.arange(400) * DT
    m = _metrics(np.full(400, V_CMD), 0.5 * np.sin(2 * math.pi * t / 4.0))
    assert m.path_length_m == pytest.approx(10.0, rel=1e-12)
    assert m.oscillation_per_m == pytest.approx(9 / m.path_length_m, rel=1e-12)
    # the config's reference is one straight segment: no corner, so no overshoot
    assert m.overshoot_corners == 0 and math.isnan(m.overshoot_max_m)
    assert math.isnan(m.overshoot_mean_m)
