"""Capture in the compiled engine (purevfh.kernels.capture) against the reference's capture.

The reference (``simulate_reference(batch, capture=True)``) defines what a recording's per-step
arrays hold (interface.CAPTURE_FIELDS): step k's scan, smoothed histogram, valley, lookahead
point and movers, held after a lane's end step. The kernel captures the values its loop already
computed, and its stages equal the reference's bit for bit on identical inputs except the scan
ranges (libm vs NumPy trig in the heading, within 1e-12 m, tests/test_kernels.py); stored as
float32 such a last-bit difference almost never survives the rounding, so on these worlds the
captured arrays are required to be identical (they are on this machine), with the same outcomes
and end steps that tests/test_kernels.py requires of whole runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from purevfh.engine.batching import make_batch
from purevfh.engine.dispatch import simulate
from purevfh.kernels.simulate import simulate_numba
from purevfh.model import algorithms
from purevfh.model.interface import CAPTURE_FIELDS
from purevfh.sim.simulate import simulate_reference
from purevfh.study import config, space

from .conftest import SEED_CONFIG
from .test_kernels import random_specs
from .test_kernels_grid import grid_spec


def _assert_same_capture(batch):
    ref = simulate_reference(batch, capture=True)
    fast = simulate_numba(batch, capture=True)
    assert np.array_equal(fast.outcome, ref.outcome)
    assert np.array_equal(fast.end_step, ref.end_step)
    assert set(fast.capture) == set(ref.capture) == set(CAPTURE_FIELDS)
    for name in CAPTURE_FIELDS:
        a, b = fast.capture[name], ref.capture[name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b, equal_nan=True), (name, np.argwhere(
            ~((a == b) | (np.isnan(a) & np.isnan(b))))[:3])
    return ref, fast


def test_static_and_dynamic_worlds_capture_bit_for_bit():
    # random_specs: circles, rectangles, walls and 0-2 movers (bounce, patrol) per lane, noise
    # and dropout on some lanes; lanes end at different steps (time limits 2 s and 5 s), so the
    # held rows are exercised
    specs = random_specs(5, seed=11, max_time=2.0) + random_specs(5, seed=12, max_time=5.0)
    assert any(s.layout["movers"] for s in specs) and any(not s.layout["movers"] for s in specs)
    ref, _ = _assert_same_capture(make_batch(specs))
    assert len(set(ref.end_step.tolist())) > 1
    # a lane that ended holds its last step's capture (the reference's semantics)
    i = int(np.argmin(ref.end_step))
    e = int(ref.end_step[i])
    assert np.array_equal(ref.capture["ranges"][i, e:], np.broadcast_to(
        ref.capture["ranges"][i, e], ref.capture["ranges"][i, e:].shape))
    # movers: the batch's bounce rows then its patrol rows, padding NaN; a lane has as many
    # finite rows as it has movers, at every step
    m = ref.capture["movers"]
    for j, s in enumerate(specs):
        finite = np.isfinite(m[j]).all(axis=-1).sum(axis=-1)  # (T+1,) finite rows per step
        assert (finite == len(s.layout["movers"])).all()


def test_occupancy_grid_worlds_capture_bit_for_bit(tmp_path):
    rng = np.random.default_rng(4)
    _assert_same_capture(make_batch([grid_spec(rng, i, tmp_path) for i in range(4)]))


def test_capture_changes_no_recorded_value_and_engine_dispatch_uses_the_kernel():
    # capture only writes extra arrays: the trajectory bits of a captured run equal the plain
    # run's in both engines; simulate(capture=True) on numba no longer falls back to NumPy
    batch = make_batch(random_specs(4, seed=5, max_time=3.0))
    for fn in (simulate_numba, simulate_reference):
        plain, cap = fn(batch), fn(batch, capture=True)
        assert not plain.capture
        for f in plain.traj:
            assert np.array_equal(plain.traj[f], cap.traj[f], equal_nan=True), f
    via_engine = simulate(batch, capture=True, engine="numba")
    direct = simulate_numba(batch, capture=True)
    for name in CAPTURE_FIELDS:
        assert np.array_equal(via_engine.capture[name], direct.capture[name], equal_nan=True)


def test_lane_views_are_valid_to_each_lanes_end_step():
    # capture="lanes" (what a sweep worker records from): views without the held copy; every
    # lane's rows up to its end step equal the dense capture's
    batch = make_batch(random_specs(6, seed=2, max_time=4.0))
    dense = simulate_numba(batch, capture=True)
    views = simulate_numba(batch, capture="lanes")
    for name in CAPTURE_FIELDS:
        for i, e in enumerate(dense.end_step):
            assert np.array_equal(views.capture[name][i, :e + 1], dense.capture[name][i, :e + 1],
                                  equal_nan=True), name


def test_capture_of_a_batch_equals_each_lane_alone():
    # lanes are independent with capture too: lane 2 of a batch captures what it captures alone
    specs = random_specs(4, seed=8, max_time=3.0)
    whole = simulate_numba(make_batch(specs), capture=True)
    alone = simulate_numba(make_batch(specs[2:3]), capture=True)
    e = int(alone.end_step[0])
    assert int(whole.end_step[2]) == e
    for name in CAPTURE_FIELDS:
        a = whole.capture[name][2, :e + 1]
        b = alone.capture[name][0, :e + 1]
        if name == "movers":  # the batch pads movers to its widest lane (NaN rows)
            a = a[:, :b.shape[1]]
        assert np.array_equal(a, b, equal_nan=True), name


@pytest.mark.parametrize("key,name", [(k, v.name) for k, vs in algorithms.REGISTRY.items()
                                      for v in vs[1:]])
def test_every_variant_captures_what_the_reference_captures(key, name):
    # The seed config's 12 scenarios (static and moving obstacles) with one non-default variant:
    # both engines capture the same scans, histograms (VFH+: its polar density), valleys and
    # movers bit for bit; the lookahead point within 1e-12 m (regulated's velocity-scaled
    # lookahead reaches it through a differently ordered arc-length sum)
    cfg = config.load(SEED_CONFIG)
    specs, _ = space.expand(cfg, {key: name, "sim.max_time_s": 12.0})
    batch = make_batch(specs)
    ref = simulate_reference(batch, capture=True)
    ker = simulate_numba(batch, capture=True)
    np.testing.assert_array_equal(ref.outcome, ker.outcome)
    for field in CAPTURE_FIELDS:
        if field == "lookahead":
            np.testing.assert_allclose(ker.capture[field], ref.capture[field], rtol=0, atol=1e-12)
        elif field == "tracks":
            # the tracker's filtered positions and velocities carry the scan's last-bit
            # differences (libm vs NumPy, ~1e-14 m here) through its alpha-beta sums; ids and
            # flags are integers and equal, empty rows NaN in both
            np.testing.assert_allclose(ker.capture[field], ref.capture[field], rtol=0, atol=1e-9,
                                       equal_nan=True)
        else:
            np.testing.assert_array_equal(ker.capture[field], ref.capture[field], err_msg=field)
    if key == "vfh.prediction":
        # the prediction's objects: the tracker's MAX_TRACKS = 8 rows of 7 columns; the moving
        # scenarios give some live rows (a tracker sees the movers, an oracle knows them)
        tr = ref.capture["tracks"]
        assert tr.shape[2:] == (8, 7) and np.isfinite(tr[..., 0]).any()
    else:
        assert ref.capture["tracks"].shape[2] == 0  # no prediction: no track rows
