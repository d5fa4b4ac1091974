"""Property tests: the numba VFH histogram and window sums (purevfh.kernels.avoid.vfh) equal the
NumPy reference (purevfh.sim.avoid.vfh) bit for bit on random scans and histograms.

The kernels count returns on a per-lane window table and write the window sums into a
padding buffer, but keep the reference's summation orders (cells in order of first return, the
binary order of window_sums), so every bit must be equal, compared as uint64 (which also tells
+0.0 from -0.0); a change to either order or to the counts fails here. The cases
hypothesis draws include empty scans, a single return, arcs of equal ranges (many beams per
cell), the 720-beam BARN sensor with beam-spacing weights, histograms with one nonzero sector
at 0 or S - 1 (windows wrapping around the circle), -0.0 and tiny entries, and windows wider
than the circle.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.kernels.avoid import vfh as kvfh
from purevfh.kernels.pack import _tables
from purevfh.sim.avoid import vfh
from purevfh.sim.sense import lidar


def bits(x: np.ndarray) -> np.ndarray:
    """The float64 values as their bit patterns (bit-for-bit comparison)."""
    return np.ascontiguousarray(x, dtype=np.float64).view(np.uint64)


def kernel_histogram(r, ang, rmax, a, dmax, cs, S, wgt):
    """The kernels' histograms (N, S) as the time loop computes them (histogram_batch)."""
    lane_tab, td, ts, te = _tables(cs, dmax, S)
    out = np.full((r.shape[0], S), np.nan)
    kvfh.histogram_batch(r, np.cos(ang), np.sin(ang), rmax, a, dmax, cs, S, td, ts, te,
                         lane_tab, 256, out, wgt)
    return out


@st.composite
def scans(draw):
    """A batch of scans: a beam count (the report's 180, BARN's 720, odd ones), a field of
    view, ranges of one kind per lane (no return, one return, an arc of equal ranges, random,
    returns near range_max and d_max) and per-lane VFH parameters."""
    nb = draw(st.sampled_from([1, 2, 7, 180, 720]))
    fov = draw(st.sampled_from([360.0, 270.0]))
    n = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    rmax = np.full(n, draw(st.sampled_from([2.0, 6.0, 30.0])))
    r = np.empty((n, nb))
    for i in range(n):
        kind = draw(st.sampled_from(["none", "single", "arc", "random", "near"]))
        r[i] = rmax[i]  # no return
        if kind == "single":
            r[i, draw(st.integers(0, nb - 1))] = rng.uniform(0.0, rmax[i])
        elif kind == "arc":  # consecutive beams on one cell or a few
            b0 = int(rng.integers(0, nb))
            r[i, b0:b0 + int(rng.integers(1, 60))] = rng.uniform(0.05, 1.5)
        elif kind == "random":
            r[i] = rng.uniform(0.0, 1.2 * rmax[i], nb)
        elif kind == "near":  # returns about d_max and range_max
            r[i] = rng.choice([rmax[i] - 1e-12, 2.0, 2.0 - 1e-9, 6.0, 0.0], nb)
    if nb > 2 and n > 1:
        r[1, 1] = np.nan
    a = rng.uniform(1.0, 10.0, n)
    dmax = np.minimum(rng.choice([1.0, 2.0, 6.0], n), 2.0 * rmax)
    cs = rng.choice([0.1, 0.07, 0.25], n)
    spacing_weight = draw(st.booleans())
    return nb, math.radians(fov), r, rmax, a, dmax, cs, spacing_weight


@settings(max_examples=30, deadline=None)
@given(scans(), st.sampled_from([180, 90, 37]))
def test_histogram_kernel_equals_the_reference_bit_for_bit(scan, S):
    nb, fov, r, rmax, a, dmax, cs, spacing_weight = scan
    ang = lidar.beam_angles(nb, fov)
    wgt = vfh.return_weight(nb, math.degrees(fov), np.full(r.shape[0], spacing_weight))
    ref = vfh.certainty_histogram(r, ang, rmax, a, dmax, cs, S, wgt)
    got = kernel_histogram(r, ang, rmax, a, dmax, cs, S, wgt)
    np.testing.assert_array_equal(bits(got), bits(ref))


@st.composite
def histograms(draw):
    """Histograms (N, S) and half-widths: all zero, one nonzero sector (often at 0 or S - 1,
    whose windows wrap around the circle), sparse, dense, with -0.0 and tiny entries; windows
    from 0 to wider than the circle."""
    S = draw(st.sampled_from([5, 36, 37, 180, 181, 360]))
    n = draw(st.integers(1, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    h = np.zeros((n, S))
    for i in range(n):
        kind = draw(st.sampled_from(["zero", "one", "edge", "sparse", "dense", "signed"]))
        if kind == "one":
            h[i, rng.integers(0, S)] = rng.uniform(0.0, 50.0)
        elif kind == "edge":
            h[i, draw(st.sampled_from([0, S - 1]))] = rng.uniform(0.0, 50.0)
        elif kind == "sparse":
            h[i] = rng.uniform(0, 50, S) * (rng.random(S) < 0.05)
        elif kind == "dense":
            h[i] = rng.uniform(0, 50, S)
        elif kind == "signed":  # -0.0, a tiny negative weight (a - b d at d = d_max), tiny ones
            h[i] = rng.choice([0.0, -0.0, -1e-15, 5e-324, 3.0], S)
    w = np.array([draw(st.integers(0, 2 * S + 3)) for _ in range(n)], dtype=np.int64)
    return h, w


@settings(max_examples=40, deadline=None)
@given(histograms())
def test_smoothing_kernels_equal_the_reference_bit_for_bit(hw):
    """smooth_batch against vfh.smooth_histogram; the time loop's own path (the histogram in
    the middle of the padding buffer, wrap_pad, window_sums on scratch full of NaN) against
    vfh.window_sums; free_batch against vfh.free_sectors."""
    h, w = hw
    n, S = h.shape
    out = np.full_like(h, np.nan)
    kvfh.smooth_batch(h, w, out)
    np.testing.assert_array_equal(bits(out), bits(vfh.smooth_histogram(h, w)))
    ref = vfh.window_sums(h, w)
    hp, pa, pb, acc = kvfh.vfh_scratch(S, w)
    for i in range(n):
        for buf in (hp, pa, pb, acc):
            buf[:] = np.nan
        if w[i] <= S:  # as kernels.avoid.avoidance.avoid: h written into hp[w:w + S]
            hp[w[i]:w[i] + S] = h[i]
            kvfh.wrap_pad(hp, S, w[i])
        else:
            kvfh.pad_circular(h[i], w[i], hp)
        kvfh.window_sums(hp, S, w[i], pa, pb, acc)
        np.testing.assert_array_equal(bits(acc[:S]), bits(ref[i]))
    thr = np.full(n, 2.0)
    free = np.zeros((n, S), np.uint8)
    kvfh.free_batch(h, w, thr, free)
    np.testing.assert_array_equal(free.astype(bool), vfh.free_sectors(ref, w, thr))
