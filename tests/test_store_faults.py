"""Fault injection against the experiment store (issue 11): each numbered case of the review,
plus kill -9 at seeded random moments of a sweep. Every case asserts a one-line error or a clean
completion, the exit code, no row lost, no duplicate run id, nothing written outside the store
root and no process left behind; ``purevfh check`` names each damage and ``--repair`` followed by
a sweep restores a store whose metrics equal an undamaged run's (the oracle: the same sweep run
once without faults, bit for bit: runs are deterministic and independent of their batch).

Case 1 (names) is in test_store_names.py."""

from __future__ import annotations

import errno
import json
import os
import random
import signal
import stat
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import duckdb
import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import StoreError
from purevfh.store import atomic, check, parts
from purevfh.store import experiment as store
from purevfh.store.experiment import Experiment
from purevfh.study import plan as planmod
from purevfh.study import pool, tasks
from purevfh.study import sweep as sw
from tests.conftest import sweep_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]

CONFIG = sweep_toml("faults", seeds=4)
N_RUNS = 16
VOLATILE = ["wall_time_s", "written_ns"]


@pytest.fixture
def cfg(tmp_path):
    f = tmp_path / "faults.toml"
    f.write_text(CONFIG)
    return f


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The undamaged store's metrics: the oracle every repaired store must equal."""
    d = tmp_path_factory.mktemp("ref")
    (d / "faults.toml").write_text(CONFIG)
    r = runner.invoke(app, ["sweep", str(d / "faults.toml"), "--root", str(d / "e"),
                            "--workers", "1", "--record", "none"])
    assert r.exit_code == 0, r.output
    return _metrics(d / "e", "faults")


def _metrics(root, name="faults") -> pd.DataFrame:
    """What a reader of the dataset sees, in a canonical order, volatile columns aside."""
    df = pd.read_parquet(Path(root) / name / "metrics")
    df = df.drop(columns=[c for c in VOLATILE if c in df]).sort_values("run_id")
    return df[sorted(df.columns)].reset_index(drop=True)


def _same_metrics(got: pd.DataFrame, want: pd.DataFrame, rtol: float = 1e-12) -> None:
    """Same runs, same parameters and outcomes exactly; float metrics to ``rtol``: the metrics
    pass of a lane can differ in the last bits with its batch's composition (a few 1e-15,
    tracked by the model-structure issue) and between the engines (within 1e-9)."""
    assert list(got["run_id"]) == list(want["run_id"])
    floats = [c for c in want.columns if pd.api.types.is_float_dtype(want[c])]
    pd.testing.assert_frame_equal(got.drop(columns=floats), want.drop(columns=floats),
                                  check_exact=True)
    pd.testing.assert_frame_equal(got[floats], want[floats], check_exact=False, rtol=rtol,
                                  atol=0)


def _invariants(root, name="faults", complete=False, killed=False):
    """No duplicate run id, every part readable, no temporaries (``killed``: a SIGKILL may
    leave one, hidden from readers by its name and removed by the next writer); all runs
    when complete."""
    exp = Experiment(name, root)
    assert exp.damaged() == []
    m = pd.read_parquet(exp.metrics_dir) if exp.parts("metrics") else pd.DataFrame(
        columns=["run_id", "status"])
    assert m["run_id"].is_unique and (m["status"] == "ok").all()
    temps = list(exp.dir.rglob(".*.tmp"))
    assert not temps or killed
    assert not [t for t in temps if t.name.endswith(".parquet")]  # never read as data
    if complete:
        assert len(m) == N_RUNS
    return m


def _sweep(cfg, root, *args):
    return runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--record", "none",
                               *args])


def _one_line_error(r, code=2, needle=""):
    assert r.exit_code == code, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert needle in lines[0], r.output
    return lines[0]


def _check(root, name="faults", *args):
    return runner.invoke(app, ["check", name, "--root", str(root), *args])


def _repair_and_resume(cfg, root, reference, name="faults"):
    r = _check(root, name, "--repair")
    assert r.exit_code == 0, r.output
    r = _sweep(cfg, root, "--workers", "1", "--name", name)
    assert r.exit_code == 0, r.output
    assert _check(root, name).exit_code == 0
    _same_metrics(_metrics(root, name), reference)


# --- subprocess helpers ----------------------------------------------------------------------
def _env(tag: str, **extra) -> dict:
    env = dict(os.environ, PYTHONPATH=str(REPO), PUREVFH_TEST_TAG=tag, **extra)
    return env


def _tagged(tag: str) -> dict[int, int]:
    """pid -> ppid of live processes started with PUREVFH_TEST_TAG=tag (zombies have no
    environment and do not count: they hold nothing)."""
    out = {}
    needle = f"PUREVFH_TEST_TAG={tag}".encode()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if needle in (d / "environ").read_bytes().split(b"\0"):
                stat_line = (d / "stat").read_text()
                out[int(d.name)] = int(stat_line.rsplit(")", 1)[1].split()[1])
        except OSError:
            continue
    return out


def _wait_gone(tag: str, timeout_s: float = 10.0) -> dict[int, int]:
    deadline = time.time() + timeout_s
    left = _tagged(tag)
    while left and time.time() < deadline:
        time.sleep(0.05)
        left = _tagged(tag)
    return left


def _popen_sweep(cfg, root, tag, *args, **env):
    cmd = [sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root", str(root),
           "--record", "none", *args]
    return subprocess.Popen(cmd, env=_env(tag, **env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


# --- case 2 ----------------------------------------------------------------------------------
def test_case2_force_with_an_empty_part_deletes_nothing(cfg, tmp_path, reference):
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1", "--batch-lanes", "4").exit_code == 0
    exp = Experiment("faults", root)
    victim = exp.parts("trajectories")[0]
    victim.write_bytes(b"")  # `: > part`
    before = sorted(p.name for p in exp.parts("metrics"))
    r = _sweep(cfg, root, "--workers", "1", "--force")
    _one_line_error(r, 2, victim.name)
    assert "check faults --repair" in r.output
    assert sorted(p.name for p in exp.parts("metrics")) == before  # nothing deleted
    rows = json.loads(runner.invoke(app, ["ls", "--root", str(root), "--json"]).output)
    assert rows[0]["runs"] == N_RUNS and rows[0]["status"].startswith("damaged")
    r = _check(root)
    assert r.exit_code == 1 and "part-damaged" in r.output and victim.name in r.output
    _repair_and_resume(cfg, root, reference)
    assert list((exp.quarantine_dir).rglob(victim.name))  # set aside, not deleted


# --- case 3 ----------------------------------------------------------------------------------
def test_case3_one_corrupt_metrics_part_is_contained(cfg, tmp_path, reference):
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1", "--batch-lanes", "4").exit_code == 0
    assert _sweep(cfg, root, "--workers", "1", "--name", "other").exit_code == 0
    exp = Experiment("faults", root)
    victim = exp.parts("metrics")[1]
    os.truncate(victim, 1000)
    r = runner.invoke(app, ["ls", "--root", str(root), "--json"])
    assert r.exit_code == 0, r.output
    rows = {x["name"]: x for x in json.loads(r.output)}
    assert rows["faults"]["status"].startswith("damaged") and rows["faults"]["runs"] == 12
    assert rows["other"]["status"] == "complete" and rows["other"]["runs"] == N_RUNS
    some = _metrics(root, "other")["run_id"][0]
    for args in (["show", "faults"], ["report", "faults", "-o", str(tmp_path / "rep")],
                 ["record", "faults", some], ["config", "faults", some]):
        r = runner.invoke(app, [*args, "--root", str(root)])
        if "No such command" in r.output:
            continue  # `config` arrives with the CLI work of issue 12
        _one_line_error(r, 2, victim.name)
    _one_line_error(_sweep(cfg, root, "--workers", "1"), 2, victim.name)
    r = _check(root)
    assert r.exit_code == 1 and victim.name in r.output and "unreadable" in r.output
    _repair_and_resume(cfg, root, reference)


# --- case 4 ----------------------------------------------------------------------------------
def test_case4_run_adds_runs_and_never_replaces(tmp_path):
    root = tmp_path / "e"
    seed = REPO / "configs" / "seed.toml"
    base = ["run", str(seed), "--root", str(root), "--record", "none"]
    assert runner.invoke(app, base).exit_code == 0
    assert runner.invoke(app, [*base, "--set", "pure_pursuit.lookahead_m=0.5"]).exit_code == 0
    m = pd.read_parquet(root / "seed" / "metrics")
    assert len(m) == 24 and m["run_id"].is_unique  # both invocations kept (12 + 12)
    r = runner.invoke(app, base)  # the same runs again: nothing added, nothing replaced
    assert r.exit_code == 0 and "12 already stored" in r.output
    assert len(pd.read_parquet(root / "seed" / "metrics")) == 24
    man = json.loads((root / "seed" / "manifest.json").read_text())
    assert [i["kind"] for i in man["invocations"]] == ["run"] * 3
    assert man["invocations"][1]["overrides"] == {"pure_pursuit.lookahead_m": 0.5}
    assert man["runs"] == 24 and man["status"] == "complete"


def test_case4_run_into_a_sweep_experiment_keeps_its_manifest(cfg, tmp_path):
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1").exit_code == 0
    r = runner.invoke(app, ["run", str(cfg), "--root", str(root), "--record", "none",
                            "--set", "sim.max_time_s=5"])
    assert r.exit_code == 0, r.output
    m = pd.read_parquet(root / "faults" / "metrics")
    assert len(m) == 2 * N_RUNS and m["run_id"].is_unique
    man = json.loads((root / "faults" / "manifest.json").read_text())
    assert [i["kind"] for i in man["invocations"]] == ["sweep", "run"]
    assert man["axes"]["pure_pursuit.lookahead_m"] == [0.5, 1.0]  # axes kept


# --- case 5 ----------------------------------------------------------------------------------
def test_case5_retried_errors_leave_one_row_per_run(cfg, tmp_path):
    """A batch that kills its worker every time is resubmitted alone MAX_ATTEMPTS times, then
    its runs are marked error (the others complete); the re-run without the fault supersedes
    the error rows, and pandas, DuckDB, ls and the report then count the same runs."""
    from purevfh.study import config, space

    root = tmp_path / "e"
    doomed = space.expand(config.load(cfg))[0][5].run_id
    tag = uuid.uuid4().hex
    p = _popen_sweep(cfg, root, tag, "--workers", "2", "--batch-lanes", "2",
                     **{tasks.FAULT_ENV: f"kill:{doomed}"})
    out, err = p.communicate(timeout=240)
    assert p.returncode == 1, out + err
    assert "worker process died" in err and "on 3 attempts" in err
    exp = Experiment("faults", root)
    errors = pd.read_parquet(exp.errors_dir)
    doomed_ids = set(errors["run_id"])
    assert doomed in doomed_ids and len(doomed_ids) == 2  # its batch of 2 lanes, no other
    assert errors["attempt"].eq(pool.MAX_ATTEMPTS).all()
    m = pd.read_parquet(exp.metrics_dir)
    assert m["run_id"].is_unique and not (set(m["run_id"]) & doomed_ids)
    total = len(m) + len(doomed_ids)
    assert total == N_RUNS
    assert json.loads(exp.manifest_path.read_text())["status"] == "failed"
    assert not _wait_gone(tag)
    r = _sweep(cfg, root, "--workers", "1")
    assert r.exit_code == 0 and f"skipping {len(m)} of {total}" in r.output, r.output
    m = pd.read_parquet(exp.metrics_dir)
    assert len(m) == total and m["run_id"].is_unique and (m["status"] == "ok").all()
    n, rate = duckdb.sql(f"select count(*), avg(success::int) from "
                         f"'{exp.metrics_dir}/*.parquet'").fetchall()[0]
    ls = json.loads(runner.invoke(app, ["ls", "--root", str(root), "--json"]).output)[0]
    from purevfh.report.build import build_report

    rep = build_report(["faults"], root, tmp_path / "rep")
    assert n == ls["runs"] == rep["runs"] == total
    assert rate == pytest.approx(ls["success_rate"]) == pytest.approx(rep["successes"] / total)
    assert ls["errors"] == 0


# --- case 6 ----------------------------------------------------------------------------------
def test_case6_a_changed_config_is_not_mixed_in(cfg, tmp_path, reference):
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1").exit_code == 0
    changed = tmp_path / "changed.toml"
    changed.write_text(CONFIG.replace("circles = [[3.5, 2.0, 0.4]]", "circles = [[3.5, 2.2, 0.4]]"))
    line = _one_line_error(_sweep(changed, root, "--workers", "1"), 2, "another config")
    assert "layouts.pillar.circles" in line and "--force" in line and "--name" in line
    _same_metrics(_metrics(root), reference)  # untouched
    # extending the grid (axes only) is not a change of config
    r = _sweep(cfg, root, "--workers", "1", "--set", "pure_pursuit.lookahead_m=0.5,1.0,1.5")
    assert r.exit_code == 0 and f"skipping {N_RUNS} of 24" in r.output
    # a new --name keeps both; the old runs stay rebuildable (record works)
    assert _sweep(changed, root, "--workers", "1", "--name", "changed").exit_code == 0
    some = _metrics(root)["run_id"][0]
    assert runner.invoke(app, ["record", "faults", some, "--root", str(root)]).exit_code == 0
    # --force replaces: only the new config's runs remain, nothing of the old is mixed in
    r = _sweep(changed, root, "--workers", "1", "--force")
    assert r.exit_code == 0 and "replacing all runs" in r.output, r.output
    got = _metrics(root)
    assert len(got) == N_RUNS
    pd.testing.assert_frame_equal(got, _metrics(root, "changed"), check_exact=True)
    man = json.loads((root / "faults" / "manifest.json").read_text())
    assert man["config_hash"] == store.config_hash(man["config"])
    assert "3.5, 2.2" in json.dumps(man["config"]) and len(man["invocations"]) == 1
    assert not (root / "faults" / "replaced").exists()  # old data deleted once complete
    assert not list((root / "faults" / "recordings").glob("*.rrd"))  # old recordings gone


# --- case 7 ----------------------------------------------------------------------------------
def test_case7_a_killed_worker_is_survived(cfg, tmp_path, reference):
    root = tmp_path / "e"
    tag = uuid.uuid4().hex
    p = _popen_sweep(cfg, root, tag, "--workers", "2", "--batch-lanes", "1", "--engine",
                     "numpy")
    exp = Experiment("faults", root)
    deadline = time.time() + 120
    victim = None
    while victim is None and time.time() < deadline and p.poll() is None:
        procs = _tagged(tag)
        workers = [pid for pid, ppid in procs.items() if ppid in procs and ppid != p.pid]
        if workers and exp.parts("metrics"):
            victim = workers[0]
            os.kill(victim, signal.SIGKILL)
        time.sleep(0.02)
    out, err = p.communicate(timeout=240)
    assert victim is not None, "the sweep ended before a worker could be killed"
    assert p.returncode == 0, out + err
    assert "resubmitted" in out
    _invariants(root, complete=True)
    _same_metrics(_metrics(root), reference, rtol=1e-9)  # numpy engine vs numba reference
    man = json.loads(exp.manifest_path.read_text())
    assert man["status"] == "complete" and man["invocations"][-1]["retried"] >= 1
    assert not _wait_gone(tag)


# --- cases 7 (manifest) and 8, and kill -9 at random moments ---------------------------------
def test_kill9_at_random_moments_20_trials(cfg, tmp_path, reference):
    """20 seeded trials on one experiment: a sweep (every other one --force, so kills land in
    the superseding code too) is killed with SIGKILL at a random moment; after each kill no
    process of it is left, every part is readable, no run id is duplicated, no row of a
    finished run is lost, and ls shows the status as not running. A final sweep completes and
    equals the undamaged reference."""
    root = tmp_path / "e"
    rng = random.Random(11)
    exp = Experiment("faults", root)
    finished: set[str] = set()
    for trial in range(20):
        tag = uuid.uuid4().hex
        args = ["--workers", "2", "--batch-lanes", "2"] + (["--force"] if trial % 2 else [])
        p = _popen_sweep(cfg, root, tag, *args)
        time.sleep(rng.uniform(0.0, 3.5))
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=60)
        left = _wait_gone(tag)
        assert not left, f"trial {trial}: processes left behind: {left}"
        m = _invariants(root, killed=True)
        assert finished <= set(m["run_id"]), f"trial {trial}: finished runs lost"
        finished = set(m["run_id"])
        if exp.manifest_path.exists():
            assert exp.status() != "running"
    r = _sweep(cfg, root, "--workers", "2")
    assert r.exit_code == 0, r.output
    _invariants(root, complete=True)
    assert _check(root).exit_code == 0
    _same_metrics(_metrics(root), reference)


def test_case7_stale_running_status_is_recognised(cfg, tmp_path):
    root = tmp_path / "e"
    tag = uuid.uuid4().hex
    p = _popen_sweep(cfg, root, tag, "--workers", "1", "--batch-lanes", "1")
    exp = Experiment("faults", root)
    deadline = time.time() + 120
    while not exp.parts("metrics") and time.time() < deadline:
        time.sleep(0.02)
    assert json.loads(exp.manifest_path.read_text())["status"] == "running"
    assert store.lock_holder(exp) == p.pid  # alive: its status is real
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    assert not _wait_gone(tag)
    assert json.loads(exp.manifest_path.read_text())["status"] == "running"  # as left
    rows = json.loads(runner.invoke(app, ["ls", "--root", str(root), "--json"]).output)
    assert rows[0]["status"] == "interrupted"  # the writer is gone (lock free)
    r = _check(root)
    assert r.exit_code == 1 and "stale-status" in r.output
    assert _check(root, "faults", "--repair").exit_code == 0
    assert json.loads(exp.manifest_path.read_text())["status"] == "interrupted"


def test_sigterm_and_sighup_end_a_sweep_like_ctrl_c(cfg, tmp_path):
    for sig in (signal.SIGTERM, signal.SIGHUP):
        root = tmp_path / sig.name
        tag = uuid.uuid4().hex
        p = _popen_sweep(cfg, root, tag, "--workers", "2", "--batch-lanes", "1")
        exp = Experiment("faults", root)
        deadline = time.time() + 120
        while not exp.parts("metrics") and time.time() < deadline and p.poll() is None:
            time.sleep(0.02)
        p.send_signal(sig)
        out, err = p.communicate(timeout=120)
        assert p.returncode == 130, (sig, out, err)
        assert "run the same command again" in err
        assert json.loads(exp.manifest_path.read_text())["status"] == "interrupted"
        _invariants(root)
        assert not _wait_gone(tag)


# --- case 9 and full disk --------------------------------------------------------------------
def _deny_writes_under(monkeypatch, root: Path, err=errno.EACCES):
    """Fault-injecting writer: creating any file under ``root`` fails with ``err`` (what a
    read-only store, a permission problem or a full disk does), the rest of the machine is
    unaffected. Root ignores permission bits, so chmod alone proves nothing here."""
    real_open, real_mkstemp = os.open, tempfile.mkstemp
    root = str(root.resolve())

    def guarded(path):
        if str(Path(path).resolve()).startswith(root):
            raise OSError(err, os.strerror(err), str(path))

    def fake_open(path, flags, *a, **k):
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
            guarded(path)
        return real_open(path, flags, *a, **k)

    def fake_mkstemp(*a, dir=None, **k):
        guarded(dir)
        return real_mkstemp(*a, dir=dir, **k)

    monkeypatch.setattr(os, "open", fake_open)
    monkeypatch.setattr(tempfile, "mkstemp", fake_mkstemp)


def test_case9_read_only_store(cfg, tmp_path, monkeypatch):
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1", "--set", "pure_pursuit.lookahead_m=0.5"
                  ).exit_code == 0
    before = _metrics(root)
    some = before["run_id"][0]
    _deny_writes_under(monkeypatch, root)
    for args in (["sweep", str(cfg)], ["run", str(cfg)], ["record", "faults", some]):
        r = runner.invoke(app, [*args, "--root", str(root)])
        line = _one_line_error(r, 2, "Permission denied")
        assert str(root) in line
    pd.testing.assert_frame_equal(_metrics(root), before)  # nothing changed
    assert not list(root.rglob(".*.tmp"))
    # reading still works on a read-only store
    assert runner.invoke(app, ["ls", "--root", str(root)]).exit_code == 0
    assert runner.invoke(app, ["show", "faults", "--root", str(root)]).exit_code == 0
    assert _check(root).exit_code == 0


def test_full_disk_mid_sweep_loses_nothing(cfg, tmp_path, monkeypatch, reference):
    """The 3rd part write fails with ENOSPC: one-line error, parts written before stay whole,
    no temporaries, the manifest says failed; a resumed sweep completes to the reference."""
    root = tmp_path / "e"
    real = store.pq_write_table if hasattr(store, "pq_write_table") else None
    import pyarrow.parquet as pq

    real = pq.write_table
    calls = {"n": 0}

    def failing(table, where, **k):
        calls["n"] += 1
        if calls["n"] == 3:
            with open(where, "wb") as f:
                f.write(b"PAR1 half")  # a torn write: must never become visible
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), where)
        return real(table, where, **k)

    monkeypatch.setattr(pq, "write_table", failing)
    r = _sweep(cfg, root, "--workers", "1", "--batch-lanes", "4")
    line = _one_line_error(r, 2, "no space left on device")
    assert "nothing was half-written" in line
    monkeypatch.setattr(pq, "write_table", real)
    m = _invariants(root)
    assert 0 < len(m) < N_RUNS
    assert json.loads((root / "faults" / "manifest.json").read_text())["status"] == "failed"
    assert _sweep(cfg, root, "--workers", "1").exit_code == 0
    _same_metrics(_metrics(root), reference)


def test_full_disk_on_a_real_tiny_filesystem(cfg, tmp_path, reference):
    """The same on a real 160 KiB tmpfs (needs mount rights, as CI's root has)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        r = _sweep(cfg, mnt / "e", "--workers", "1", "--batch-lanes", "1",
                   "--trajectories", "all")
        line = _one_line_error(r, 2, "no space left on device")
        assert str(mnt) in line
        _invariants(mnt / "e")
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


# --- case 10 ---------------------------------------------------------------------------------
def test_case10_plan_is_made_under_the_lock(cfg, tmp_path, monkeypatch):
    """A plan made without the lock is redone by run_sweep once it holds the lock: runs a
    concurrent writer finished in between are skipped, not duplicated."""
    from purevfh.study import config, space

    root = tmp_path / "e"
    c = config.load(cfg)
    exp = Experiment("faults", root)
    stale = planmod.plan(c, None, exp)  # no lock held: 16 to run
    assert len(stale.todo) == N_RUNS and stale.lock_entry is None
    assert _sweep(cfg, root, "--workers", "1").exit_code == 0  # "another writer" finishes
    summary = sw.run_sweep(stale, c, workers=1, trajectories="none")
    assert summary.done == 0 and summary.skipped == N_RUNS
    m = pd.read_parquet(exp.metrics_dir)
    assert len(m) == N_RUNS and m["run_id"].is_unique
    assert {s.run_id for s in space.expand(c)[0]} == set(m["run_id"])


def test_case10_two_concurrent_sweeps_one_refused(cfg, tmp_path, reference):
    root = tmp_path / "e"
    tags = [uuid.uuid4().hex, uuid.uuid4().hex]
    ps = [_popen_sweep(cfg, root, t, "--workers", "1") for t in tags]
    outs = [p.communicate(timeout=240) for p in ps]
    codes = sorted(p.returncode for p in ps)
    assert codes in ([0, 0], [0, 2]), outs  # either serialised by chance or one refused
    if codes == [0, 2]:
        err = [o[1] for p, o in zip(ps, outs, strict=True) if p.returncode == 2][0]
        assert "being written by another command" in err
    _invariants(root, complete=True)
    _same_metrics(_metrics(root), reference)


# --- case 11 ---------------------------------------------------------------------------------
def test_case11_files_honour_the_umask(cfg, tmp_path):
    old = os.umask(0o022)
    try:
        root = tmp_path / "e"
        r = _sweep(cfg, root, "--workers", "1", "--set", "pure_pursuit.lookahead_m=0.5")
        assert r.exit_code == 0
        files = [p for p in (root / "faults").rglob("*") if p.is_file()]
        assert any(p.suffix == ".parquet" for p in files) and any(
            p.name == "manifest.json" for p in files)
        for p in files:
            assert stat.S_IMODE(p.stat().st_mode) == 0o644, p
        os.umask(0o077)
        atomic.atomic_write_bytes(tmp_path / "private.txt", b"x")
        assert stat.S_IMODE((tmp_path / "private.txt").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_check_names_every_kind_of_damage(cfg, tmp_path):
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1", "--batch-lanes", "4").exit_code == 0
    exp = Experiment("faults", root)
    assert _check(root).exit_code == 0
    # a duplicated metrics part, an orphan recording, a temporary, an error row in metrics
    part = exp.parts("metrics")[0]
    df = pd.read_parquet(part)
    atomic.atomic_write_parquet(exp.metrics_dir / "part-99999999999999999999-dup.parquet", df)
    exp.recordings_dir.mkdir(exist_ok=True)
    (exp.recordings_dir / "0123456789abcdef.rrd").write_bytes(b"x")
    (exp.metrics_dir / ".part-x.parquet.abc.tmp").write_bytes(b"x")
    out = _check(root).output
    for code in ("duplicate-run-ids", "orphan-recordings", "temporaries"):
        assert code in out, out
    found = {f.code for f in check.check_experiment(exp)}
    assert found == {"duplicate-run-ids", "orphan-recordings", "temporaries"}
    assert _check(root, "faults", "--repair").exit_code == 0
    assert check.check_experiment(exp) == []
    m = pd.read_parquet(exp.metrics_dir)
    assert len(m) == N_RUNS and m["run_id"].is_unique


def test_store_surgery_reads_parts_through_read_part(cfg, tmp_path):
    """Issue 23: the store's surgery reads every part through read_part's damage handling. A
    part a forced re-run indexed, torn before its rows are replaced, stops ``place`` with the
    one line naming the part and the repair (not a pyarrow traceback), and nothing is
    written."""
    root = tmp_path / "e"
    assert _sweep(cfg, root, "--workers", "1").exit_code == 0
    exp = Experiment("faults", root)
    m = exp.read_metrics()
    index = parts.part_index(exp, "metrics", set(m["run_id"]))
    assert sorted(index) == exp.parts("metrics")
    for part in index:
        part.write_bytes(b"PAR1 torn")
    with pytest.raises(StoreError) as e:
        parts.place(exp, "metrics", m, "new", index)
    assert len(str(e.value).splitlines()) == 1
    assert str(sorted(index)[0]) in str(e.value) and "check faults --repair" in str(e.value)
    assert exp.parts("metrics") == sorted(index)  # no new part, the torn ones as they were
