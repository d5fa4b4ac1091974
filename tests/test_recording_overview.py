"""The experiment overview recording (purevfh.recording.overview): read back with RrdReader, one
entity tree per run under /runs/<run_id> with the outcome the metrics hold, each world once."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rerun as rr
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.recording import overview
from purevfh.store.check import check_experiment
from purevfh.store.experiment import Experiment
from purevfh.study import sweep
from purevfh.study.config import parse

from .test_recording import CONFIG

rr.set_strict_mode(True)
runner = CliRunner()


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """CONFIG (3 runs: an open world and, twice, one blocked world with a mover; one of
    those with a 3 s limit) swept with --record all at summary detail."""
    root = tmp_path_factory.mktemp("ov")
    cfg = parse(json.loads(json.dumps(CONFIG)), "test.toml")
    exp = Experiment("ov", root)
    p = sweep.plan(cfg, None, exp)
    sweep.run_sweep(p, cfg, workers=1, trajectories="all", record="all",
                    record_detail="summary")
    return {"root": root, "exp": exp, "specs": p.specs}


def _entities(path):
    return {c.entity_path for c in rr.chunk.RrdReader(path).stream()}


def test_overview_holds_one_tree_per_run_with_its_outcome(swept):
    exp, specs = swept["exp"], swept["specs"]
    path = exp.recordings_dir / overview.FILE
    rows = overview.read_overview(path).set_index("run_id")
    metrics = exp.read_metrics().set_index("run_id")
    traj = exp.read_trajectories()
    assert sorted(rows.index) == sorted(s.run_id for s in specs)
    for s in specs:
        r = rows.loc[s.run_id]
        assert r["outcome"] == metrics.loc[s.run_id, "outcome"] and r["label"] == s.label
        # the trajectory file has a row per step; the strip samples them every 2 steps (the
        # most within SAMPLE_S = 0.25 s at dt 0.1 s) and the last: 0, 2, ..., the end step
        rows_run = int((traj["run_id"] == s.run_id).sum())
        assert rows_run == r["steps"] + 1
        assert r["points"] == len(range(0, rows_run, 2)) + (r["steps"] % 2 != 0)
    assert len(set(rows["outcome"])) >= 2  # collision and timeout here: colours differ
    # worlds: the open layout and the blocked one (shared by two runs), each logged once
    keys = {overview.world_key(s) for s in specs}
    assert len(keys) == 2 and set(rows["world"]) == keys
    ents = _entities(path)
    for k in keys:
        assert f"/worlds/{k}/world/bounds" in ents
    for s in specs:
        for leaf in ("trajectory", "plots"):
            assert f"/runs/{s.run_id}/{leaf}" in ents
    # few components per run: Rerun 0.41 rejects the footer of a file indexing ~110,000
    # (entity, component) pairs, and the seed study has 8,640 runs (module docstring)
    per_run = [c for c in rr.chunk.RrdReader(path).stream()
               if c.entity_path.startswith(f"/runs/{specs[0].run_id}/")]
    assert sum(c.num_columns for c in per_run) <= 12  # incl. row ids and the step column
    # the trajectory's colour is its outcome's (Rerun packs colours as 0xRRGGBBAA)
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path.endswith("/trajectory"):
            rb = chunk.to_record_batch()
            rgba = overview.OUTCOME_COLORS[rows.loc[chunk.entity_path.split("/")[2], "outcome"]]
            packed = int.from_bytes(bytes(rgba), "big")
            assert rb.column("LineStrips2D:colors")[rb.num_rows - 1].as_py() == [packed]
    # the store holds it as its own (no orphan recording for `purevfh check`)
    assert not [f for f in check_experiment(exp) if f.code == "orphan-recordings"]


def test_overview_series_equal_the_trajectories(swept):
    # the scalars over time are the run's own values at the sampled steps (float64 scalars vs
    # the float32 trajectory file: equal after rounding to float32)
    exp, s = swept["exp"], swept["specs"][1]
    traj = exp.read_trajectories()
    t = traj[traj["run_id"] == s.run_id].sort_values("step")
    want = overview.sample_steps(len(t), s.params["sim.dt_s"])
    assert want[1] - want[0] == 2 and want[-1] == len(t) - 1  # 0.2 s at dt 0.1 s; the end
    for chunk in rr.chunk.RrdReader(exp.recordings_dir / overview.FILE).stream():
        if chunk.entity_path == f"/runs/{s.run_id}/plots" and not chunk.is_static:
            rb = chunk.to_record_batch()
            assert rb.column("step").to_pylist() == want.tolist()
            # three values per step: cte, v, clearance (overview.SERIES)
            assert [k for k, _ in overview.SERIES] == ["cte", "v", "clearance"]
            got = np.array([v[2] for v in rb.column("Scalars:scalars").to_pylist()])
            assert np.array_equal(got.astype(np.float32), t["clearance_m"].to_numpy()[want])
            break
    else:
        raise AssertionError("no clearance series")


def test_record_overview_command_rebuilds_it(swept):
    exp, root = swept["exp"], swept["root"]
    path = exp.recordings_dir / overview.FILE
    before = overview.read_overview(path).set_index("run_id").sort_index()
    path.unlink()
    r = runner.invoke(app, ["record", "ov", "--overview", "--root", str(root)])
    assert r.exit_code == 0, r.output
    after = overview.read_overview(path).set_index("run_id").sort_index()
    assert after.equals(before)  # re-simulated: the same runs, outcomes, worlds and points


def test_record_without_run_ids_or_overview_is_one_line(swept):
    r = runner.invoke(app, ["record", "ov", "--root", str(swept["root"])])
    assert r.exit_code == 2 and "--overview" in r.output and "Traceback" not in r.output


def test_a_resumed_sweep_carries_the_earlier_runs_over(tmp_path, monkeypatch):
    """A sweep that stopped after its first batch, then resumed: the overview holds every run;
    the earlier one is carried over from the existing file (nothing is re-simulated for it:
    the fill step is handed no run), the others come from the workers' samples."""
    cfg = parse(json.loads(json.dumps(CONFIG)), "test.toml")
    exp = Experiment("ov2", tmp_path)
    with exp.lock("sweep"):  # planned under the lock: run_sweep keeps the trimmed plan
        p1 = sweep.plan(cfg, None, exp, batch_lanes=1)
        p1.batches = p1.batches[:1]  # as if interrupted after one batch of one run
        sweep.run_sweep(p1, cfg, workers=1, trajectories="none", record="all",
                        record_detail="summary")
    before = overview.read_overview(exp.recordings_dir / overview.FILE).set_index("run_id")
    assert len(before) == 1
    p2 = sweep.plan(cfg, None, exp, batch_lanes=1)
    assert len(p2.todo) == 2 and len(p2.specs) == 3
    handed = []
    real_fill = overview.fill
    monkeypatch.setattr(overview, "fill", lambda w, specs: handed.append(
        [s for s in specs if s.run_id not in w.covered]) or real_fill(w, specs))
    sweep.run_sweep(p2, cfg, workers=1, trajectories="none", record="all",
                    record_detail="summary")
    after = overview.read_overview(exp.recordings_dir / overview.FILE).set_index("run_id")
    assert sorted(after.index) == sorted(s.run_id for s in p2.specs)
    assert handed == [[]]  # every run came from the old file or from its worker
    assert after.loc[before.index].equals(before)
