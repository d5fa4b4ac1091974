"""The experiment overview recording (purevfh.recording.overview): read back with RrdReader, one
entity per world and outcome holding its runs' paths as one batch of strips, each world once."""

from __future__ import annotations

import json

import numpy as np
import pytest
import rerun as rr
from hypothesis import given, settings
from hypothesis import strategies as st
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


def _runs_chunks(path, leaf="runs"):
    """runs (or run_facts) entity -> its static row (record batch) of an overview file."""
    return {c.entity_path: c.to_record_batch() for c in rr.chunk.RrdReader(path).stream()
            if f"/{leaf}/" in c.entity_path and c.entity_path.startswith("/worlds/")}


def test_overview_has_one_entity_per_world_and_outcome(swept):
    exp, specs = swept["exp"], swept["specs"]
    path = exp.recordings_dir / overview.FILE
    rows = overview.read_overview(path).set_index("run_id")
    metrics = exp.read_metrics().set_index("run_id")
    traj = exp.read_trajectories()
    assert sorted(rows.index) == sorted(s.run_id for s in specs)
    for s in specs:
        r = rows.loc[s.run_id]
        assert r["outcome"] == metrics.loc[s.run_id, "outcome"] and r["label"] == s.label
        assert r["world"] == overview.world_key(s)
        # the trajectory file has a row per step 0..steps (the strip's points: next test)
        assert int((traj["run_id"] == s.run_id).sum()) == r["steps"] + 1
    assert len(set(rows["outcome"])) >= 2  # collision and timeout here: colours differ
    # one runs entity per (world, outcome) the metrics hold, and nothing per run: the open
    # layout and the blocked one (two runs), each world logged once
    pairs = {(overview.world_key(s), metrics.loc[s.run_id, "outcome"]) for s in specs}
    by_id = {s.run_id: s for s in specs}
    runs = _runs_chunks(path)
    assert set(runs) == {overview.runs_entity(k, o) for k, o in pairs}
    ents = _entities(path)
    keys = {k for k, _ in pairs}
    assert len(keys) == 2
    assert not [e for e in ents if e.startswith("/runs")]
    facts = _runs_chunks(path, "run_facts")
    assert set(facts) == {overview.facts_entity(k, o) for k, o in pairs}
    per_world = {e for e in ents if e.startswith("/worlds/") and "/world/" not in e}
    assert per_world == set(runs) | set(facts) | {f"/worlds/{k}/waypoint_sets" for k in keys}
    for k in keys:
        assert f"/worlds/{k}/world/bounds" in ents
    # strips per entity = the runs of that world and outcome, in run-id order, in the
    # outcome's colour (one colour for the batch; Rerun packs colours as 0xRRGGBBAA); the
    # run-facts entity beside it has a run id, label and end step per strip, in that order
    for (k, o) in pairs:
        rb = runs[overview.runs_entity(k, o)]
        want = sorted(s.run_id for s in specs
                      if overview.world_key(s) == k and metrics.loc[s.run_id, "outcome"] == o)
        # only LineStrips2D components on the strips: the viewer's hover card then lists a
        # strip's label (with a component of another archetype it shows a summary only)
        assert {n.split(":")[0] for n in rb.schema.names if ":" in n} == {"LineStrips2D"}
        fb = facts[overview.facts_entity(k, o)]
        assert rb.num_rows == 1 and fb.column("run_id")[0].as_py() == want
        assert fb.column("label")[0].as_py() == [by_id[r].label for r in want]
        assert len(rb.column("LineStrips2D:strips")[0].as_py()) == len(want)
        labels = rb.column("LineStrips2D:labels")[0].as_py()
        assert [lab.split()[0] for lab in labels] == want  # a hovered strip names its run
        packed = int.from_bytes(bytes(overview.OUTCOME_COLORS[o]), "big")
        assert rb.column("LineStrips2D:colors")[0].as_py() == [packed]
    # the store holds it as its own (no orphan recording for `purevfh check`)
    assert not [f for f in check_experiment(exp) if f.code == "orphan-recordings"]


def test_overview_paths_equal_the_stored_trajectories(swept):
    # each strip is its run's stored trajectory at the sampled steps (every 2 steps: the most
    # within SAMPLE_S = 0.25 s at dt 0.1 s, and the end step), the points simplify() keeps
    # (first, last and wherever the path bends by more than 1 cm), y negated for the viewer
    # (to_view); the trajectory file and the strips are both float32: exactly equal
    exp, specs = swept["exp"], swept["specs"]
    traj = exp.read_trajectories()
    rows = overview.read_overview(exp.recordings_dir / overview.FILE).set_index("run_id")
    paths = overview.read_paths(exp.recordings_dir / overview.FILE)
    assert sorted(paths) == sorted(s.run_id for s in specs)
    for s in specs:
        t = traj[traj["run_id"] == s.run_id].sort_values("step")
        k = overview.sample_steps(len(t), s.params["sim.dt_s"])
        assert k[1] - k[0] == 2 and k[-1] == len(t) - 1  # 0.2 s at dt 0.1 s; the end
        xy = np.stack([t["x_m"].to_numpy()[k], t["y_m"].to_numpy()[k]], axis=1)
        keep = overview.simplify(xy, np.array([0, len(k)]))
        assert keep[0] and keep[-1] and 2 < keep.sum() < len(k)  # these runs turn and idle
        want = np.stack([xy[keep, 0], -xy[keep, 1]], axis=1).astype(np.float32)
        assert np.array_equal(paths[s.run_id].view, want)
        assert rows.loc[s.run_id, "points"] == keep.sum()


def test_the_index_finds_every_run(swept):
    # /index: one line per run (after two header lines), sorted by run id, naming the world,
    # outcome and strip number that read_overview reports
    exp = swept["exp"]
    path = exp.recordings_dir / overview.FILE
    rows = overview.read_overview(path).set_index("run_id")
    store = rr.chunk.RrdReader(path).stream().collect()
    df = store.reader(index=None, contents=["/index"]).to_pandas()
    (text,) = [c for c in df.columns if c.endswith("TextDocument:text")]
    lines = df[text].iloc[0][0].splitlines()
    assert lines[0].startswith(f"{len(rows)} runs") and len(lines) == 2 + len(rows)
    body = [ln.split("  ") for ln in lines[2:]]
    assert [b[0] for b in body] == sorted(rows.index)
    for run_id, world, outcome, strip, steps, _ in body:
        r = rows.loc[run_id]
        assert (world, outcome, int(strip), int(steps)) == (r["world"], r["outcome"],
                                                             r["strip"], r["steps"])


def test_the_blueprint_shows_a_view_per_world_and_the_index(swept):
    specs = swept["specs"]
    bp = overview.blueprint(specs)
    tabs = bp.root_container
    names = [v.name for v in tabs.contents]
    keys = sorted({overview.world_key(s) for s in specs})
    assert len(names) == len(keys) + 1 and names[-1] == "runs index"
    assert [n.split()[2] for n in names[:-1]] == [k[:6] for k in keys]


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


def test_simplify_keeps_ends_and_corners():
    # two lines: a straight one (interior points lie on it: only its ends stay) and an L whose
    # corner (3, 0) is 2.1 m from the chord (0,0)-(3,3) (3/sqrt(2)), far over the tolerance;
    # the 5 mm wiggle at (1.5, 0.005) is under the 1 cm tolerance: dropped
    line = [[0, 0], [1, 1], [2, 2], [3, 3]]
    ell = [[0, 0], [1.5, 0.005], [3, 0], [3, 1.5], [3, 3]]
    xy = np.array(line + ell, np.float32)
    keep = overview.simplify(xy, np.array([0, 4, 9]))
    assert keep.tolist() == [True, False, False, True, True, False, True, False, True]
    # a one-point line (a run that ended at step 0) keeps its point
    assert overview.simplify(np.zeros((1, 2), np.float32), np.array([0, 1])).tolist() == [True]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(1, 40), min_size=1, max_size=6), st.integers(0, 2**31 - 1))
def test_simplify_keeps_every_point_within_the_tolerance(lengths, seed):
    # invariant of Douglas-Peucker: every dropped point lies within the tolerance of the
    # segment between the kept points around it; first and last points are kept
    rng = np.random.default_rng(seed)
    xy = np.cumsum(rng.normal(0, 0.02, (sum(lengths), 2)), axis=0).astype(np.float32)
    offsets = np.concatenate([[0], np.cumsum(lengths)])
    keep = overview.simplify(xy, offsets)
    for a, b in zip(offsets[:-1], offsets[1:], strict=True):
        k = np.flatnonzero(keep[a:b]) + a
        assert k[0] == a and k[-1] == b - 1
        for lo, hi in zip(k[:-1], k[1:], strict=True):
            q = xy[lo + 1:hi].astype(np.float64)
            p0, p1 = xy[lo].astype(np.float64), xy[hi].astype(np.float64)
            ab = p1 - p0
            t = np.clip((q - p0) @ ab / max(ab @ ab, 1e-300), 0, 1)
            assert (np.hypot(*(q - p0 - t[:, None] * ab).T) <= overview.TOLERANCE_M).all()


def test_an_overview_of_the_earlier_format_carries_nothing(swept, tmp_path):
    # the format before the batches (a /runs/<id>/trajectory entity per run) has no runs
    # entities: a resumed sweep carries none of its runs and simulates them again (fill)
    specs = swept["specs"]
    rec = rr.RecordingStream(overview.APP_ID, recording_id="old")
    rec.save(tmp_path / overview.FILE)
    for s in specs:
        rec.log(f"/runs/{s.run_id}/trajectory",
                rr.LineStrips2D([np.array([[0.0, 0.0], [1.0, 1.0]])]), static=True)
    rec.flush()
    rec.disconnect()
    w = overview.OverviewWriter(tmp_path, specs, carry={s.run_id for s in specs})
    assert w.covered == set()
    overview.fill(w, specs)
    w.close()
    got = overview.read_overview(tmp_path / overview.FILE).set_index("run_id").sort_index()
    want = overview.read_overview(swept["exp"].recordings_dir / overview.FILE)
    assert got.equals(want.set_index("run_id").sort_index())  # as the sweep wrote it
