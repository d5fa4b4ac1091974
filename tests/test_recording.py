"""Rerun recordings: contents read back without a viewer, worker processes, CLI errors, web viewer.

Recordings are read back with ``rr.chunk.RrdReader(path).stream().collect()``: through the
``store.reader(index="step", ...)`` dataframe path (needs the dev dependency ``datafusion``) and
through the chunk-level reader ``recording.read_recording``.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import socket
import subprocess
import urllib.request
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import rerun as rr
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.engine.batching import make_batch
from purevfh.engine.dispatch import simulate
from purevfh.engine.runner import run_batch
from purevfh.model.errors import ConfigError
from purevfh.recording import run as recording
from purevfh.recording import select
from purevfh.sim.simulate import OUTCOMES, beam_angles
from purevfh.store.experiment import Experiment
from purevfh.store.provenance import manifest
from purevfh.study import rebuild
from purevfh.study.config import parse
from purevfh.study.space import expand

rr.set_strict_mode(True)

CONFIG = {
    "experiment": {"name": "rec"},
    "sim": {"dt_s": 0.1, "max_time_s": 20.0},
    "sensor": {"beams": 36, "range_max_m": 4.0},
    "vfh": {"sectors": 36, "s_max": 4, "smoothing_window": 2},
    "paths": {"line": [[1.0, 1.0], [4.0, 1.0], [4.0, 4.0]]},
    "layouts": {
        "open": {"bounds": [-1, -1, 7, 7]},
        "blocked": {"bounds": [-1, -1, 7, 7], "circles": [[2.5, 1.0, 0.4]],
                    "rectangles": [[4.0, 2.5, 0.6, 0.4, 30.0]], "walls": [[5.0, 3.0, 5.0, 5.0]],
                    "movers": [{"kind": "patrol", "radius": 0.3, "a": [3.0, 4.0],
                                "b": [5.0, 4.0], "speed_mps": 0.3}]},
        "tight": {"bounds": [0, 0, 5, 2]},
    },
    "scenarios": [{"path": "line", "layout": "open"}, {"path": "line", "layout": "blocked"},
                  {"path": "line", "layout": "blocked", "name": "short",
                   "sim.max_time_s": 3.0}],
}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """A small experiment written like ``purevfh run`` does, plus its captured simulation."""
    root = tmp_path_factory.mktemp("exp")
    cfg = parse(json.loads(json.dumps(CONFIG)), "test.toml")
    specs, _ = expand(cfg)
    out = run_batch(specs, trajectories="none")
    exp = Experiment("rec", root)
    exp.write_part("metrics", "run", out.metrics)
    exp.write_manifest(manifest(cfg, ["test"], {"runs": len(specs)}))
    batch = make_batch(specs)
    res = simulate(batch, capture=True)
    paths = []
    for i, s in enumerate(specs):
        paths.append(recording.record_run(s, res, i, exp.recordings_dir / f"{s.run_id}.rrd",
                                          beam_angles(batch)).path)
    return {"root": root, "exp": exp, "specs": specs, "res": res, "paths": paths,
            "metrics": out.metrics}


def _by_step(rec: dict, entity: str, comp: str) -> dict[int, list]:
    return rec["temporal"][entity][comp]


def test_recording_matches_simulation(study):
    res, specs = study["res"], study["specs"]
    outcomes = set()
    for i, (s, path) in enumerate(zip(specs, study["paths"], strict=True)):
        rec = recording.read_recording(path)
        n = int(res.end_step[i]) + 1
        # the trail: every step's position, in rows of trail_row_steps steps
        k = recording.trail_row_steps(s.params, res.dt_s)
        assert k == 4  # 0.2 m radius, 0.5 m/s x 0.1 s = 5 cm a step: 3 steps of wait < 0.2 m
        rows = _by_step(rec, "/world/robot/trail", "Points2D:positions")
        assert sorted(rows) == sorted(set(range(k - 1, n, k)) | {n - 1})
        xy = recording.trail_positions(rec)
        assert len(xy) == n
        np.testing.assert_allclose(xy[:, 0], res.traj["x"][i, :n], atol=1e-5)
        np.testing.assert_allclose(-xy[:, 1], res.traj["y"][i, :n], atol=1e-5)  # y negated
        # the robot's frame entity: its pose and four signal values per step
        sc = _by_step(rec, "/world/robot/frame", "Scalars:scalars")
        assert [k for k, _ in recording.SERIES] == ["cte", "v", "omega", "clearance"]
        for j, key in enumerate(("cte", "v", "omega", "clearance")):
            np.testing.assert_allclose([sc[k][j] for k in range(n)], res.traj[key][i, :n])
        # Scans and histograms every stride-th step and the last (scan_stride's budget).
        stride = recording.scan_stride(res.capture["ranges"][i, :n], 4.0, 36)
        ks = sorted(set(range(0, n, stride)) | {n - 1})
        hist = _by_step(rec, "/vfh/histogram", "BarChart:values")
        assert sorted(hist) == ks
        for k in ks:  # float32 tensors of the smoothed histogram
            np.testing.assert_allclose(hist[k][0]["buffer"], res.capture["hist"][i, k],
                                       rtol=1e-6, atol=1e-6)
        scan = _by_step(rec, "/world/robot/frame/scan", "Arrows2D:vectors")
        for k in ks:  # ray vector lengths are the ranges of the beams with a return
            rg = res.capture["ranges"][i, k]
            want = rg[rg < 4.0 - 1e-9]
            got = np.hypot(*np.array(scan.get(k, []), dtype=np.float64).reshape(-1, 2).T)
            np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
        # The robot frame's rotation is -theta about z (the view is y-down), stored as an axis
        # and a float32 angle: exact to theta rounded to float32.
        rot = _by_step(rec, "/world/robot/frame", "Transform3D:rotation_axis_angle")
        assert all(rot[k][0]["axis"] == [0.0, 0.0, 1.0] for k in range(n))
        np.testing.assert_array_equal([rot[k][0]["angle"] for k in range(n)],
                                      (-res.traj["theta"][i, :n]).astype(np.float32))
        events = _by_step(rec, "/events", "TextLog:text")
        last = max(events)
        outcome = OUTCOMES[int(res.outcome[i])]
        assert last == n - 1 and events[last][0].startswith(outcome + ":")
        outcomes.add(outcome)
        props = rec["properties"]
        assert json.loads(props["config"]["params"][0])["vfh.sectors"] == s.params["vfh.sectors"]
        assert recording.run_property(rec)["run_id"] == s.run_id
        assert "/world/obstacles/circles" in rec["static"] or s.params["scenario.layout"] == "open"
    assert len(outcomes) >= 2  # the study has goal and non-goal runs


def test_summary_detail_from_numba_result(study, tmp_path):
    """Summary recordings come from any engine's batch result (no capture): the same poses and
    scalars as the NumPy capture run (both engines give the same bits, README "Speed"), no scan
    or histogram entity, and the detail is stated in the properties."""
    specs, res = study["specs"], study["res"]
    out = run_batch(specs, trajectories="none", engine="numba")
    paths = recording.record_lanes(specs, out.result, tmp_path, detail="summary")
    for i, path in enumerate(paths):
        rec = recording.read_recording(path)
        n = int(res.end_step[i]) + 1
        xy = recording.trail_positions(rec)  # the path so far: every step's position
        assert len(xy) == n
        np.testing.assert_allclose(-xy[:, 1], res.traj["y"][i, :n], atol=1e-5)
        assert not any(e.startswith(("/vfh", "/world/robot/frame/scan"))
                       for e in rec["temporal"])
        assert recording.run_property(rec)["detail"] == "summary"
        events = _by_step(rec, "/events", "TextLog:text")
        assert events[n - 1][0].startswith(OUTCOMES[int(res.outcome[i])] + ":")


def test_sweep_workers_write_summary_recordings(tmp_path):
    """``--record all --record-detail summary``: every run is recorded, by the worker from its
    batch, into one batch recording (no file per run until replay asks), with the shared
    blueprint beside it; each run's tree holds its own pose and properties."""
    from purevfh.recording.batch import covered
    from purevfh.study import plan as planmod
    from purevfh.study import sweep as sw

    cfg = parse(json.loads(json.dumps(CONFIG)), "test.toml")
    exp = Experiment("rec", tmp_path)
    p = planmod.plan(cfg, None, exp)
    summary = sw.run_sweep(p, cfg, workers=1, trajectories="all", record="all",
                           record_detail="summary")
    # no file per run: the experiment overview only (tests/test_recording_overview.py)
    assert sorted(f.stem for f in exp.recordings_dir.glob("*.rrd")) == ["overview"]
    batches = covered(exp.recordings_dir)
    assert sorted(batches) == sorted(s.run_id for s in p.specs)
    assert len(set(batches.values())) == len(p.batches) == 1
    assert summary.recorded == len(p.specs)
    assert (exp.recordings_dir / recording.BLUEPRINT_FILE).exists()
    rec = recording.read_recording(batches[p.specs[0].run_id])
    traj = exp.read_trajectories()
    for s in p.specs:
        run = f"/runs/{s.run_id}"
        info = json.loads(rec["static"][f"{run}/info/config"]["run"][0])
        assert info["run_id"] == s.run_id and info["detail"] == "summary"
        t = traj[traj["run_id"] == s.run_id].sort_values("step")
        xy = recording.trail_positions(rec, f"{run}/world/robot/trail")
        assert len(xy) == len(t) and t["step"].tolist() == list(range(len(t)))  # every step
        assert np.array_equal(xy[:, 0], t["x_m"].to_numpy())  # float32 both: exact
        assert np.array_equal(-xy[:, 1], t["y_m"].to_numpy())  # y negated (to_view)
        assert not any(e.startswith((f"{run}/vfh", f"{run}/world/robot/frame/scan"))
                       for e in rec["temporal"])
    # each scene (layout + path) is logged once for the batch: the open and the blocked world
    scenes = {e.split("/")[2] for e in rec["static"] if e.startswith("/worlds/")}
    assert len(scenes) == 2


def test_sweep_workers_write_full_recordings_from_the_compiled_capture(tmp_path, study):
    """``--record all --record-detail full``: the workers record from the batch they ran with
    the compiled engine's capture (no re-simulation). The batch recording's poses, ranges and
    histograms, read back, equal the NumPy reference's capture of the same runs
    (tests/test_capture.py: the captures are bit-identical, so float32 values compare
    exactly), and the file embeds no blueprint (the shared full blueprint stands for it)."""
    from purevfh.recording.batch import covered
    from purevfh.study import plan as planmod
    from purevfh.study import sweep as sw

    cfg = parse(json.loads(json.dumps(CONFIG)), "test.toml")
    exp = Experiment("recfull", tmp_path)
    p = planmod.plan(cfg, None, exp)
    assert all(isinstance(b, list) for b in p.batches)
    summary = sw.run_sweep(p, cfg, workers=1, trajectories="none", record="all",
                           record_detail="full")
    assert summary.recorded == len(p.specs)
    specs = study["specs"]
    ref = simulate(make_batch(specs), capture=True, engine="numpy")  # the reference's capture
    assert [s.run_id for s in specs] == [s.run_id for s in p.specs]
    batches = covered(exp.recordings_dir)
    rec = recording.read_recording(batches[specs[0].run_id])
    ang = beam_angles(make_batch(specs))
    for i, s in enumerate(specs):
        run = f"/runs/{s.run_id}"
        assert json.loads(rec["static"][f"{run}/info/config"]["run"][0])["detail"] == "full"
        n = int(ref.end_step[i]) + 1
        xy = recording.trail_positions(rec, f"{run}/world/robot/trail")
        assert len(xy) == n
        np.testing.assert_allclose(-xy[:, 1], ref.traj["y"][i, :n], atol=1e-5)  # float32
        # movers only where the layout has some (the batch pads the open world's lane with NaN)
        movers = rec["temporal"].get(f"{run}/world/movers", {}).get("Points2D:positions", {})
        if s.layout.get("movers"):
            got = np.array([movers[k] for k in range(n)], dtype=np.float64).reshape(n, -1, 2)
            want = ref.capture["movers"][i, :n][:, :1, :2] * [1, -1]  # the one mover, y negated
            np.testing.assert_allclose(got, want, atol=1e-5)
        else:
            assert not movers
        stride = recording.scan_stride(ref.capture["ranges"][i, :n], 4.0, 36)
        ks = sorted(set(range(0, n, stride)) | {n - 1})
        hist = _by_step(rec, f"{run}/vfh/histogram", "BarChart:values")
        assert sorted(hist) == ks
        scan = _by_step(rec, f"{run}/world/robot/frame/scan", "Arrows2D:vectors")
        for k in ks:
            assert np.array_equal(np.float32(hist[k][0]["buffer"]), ref.capture["hist"][i, k])
            rg = ref.capture["ranges"][i, k]
            hit = rg < 4.0 - 1e-9  # rays are drawn for the beams with a return, as float32
            want = np.stack([rg[hit] * np.cos(ang[hit]), -(rg[hit] * np.sin(ang[hit]))], -1)
            got = np.array(scan.get(k, []), dtype=np.float32).reshape(-1, 2)
            assert np.array_equal(got, want.astype(np.float32))
    assert not any(e.startswith("/__blueprint") for e in rec["static"])
    assert (exp.recordings_dir / recording.BLUEPRINT_FILE).exists()


def _contents(rec: dict) -> dict:
    """A recording's data without what each stream adds itself (start time, name)."""
    static = {e: v for e, v in rec["static"].items() if e != "/__properties"}
    return {"temporal": rec["temporal"], "static": static}


def test_a_run_cut_out_of_a_batch_recording_equals_its_own_file(study, tmp_path):
    """extract_run gives a run's file the same entities, components and values as writing that
    run directly (study["paths"]: record_run at full detail from the same captured result)."""
    from purevfh.recording.batch import extract_run, write_batch

    specs, res = study["specs"], study["res"]
    batch = write_batch(specs, res, range(len(specs)), tmp_path, "full")
    for s, own in zip(specs, study["paths"], strict=True):
        cut = extract_run(batch, s.run_id, tmp_path / f"{s.run_id}.rrd")
        a, b = recording.read_recording(cut), recording.read_recording(own)
        ca, cb = _contents(a), _contents(b)
        for part in ("temporal", "static"):
            assert sorted(ca[part]) == sorted(cb[part])
            for ent in ca[part]:  # as JSON text: NaN (no valley, no mover) equals NaN
                assert json.dumps(ca[part][ent], sort_keys=True, default=str) == json.dumps(
                    cb[part][ent], sort_keys=True, default=str), ent
        assert recording.run_property(a)["run_id"] == s.run_id
        run = subprocess.run([recording.rerun_binary(), "rrd", "verify", str(cut)],
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr


def test_cli_bad_record_detail(study):
    r = runner.invoke(app, ["record", "rec", "abc", "--record-detail", "tiny",
                            "--root", str(study["root"])])
    assert r.exit_code == 2 and "--record-detail" in r.output and "Traceback" not in r.output


def test_recording_verifies_and_has_world(study):
    path = study["paths"][1]
    run = subprocess.run([recording.rerun_binary(), "rrd", "verify", str(path)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    st = recording.read_recording(path)["static"]
    for ent in ("/world/bounds", "/world/obstacles/rectangles", "/world/obstacles/walls",
                "/world/path", "/world/goal", "/world/waypoints"):
        assert ent in st
    assert "/world/movers" in recording.read_recording(path)["temporal"]


def test_series_views_show_one_signal_each():
    """The blueprint names the four signals and shows one per plot (a one-hot visible_series
    default per view): the data carry no names, the views do."""
    views = recording.series_views(recording.SERIES, [recording.SIGNALS])
    assert len(views) == 4
    for j, v in enumerate(views):
        contents = str(v.contents)
        assert recording.SIGNALS in contents
        d = v.defaults[0]
        assert [b.as_arrow_array().to_pylist() for b in d.as_component_batches()
                if "visible" in str(b.component_descriptor())] == [[i == j for i in range(4)]]


def test_dataframe_reader(study):
    store = rr.chunk.RrdReader(study["paths"][0]).stream().collect()
    df = store.reader(index="step", contents=["/world/robot/frame"]).to_pandas()
    v = [c for c in df.columns if "Scalars" in c][0]
    n = int(study["res"].end_step[0]) + 1  # the second value of each step is v
    np.testing.assert_allclose([c[1] for c in df[v].iloc[:n]], study["res"].traj["v"][0, :n])


def test_select_runs():
    df = pd.DataFrame({"run_id": list("abcdef"), "success": [1, 0, 1, 1, 0, 1],
                       "status": ["ok"] * 6, "time_to_goal_s": [5, np.nan, 3, 4, np.nan, 9],
                       "cte_rms_m": [0.1] * 6})
    assert select.select_runs(df, "failed") == ["b", "e"]
    assert select.select_runs(df, "none") == []
    assert select.select_runs(df, "all") == list("abcdef")
    assert select.select_runs(df, "best:2") == ["c", "d"]
    s = select.select_runs(df, "sample:3", seed=1)
    assert len(s) == 3 and s == select.select_runs(df, "sample:3", seed=1)
    assert set(select.select_runs(df, "failed+best:1")) == {"b", "c", "e"}
    f1 = select.select_runs(df, "failed:1", seed=4)
    assert len(f1) == 1 and f1[0] in ("b", "e")  # a seeded sample of the failed runs
    for bad in ("worst", "sample:x", "failed:x", "all:2"):
        with pytest.raises(ConfigError):
            select.select_runs(df, bad)


def test_resimulate_from_metrics_is_deterministic(study):
    exp, specs = study["exp"], study["specs"]
    rebuilt = rebuild.experiment_specs(exp, [specs[2].run_id[:6], "short"])
    assert [s.run_id for s in rebuilt] == [specs[2].run_id] * 2
    data = recording.simulate_captured(rebuilt[:1])[0]
    n = int(study["res"].end_step[2]) + 1
    np.testing.assert_array_equal(data.traj["x"], study["res"].traj["x"][2, :n])


def _record_in_worker(args):
    specs, out = args
    return [str(p) for p in recording.record_specs(specs, out)]


@pytest.mark.parametrize("method", ["spawn", "fork"])
def test_worker_processes(study, tmp_path, method):
    specs = study["specs"][:2]
    with mp.get_context(method).Pool(2) as pool:
        files = pool.map(_record_in_worker, [([s], tmp_path) for s in specs])
    paths = [Path(f[0]) for f in files]
    assert sorted(p.name for p in paths) == sorted(f"{s.run_id}.rrd" for s in specs)
    for p, s in zip(paths, specs, strict=True):
        run = subprocess.run([recording.rerun_binary(), "rrd", "verify", str(p)],
                             capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr
        assert recording.run_property(recording.read_recording(p))["run_id"] == s.run_id


def test_comparison_recording(study, tmp_path):
    items = recording.simulate_captured(study["specs"][1:3])
    st = recording.record_comparison(items, tmp_path / "cmp.rrd")
    rec = recording.read_recording(st.path)
    for d in items:
        assert f"/runs/{d.spec.run_id}/world/robot/trail" in rec["temporal"]


runner = CliRunner()


def test_cli_unknown_experiment(study):
    for cmd in ("record", "replay"):
        r = runner.invoke(app, [cmd, "re", "abc", "--root", str(study["root"])])
        assert r.exit_code == 2
        assert "no experiment 're'" in r.output and "rec" in r.output


def test_cli_unknown_run_id(study):
    rid = study["specs"][0].run_id
    wrong = rid[:-1] + ("0" if rid[-1] != "0" else "1")
    for cmd in ("record", "replay"):
        r = runner.invoke(app, [cmd, "rec", wrong, "--root", str(study["root"])])
        assert r.exit_code == 2
        assert f"no run '{wrong}'" in r.output and rid in r.output


def test_cli_record(study):
    rid = study["specs"][0].run_id
    r = runner.invoke(app, ["record", "rec", rid[:5], "--root", str(study["root"])])
    assert r.exit_code == 0, r.output
    assert (study["exp"].recordings_dir / f"{rid}.rrd").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_web_viewer_serves_recording(study):
    """The page's ``url`` parameter points at the recording on the data port (HTTP, served by
    this process) and that URL returns the file's bytes; the Rerun server is given that URL,
    not the file (given a file, rerun 0.41 keeps a core busy polling the finished file source
    for as long as it runs, see purevfh/recording/viewer.py), so it opens no gRPC port."""
    from urllib.parse import parse_qs, urlparse

    from purevfh.recording import viewer

    path = study["paths"][0]
    web, data = _free_port(), _free_port()
    v = viewer.serve_web([path], web, data)  # returns once the viewer answers
    try:
        assert Path(v.proc.args[0]).name == "rerun" and "rerun_cli" in v.proc.args[0]
        html = urllib.request.urlopen(v.url, timeout=5).read().decode()
        assert "<html" in html.lower() and "rerun" in html.lower()
        assert v.url.startswith(f"http://127.0.0.1:{web}/?")
        (file_url,) = parse_qs(urlparse(v.url).query)["url"]
        assert file_url == f"http://127.0.0.1:{data}/0/{path.name}"
        assert str(path) not in v.proc.args and "--port" not in v.proc.args
        assert file_url in v.proc.args
        with urllib.request.urlopen(file_url, timeout=5) as r:
            assert r.read() == path.read_bytes()
            # the page on the web port may read it, and nothing caches an old file
            assert r.headers["Access-Control-Allow-Origin"] == f"http://127.0.0.1:{web}"
            assert r.headers["Cache-Control"] == "no-store"
    finally:
        viewer.stop(v)
    assert v.proc.poll() is not None
    assert viewer.port_free(web) and viewer.port_free(data)  # nothing holds the ports


def test_file_server_serves_only_its_files(tmp_path):
    """Each file at ``/<i>/<name>`` (GET: its bytes, HEAD: its length, no body); another
    name, index or path, even of a file that exists, is 404. After close the port is free."""
    import urllib.error

    from purevfh.recording import viewer

    a, b = tmp_path / "a.rrd", tmp_path / "b b.rbl"
    a.write_bytes(b"\x00rrd" * 1000)
    b.write_bytes(b"blueprint")
    (tmp_path / "secret.txt").write_text("not served")
    port = _free_port()
    fs = viewer.FileServer([a, b], port, origin="http://127.0.0.1:1")
    try:
        assert fs.urls() == [f"http://127.0.0.1:{port}/0/a.rrd",
                             f"http://127.0.0.1:{port}/1/b%20b.rbl"]
        for url, f in zip(fs.urls(), (a, b), strict=True):
            assert urllib.request.urlopen(url, timeout=5).read() == f.read_bytes()
            with urllib.request.urlopen(urllib.request.Request(url, method="HEAD"),
                                        timeout=5) as r:
                assert r.headers["Content-Length"] == str(f.stat().st_size)
                assert r.read() == b""
        base = f"http://127.0.0.1:{port}"
        for bad in ("/", "/0/b%20b.rbl", "/1/a.rrd", "/2/a.rrd", "/0/secret.txt",
                    "/secret.txt", "/0/../secret.txt", "/a.rrd"):
            with pytest.raises(urllib.error.HTTPError) as e:
                urllib.request.urlopen(base + bad, timeout=5)
            assert e.value.code == 404, bad
    finally:
        fs.close()
    assert viewer.port_free(port)


def test_recording_documents_the_y_negation(study):
    """A reader of the .rrd learns from its properties that world y is stored negated."""
    rec = recording.read_recording(study["paths"][0])
    props = rec["properties"]
    coords = next(v for k, v in props.items() if k.startswith("coordinates"))
    assert any("(x, -y)" in str(x) for x in coords.values()), coords


def test_replay_cuts_a_swept_run_out_of_its_batch_recording(tmp_path, monkeypatch):
    """After ``sweep --record all`` a run has no file of its own; ``replay`` cuts it out of the
    batch recording (no re-simulation: record_specs is made to fail) and opens that file."""
    import types

    from purevfh.cli.toml import dumps
    from purevfh.recording import viewer
    from purevfh.recording.batch import covered

    cfg = tmp_path / "rec.toml"
    cfg.write_text(dumps(CONFIG))
    root = tmp_path / "e"
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--workers", "1",
                            "--record", "all", "--record-detail", "summary"])
    assert r.exit_code == 0, r.output
    exp = Experiment("rec", root)
    run_id = sorted(covered(exp.recordings_dir))[0]
    assert not (exp.recordings_dir / f"{run_id}.rrd").exists()
    opened = []
    monkeypatch.setattr(viewer, "open_native", lambda paths: opened.append(paths) or
                        types.SimpleNamespace(proc=types.SimpleNamespace(poll=lambda: 0)))

    def no_resimulation(*a, **k):
        raise AssertionError("replay re-simulated a recorded run")

    monkeypatch.setattr(recording, "record_specs", no_resimulation)
    r = runner.invoke(app, ["replay", "rec", run_id[:8], "--root", str(root)])
    assert r.exit_code == 0, r.output
    own = exp.recordings_dir / f"{run_id}.rrd"
    assert opened and opened[0][0] == own and own.exists()
    rec = recording.read_recording(own)
    assert recording.run_property(rec)["run_id"] == run_id
    assert recording.run_property(rec)["detail"] == "summary"
    assert "/world/robot/trail" in rec["temporal"] and "/world/bounds" in rec["static"]
