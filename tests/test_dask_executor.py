"""The executor layer of issue 16 without a separate cluster: option errors, the missing extra,
the per-task software check, how Dask failures are classified, batch sizing, idempotent writes,
and one sweep on a LocalCluster (``--executor dask`` without an address)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from concurrent.futures import CancelledError, Future
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.store.experiment import Experiment
from purevfh.study import config, space
from purevfh.study import executors as ex
from purevfh.study import plan as planmod
from purevfh.study import sweep as sw
from tests.conftest import SWEEP, config_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]

N_RUNS = 8  # 2 lookaheads x 2 layouts x 2 seeds


@pytest.fixture
def cfg(tmp_path):
    return config_toml(tmp_path, "dx", base=SWEEP, sweep={"seeds": 2}).path


def _sweep(cfg, root, *args):
    return runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--record", "none",
                               *args])


def _one_line_error(r, needle: str) -> str:
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert needle in lines[0], r.output
    return lines[0]


def _metrics(root, name="dx") -> pd.DataFrame:
    df = pd.read_parquet(Path(root) / name / "metrics").drop(columns=["wall_time_s",
                                                                     "written_ns"])
    return df.sort_values("run_id")[sorted(df.columns)].reset_index(drop=True)


# --- options ---------------------------------------------------------------------------------
def test_executor_dask_without_the_extra_says_how_to_install_it(cfg, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # as if dask were not installed
    r = _sweep(cfg, tmp_path / "e", "--executor", "dask")
    line = _one_line_error(r, "--executor dask: Dask is not installed")
    assert "pip install 'purevfh[dask]'" in line
    assert not (tmp_path / "e").exists()


def test_scheduler_needs_the_dask_executor_and_executor_names_are_checked(cfg, tmp_path):
    r = _sweep(cfg, tmp_path / "e", "--scheduler", "tcp://127.0.0.1:8786")
    _one_line_error(r, "--scheduler: only with --executor dask")
    r = _sweep(cfg, tmp_path / "e", "--executor", "spark")
    _one_line_error(r, "--executor: expected local | dask, got 'spark'")
    assert not (tmp_path / "e").exists()


def test_unreachable_scheduler_from_the_environment_is_one_line(cfg, tmp_path, monkeypatch):
    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setenv(ex.SCHEDULER_ENV, f"tcp://127.0.0.1:{port}")
    monkeypatch.setattr(ex, "CONNECT_TIMEOUT_S", 1)
    r = _sweep(cfg, tmp_path / "e", "--executor", "dask")
    _one_line_error(r, f"--scheduler tcp://127.0.0.1:{port}: cannot reach a Dask scheduler")
    assert not (tmp_path / "e").exists()  # nothing written: connected before the lock


# --- the software check and failure classes --------------------------------------------------
def _add(a, b):
    return a + b


def _boom():
    raise MemoryError("no room\nsecond line")


def test_run_checked_refuses_another_identity_and_sends_failures_as_one_line():
    mine = ex.software_identity()
    assert ex.run_checked(mine, ex.Call(_add, (2, 3))) == 5
    other = dict(mine, numba="0.1", model_version="99")
    with pytest.raises(ex.WorkerMismatch) as e:
        ex.run_checked(other, ex.Call(_add, (2, 3)))
    # the worker (this process) names what it has and what the client has
    assert f"model_version {mine['model_version']} (client: 99)" in str(e.value)
    assert f"numba {mine['numba']} (client: 0.1)" in str(e.value)
    assert "purevfh" not in str(e.value).split(" has ")[1].split(";")[0]  # purevfh is equal
    with pytest.raises(ex.TaskFailed, match=r"^MemoryError: no room$"):
        ex.run_checked(mine, ex.Call(_boom, ()))


class _Stub:
    """A DaskPool's surface without a cluster: classify and the fields it reads."""


def _stub_pool() -> ex.DaskPool:
    pool = object.__new__(ex.DaskPool)
    client = _Stub()
    client.scheduler = _Stub()
    client.scheduler.address = "tcp://127.0.0.1:8786"
    pool.client, pool.cluster, pool.scheduler = client, None, "tcp://127.0.0.1:8786"
    pool.identity = ex.software_identity()
    pool.workers = 2
    return pool


def test_dask_failures_are_classified():
    from distributed import KilledWorker

    pool = _stub_pool()
    # allowed-failures 3 (Dask's default): the 4th worker to die gives the task up
    f = pool.classify(KilledWorker("purevfh-batch-x", None, 3))
    assert f == ex.Failure(ex.GAVE_UP, "worker process died (killed or out of memory) on 4 "
                                       "attempts", 4)
    assert pool.classify(ex.WorkerMismatch("other")).kind == ex.FATAL
    lost = pool.classify(CancelledError())
    assert lost.kind == ex.FATAL and "lost the Dask scheduler tcp://127.0.0.1:8786" in \
        lost.message
    no_module = pool.classify(Exception("ModuleNotFoundError(\"No module named 'purevfh'\")"))
    assert no_module.kind == ex.FATAL and "cannot run purevfh tasks" in no_module.message
    assert pool.classify(ValueError("x")) == ex.Failure(ex.FAILED, "worker failed: "
                                                                  "ValueError('x')")


class _FakeCluster(ex.DaskPool):
    """Runs each task here, at once; the batch holding ``doomed`` fails like a task whose
    workers all died (KilledWorker)."""

    def __init__(self, doomed: str):
        stub = _stub_pool()
        self.__dict__.update({k: getattr(stub, k) for k in
                              ("client", "cluster", "scheduler", "identity", "workers")})
        self.doomed = doomed
        self.keys: list[str] = []

    def submit(self, fn, *args, key=None):
        from distributed import KilledWorker

        self.keys.append(key)
        f: Future = Future()
        if any(s.run_id == self.doomed for s in args[0]):
            f.set_exception(KilledWorker(key, None, 3))
        else:
            f.set_result(ex.run_checked(self.identity, ex.Call(fn, args)))
        return f

    def close(self):
        pass


def test_a_task_the_cluster_gave_up_marks_its_runs_error_and_the_sweep_goes_on(cfg, tmp_path):
    c = config.load(cfg)
    exp = Experiment("dx", tmp_path / "e")
    specs, _ = space.expand(c)
    pool = _FakeCluster(doomed=specs[0].run_id)
    with exp.lock("sweep"):
        p = planmod.plan(c, {}, exp, pool.workers, batch_lanes=2, min_task_s=pool.min_task_s)
        summary = sw.run_sweep(p, c, workers=pool.workers, trajectories="none",
                               executor=pool)
    # 4 batches of 2 lanes; the doomed one's 2 runs are errors, the other 6 are done
    assert (summary.done, summary.failed) == (N_RUNS - 2, 2)
    errors = exp.read_errors()
    assert sorted(errors["run_id"]) == sorted(s.run_id for s in p.batches[0])
    assert set(errors["attempt"]) == {4}
    assert set(errors["error"]) == {"worker process died (killed or out of memory) on 4 "
                                    "attempts"}
    # task keys name the batch's content: the same batch gets the same key, others differ
    assert len(set(pool.keys)) == 4 and all(k.startswith("purevfh-batch-") for k in pool.keys)
    assert ex.task_key("batch", p.batches[1], "none", "auto") == \
        ex.task_key("batch", list(reversed(p.batches[1])), "none", "auto")


# --- batches and writes ----------------------------------------------------------------------
def test_dask_batches_carry_half_a_second_and_local_ones_are_unchanged(tmp_path):
    c = config.load(REPO / "configs" / "seed_study.toml")
    expanded = space.expand(c)
    exp = Experiment("seed_study", tmp_path)
    # the seed study: 120 s / 0.05 s = 2,400 steps a lane, at SECONDS_PER_LANE_STEP = 1 us:
    # 0.5 s / (2,400 x 1e-6 s) = 208.3 -> 209 lanes at least
    assert planmod.lanes_for_seconds(0.5, expanded[0]) == 209
    local = planmod.plan(c, {}, exp, 2, expanded=expanded)
    dask2 = planmod.plan(c, {}, exp, 2, expanded=expanded, min_task_s=0.5)
    dask100 = planmod.plan(c, {}, exp, 100, expanded=expanded, min_task_s=0.5)
    # 8,640 runs on 2 workers: ceil(8640 / 8) = 1080 -> MAX_LANES 256 for both executors (the
    # same batches: bit-equal metrics); on 100 workers ceil(8640 / 400) = 22 lanes would be
    # 2 ms tasks, so the floor of 209 applies
    assert max(len(b) for b in local.batches) == max(len(b) for b in dask2.batches) == 256
    assert [len(b) for b in local.batches] == [len(b) for b in dask2.batches]
    assert max(len(b) for b in dask100.batches) == 209
    assert planmod.choose_batch_lanes(N_RUNS, 2) == planmod.MIN_LANES  # min_lanes 0: as before


def test_a_result_delivered_twice_adds_no_row():
    metrics = pd.DataFrame({"run_id": ["a", "b", "c"], "x": [1.0, 2.0, 3.0]})
    traj = pd.DataFrame({"run_id": ["a", "a", "b", "c"], "step": np.arange(4)})
    written = {"b"}
    m, t = sw.unwritten(metrics, traj, written)
    assert list(m["run_id"]) == ["a", "c"] and list(t["step"]) == [0, 1, 3]
    assert written == {"a", "b", "c"}
    m, t = sw.unwritten(metrics, traj, written)  # the same result again: nothing left
    assert len(m) == 0 and len(t) == 0


# --- a LocalCluster --------------------------------------------------------------------------
def test_executor_dask_without_an_address_runs_on_a_local_cluster(cfg, tmp_path):
    r = _sweep(cfg, tmp_path / "local", "--workers", "2", "--batch-lanes", "2")
    assert r.exit_code == 0, r.output
    r = _sweep(cfg, tmp_path / "dask", "--workers", "2", "--batch-lanes", "2", "--executor",
               "dask")
    assert r.exit_code == 0, r.output
    assert "dask: 2 worker threads at tcp://127.0.0.1:" in r.output
    assert "(LocalCluster)" in r.output and f"{N_RUNS}/{N_RUNS}" in r.output
    # the same 4 batches of 2 lanes: the same bits
    pd.testing.assert_frame_equal(_metrics(tmp_path / "dask"), _metrics(tmp_path / "local"),
                                  check_exact=True)


def _tagged(tag: str) -> list[int]:
    """Live processes (zombies aside) started with PUREVFH_TEST_TAG=tag in their environment."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                env = (d / "environ").read_bytes().split(b"\0")
                state = (d / "stat").read_text().rsplit(")", 1)[1].split()[0]
            except OSError:
                continue
            if f"PUREVFH_TEST_TAG={tag}".encode() in env and state not in ("Z", "X"):
                out.append(int(d.name))
    return out


def test_ctrl_c_on_a_local_cluster_finishes_running_batches_and_stops_everything(tmp_path):
    # Ctrl-C in a terminal reaches the whole foreground process group, the LocalCluster's
    # worker processes included: they leave it to the sweep, which lets the batches in flight
    # finish, saves them and exits 130 with every process of it gone.
    tag = uuid.uuid4().hex
    root = tmp_path / "e"
    exp = Experiment("seed_study", root)
    cmd = [sys.executable, "-m", "purevfh.cli", "sweep", str(REPO / "configs" / "seed_study.toml"),
           "--root", str(root), "--executor", "dask", "--workers", "2", "--batch-lanes", "64",
           "--record", "none", "--trajectories", "none"]
    p = subprocess.Popen(cmd, env=dict(os.environ, PYTHONPATH=str(REPO), PUREVFH_TEST_TAG=tag),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.time() + 120
        while time.time() < deadline and p.poll() is None and not exp.parts("metrics"):
            time.sleep(0.01)
        assert len(_tagged(tag)) >= 3  # the sweep and its two worker processes
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 130, out + err
    assert "interrupted: finished batches are saved" in err and "Traceback" not in err
    m = pd.read_parquet(exp.metrics_dir)
    assert 0 < len(m) < 8640 and m["run_id"].is_unique
    assert Experiment("seed_study", root).read_manifest()["status"] == "interrupted"
    deadline = time.time() + 10
    while _tagged(tag) and time.time() < deadline:
        time.sleep(0.05)
    assert not _tagged(tag)


def test_a_half_built_future_left_by_ctrl_c_prints_no_traceback():
    # a Ctrl-C inside distributed.Future's constructor leaves one whose __del__ raises
    # AttributeError ('_client'); the sweep's filter drops exactly that, other unraisable
    # exceptions still print
    code = ("import distributed\nfrom purevfh.study import executors as ex\n"
            "ex._ignore_unborn_future_del()\n"
            "f = distributed.Future.__new__(distributed.Future)\ndel f\n"
            "class C:\n    def __del__(self):\n        raise RuntimeError('still shown')\n"
            "c = C()\ndel c\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(REPO)), timeout=60)
    assert r.returncode == 0, r.stderr
    assert "_client" not in r.stderr and "still shown" in r.stderr
