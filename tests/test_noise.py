"""Tests for the counter-based random numbers in purevfh.sim.noise."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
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
        noise.paired_normal(_seeds(2**64 - 1), 2**40, np.arange(-3, 8), 5)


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
    for fn in (noise.uniform01, noise.normal, noise.paired_normal):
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


def _ref_hash(seed: int, step: int, index: int, key: int) -> int:
    h = _ref_mix((seed + (key + 1) * G) & MASK)
    h = _ref_mix((h + ((step & MASK) + 1) * G) & MASK)
    return _ref_mix((h + ((index & MASK) + 1) * G) & MASK)


def test_paired_normal_is_box_muller_of_the_documented_uniforms():
    """Python ints for the documented hashes, math.log/cos/sin for Box-Muller: the polynomial
    logarithm and cosine agree to a few ulp. |z| < 8.6 (r <= sqrt(106 ln 2)), and the test's
    own theta = 2 pi w 2**-55 is rounded (~4e-16 rad), so 1e-14 bounds ~10 ulp of z."""
    for seed in (0, 7, 2**64 - 1):
        for step in (0, 5, -1):
            idx = np.arange(-2, 40)
            got = noise.paired_normal(_seeds(seed), step, idx, 1)[0]
            for i, g in zip(idx, got, strict=True):
                j = (int(i) & MASK) >> 1
                k = (_ref_hash(seed, step, j, (1 << 2) | 1) >> 11) + 1
                w = _ref_hash(seed, step, j, (1 << 2) | 2) >> 9
                r = math.sqrt(-2.0 * math.log(k * 2.0**-53))
                theta = 2.0 * math.pi * (w * 2.0**-55)
                want = r * (math.sin(theta) if int(i) & 1 else math.cos(theta))
                assert g == pytest.approx(want, abs=1e-14), (seed, step, int(i))


def test_log_unit_and_cos_turn_at_their_edges():
    # ln(k 2**-53) at the ends (k = 1: -53 ln 2; k = 2**53: 0), around sqrt 2 (the halving)
    # and powers of 2; math.log is correctly rounded to < 1 ulp, the polynomial to a few ulp
    # of |ln u| <= 36.8 (4 ulp of 36.8 is 2.8e-14)
    s2 = int(math.sqrt(2.0) * 2**52)
    ks = [1, 2, 3, 2**26, 2**52 - 1, 2**52, 2**52 + 1, s2 - 1, s2, s2 + 1, 2**53 - 1, 2**53]
    got = noise.log_unit(np.array(ks, dtype=np.uint64))
    for k, g in zip(ks, got, strict=True):
        assert g == pytest.approx(math.log(k * 2.0**-53), rel=4e-16, abs=3e-16), k
    assert got[-1] == 0.0  # u = 1: r = 0 exactly, no NaN from a rounding above 0
    # cos(2 pi w 2**-55 - q pi/2) around the quadrant edges (w = m 2**53 +- 2**52 are the
    # octant switches of phi): exact values at the quarter turns, 1e-15 elsewhere
    ws = [0, 1, 2**52 - 1, 2**52, 2**53, 2**54, 3 * 2**53, 3 * 2**53 + 2**52, 2**55 - 1]
    for q in (0, 1):
        got = noise.cos_turn(np.array(ws, dtype=np.uint64), np.full(len(ws), q, dtype=np.uint64))
        for w, g in zip(ws, got, strict=True):
            want = math.cos(2.0 * math.pi * (w * 2.0**-55) - q * math.pi / 2)
            assert g == pytest.approx(want, abs=1e-15), (w, q)
    quarter = noise.cos_turn(np.array([0, 2**53, 2**54, 3 * 2**53], dtype=np.uint64),
                             np.zeros(4, dtype=np.uint64))
    assert quarter.tolist() == [1.0, 0.0, -1.0, 0.0]  # phi = 0: cos 0 = 1 and sin 0 = 0 exactly


def _normal_cdf(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))


def test_paired_normal_distribution():
    # 1e5 draws (50 lanes x 2000 beams: 5e4 pairs). Kolmogorov-Smirnov: for n draws of a true
    # normal, P(sqrt(n) D > 1.95) = 0.001 (the Kolmogorov distribution), so D < 1.95/sqrt(n);
    # moments in 5-sigma bands as test_normal_moments (the numbers are deterministic: the test
    # either always passes or reveals a real bias).
    z = noise.paired_normal(np.arange(50, dtype=np.uint64), 3, np.arange(2000), 1)
    x = np.sort(z.ravel())
    n = x.size
    cdf = _normal_cdf(x)
    d = max(np.max(np.arange(1, n + 1) / n - cdf), np.max(cdf - np.arange(n) / n))
    assert d < 1.95 / math.sqrt(n)
    assert abs(z.mean()) < 5.0 / math.sqrt(n)
    assert abs(z.std() - 1.0) < 5.0 / math.sqrt(2.0 * n)
    # the two outputs of a pair: uncorrelated, and z0^2 + z1^2 = -2 ln u is exponential with
    # mean 2 and std 2 (chi-square, 2 degrees of freedom)
    even, odd = z[:, 0::2].ravel(), z[:, 1::2].ravel()
    m = even.size
    assert abs(np.corrcoef(even, odd)[0, 1]) < 5.0 / math.sqrt(m)
    assert abs(np.mean(even**2 + odd**2) - 2.0) < 5.0 * 2.0 / math.sqrt(m)
    # and the pairs' uniforms are independent of the dropout stream's (stream 2)
    u = noise.uniform01(np.arange(50, dtype=np.uint64), 3, np.arange(2000), 2).ravel()
    assert abs(np.corrcoef(u, z.ravel())[0, 1]) < 5.0 / math.sqrt(n)
