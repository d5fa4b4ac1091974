"""The trajectory table of a batch (engine/runner.trajectory_frame) built as one frame."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from purevfh.engine.runner import trajectory_frame
from purevfh.model.interface import FIELDS, TRAJ_FIELDS, SimResult


def _per_lane_concat(specs, res, lanes, every):
    """One frame per lane, concatenated (how the table was built before): the reference."""
    frames = []
    for i in lanes:
        n = int(res.end_step[i]) + 1
        steps = np.arange(0, n, every)
        if steps[-1] != n - 1:
            steps = np.append(steps, n - 1)
        cols = {"run_id": specs[i].run_id, "step": steps.astype(np.int32)}
        for f in FIELDS:
            cols[f.column] = res.traj[f.name][i, steps].astype(f.stored)
        frames.append(pd.DataFrame(cols))
    return pd.concat(frames, ignore_index=True) if frames else None


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), steps=st.integers(1, 60),
       every=st.integers(1, 7), pick=st.sampled_from(["all", "some", "none"]))
def test_one_frame_equals_the_per_lane_concatenation(seed, n, steps, every, pick):
    # the Parquet trajectory parts are written from this frame: same rows in the same order,
    # same columns, dtypes and values (float32 fields included), same RangeIndex
    rng = np.random.default_rng(seed)
    specs = [SimpleNamespace(run_id=f"{i:016x}") for i in range(n)]
    res = SimResult(outcome=np.zeros(n, dtype=np.int8), end_step=rng.integers(0, steps, n),
                    traj={f: rng.normal(size=(n, steps)) for f in TRAJ_FIELDS},
                    recovery_time_s=np.zeros(n), dt_s=0.05)
    lanes = {"all": list(range(n)), "some": sorted(rng.choice(n, (n + 1) // 2, replace=False)),
             "none": []}[pick]
    got = trajectory_frame(specs, res, lanes, every)
    want = _per_lane_concat(specs, res, lanes, every)
    if want is None:
        assert got is None
        return
    assert list(got.dtypes) == list(want.dtypes)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    if pick == "all":
        pd.testing.assert_frame_equal(trajectory_frame(specs, res, None, every), want,
                                      check_exact=True)
