"""Tests for the batched lidar in purevfh.sim.sense.lidar."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.sim import geometry, noise
from purevfh.sim.sense import lidar

BOX = np.array([[0.0, 0.0, 10.0, 10.0]])


def _lanes(n, v):
    return np.full(n, float(v))


def _tile(a, n):
    return np.repeat(a, n, axis=0)


def _empty(k, n=1):
    return np.zeros((n, 0, k))


def test_beam_angles_full_circle():
    a = lidar.beam_angles(8, 2 * math.pi)
    np.testing.assert_allclose(a, -math.pi + 2 * math.pi * np.arange(8) / 8)
    assert a[0] == -math.pi and a[-1] < math.pi
    assert np.array_equal(lidar.beam_angles(8, 2 * math.pi - 1e-10), a)


def test_beam_angles_partial_fov():
    a = lidar.beam_angles(5, math.pi)
    np.testing.assert_allclose(a, [-math.pi / 2, -math.pi / 4, 0, math.pi / 4, math.pi / 2])
    assert lidar.beam_angles(1, 1.0).shape == (1,)
    with pytest.raises(ValueError):
        lidar.beam_angles(0, 1.0)


def test_scan_empty_box_robot_frame():
    # robot at the centre heading +y: the forward beam (rel 0) points up, rel +pi/2 to the left
    rel = np.array([0.0, math.pi / 2, -math.pi / 2])
    r = lidar.scan([5.0], [3.0], [math.pi / 2], rel, [20.0], BOX, _empty(3), _empty(5), _empty(4))
    np.testing.assert_allclose(r, [[7.0, 5.0, 5.0]], rtol=1e-12)


def test_scan_clips_to_range_max_and_no_hit_reads_range_max():
    rel = lidar.beam_angles(16, 2 * math.pi)
    r = lidar.scan([5.0], [5.0], [0.0], rel, [3.0], BOX, None, None, None)
    assert np.array_equal(r, np.full((1, 16), 3.0))
    # no bounds and no obstacles: every beam is "no return"
    r = lidar.scan([5.0], [5.0], [0.0], rel, [3.0], None, _empty(3), None, None)
    assert np.array_equal(r, np.full((1, 16), 3.0))


def test_scan_inside_obstacle_reads_zero():
    circ = np.array([[[5.0, 5.0, 1.0]]])
    r = lidar.scan([5.2], [5.0], [0.3], np.zeros(4), [8.0], BOX, circ, None, None)
    assert np.array_equal(r, np.zeros((1, 4)))


def test_dynamic_obstacles_as_extra_circles():
    static = np.array([[[8.0, 5.0, 0.5]]])
    dynamic = np.array([[[6.0, 5.0, 0.5]]])
    both = np.concatenate([static, dynamic], axis=1)
    args = ([2.0], [5.0], [0.0], np.zeros(1), [20.0], BOX)
    assert lidar.scan(*args, static, None, None)[0, 0] == pytest.approx(5.5)
    assert lidar.scan(*args, both, None, None)[0, 0] == pytest.approx(3.5)


def test_no_random_numbers_without_noise(monkeypatch):
    def boom(*_a, **_k):
        raise AssertionError("random numbers were computed")

    monkeypatch.setattr(noise, "normal", boom)
    monkeypatch.setattr(noise, "uniform01", boom)
    rel = lidar.beam_angles(8, 2 * math.pi)
    args = ([5.0, 4.0], [5.0, 5.0], [0.0, 1.0], rel, [4.5, 9.0], _tile(BOX, 2), None, None, None)
    clean = lidar.scan(*args)
    assert np.array_equal(clean, lidar.scan(*args, noise_std_m=[0.0, 0.0], dropout_prob=0.0))
    assert np.array_equal(clean, lidar.scan(*args, noise_std_m=None, dropout_prob=None))


def test_seed_required_with_noise():
    with pytest.raises(ValueError, match="seed"):
        lidar.scan([5.0], [5.0], [0.0], np.zeros(2), [9.0], BOX, None, None, None, [0.1])


def test_noise_only_on_hits_and_deterministic():
    rel = lidar.beam_angles(64, 2 * math.pi)
    n = 3
    args = (_lanes(n, 2.0), _lanes(n, 5.0), _lanes(n, 0.0), rel, _lanes(n, 6.0), _tile(BOX, n))
    clean = lidar.scan(*args, None, None, None)
    seed = np.array([1, 2, 3], dtype=np.uint64)
    noisy = lidar.scan(*args, None, None, None, noise_std_m=_lanes(n, 0.05), seed=seed, step=7)
    again = lidar.scan(*args, None, None, None, noise_std_m=_lanes(n, 0.05), seed=seed, step=7)
    other_step = lidar.scan(*args, None, None, None, noise_std_m=_lanes(n, 0.05), seed=seed, step=8)
    assert np.array_equal(noisy, again)
    hit = clean < 6.0
    assert hit.any() and (~hit).any()
    assert np.array_equal(noisy[~hit], clean[~hit])  # no-return beams are untouched
    assert np.all(noisy[hit] != clean[hit])
    assert not np.array_equal(noisy, other_step)
    assert not np.array_equal(noisy[0], noisy[1])  # different lane seeds, different noise
    # the noise is exactly std * paired_normal(seed, step, beam, STREAM_RANGE_NOISE) (model
    # version 5: beams 2j, 2j + 1 share a Box-Muller pair), then clipped
    z = noise.paired_normal(seed, 7, np.arange(rel.size), lidar.STREAM_RANGE_NOISE)
    want = np.where(hit, np.clip(clean + 0.05 * z, 0.0, 6.0), clean)
    assert np.array_equal(noisy, want)


def test_dropout():
    rel = lidar.beam_angles(500, 2 * math.pi)
    args = ([5.0], [5.0], [0.0], rel, [20.0], BOX, None, None, None)
    seed = np.array([9], dtype=np.uint64)
    clean = lidar.scan(*args)
    assert np.array_equal(lidar.scan(*args, dropout_prob=[1.0], seed=seed), np.full((1, 500), 20.0))
    r = lidar.scan(*args, dropout_prob=[0.2], seed=seed, step=3)
    dropped = r == 20.0
    assert np.array_equal(r[~dropped], clean[~dropped])
    # binomial(500, 0.2): mean 100, std ~8.9; 5-sigma band (deterministic numbers, not flaky)
    assert abs(dropped.sum() - 100) < 5 * math.sqrt(500 * 0.2 * 0.8)
    u = noise.uniform01(seed, 3, np.arange(500), lidar.STREAM_DROPOUT)
    assert np.array_equal(dropped, u < 0.2)


def test_noise_statistics():
    # a far wall with many lanes: the added noise should have mean ~0 and the requested std
    n, b = 200, 100
    rel = np.linspace(-0.1, 0.1, b)
    args = (_lanes(n, 1.0), _lanes(n, 5.0), _lanes(n, 0.0), rel, _lanes(n, 20.0), _tile(BOX, n))
    clean = lidar.scan(*args, None, None, None)
    seed = np.arange(n, dtype=np.uint64)
    noisy = lidar.scan(*args, None, None, None, noise_std_m=_lanes(n, 0.1), seed=seed)
    e = (noisy - clean) / 0.1
    assert abs(e.mean()) < 5 / math.sqrt(e.size)
    assert abs(e.std() - 1) < 5 / math.sqrt(2 * e.size)


def _random_scene(rng, n, m):
    bounds = np.tile([-8.0, -8.0, 8.0, 8.0], (n, 1))
    circles = np.stack(
        [rng.uniform(-8, 8, (n, m)), rng.uniform(-8, 8, (n, m)), rng.uniform(0.1, 1.5, (n, m))],
        -1,
    )
    rects = np.stack(
        [
            rng.uniform(-8, 8, (n, m)),
            rng.uniform(-8, 8, (n, m)),
            rng.uniform(0.1, 1.5, (n, m)),
            rng.uniform(0.1, 1.5, (n, m)),
            rng.uniform(-math.pi, math.pi, (n, m)),
        ],
        -1,
    )
    segments = rng.uniform(-8, 8, (n, m, 4))
    return bounds, circles, rects, segments


scan_args = dict(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 6),
    m=st.integers(0, 4),
    beams=st.integers(1, 40),
    fov=st.floats(0.1, 2 * math.pi),
    with_noise=st.booleans(),
)


def _scan_inputs(seed, n, m, beams, fov, with_noise):
    rng = np.random.default_rng(seed)
    scene = _random_scene(rng, n, m)
    x = rng.uniform(-9, 9, n)  # some origins outside the box or inside obstacles
    y = rng.uniform(-9, 9, n)
    th = rng.uniform(-math.pi, math.pi, n)
    rmax = rng.uniform(0.5, 25, n)
    kw = {}
    if with_noise:
        kw = dict(
            noise_std_m=rng.uniform(0, 0.5, n),
            dropout_prob=rng.uniform(0, 0.5, n),
            seed=rng.integers(0, 2**63, n).astype(np.uint64),
            step=int(rng.integers(0, 10_000)),
        )
    return (x, y, th, lidar.beam_angles(beams, fov), rmax, *scene), kw


@settings(max_examples=60, deadline=None)
@given(**scan_args)
def test_ranges_within_limits(seed, n, m, beams, fov, with_noise):
    args, kw = _scan_inputs(seed, n, m, beams, fov, with_noise)
    r = lidar.scan(*args, **kw)
    rmax = args[4]
    assert r.shape == (n, beams)
    assert np.all(np.isfinite(r))
    assert np.all((r >= 0) & (r <= rmax[:, None]))


@settings(max_examples=50, deadline=None)
@given(**scan_args)
def test_noiseless_hit_points_on_surface(seed, n, m, beams, fov, with_noise):
    args, _ = _scan_inputs(seed, n, m, beams, fov, False)
    x, y, th, rel, rmax, bounds, circles, rects, segments = args
    r = lidar.scan(*args)
    ang = th[:, None] + rel[None, :]
    hx = (x[:, None] + r * np.cos(ang)).ravel()
    hy = (y[:, None] + r * np.sin(ang)).ravel()
    rep = [np.repeat(a, beams, axis=0) for a in (bounds, circles, rects, segments)]
    clr = geometry.clearance_all(hx, hy, *rep).reshape(n, beams)
    start = geometry.clearance_all(x, y, bounds, circles, rects, segments)
    hit = (r < rmax[:, None]) & (start[:, None] > 0)
    assert np.all(np.abs(clr[hit]) <= 1e-9 * 20)
    # beams reading range_max had free space all the way to range_max
    free = (r == rmax[:, None]) & (start[:, None] > 0)
    assert np.all(clr[free] >= -1e-9 * 20)


@settings(max_examples=50, deadline=None)
@given(**scan_args)
def test_batch_equals_single_lanes(seed, n, m, beams, fov, with_noise):
    args, kw = _scan_inputs(seed, n, m, beams, fov, with_noise)
    batch = lidar.scan(*args, **kw)
    rel = args[3]
    for i in range(n):
        s = slice(i, i + 1)
        one_args = [a if a is rel else a[s] for a in args]
        one_kw = {k: (v[s] if isinstance(v, np.ndarray) else v) for k, v in kw.items()}
        assert np.array_equal(batch[i], lidar.scan(*one_args, **one_kw)[0])
