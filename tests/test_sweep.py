"""Sweeps: grid expansion, resume, crash safety, parallel determinism, store readability."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model import spec
from purevfh.store.experiment import Experiment
from purevfh.study import config, space, tasks
from purevfh.study import plan as planmod

from .conftest import SWEEP, config_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]

#: The shared small sweep (conftest.SWEEP: 2 lookaheads x 2 layouts x 2 seeds) with a second,
#: unswept path q.
SMALL_PATHS = {"p": [[1, 2], [6, 2]], "q": [[1, 2], [4, 4]]}
SMALL = config_toml(name="small", base=SWEEP, paths=SMALL_PATHS).text


@pytest.fixture
def small(tmp_path):
    f = tmp_path / "small.toml"
    f.write_text(SMALL)
    return f


def _sweep(cfg_path, root, *args):
    return runner.invoke(app, ["sweep", str(cfg_path), "--root", str(root), *args])


def test_grid_axes_ranges_zip_and_random():
    doc = {"paths": {"p": [[0, 0], [1, 0]]}, "layouts": {"b": {"bounds": [-5, -5, 5, 5]}},
           "scenario": {"path": "p", "layout": "b"},
           "sweep": {"pure_pursuit": {"lookahead_m": {"start": 0.5, "stop": 1.5, "num": 3}},
                     "vfh.sectors": {"start": 90, "stop": 180, "step": 45},
                     "zip": [{"pure_pursuit.speed_mps": [0.3, 0.6],
                              "robot.max_accel_mps2": [1.0, 2.0]}],
                     "seeds": 2}}
    cfg = config.parse(doc, "g.toml")
    specs, g = space.expand(cfg)
    # 3 lookaheads x 3 sector counts (90, 135, 180) x 2 zipped pairs x 2 seeds.
    assert g.axes["pure_pursuit.lookahead_m"] == [0.5, 1.0, 1.5]
    assert g.axes["vfh.sectors"] == [90, 135, 180]
    assert len(specs) == 36 == g.size()
    pairs = {(s.params["pure_pursuit.speed_mps"], s.params["robot.max_accel_mps2"])
             for s in specs}
    assert pairs == {(0.3, 1.0), (0.6, 2.0)}  # zipped, not crossed
    doc["sweep"].update(mode="random", samples=5, random_seed=3)
    r1, g1 = space.expand(config.parse(doc, "g.toml"))
    r2, _ = space.expand(config.parse(doc, "g.toml"))
    assert len(r1) == 10 == g1.size()  # 5 sampled points x 2 seeds
    assert [s.run_id for s in r1] == [s.run_id for s in r2]  # seeded sampling is stable
    assert {s.run_id for s in r1} <= {s.run_id for s in specs}  # drawn from the same space


def test_overrides_replace_and_fix_axes():
    cfg = config.parse({"paths": {"p": [[0, 0], [1, 0]]},
                        "layouts": {"b": {"bounds": [-5, -5, 5, 5]}},
                        "scenario": {"path": "p", "layout": "b"},
                        "sweep": {"vfh.sectors": [90, 180]}}, "o.toml")
    over = space.parse_overrides(["pure_pursuit.lookahead_m=0.5,1,1.5", "vfh.sectors=90"])
    specs, g = space.expand(cfg, over)
    assert sorted(s.params["pure_pursuit.lookahead_m"] for s in specs) == [0.5, 1.0, 1.5]
    assert {s.params["vfh.sectors"] for s in specs} == {90}
    assert "vfh.sectors" not in g.axes


def test_run_id_is_stable_and_content_based():
    cfg = config.parse({"paths": {"p": [[0, 0], [1, 0]]},
                        "layouts": {"b": {"bounds": [-5, -5, 5, 5]}},
                        "scenario": {"path": "p", "layout": "b"}}, "a.toml")
    a, _ = space.expand(cfg)
    b, _ = space.expand(config.parse({**cfg.raw}, "elsewhere.toml"))
    assert a[0].run_id == b[0].run_id  # the file name is not part of the run
    c, _ = space.expand(cfg, {"vfh.a": 6.5})
    assert c[0].run_id != a[0].run_id


def test_sweep_skip_extend_force_and_readers(small, tmp_path):
    root = tmp_path / "exp"
    r = _sweep(small, root, "--workers", "1")
    assert r.exit_code == 0, r.output
    exp = Experiment("small", root)
    m = pd.read_parquet(exp.metrics_dir)
    assert len(m) == 8 and m["run_id"].is_unique and (m["status"] == "ok").all()
    # Swept parameters are flat columns; schema version in the file metadata.
    assert {"pure_pursuit.lookahead_m", "scenario.layout", "scenario.seed"} <= set(m.columns)
    import pyarrow.parquet as pq

    meta = pq.read_schema(exp.parts("metrics")[0]).metadata
    assert meta[b"purevfh.schema_version"] == b"1"
    # DuckDB reads the same dataset as is.
    n, sr = duckdb.sql(f"select count(*), avg(success::int) from "
                       f"'{exp.metrics_dir}/*.parquet'").fetchall()[0]
    assert n == 8 and sr == pytest.approx(m["success"].mean())
    # Second invocation: everything skipped.
    r = _sweep(small, root, "--workers", "1")
    assert r.exit_code == 0 and "skipping 8 of 8" in r.output
    # Extending the grid runs only the new points.
    r = _sweep(small, root, "--workers", "1", "--set", "pure_pursuit.lookahead_m=0.5,1.0,1.5")
    assert "skipping 8 of 12" in r.output
    m2 = pd.read_parquet(exp.metrics_dir)
    assert len(m2) == 12 and m2["run_id"].is_unique
    # --force re-runs and still leaves one row per run id.
    r = _sweep(small, root, "--workers", "1", "--force")
    m3 = pd.read_parquet(exp.metrics_dir)
    assert len(m3) == 12 and m3["run_id"].is_unique
    man = json.loads(exp.manifest_path.read_text())
    assert man["status"] == "complete" and len(man["invocations"]) == 4
    assert man["axes"]["pure_pursuit.lookahead_m"] == [0.5, 1.0]
    for key in ("config", "command", "purevfh_version", "git", "python", "packages", "host"):
        assert key in man


def test_runs_of_another_model_version_are_not_mixed_in(small, tmp_path):
    """An experiment written by another model version (its manifest says so, or predates the
    field) is refused with a one-line error naming it and the versions; --force replaces all
    its runs (none of the old rows or recordings stay), and the manifest records the version."""
    root = tmp_path / "exp"
    assert _sweep(small, root, "--workers", "1", "--record", "all").exit_code == 0
    exp = Experiment("small", root)
    man = json.loads(exp.manifest_path.read_text())
    assert man["model_version"] == spec.MODEL_VERSION
    old_ids = set(pd.read_parquet(exp.metrics_dir)["run_id"])
    # pretend it was written by an older model: its run ids are not this model's
    for part in exp.parts("metrics"):
        df = pd.read_parquet(part)
        df["run_id"] = "old" + df["run_id"]
        df.to_parquet(part)
    del man["model_version"]
    exp.manifest_path.write_text(json.dumps(man))
    r = _sweep(small, root, "--workers", "1")
    assert r.exit_code == 2, r.output
    line = r.output.strip().splitlines()[-1]
    assert "model version 1" in line and f"model version {spec.MODEL_VERSION}" in line
    assert str(exp.dir) in line and "--force" in line and "Traceback" not in r.output
    assert len(pd.read_parquet(exp.metrics_dir)) == 8  # nothing touched
    # nor can its runs be rebuilt (re-recorded) by this model: one line, exit 2
    some = sorted(pd.read_parquet(exp.metrics_dir)["run_id"])[0]
    r = runner.invoke(app, ["record", "small", some, "--root", str(root)])
    assert r.exit_code == 2, r.output
    assert "model version 1" in r.output and "--force" in r.output and "Traceback" not in r.output
    from purevfh.recording.batch import covered

    assert len(covered(exp.recordings_dir)) == 8  # every run in the sweep's batch recordings
    t_force = time.time_ns()
    r = _sweep(small, root, "--workers", "1", "--force")
    assert r.exit_code == 0, r.output
    m = pd.read_parquet(exp.metrics_dir)
    assert set(m["run_id"]) == old_ids and len(m) == 8
    # the old recordings are gone; any recording there now was written by this sweep
    # (the recorder skips runs that already have a recording, so a kept file keeps its time)
    after = list(exp.recordings_dir.rglob("*.rrd"))
    assert all(p.stat().st_mtime_ns >= t_force for p in after)
    assert set(covered(exp.recordings_dir)) <= old_ids
    assert json.loads(exp.manifest_path.read_text())["model_version"] == spec.MODEL_VERSION


def test_workers_1_and_2_give_identical_metrics(small, tmp_path):
    r1 = _sweep(small, tmp_path / "a", "--workers", "1", "--batch-lanes", "8")
    r2 = _sweep(small, tmp_path / "b", "--workers", "2", "--batch-lanes", "2")
    assert r1.exit_code == 0 and r2.exit_code == 0, r1.output + r2.output
    drop = ["wall_time_s", "written_ns"]
    a = Experiment("small", tmp_path / "a").read_metrics().drop(columns=drop)
    b = Experiment("small", tmp_path / "b").read_metrics().drop(columns=drop)
    a = a.sort_values("run_id").reset_index(drop=True)
    b = b.sort_values("run_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(a, b, check_exact=True)  # bit for bit


def test_dry_run_and_size_limit(small, tmp_path, monkeypatch):
    r = _sweep(small, tmp_path, "--dry-run")
    assert r.exit_code == 0 and "8 runs" in r.output and "pure_pursuit.lookahead_m" in r.output
    assert not (tmp_path / "small").exists()
    monkeypatch.setattr(planmod, "MAX_RUNS_WITHOUT_CONFIRM", 4)
    r = _sweep(small, tmp_path)
    assert r.exit_code == 2 and "--yes" in r.output


@pytest.mark.parametrize("args,needle", [
    (["--set", "pure_pursuit.lookahed_m=1,2"], "pure_pursuit.lookahead_m"),
    (["--set", "vfh.sectors=4"], "vfh.sectors"),
    (["--trajectories", "sometimes"], "--trajectories"),
])
def test_sweep_errors_exit_2(small, tmp_path, args, needle):
    r = _sweep(small, tmp_path, *args)
    assert r.exit_code == 2 and needle in r.output and "Traceback" not in r.output


def test_failing_run_is_recorded_and_sweep_goes_on(small, tmp_path, monkeypatch):
    real = tasks.run_batch

    def flaky(specs, trajectories="all", capture=False, engine=None):
        if any(s.params["pure_pursuit.lookahead_m"] == 1.0 and s.params["scenario.seed"] == 1
               for s in specs):
            raise RuntimeError("boom")
        return real(specs, trajectories=trajectories, engine=engine)

    monkeypatch.setattr(tasks, "run_batch", flaky)
    r = _sweep(small, tmp_path, "--workers", "1")
    assert r.exit_code == 1 and "boom" in r.output
    m = Experiment("small", tmp_path).read_metrics()
    assert len(m) == 8
    err = m[m["status"] == "error"]
    # Only the 2 failing runs (lookahead 1.0, seed 1, two layouts) are errors: the batch was
    # retried lane by lane.
    assert len(err) == 2 and (err["error"] == "RuntimeError: boom").all()
    # Error rows never sit beside the data: metrics/ holds the 6 finished runs, errors/ the
    # log of the 2 that raised (same parameter columns, null metrics).
    raw = pd.read_parquet(Experiment("small", tmp_path).metrics_dir)
    assert len(raw) == 6 and (raw["status"] == "ok").all() and raw["run_id"].is_unique
    log = pd.read_parquet(Experiment("small", tmp_path).errors_dir)
    assert len(log) == 2 and log["cte_rms_m"].isna().all()
    assert duckdb.sql(f"select count(*) from '{tmp_path}/small/errors/*.parquet' where "
                      f"status = 'error'").fetchall()[0][0] == 2
    monkeypatch.setattr(tasks, "run_batch", real)
    r = _sweep(small, tmp_path, "--workers", "1")  # errors are not "done": they re-run
    assert r.exit_code == 0 and "skipping 6 of 8" in r.output
    # the successful retry supersedes the error rows: one row per run id, all ok
    raw = pd.read_parquet(Experiment("small", tmp_path).metrics_dir)
    assert len(raw) == 8 and raw["run_id"].is_unique and (raw["status"] == "ok").all()
    assert (Experiment("small", tmp_path).read_metrics()["status"] == "ok").all()
    # the successful retry supersedes the error rows: one row per run id, all ok
    raw = pd.read_parquet(Experiment("small", tmp_path).metrics_dir)
    assert len(raw) == 8 and raw["run_id"].is_unique and (raw["status"] == "ok").all()
    assert (Experiment("small", tmp_path).read_metrics()["status"] == "ok").all()


def test_lock_prevents_concurrent_writers(small, tmp_path):
    """Another process holding the experiment's lock: sweep (and run) refuse in one line."""
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from purevfh.store.experiment import Experiment; "
         f"e = Experiment('small', {str(tmp_path)!r}); l = e.lock(); l.__enter__(); "
         "print('held', flush=True); time.sleep(60)"],
        env=_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        r = _sweep(small, tmp_path, "--workers", "1")
        assert r.exit_code == 2 and "being written by another command" in r.output
        assert f"pid {holder.pid}" in r.output
        r = runner.invoke(app, ["run", str(small), "--root", str(tmp_path), "--record", "none"])
        assert r.exit_code == 2 and "being written by another command" in r.output
    finally:
        holder.kill()
        holder.wait()


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO)
    return env


SLOW = config_toml(name="small", base=SWEEP, paths=SMALL_PATHS, sim={"max_time_s": 8.0},
                   sweep={"seeds": 6}).text


def test_sigkill_midway_then_restart_gives_complete_duplicate_free_set(tmp_path):
    cfg = tmp_path / "slow.toml"
    cfg.write_text(SLOW)  # 2 x 2 x 6 = 24 runs, batches of 2 lanes
    cmd = [sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root", str(tmp_path),
           "--workers", "1", "--batch-lanes", "2"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    exp = Experiment("small", tmp_path)
    deadline = time.time() + 120
    while len(exp.parts("metrics")) < 2 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = pd.read_parquet(exp.metrics_dir)
    assert 0 < len(before) < 24  # killed mid-way, with complete parts only
    r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"skipping {len(before)} of 24" in r.stdout
    after = pd.read_parquet(exp.metrics_dir)
    assert len(after) == 24 and after["run_id"].is_unique
    specs, _ = space.expand(config.load(cfg))
    assert set(after["run_id"]) == {s.run_id for s in specs}
    assert not list(exp.metrics_dir.glob(".*.tmp"))


def test_ctrl_c_finishes_batch_and_hints_resume(tmp_path):
    cfg = tmp_path / "slow.toml"
    # 96 runs: with the compiled kernels 24 runs could all be done before the signal landed
    cfg.write_text(config_toml(name="small", base=SWEEP, paths=SMALL_PATHS,
                               sim={"max_time_s": 8.0}, sweep={"seeds": 24}).text)
    cmd = [sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root", str(tmp_path),
           "--workers", "1", "--batch-lanes", "2"]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    exp = Experiment("small", tmp_path)
    deadline = time.time() + 120
    while len(exp.parts("metrics")) < 1 and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "run the same command again" in err
    m = pd.read_parquet(exp.metrics_dir)
    assert len(m) % 2 == 0 and m["run_id"].is_unique  # whole batches only
    assert json.loads(exp.manifest_path.read_text())["status"] == "interrupted"


def test_ls_and_show(small, tmp_path):
    assert _sweep(small, tmp_path, "--workers", "1").exit_code == 0
    r = runner.invoke(app, ["ls", "--root", str(tmp_path), "--json"])
    rows = json.loads(r.output)
    assert rows[0]["name"] == "small" and rows[0]["runs"] == 8 and rows[0]["status"] == "complete"
    m = Experiment("small", tmp_path).read_metrics()
    assert rows[0]["success_rate"] == pytest.approx(m["success"].mean())
    r = runner.invoke(app, ["show", "small", "--root", str(tmp_path), "--json", "--top", "3",
                            "--by", "cte_rms_m", "--where", "pure_pursuit.lookahead_m == 1.0"])
    got = json.loads(r.output)
    want = m[m["pure_pursuit.lookahead_m"] == 1.0].sort_values("cte_rms_m").head(3)
    assert [g["run_id"] for g in got] == list(want["run_id"])
    assert np.allclose([g["cte_rms_m"] for g in got], want["cte_rms_m"])
    r = runner.invoke(app, ["show", "smal", "--root", str(tmp_path)])
    assert r.exit_code == 2 and "small" in r.output  # close match offered
    r = runner.invoke(app, ["show", "small", "--root", str(tmp_path), "--by", "cte_rms"])
    assert r.exit_code == 2 and "cte_rms_m" in r.output
    r = runner.invoke(app, ["show", "small", "--root", str(tmp_path), "--where", "(("])
    assert r.exit_code == 2 and "--where" in r.output


def test_seed_config_without_sweep_table_runs_its_scenarios(tmp_path):
    cfg = config.load(REPO / "configs" / "seed.toml")
    specs, g = space.expand(cfg)
    assert len(specs) == 12 and g.size() == 1


def test_sweep_records_chosen_runs_in_workers(small, tmp_path):
    r = _sweep(small, tmp_path, "--workers", "2", "--record", "failed:1+sample:2")
    assert r.exit_code == 0, r.output
    exp = Experiment("small", tmp_path)
    m = exp.read_metrics()
    files = sorted(exp.recordings_dir.glob("*.rrd"))
    n_failed = int((~m["success"]).sum())
    # One failed run (if any) plus two sampled runs; they may coincide.
    assert 2 <= len(files) <= 2 + min(1, n_failed)
    assert {f.stem for f in files} <= set(m["run_id"])
    r = _sweep(small, tmp_path, "--workers", "1", "--record", "sometimes")
    assert r.exit_code == 2 and "--record" in r.output
