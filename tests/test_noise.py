"""Tests for the counter-based random numbers in purevfh.sim.noise."""

from __future__ import annotations

import math
import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.sim import noise

MASK = (1 << 64) - 1
G = 0x9E3779B97F4A7C15


def _ref_mix(z: int) -> int:
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def _ref_uniform(seed: int, step: int, index: int, stream: int, sub: int = 0) -> float:
    """Pure-Python reference of the algorithm documented in noise.py."""
    key = ((stream << 2) | sub) & MASK
    h = _ref_mix((seed + (key + 1) * G) & MASK)
    h = _ref_mix((h + ((step & MASK) + 1) * G) & MASK)
    h = _ref_mix((h + ((index & MASK) + 1) * G) & MASK)
    return (h >> 11) * 2.0**-53


def _seeds(*vals: int) -> np.ndarray:
    return np.array(vals, dtype=np.uint64)


def test_shape_and_range():
    u = noise.uniform01(_seeds(1, 2, 3), 7, np.arange(5), 0)
    assert u.shape == (3, 5)
    assert u.dtype == np.float64
    assert np.all((u >= 0.0) & (u < 1.0))


def test_deterministic():
    seed = _seeds(11, 12, 2**64 - 1)
    idx = np.arange(16)
    assert np.array_equal(noise.uniform01(seed, 3, idx, 1), noise.uniform01(seed, 3, idx, 1))
    assert np.array_equal(noise.normal(seed, 3, idx, 1), noise.normal(seed, 3, idx, 1))


def test_different_keys_differ():
    idx = np.arange(64)
    base = noise.uniform01(_seeds(5), 0, idx, 0)
    assert not np.any(base == noise.uniform01(_seeds(6), 0, idx, 0))
    assert not np.any(base == noise.uniform01(_seeds(5), 1, idx, 0))
    assert not np.any(base == noise.uniform01(_seeds(5), 0, idx, 1))
    assert len(np.unique(base)) == base.size  # different beam indices differ too


def test_matches_pure_python_reference():
    """The documented hash, re-implemented with Python ints, is what the compiled kernels copy."""
    seeds = [0, 1, 42, 2**63 + 17, 2**64 - 1]
    idx = np.array([0, 1, 5, 1000, -1])
    for step in (0, 1, 123456, -3):
        for stream in (0, 1, 2, 7):
            got = noise.uniform01(np.array(seeds, dtype=np.uint64), step, idx, stream)
            want = [[_ref_uniform(s, step, int(i), stream) for i in idx] for s in seeds]
            assert np.array_equal(got, np.array(want))


def test_normal_matches_box_muller_reference():
    seed, step, idx, stream = 99, 4, np.arange(6), 3
    got = noise.normal(_seeds(seed), step, idx, stream)[0]
    for i, g in zip(idx, got, strict=True):
        u1 = _ref_uniform(seed, step, int(i), stream, sub=1)
        u2 = _ref_uniform(seed, step, int(i), stream, sub=2)
        assert g == math.sqrt(-2.0 * math.log1p(-u1)) * math.cos(2.0 * math.pi * u2)


def test_top_53_bits():
    u = noise.uniform01(_seeds(*range(10)), 0, np.arange(100), 0)
    scaled = u * 2.0**53
    assert np.array_equal(scaled, np.floor(scaled))


def test_no_overflow_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        noise.uniform01(_seeds(2**64 - 1), 2**40, np.arange(8), 5)
        noise.normal(_seeds(2**64 - 1), 2**40, np.arange(8), 5)


def test_uniform_mean():
    # 1e5 samples; the sample mean has std 1/sqrt(12 n) ~ 9.1e-4. A 5-sigma band has a false
    # failure probability ~6e-7 for a truly uniform source, and the numbers are deterministic, so
    # the test is not flaky: it either always passes or reveals a real bias.
    n_lanes, n_beams = 100, 1000
    u = noise.uniform01(np.arange(n_lanes, dtype=np.uint64), 0, np.arange(n_beams), 0)
    n = u.size
    assert abs(u.mean() - 0.5) < 5.0 / math.sqrt(12.0 * n)
    assert abs(u.var() - 1.0 / 12.0) < 5.0 * math.sqrt(1.0 / 180.0 / n)  # var of (u-1/2)^2


def test_normal_moments():
    # mean has std 1/sqrt(n); sample std has std ~ 1/sqrt(2 n); 5-sigma bands (see above).
    z = noise.normal(np.arange(100, dtype=np.uint64), 0, np.arange(1000), 1)
    n = z.size
    assert abs(z.mean()) < 5.0 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 5.0 / math.sqrt(2.0 * n)
    # tail sanity: P(|z| > 2) = 0.0455
    frac = np.mean(np.abs(z) > 2.0)
    p = 0.04550026
    assert abs(frac - p) < 5.0 * math.sqrt(p * (1 - p) / n)


def test_uniform_and_normal_streams_uncorrelated():
    seed = np.arange(50, dtype=np.uint64)
    idx = np.arange(2000)
    u = noise.uniform01(seed, 0, idx, 1).ravel()
    z = noise.normal(seed, 0, idx, 1).ravel()
    r = np.corrcoef(u, z)[0, 1]
    assert abs(r) < 5.0 / math.sqrt(u.size)


@settings(max_examples=60, deadline=None)
@given(
    seeds=st.lists(st.integers(0, 2**64 - 1), min_size=1, max_size=8),
    lane=st.data(),
    step=st.integers(0, 10**9),
    stream=st.integers(0, 1000),
)
def test_batch_independent(seeds, lane, step, stream):
    idx = np.arange(13)
    batch_seed = np.array(seeds, dtype=np.uint64)
    i = lane.draw(st.integers(0, len(seeds) - 1))
    for fn in (noise.uniform01, noise.normal):
        batch = fn(batch_seed, step, idx, stream)
        alone = fn(batch_seed[i : i + 1], step, idx, stream)
        assert np.array_equal(batch[i], alone[0])
        perm = np.random.default_rng(0).permutation(len(seeds))
        permuted = fn(batch_seed[perm], step, idx, stream)
        assert np.array_equal(permuted, batch[perm])


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**64 - 1),
    step=st.integers(-(2**31), 2**31),
    index=st.integers(0, 10**6),
    stream=st.integers(0, 2**20),
)
def test_reference_property(seed, step, index, stream):
    u = noise.uniform01(_seeds(seed), step, np.array([index]), stream)[0, 0]
    assert 0.0 <= u < 1.0
    assert u == _ref_uniform(seed, step, index, stream)
