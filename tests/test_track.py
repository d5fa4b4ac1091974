"""Mover tracking (purevfh.sim.track.tracker, purevfh.kernels.track.tracker): constant-velocity
movers recovered, identities kept through a crossing, static obstacles without velocity, and
the compiled tracker equal to the reference on the same scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.kernels.track import tracker as ktracker
from purevfh.sim.sense import lidar
from purevfh.sim.track import tracker
from purevfh.sim.track.tracker import MAX_CLUSTERS, MAX_TRACKS

DT = 0.05
ANGLES = lidar.beam_angles(180, 2 * math.pi)  # the report's 180 beams over 360 deg
FAR = np.array([[-50.0, -50.0, 50.0, 50.0]])  # bounds beyond the 6 m range
PARAMS = {"sensor.range_max_m": np.array([6.0]), "track.jump_m": np.array([0.5]),
          "track.max_cluster_m": np.array([1.2]), "track.min_points": np.array([2]),
          "track.radius_m": np.array([0.3]), "track.gate_m": np.array([0.6]),
          "track.alpha": np.array([0.3]), "track.beta": np.array([0.05]),
          "track.max_misses": np.array([5])}


def scan_of(x, y, theta, circles):
    """The 180-beam scan of a robot at (x, y, theta) among circles [[x, y, r], ...]."""
    c = np.asarray(circles, dtype=np.float64).reshape(1, -1, 3)
    return lidar.scan(np.array([x]), np.array([y]), np.array([theta]), ANGLES, np.array([6.0]),
                      FAR, c, None, None)


def run(poses, movers, steps):
    """Track ``movers`` (functions t -> (x, y, r)) from the robot poses (functions t -> (x, y,
    theta)) for ``steps`` steps in both engines; returns the reference's states per step and
    the kernel's final (tf, ti)."""
    st = tracker.initial_tracks(1)
    tf = np.zeros((MAX_TRACKS, 4))
    ti = np.zeros((MAX_TRACKS + 1, 3), dtype=np.int64)
    z = np.zeros((MAX_CLUSTERS, 2))
    dist = np.zeros((MAX_TRACKS, MAX_CLUSTERS))
    pair = np.zeros(MAX_TRACKS, dtype=np.int64)
    used = np.zeros(MAX_CLUSTERS, dtype=bool)
    states = []
    for k in range(steps):
        t = k * DT
        x, y, th = poses(t)
        r = scan_of(x, y, th, [m(t) for m in movers])
        st = tracker.track_step(st, r, np.array([x]), np.array([y]), np.array([th]), ANGLES,
                                DT, PARAMS)
        nz = ktracker.clusters(r[0], r.shape[1], x, y, th, ANGLES, 6.0, 0.5, 1.2, 2, 0.3, z)
        ktracker.update(tf, ti, z, nz, DT, 0.6, 0.3, 0.05, 5, dist, pair, used)
        states.append(st)
    return states, tf, ti


def still(t):
    return 0.0, 0.0, 0.0


def moving(x0, y0, vx, vy, r=0.3):
    return lambda t: (x0 + vx * t, y0 + vy * t, r)


def live(st):
    """(position, velocity, id) of each live track of lane 0."""
    return [(st.pos[0, j], st.vel[0, j], int(st.ident[0, j]))
            for j in range(MAX_TRACKS) if st.hits[0, j] > 0]


def assert_kernel_equals(st, tf, ti):
    """The compiled tracker holds the reference's tracks: the same slots, hits, misses and
    ids, positions and velocities within 1e-9 (libm vs NumPy last bits only)."""
    np.testing.assert_array_equal(ti[:MAX_TRACKS, 0], st.hits[0])
    np.testing.assert_array_equal(ti[:MAX_TRACKS, 1], st.misses[0])
    np.testing.assert_array_equal(ti[:MAX_TRACKS, 2], st.ident[0])
    assert ti[MAX_TRACKS, 0] == st.next_id[0]
    np.testing.assert_allclose(tf[:, :2], st.pos[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(tf[:, 2:], st.vel[0], rtol=0, atol=1e-9)


@pytest.mark.parametrize("vx,vy", [(0.5, 0.0), (0.3, -0.4), (-0.8, 0.1), (0.0, 0.2), (0.2, 0.2)])
def test_a_constant_velocity_mover_is_recovered(vx, vy):
    """A 0.3 m mover 2.5-4 m from a still robot at 0.2-0.8 m/s: from N = 80 steps (4 s) on,
    its track's velocity averaged over 40 steps is within 0.03 m/s of the truth, each step's
    within 0.2 m/s, and its position within 0.08 m. Why: an alpha-beta filter has no
    steady-state lag at constant velocity, so what is left is the centroid's jitter as beams
    (2 deg, ~0.1 m at 3 m) enter and leave the disc (a few cm per step, correlated over the
    ~0.5 s a beam takes to cross a slow mover, which the filter passes into the velocity:
    measured 0.15 m/s at most at 0.2 m/s, 0.01 m/s at most averaged) plus the pi r / 4 centroid
    shift's error (a few cm)."""
    mover = moving(2.0, 2.0, vx, vy)
    states, tf, ti = run(still, [mover], 120)
    vel_sum = np.zeros(2)
    for k in range(80, 120):
        (pos, vel, _), = live(states[k])
        tx, ty, _ = mover(k * DT)
        assert math.hypot(vel[0] - vx, vel[1] - vy) < 0.2
        assert math.hypot(pos[0] - tx, pos[1] - ty) < 0.08
        vel_sum += vel
    mean = vel_sum / 40
    assert math.hypot(mean[0] - vx, mean[1] - vy) < 0.03
    assert_kernel_equals(states[-1], tf, ti)


def test_two_movers_crossing_each_other_keep_their_identities():
    """Two 0.2 m movers at 0.5 m/s on crossing lines (x = 1 and y = 3), at the crossing 1.5 s
    apart: their centres come 0.53 m close, within the 0.6 m gate of each other's track, seen
    from a robot at (3, 0). Each track stays on its mover, by its id, before and after.
    (Movers whose discs merge into one cluster, e.g. 0.35 m apart, are not kept apart: one
    track coasts, is dropped and re-created; docs/tracking.md.)"""
    PARAMS["track.radius_m"] = np.array([0.2])
    try:
        a = moving(-1.5, 3.0, 0.5, 0.0, 0.2)   # at (1, 3) at t = 5 s
        b = moving(1.0, -0.25, 0.0, 0.5, 0.2)  # at (1, 3) at t = 6.5 s
        st = tracker.initial_tracks(1)
        states = []
        for k in range(220):
            t = k * DT
            r = scan_of(3.0, 0.0, 0.0, [a(t), b(t)])
            st = tracker.track_step(st, r, np.array([3.0]), np.zeros(1), np.zeros(1), ANGLES,
                                    DT, PARAMS)
            states.append(st)
    finally:
        PARAMS["track.radius_m"] = np.array([0.3])

    def id_near(st, m, t):
        x, y, _ = m(t)
        near = [i for p, _, i in live(st) if math.hypot(p[0] - x, p[1] - y) < 0.3]
        assert len(near) == 1, (t, live(st))
        return near[0]

    closest = min(math.dist(a(k * DT)[:2], b(k * DT)[:2]) for k in range(220))
    assert closest == pytest.approx(0.53, abs=0.01)  # 0.75 / sqrt(2)
    before = [id_near(states[60], m, 60 * DT) for m in (a, b)]   # t = 3 s
    after = [id_near(states[219], m, 219 * DT) for m in (a, b)]  # t = 10.95 s
    assert before[0] != before[1]
    assert after == before


def test_a_static_obstacle_gets_no_velocity_while_the_robot_drives_by():
    """A static 0.3 m circle 1.5 m beside the line a robot drives at 0.5 m/s: from N = 40 steps
    on its track's speed stays below 0.1 m/s at every step and averages below 0.03 m/s, so it
    is never swept (track.min_speed_mps = 0.15); the centroid moves only with the viewing
    angle's change of the visible arc (within 0.1 m)."""
    states, tf, ti = run(lambda t: (-2.0 + 0.5 * t, 0.0, 0.0), [(lambda t: (0.0, 1.5, 0.3))],
                         160)
    speeds = []
    for st in states[40:]:
        (pos, vel, _), = live(st)
        speeds.append(math.hypot(*vel))
        assert math.hypot(pos[0], pos[1] - 1.5) < 0.1
    assert max(speeds) < 0.1 and np.mean(speeds) < 0.03
    assert_kernel_equals(states[-1], tf, ti)


def test_a_wall_is_no_measurement_and_stale_tracks_are_dropped():
    """A cluster wider than track.max_cluster_m (a wall 1 m away seen over ~90 deg) makes no
    track; a mover that leaves the range is dropped after track.max_misses = 5 coasting steps."""
    r = scan_of(0.0, 0.0, 0.0, [[0.0, -20.0, 19.0]])  # a huge circle's near face 1 m away
    z, valid = tracker.clusters(r, np.zeros(1), np.zeros(1), np.zeros(1), ANGLES,
                                *(PARAMS[k] for k in ("sensor.range_max_m", "track.jump_m",
                                                      "track.max_cluster_m", "track.min_points",
                                                      "track.radius_m")))
    assert not valid.any()
    gone = moving(5.0, 0.0, 4.0, 0.0)  # leaves the 6 m range after 0.25 s (5 steps)
    states, tf, ti = run(still, [gone], 20)
    seen = [k for k, st in enumerate(states) if live(st)]
    # out of range from step 5 (x = 6.0 - r... first no return at x - r >= 6), dropped 6
    # misses later
    assert seen and seen[-1] - seen[0] < 12 and not live(states[-1])
    assert_kernel_equals(states[-1], tf, ti)
