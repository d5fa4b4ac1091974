"""Predictive avoidance (purevfh.sim.track.prediction, purevfh.kernels.track.prediction) on
hand geometry, both engines; the mover generator's timing (purevfh.worlds.movers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.kernels.track import prediction as kpred
from purevfh.sim.track import prediction
from purevfh.sim.world import make_worlds, mover_circles
from purevfh.worlds import movers

ANGLES = np.array([0.0, math.pi / 2])  # two beams: ahead and to the left


def one(a):
    return np.array([a], dtype=np.float64)


def swept(px, py, vx, vy, r, horizon):
    """Both engines' swept-disc scan of a robot at the origin, heading 0, 6 m free ranges."""
    ref = prediction.sweep_into(np.full((1, 2), 6.0), one(0), one(0), one(0), ANGLES,
                                np.array([[[px, py]]]), np.array([[[vx, vy]]]), np.array([[r]]),
                                np.array([[True]]), one(horizon))[0]
    fast = np.full(2, 6.0)
    kpred.sweep_disc(fast, 2, 0.0, 0.0, 0.0, ANGLES, px, py, vx, vy, r, horizon)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12)
    return ref


def vo(px, py, vx, vy, reach, horizon, speed):
    """Both engines' velocity-obstacle scan (robot at the origin, heading 0)."""
    ref = prediction.vo_into(np.full((1, 2), 6.0), one(0), one(0), one(0), ANGLES,
                             np.array([[[px, py]]]), np.array([[[vx, vy]]]),
                             np.array([[reach]]), np.array([[True]]), one(horizon),
                             one(speed))[0]
    fast = np.full(2, 6.0)
    kpred.vo_disc(fast, 2, 0.0, 0.0, 0.0, ANGLES, px, py, vx, vy, reach, horizon, speed)
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-12)
    return ref


def test_a_swept_disc_shortens_the_beams_it_crosses():
    # a still disc 3 m ahead, r 0.3: the beam ahead meets it at 2.7 m; the left beam misses
    assert swept(3.0, 0.0, 0.0, 0.0, 0.3, 2.0) == pytest.approx([2.7, 6.0])
    # coming at 0.5 m/s over 2 s: the nearest disc is at 2 m, so 1.7 m
    assert swept(3.0, 0.0, -0.5, 0.0, 0.3, 2.0) == pytest.approx([1.7, 6.0])
    # crossing from the right toward the left beam: the swept path (3, -1) .. (3, 1) covers
    # the beam ahead (2.7 m at its disc on the axis, k = 4 of 8) and not the left beam
    assert swept(3.0, -1.0, 0.0, 1.0, 0.3, 2.0) == pytest.approx([2.7, 6.0])
    # a disc around the robot is skipped: nothing shortened
    assert swept(0.1, 0.0, 0.0, 0.0, 0.3, 2.0) == pytest.approx([6.0, 6.0])


def test_the_velocity_obstacle_reads_speed_times_time_to_collision():
    # head-on: 4 m apart, closing at 0.5 + 0.5 m/s, reach 0.5 m: contact at tau = 3.5 s, so the
    # beam ahead reads 0.5 m/s x 3.5 s = 1.75 m (horizon 4 s); the left beam: relative velocity
    # (-0.5, -0.5) from (4, 0) never comes within 0.5 m (closest 2.83 m)
    assert vo(4.0, 0.0, -0.5, 0.0, 0.5, 4.0, 0.5) == pytest.approx([1.75, 6.0])
    # the same beyond a 3 s horizon: unchanged
    assert vo(4.0, 0.0, -0.5, 0.0, 0.5, 3.0, 0.5) == pytest.approx([6.0, 6.0])
    # a crosser from (2, -2) at (0, 1) m/s, the robot at 1 m/s ahead: w + g tau = (2 - tau,
    # -2 + tau), |.| = sqrt(2) |2 - tau| = 0.5 at tau = 2 - 0.5 / sqrt(2); distance 1 x tau
    tau = 2.0 - 0.5 / math.sqrt(2.0)
    assert vo(2.0, -2.0, 0.0, 1.0, 0.5, 3.0, 1.0)[0] == pytest.approx(tau)
    # an object moving away faster than the robot: never met
    assert vo(2.0, 0.0, 1.5, 0.0, 0.5, 3.0, 1.0) == pytest.approx([6.0, 6.0])


def _layout(gen):
    return {"bounds": [-20, -20, 20, 20], "movers": movers.generate_movers(
        gen, [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]], seed=3)}


@pytest.mark.parametrize("kind,direction", [("crossers", None), ("head_on", (-1.0, 0.0)),
                                            ("overtaking", (1.0, 0.0))])
def test_a_generated_mover_meets_the_path_where_and_when_asked(kind, direction):
    """A mover asked to meet the path [(0, 0), (10, 0), (10, 10)] at arc length 5 m (the
    point (5, 0), direction +x) with the robot at 0.5 m/s and an offset of 0.5 s is at (5, 0)
    at t = 5 / 0.5 + 0.5 = 10.5 s and, 1 s later, 0.4 m (its speed) further along its
    direction: across the path (+-y) for a crosser, -x head-on, +x overtaking."""
    gen = {"kind": "movers", "crossers": 0, kind: 1, "speed_mps": 0.4, "radius_m": 0.25,
           "meet_at_m": 5.0, "robot_speed_mps": 0.5, "time_offset_s": 0.5, "span_m": 3.0}
    world = make_worlds([_layout(gen)])
    at = mover_circles(world, 10.5)[0, 0]
    assert at == pytest.approx([5.0, 0.0, 0.25], abs=1e-6)
    later = mover_circles(world, 11.5)[0, 0, :2] - at[:2]
    if direction is None:
        assert abs(later[0]) < 1e-6 and abs(abs(later[1]) - 0.4) < 1e-6
    else:
        assert later == pytest.approx(np.array(direction) * 0.4, abs=1e-6)


def test_generated_movers_follow_the_seed_and_keep_the_start_clear():
    """The same seed draws the same movers, another seed others; no mover starts within
    clearance_m + its radius of the path's start; speeds and radii lie in their ranges."""
    gen = {"kind": "movers", "crossers": 3, "head_on": 1, "overtaking": 1,
           "speed_mps": [0.2, 0.8], "radius_m": [0.2, 0.4], "meet_at_m": [0.0, 4.0]}
    wps = [[0.0, 0.0], [10.0, 0.0]]
    a, b = movers.generate_movers(gen, wps, 7), movers.generate_movers(gen, wps, 8)
    assert a == movers.generate_movers(gen, wps, 7) and a != b
    assert len(a) == 5 == movers.generated_count(gen)
    for m in a + b:
        x0, y0 = movers.start_position(m)
        assert math.hypot(x0, y0) >= 1.0 + m["radius"]
        assert 0.2 <= m["speed_mps"] <= 0.8 and 0.2 <= m["radius"] <= 0.4
