"""Per-element naive oracles for the stages the VFH oracles do not cover: path following, the
navigator law, the command limits, the integration and the outcome check, each against BOTH
engines (the reference's vectorised function and the kernels' per-lane function).

The oracles are plain Python, one element at a time, written from the module docstrings. Where
an oracle uses the same elementary operations in the same order as the implementation, the
results must agree bit for bit (``==``); where it uses a different but equivalent formula (the
report's ``kappa = 2 y_L / L^2`` against ``2 sin(alpha) / L``, the closed-form arc against the
chord form), the tolerance is stated with the rounding argument. Libm trig (``math``, the
kernels) and NumPy's trig (the reference) may differ in the last ulp, so comparisons that go
through a sin/cos/atan2 of the reference allow 1 ulp-scale (4e-16 absolute on O(1) values).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.kernels.follow import pure_pursuit as kpp
from purevfh.kernels.layout import COLUMN, N_PARAMS
from purevfh.kernels.motion import robot as krobot
from purevfh.kernels.navigate import navigator as knav
from purevfh.kernels.simulate import outcome_code
from purevfh.model import algorithms
from purevfh.model.interface import COLLISION, GOAL, RUNNING, STUCK, TIMEOUT
from purevfh.sim.follow import pure_pursuit as pp
from purevfh.sim.motion import robot
from purevfh.sim.navigate.navigator import NavInputs, navigate
from purevfh.sim.simulate import WorkingSet, outcome_codes

HALF_PI = 0.5 * math.pi
#: last-ulp differences of libm against NumPy's SIMD trig, on values of order 1
TRIG_ULP = 4e-16


def param_matrix(p: dict[str, np.ndarray], n: int) -> np.ndarray:
    """The kernels' (n, N_PARAMS) parameter matrix with the given lane values (others 0)."""
    fp = np.zeros((n, N_PARAMS))
    for k, v in p.items():
        fp[:, COLUMN[k]] = v
    return fp


# --------------------------------------------------------------------------- path following

def random_path(rng) -> np.ndarray:
    """3-6 waypoints; one repeated point (a zero-length segment) in some paths."""
    pts = rng.uniform(-5, 5, (int(rng.integers(3, 7)), 2))
    if rng.random() < 0.3:
        pts = np.insert(pts, 2, pts[1], axis=0)
    return pts


def oracle_project(px, py, pts, s_prev, window):
    """Nearest point of the polyline whose arc length lies in [s_prev, s_prev + window]: per
    segment the orthogonal projection, its parameter clamped to the window's part of the
    segment; the first segment of least distance wins; progress never decreases."""
    best, best_s, cum = math.inf, None, 0.0
    for (ax, ay), (bx, by) in zip(pts[:-1], pts[1:], strict=True):
        dx, dy = bx - ax, by - ay
        length = math.sqrt(dx * dx + dy * dy)
        c0, c1 = cum, cum + length
        cum = c1
        if length == 0.0 or c1 < s_prev or c0 > s_prev + window:
            continue
        lo = min(max((s_prev - c0) / length, 0.0), 1.0)
        hi = min(max((s_prev + window - c0) / length, 0.0), 1.0)
        t = ((px - ax) * dx + (py - ay) * dy) / (length * length)
        t = min(max(t, lo), hi)
        ex, ey = px - (ax + t * dx), py - (ay + t * dy)
        d = math.sqrt(ex * ex + ey * ey)
        if d < best:
            best, best_s = d, c0 + t * length
    return s_prev if best_s is None else max(best_s, s_prev)


def oracle_point_at(pts, s):
    """The point at arc length s (clamped to [0, total]) walking the segments in order; a point
    on a waypoint belongs to the segment that starts there (the last one to the end)."""
    seg = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(pts[:-1], pts[1:], strict=True)]
    total = sum(seg)
    s = min(max(s, 0.0), total)
    cum = 0.0
    for j, length in enumerate(seg):
        last = j == len(seg) - 1 or all(q == 0.0 for q in seg[j + 1:])
        if s < cum + length or last:
            t = min(max((s - cum) / length, 0.0), 1.0) if length > 0 else 0.0
            a, b = pts[j], pts[j + 1]
            return a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
        cum += length
    raise AssertionError("unreachable")


def test_path_following_against_oracles():
    rng = np.random.default_rng(13)
    for trial in range(60):
        pts = random_path(rng)
        path = pp.make_paths([pts])
        n = 40
        px, py = rng.uniform(-6, 6, n), rng.uniform(-6, 6, n)
        theta = rng.uniform(-math.pi, math.pi, n)
        s_prev = rng.uniform(0, path.total[0], n)
        s_prev[:3] = [0.0, path.total[0], path.cum[0, 1]]  # the ends and a waypoint
        window = rng.uniform(0.2, 3.0, n)
        lookahead = rng.uniform(0.3, 2.0, n)
        big = pp.make_paths([pts] * n)
        # forward-only projection: the engines agree bit for bit (the same expressions); the
        # oracle measures segments with sqrt where PathBatch has np.hypot (last-ulp
        # differences of arc lengths up to ~30 m: 1e-12 m)
        ref = pp.project_forward(px, py, big, s_prev, window)
        for i in range(n):
            want = oracle_project(px[i], py[i], pts, s_prev[i], window[i])
            assert ref[i] == pytest.approx(want, abs=1e-12), (trial, i)
            assert kpp.project_forward(px[i], py[i], big.points[i], big.seg_len[i], big.cum[i],
                                       s_prev[i], window[i]) == ref[i]
        # the lookahead target: point at min(s + L, total), its robot-frame direction/distance
        tg = pp.lookahead_target(px, py, theta, big, ref, lookahead)
        for i in range(n):
            lx, ly = oracle_point_at(pts, ref[i] + lookahead[i])
            assert (tg.x[i], tg.y[i]) == pytest.approx((lx, ly), abs=1e-12)  # interpolation
            ct, st = math.cos(theta[i]), math.sin(theta[i])
            xl = ct * (lx - px[i]) + st * (ly - py[i])
            yl = -st * (lx - px[i]) + ct * (ly - py[i])
            got = kpp.lookahead_target(px[i], py[i], ct, st, big.points[i], big.seg_len[i],
                                       big.cum[i], big.total[i], big.n_points[i], ref[i],
                                       lookahead[i])
            # the kernel rotates with libm cos/sin like the oracle; the reference with NumPy's
            assert got[1:] == pytest.approx((xl, yl), abs=1e-12)
            assert got[0] == pytest.approx(math.atan2(yl, xl), abs=1e-12)
            assert tg.target_rel[i] == pytest.approx(got[0], abs=1e-12)
            assert tg.dist_m[i] == pytest.approx(math.hypot(xl, yl), abs=1e-12)


def test_curvature_and_cruise_speed_against_oracles():
    rng = np.random.default_rng(5)
    n = 500
    alpha = rng.uniform(-math.pi, math.pi, n)
    alpha[:4] = [0.0, HALF_PI, -HALF_PI, math.pi]
    dist = rng.uniform(1e-7, 5.0, n)
    dist[4] = 0.0  # the floor of 1e-6 m
    th_t, sin_t, kappa = pp.pursuit_curvature(alpha, dist)
    for i in range(n):
        # the report's eq. 6.3, kappa = 2 y_L / L^2 for the point (L cos a, L sin a), with a
        # point behind the robot treated as straight to its side (+-pi/2: the tightest turn);
        # 2 sin(a) / L and 2 (L sin a) / L^2 differ by a rounding of L (relative 3e-16)
        a = min(max(alpha[i], -HALF_PI), HALF_PI)
        L = max(dist[i], 1e-6)
        want = 2.0 * (L * math.sin(a)) / (L * L)
        assert kappa[i] == pytest.approx(want, rel=1e-15, abs=1e-300)
        assert th_t[i] == a and sin_t[i] == pytest.approx(math.sin(a), abs=TRIG_ULP)
        k_th, k_sin, k_kappa = kpp.pursuit_curvature(alpha[i], dist[i])
        assert (k_th, k_sin) == (a, math.sin(a))  # libm sin, as the oracle
        assert k_kappa == pytest.approx(want, rel=1e-15, abs=1e-300)
    speed = rng.uniform(0.1, 2.0, n)
    la = rng.uniform(0.3, 2.0, n)
    remaining = rng.uniform(0.0, 4.0, n)
    remaining[:2] = la[:2]  # exactly one lookahead left: the slow-down applies
    goal = rng.uniform(0.0, 4.0, n)
    got = pp.cruise_speed(speed, la, remaining, goal)
    for i in range(n):
        want = speed[i] * (min(max(goal[i] / la[i], 0.0), 1.0) if remaining[i] <= la[i] else 1.0)
        assert got[i] == want
        assert kpp.cruise_speed(speed[i], la[i], remaining[i], goal[i]) == want


# --------------------------------------------------------------------------- navigator laws

def oracle_speed(v_cruise, density, p):
    """The navigator's speed: cruise speed, the optional density reduction, the floor."""
    floor = min(p["pure_pursuit.min_speed_mps"], p["pure_pursuit.speed_mps"])
    if p["navigator.speed_reduction"]:
        h_m = p["navigator.h_m"]
        v = v_cruise * (1.0 - min(density, h_m) / h_m)
    else:
        v = v_cruise * 1.0
    return max(v, floor)


def oracle_vfh_pursuit(v_cruise, target, steer, density, kappa, gain, goal_clear, p):
    """navigator.law = "vfh_pursuit" from the module docstring, one lane: omega = g sin(theta_s)
    plus the one-sided correction k_f (sin theta_s - sin theta_t) faded in over |sin| < 0.2;
    v = v_ref max(cos e, 0) min(1, (max(cos theta_s, 0) + 0.05) / (max(cos theta_t, 0) + 0.05));
    theta_s = theta_t on the final approach to a clear goal."""
    v = oracle_speed(v_cruise, density, p)
    if goal_clear:
        steer = target
    if not math.isfinite(steer):
        return 0.0, (1.0 if target >= 0.0 else -1.0) * p["navigator.recovery_omega_radps"], True
    th_t = min(max(target, -HALF_PI), HALF_PI)
    x = math.sin(min(max(steer, -HALF_PI), HALF_PI))
    c = p["navigator.follow_gain_radps"] * (x - math.sin(th_t))
    omega = gain * x
    if c * x > 0.0:  # the correction turns further toward theta_s
        omega += c * min(1.0, abs(x) / 0.2)
    e = abs((steer - target + math.pi) % (2.0 * math.pi) - math.pi)
    ratio = min(1.0, (max(math.cos(steer), 0.0) + 0.05) / (max(math.cos(target), 0.0) + 0.05))
    return v * max(math.cos(e), 0.0) * ratio, omega, False


def oracle_blend(v_cruise, target, steer, density, kappa, gain, goal_clear, p):
    """navigator.law = "blend" from the module docstring, one lane."""
    v = oracle_speed(v_cruise, density, p)
    if not math.isfinite(steer):  # no valley: stop and turn toward the target
        return 0.0, (1.0 if target >= 0.0 else -1.0) * p["navigator.recovery_omega_radps"], True
    th_t = min(max(target, -HALF_PI), HALF_PI)
    th_s = min(max(steer, -HALF_PI), HALF_PI)
    return v, v * kappa + p["navigator.steer_gain_radps"] * (math.sin(th_s) - math.sin(th_t)), \
        False


def oracle_pure_pursuit_only(v_cruise, target, steer, density, kappa, gain, goal_clear, p):
    """navigator.law = "pure_pursuit_only": Pure Pursuit's speed and curvature, VFH ignored."""
    v = max(v_cruise, min(p["pure_pursuit.min_speed_mps"], p["pure_pursuit.speed_mps"]))
    return v, v * kappa, False


ORACLE_LAWS = {"vfh_pursuit": oracle_vfh_pursuit, "blend": oracle_blend,
               "pure_pursuit_only": oracle_pure_pursuit_only}


def test_every_registered_law_has_an_oracle():
    assert set(ORACLE_LAWS) == set(algorithms.names("navigator.law"))


@pytest.mark.parametrize("law", algorithms.names("navigator.law"))
def test_navigator_law_against_its_oracle(law):
    rng = np.random.default_rng(abs(hash(law)) % 2**32)
    n = 400
    p = {"pure_pursuit.speed_mps": rng.uniform(0.2, 1.5, n),
         "pure_pursuit.min_speed_mps": rng.uniform(0.0, 0.5, n),
         "navigator.speed_reduction": rng.random(n) < 0.5,
         "navigator.h_m": rng.uniform(1.0, 30.0, n),
         "navigator.recovery_omega_radps": rng.uniform(0.1, 1.0, n),
         "navigator.steer_gain_radps": rng.uniform(0.0, 4.0, n),
         "navigator.follow_gain_radps": rng.uniform(0.0, 8.0, n),
         "navigator.law": np.full(n, algorithms.code("navigator.law", law))}
    target = rng.uniform(-math.pi, math.pi, n)
    steer = np.where(rng.random(n) < 0.2, np.nan, rng.uniform(-math.pi, math.pi, n))
    steer[:3] = [target[0], np.inf, -np.inf]  # steering at the target; non-finite = no valley
    target[3] = 0.0  # the recovery turn at a target straight ahead is to the left
    steer[3] = np.nan
    density = rng.uniform(0.0, 40.0, n)
    v_cruise = rng.uniform(0.0, 1.5, n)
    dist = rng.uniform(0.1, 3.0, n)
    th_t, sin_t, kappa = pp.pursuit_curvature(target, dist)
    gain = 2.0 * v_cruise / dist  # the report's Pure Pursuit turn gain 2 v / L
    goal_clear = rng.random(n) < 0.1  # the clear goal on the final approach
    v, w, rec = navigate(NavInputs(v_cruise, th_t, sin_t, kappa, target, steer, density, gain,
                                   goal_clear), p)
    out = np.zeros((n, 3))
    knav.navigate_batch(v_cruise, th_t, sin_t, kappa, target, steer, density, gain, goal_clear,
                        param_matrix(p, n), out)
    for i in range(n):
        lane = {k: a[i] for k, a in p.items()}
        want = ORACLE_LAWS[law](v_cruise[i], target[i], steer[i], density[i], kappa[i], gain[i],
                                goal_clear[i], lane)
        # the same operations: the kernel (libm sin) bit for bit, the reference (NumPy sin)
        # within the last ulp of sin(steer) times the gain
        assert (out[i, 0], out[i, 1], bool(out[i, 2])) == want, i
        assert w[i] == pytest.approx(want[1], abs=4 * TRIG_ULP * (1 + abs(want[1])))
        assert rec[i] == want[2]
        if law == "vfh_pursuit":  # NumPy cos vs libm cos in its speed factors
            assert v[i] == pytest.approx(want[0], abs=8 * TRIG_ULP * (1 + want[0]))
        else:
            assert v[i] == want[0]


# --------------------------------------------------------------------------- command limits

def oracle_limits(v_cmd, w_cmd, v_prev, w_prev, dt, p):
    """robot.limit_command from the module docstring, one lane: acceleration limits, the
    angular-velocity limit, then both scaled by the same factor when a wheel is too fast."""
    dv, dw = p["robot.max_accel_mps2"] * dt, p["robot.max_angular_accel_radps2"] * dt
    v = min(max(v_cmd, v_prev - dv), v_prev + dv)
    w = min(max(w_cmd, w_prev - dw), w_prev + dw)
    w = min(max(w, -p["robot.max_omega_radps"]), p["robot.max_omega_radps"])
    half = 0.5 * p["robot.track_width_m"]
    wheel = max(abs(v + w * half), abs(v - w * half)) / p["robot.wheel_radius_m"]
    if wheel > p["robot.max_wheel_speed_radps"]:
        scale = p["robot.max_wheel_speed_radps"] / wheel
        v, w = v * scale, w * scale
    return v, w


def test_command_limits_against_oracle():
    rng = np.random.default_rng(17)
    n = 2000
    p = {"robot.max_accel_mps2": rng.uniform(0.1, 5.0, n),
         "robot.max_angular_accel_radps2": rng.uniform(0.5, 10.0, n),
         "robot.max_omega_radps": rng.uniform(0.3, 4.0, n),
         "robot.track_width_m": rng.uniform(0.1, 1.0, n),
         "robot.wheel_radius_m": rng.uniform(0.02, 0.2, n),
         "robot.max_wheel_speed_radps": rng.uniform(2.0, 40.0, n)}
    v_cmd, w_cmd = rng.uniform(-3, 3, n), rng.uniform(-6, 6, n)
    v_prev, w_prev = rng.uniform(-2, 2, n), rng.uniform(-4, 4, n)
    dt = 0.05
    v, w = robot.limit_command(v_cmd, w_cmd, v_prev, w_prev, dt,
                               **{k.split(".")[1]: a for k, a in p.items()})
    out = np.zeros((n, 2))
    krobot.limit_batch(v_cmd, w_cmd, v_prev, w_prev, dt, param_matrix(p, n), out)
    scaled = 0
    for i in range(n):
        want = oracle_limits(v_cmd[i], w_cmd[i], v_prev[i], w_prev[i], dt,
                             {k: a[i] for k, a in p.items()})
        assert (v[i], w[i]) == want and tuple(out[i]) == want, i  # the same operations
        scaled += abs(want[0]) < abs(min(max(v_cmd[i], v_prev[i] - p["robot.max_accel_mps2"][i]
                                             * dt), v_prev[i] + p["robot.max_accel_mps2"][i] * dt))
    assert scaled > 100  # the wheel limit was exercised


# --------------------------------------------------------------------------- integration

def test_arc_integration_against_the_closed_form():
    rng = np.random.default_rng(23)
    n = 2000
    x, y = rng.uniform(-10, 10, n), rng.uniform(-10, 10, n)
    th = rng.uniform(-math.pi, math.pi, n)
    v = rng.uniform(-1.5, 1.5, n)
    w = rng.uniform(-4.0, 4.0, n)
    w[:10] = 0.0  # straight lines
    dt = 0.05
    rx, ry, rth = robot.integrate_arc(x, y, th, v, w, dt)
    out = np.zeros((n, 3))
    krobot.integrate_batch(x, y, th, v, w, dt, out)
    for i in range(n):
        if w[i] == 0.0:
            want = (x[i] + v[i] * dt * math.cos(th[i]), y[i] + v[i] * dt * math.sin(th[i]))
            tol = 1e-15 * (1 + abs(x[i]) + abs(y[i]))  # the same straight line: rounding only
        elif abs(w[i] * dt) > 1e-3:
            # the circle of radius v / w: x + v/w (sin(th + w dt) - sin th), y - v/w (cos ...);
            # the chord form v dt sinc(w dt / 2) has no cancellation, the closed form loses
            # about eps * |v / w| (< 1e-13 m here)
            r = v[i] / w[i]
            want = (x[i] + r * (math.sin(th[i] + w[i] * dt) - math.sin(th[i])),
                    y[i] - r * (math.cos(th[i] + w[i] * dt) - math.cos(th[i])))
            tol = 1e-12
        else:
            continue
        for got in ((rx[i], ry[i]), tuple(out[i, :2])):
            assert got == pytest.approx(want, abs=tol), i
        heading = math.remainder(th[i] + w[i] * dt, 2 * math.pi)
        assert math.cos(rth[i] - heading) == pytest.approx(1.0, abs=1e-15)
        assert -math.pi <= out[i, 2] < math.pi and out[i, 2] == rth[i]  # the same wrap


# --------------------------------------------------------------------------- outcome check

def oracle_outcome(clr, goal_dist, remaining, rec_run, t, last_imp, p):
    """Collision, goal, stuck, timeout: the first that holds (sim.simulate docstring)."""
    if clr < 0.0:
        return COLLISION
    if goal_dist <= p["pure_pursuit.goal_radius_m"] and remaining <= (
            p["pure_pursuit.lookahead_m"] + p["pure_pursuit.goal_radius_m"]):
        return GOAL
    limit = p["navigator.follow_timeout_s"] if p["navigator.recovery"] == algorithms.code(
        "navigator.recovery", "boundary") else p["navigator.recovery_timeout_s"]
    if rec_run > limit or t - last_imp > p["navigator.stall_timeout_s"]:
        return STUCK
    if t >= p["sim.max_time_s"] - 1e-9:
        return TIMEOUT
    return RUNNING


def test_outcome_check_against_oracle():
    rng = np.random.default_rng(29)
    n = 3000
    keys = ("pure_pursuit.goal_radius_m", "pure_pursuit.lookahead_m",
            "navigator.recovery_timeout_s", "navigator.stall_timeout_s", "sim.max_time_s",
            "navigator.follow_timeout_s")
    p = {k: rng.uniform(0.5, 3.0, n) for k in keys}
    p["navigator.recovery"] = rng.integers(0, 2, n)  # rotate (0) | boundary (1): their limits
    p["sim.max_time_s"] = rng.uniform(5.0, 10.0, n)
    clr = rng.uniform(-0.2, 1.0, n)
    goal = rng.uniform(0.0, 4.0, n)
    remaining = rng.uniform(0.0, 6.0, n)
    rec_run = rng.uniform(0.0, 4.0, n)
    t = rng.choice([0.0, 4.0, 8.0, 10.0], n)
    last_imp = rng.uniform(0.0, 8.0, n)
    t[:4] = p["sim.max_time_s"][:4]  # exactly at the timeout
    clr[:4] = 1.0
    goal[:4] = 10.0
    rec_run[:4] = 0.0
    last_imp[:4] = t[:4]
    fp = param_matrix(p, n)
    codes = np.zeros(n, dtype=np.int64)
    for i in range(n):
        want = oracle_outcome(clr[i], goal[i], remaining[i], rec_run[i], t[i], last_imp[i],
                              {k: a[i] for k, a in p.items()})
        codes[i] = want
        assert outcome_code(clr[i], goal[i], remaining[i], rec_run[i], t[i], last_imp[i],
                            fp[i]) == want
    for tv in np.unique(t):  # vectorised over the lanes at one time (the loop's t is a scalar)
        at = np.flatnonzero(t == tv)
        q = {k: a[at] for k, a in p.items()}
        ws = WorkingSet(lanes=at, p=q, path=None, world=None, seeds=None, grid=None,
                        window_m=None, goal_x=None, goal_y=None,
                        near_end_m=q["pure_pursuit.lookahead_m"] + q["pure_pursuit.goal_radius_m"],
                        t_end_s=q["sim.max_time_s"] - 1e-9)
        got = outcome_codes(clr[at], goal[at], remaining[at], rec_run[at], tv, last_imp[at], ws)
        np.testing.assert_array_equal(got, codes[at])
    assert set(codes) == {COLLISION, GOAL, STUCK, TIMEOUT, RUNNING}
