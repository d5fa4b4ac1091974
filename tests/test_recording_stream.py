"""Batch recordings streamed part by part (purevfh.study.tasks.RecordingBatch.run,
purevfh.recording.batch.BatchWriter): the same numbers as one whole-batch simulation, a file
whose runs read back as their own files would, a layout whose bytes per recorded step stay under
what its columns can cost, and the guidance arrows on the robot frame's own rows."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import rerun as rr

from purevfh.engine.runner import run_batch
from purevfh.model import budget
from purevfh.recording import run as recording
from purevfh.recording.batch import covered, extract_run
from purevfh.recording.overview import lane_samples
from purevfh.study.config import parse
from purevfh.study.space import expand
from purevfh.study.tasks import RecordingBatch, execute_batch

rr.set_strict_mode(True)

CONFIG = {
    "experiment": {"name": "stream"},
    "sim": {"dt_s": 0.1, "max_time_s": 20.0},
    "sensor": {"beams": 36, "range_max_m": 4.0},
    "vfh": {"sectors": 36, "s_max": 4, "smoothing_window": 2},
    "paths": {"line": [[1.0, 1.0], [4.0, 1.0], [4.0, 4.0]]},
    "layouts": {
        "open": {"bounds": [-1, -1, 7, 7]},
        "blocked": {"bounds": [-1, -1, 7, 7], "circles": [[2.5, 1.0, 0.4]],
                    "movers": [{"kind": "patrol", "radius": 0.3, "a": [3.0, 4.0],
                                "b": [5.0, 4.0], "speed_mps": 0.3}]},
    },
    "scenarios": [{"path": "line", "layout": "open"}, {"path": "line", "layout": "blocked"}],
    "sweep": {"seeds": 2, "pure_pursuit.lookahead_m": [0.5, 1.0]},
}


@pytest.fixture(scope="module")
def specs():
    return expand(parse(json.loads(json.dumps(CONFIG)), "test.toml"))[0]


@pytest.fixture(scope="module")
def streamed(specs, tmp_path_factory):
    """The batch recorded at full detail in parts of 3 lanes (a budget of 3 lanes' capture)."""
    out = tmp_path_factory.mktemp("rec")
    mp = pytest.MonkeyPatch()
    per_lane = budget.run_bytes(specs[0].params, 1, capture=True)
    mp.setattr(budget, "RECORD_BATCH_BYTES", 3 * per_lane)
    batch = RecordingBatch(specs, str(out), "all", "full")
    parts = batch.parts()
    result = execute_batch(batch, "all")
    mp.undo()
    return {"out": out, "parts": parts, "result": result}


def test_a_batch_recorded_in_parts_gives_the_numbers_of_one_simulation(specs, streamed):
    """Lanes are independent (engine.batching), so simulating the batch in parts changes no
    metric, trajectory row or overview sample; only the wall time per run is per part."""
    assert [len(p) for p in streamed["parts"]] == [3, 3, 2]  # 8 runs, 3 lanes a part
    metrics, trajs, samples = streamed["result"]
    whole = run_batch(specs, trajectories="all", capture="lanes")
    pd.testing.assert_frame_equal(metrics.drop(columns="wall_time_s"),
                                  whole.metrics.drop(columns="wall_time_s"))
    pd.testing.assert_frame_equal(trajs, whole.trajectories)
    want = lane_samples(specs, whole.result)
    assert samples["run_id"] == want["run_id"] and samples.keys() == want.keys()
    for key in want.keys() - {"run_id"}:
        assert np.array_equal(samples[key], want[key]), key


def test_a_run_cut_out_of_a_streamed_batch_equals_its_own_file(specs, streamed, tmp_path):
    """Every run is in the one batch file (its index names them all), and the file replay cuts
    out of it holds the same entities, components and values as write_run's own file of the
    run (the shared styles under /styles/<style> moved back to the run's paths)."""
    batches = covered(streamed["out"])
    assert sorted(batches) == sorted(s.run_id for s in specs)
    assert len(set(batches.values())) == 1
    whole = run_batch(specs, trajectories="none", capture="lanes")
    angles = recording.spec_beam_angles(specs[0])
    for i, s in enumerate(specs):
        cut = extract_run(batches[s.run_id], s.run_id, tmp_path / f"cut-{s.run_id}.rrd")
        own = recording.write_run(recording.RunData.from_result(s, whole.result, i, angles),
                                  tmp_path / f"own-{s.run_id}.rrd", blueprint=False).path
        a, b = recording.read_recording(cut), recording.read_recording(own)
        assert a["temporal"] == b["temporal"]
        strip = {"/__properties"}  # the recording's own start time
        assert ({e: v for e, v in a["static"].items() if e not in strip}
                == {e: v for e, v in b["static"].items() if e not in strip})


def _chunks(path) -> list:
    return list(rr.chunk.RrdReader(path).stream())


def test_each_run_has_one_static_chunk_and_shares_its_style(specs, streamed):
    """Per run the batch file holds its per-step entities and one static chunk (its
    properties); the static style chunks are stored once per distinct RunStyle (here 2: the
    open world's runs and the blocked world's, whose mover adds its radius), the worlds once
    per scene (2)."""
    (path,) = set(covered(streamed["out"]).values())
    per_run: dict[str, set] = {}
    styles, worlds = set(), set()
    for c in _chunks(path):
        parts = c.entity_path.split("/")
        if parts[1] == "runs":
            per_run.setdefault(parts[2], set()).add(
                ("/".join(parts[3:]), c.is_static))
        elif parts[1] == "styles":
            styles.add(parts[2])
        elif parts[1] == "worlds":
            worlds.add(parts[2])
    assert len(styles) == 2 and len(worlds) == 2
    frame = {"world/robot/frame", "world/robot/trail", "events", "world/robot/frame/scan",
             "world/robot/frame/valley", "vfh/histogram"}
    for s in specs:
        want = {(e, False) for e in frame} | {("info/config", True)}
        if s.layout.get("movers"):
            want.add(("world/movers", False))
        assert per_run[s.run_id] == want


#: Bytes a chunk costs in a 0.41 file whatever its rows: its Arrow schema with Rerun's field
#: metadata (~1.2 KB, LZ4-compressed) and its entry in the footer's manifest (~0.6 KB); measured
#: 1.8 KB for a one-column chunk of 5 rows (1,000 such chunks in one file).
CHUNK_B = 2_000


def _layout_bytes(specs, res, path) -> tuple[int, int, int]:
    """(bytes the columns of the batch's runs hold before compression plus CHUNK_B per chunk
    of ``path``; the float bytes no compression removes; recorded steps). Per step: the frame
    row (row id 16, step 8, translation 12, rotation axis + angle 16, 4 float64 signals 32, 3
    guidance vectors 24, 4 list offsets 16 = 124 B), the trail's position (8 B; its rows of
    trail_row_steps steps 16 + 8 + 4 B each) and a mover row (28 B + 8 B per mover); every
    stride-th step (scan_stride, and the last) a scan,
    valley and histogram row (28 B row overhead each, 8 B per hit, 16 B of valley edges, 4 B per
    sector and ~20 B of tensor shape). Incompressible: IEEE floats that change every step in
    their low bytes (LZ4 matches 4 equal bytes at least): the translation's x, y and the angle
    (12 B), three of the signals (24 B; v may stay constant), the three guidance vectors (24 B),
    the trail's copy of x, y (8 B, another chunk) and 8 B per scan hit."""
    raw = floor = steps = 0
    for i, s in enumerate(specs):
        n = int(res.end_step[i]) + 1
        steps += n
        rmax, sectors = s.params["sensor.range_max_m"], int(s.params["vfh.sectors"])
        ranges = res.capture["ranges"][i, :n]
        stride = recording.scan_stride(ranges, rmax, sectors)
        ks = np.unique(np.append(np.arange(0, n, stride), n - 1))
        hits = int((ranges[ks] < rmax - 1e-9).sum())
        movers = len(s.layout.get("movers", []))
        trail_rows = -(-n // recording.trail_row_steps(s.params, res.dt_s))
        raw += n * (124 + 8 + (28 + 8 * movers if movers else 0)) + 28 * (trail_rows + 1)
        raw += len(ks) * (3 * 28 + 16 + 4 * sectors + 20) + 8 * hits
        floor += n * (12 + 24 + 24 + 8) + 8 * hits
    return raw + CHUNK_B * len(_chunks(path)), floor, steps


#: A batch of four runs of ~750 steps (dt 0.05 s on a 16 m path; 90 beams and sectors), two of
#: them with a mover: long enough that the steps, not the chunks, make most of the file.
LONG = dict(CONFIG, sim={"dt_s": 0.05, "max_time_s": 60.0},
            sensor={"beams": 90, "range_max_m": 4.0}, vfh={"sectors": 90},
            paths={"line": [[1.0, 1.0], [9.0, 1.0], [9.0, 9.0]]},
            layouts={"open": {"bounds": [-1, -1, 11, 11]},
                     "blocked": {"bounds": [-1, -1, 11, 11], "circles": [[5.0, 1.0, 0.4]],
                                 "movers": [{"kind": "patrol", "radius": 0.3, "a": [3.0, 4.0],
                                             "b": [9.0, 4.0], "speed_mps": 0.3}]}},
            sweep={"seeds": 2})


def test_bytes_per_recorded_step_stay_within_the_layout(tmp_path):
    """A batch file at full detail is no larger than its columns' raw bytes plus CHUNK_B per
    chunk (a second per-step entity, float64 where float32 is stored or static chunks per run
    push it over) and no smaller than its incompressible floats (content dropped would). When
    written: 180 B per step (4 runs: 54 chunks are ~35 B of it), 0.76 of the bound, 2.1x the
    floor."""
    from purevfh.recording.batch import write_batch

    specs = expand(parse(json.loads(json.dumps(LONG)), "long.toml"))[0]
    res = run_batch(specs, trajectories="none", capture="lanes").result
    assert int(res.end_step.min()) > 700  # the runs are long (see LONG)
    path = write_batch(specs, res, range(len(specs)), tmp_path, "full")
    bound, floor, steps = _layout_bytes(specs, res, path)
    size = path.stat().st_size
    assert floor <= size <= bound, (size / steps, floor / steps, bound / steps)


def test_guidance_arrows_are_rows_of_the_robot_frame(specs, streamed, tmp_path):
    """The lookahead, target and steering arrows are three Arrows2D vectors of the frame's own
    row each step (robot frame, view y negated): the target arrow is the unit vector at the
    target angle, float32; the heading arrow is the static child frame/heading, 1.5 radii long
    along the frame's x axis."""
    whole = run_batch(specs[:1], trajectories="none", capture="lanes")
    d = recording.RunData.from_result(specs[0], whole.result, 0,
                                      recording.spec_beam_angles(specs[0]))
    rec = recording.read_recording(recording.write_run(d, tmp_path / "g.rrd").path)
    vec = rec["temporal"]["/world/robot/frame"]["Arrows2D:vectors"]
    n = len(d.traj["t"])
    assert sorted(vec) == list(range(n)) and all(len(vec[k]) == 3 for k in range(n))
    target = np.array([vec[k][1] for k in range(n)], np.float32)
    t = d.traj["target"]
    np.testing.assert_array_equal(target, np.stack([np.cos(t), -np.sin(t)], -1).astype(
        np.float32))
    st = rec["static"]
    assert st["/world/robot/frame"]["Arrows2D:labels"] == ["lookahead", "target", "steer"]
    r = specs[0].params["robot.radius_m"]
    assert st["/world/robot/frame/heading"]["Arrows2D:vectors"] == [[pytest.approx(1.5 * r),
                                                                       0.0]]
    assert "/world/robot/frame/guidance" not in rec["temporal"]
