"""Sweeps on a real Dask cluster (issue 16): ``dask scheduler`` and ``dask worker`` processes
bound to 127.0.0.1 on free ports, a ``purevfh sweep --executor dask --scheduler ...`` run as a
real process, checked against the local process pool.

Oracle: the same batches (``--batch-lanes``) and seeds simulated by the local pool. Lanes are
independent and a batch's numbers depend only on its composition, so the cluster's metrics
must equal the local ones bit for bit, whichever worker ran which batch and in whatever order
the results arrived. Every test stops every process it started (process groups, in finally).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

import purevfh
from purevfh.cli.app import app
from purevfh.store.experiment import Experiment
from tests.conftest import SWEEP, config_toml

distributed = pytest.importorskip("distributed")

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]
DASK = Path(sys.executable).with_name("dask")
VOLATILE = ["wall_time_s", "written_ns"]

N_RUNS = 16  # 2 lookaheads x 2 layouts x 4 seeds


@pytest.fixture
def cfg(tmp_path):
    return config_toml(tmp_path, "cluster", base=SWEEP, sweep={"seeds": 4}).path


def _kill_group(p: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """SIGKILL a process group (a worker's nanny, its worker and helpers; nothing of them needs
    a graceful end) and wait until no process of it is left."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=timeout_s)
    deadline = time.time() + timeout_s
    while _group_alive(p.pid) and time.time() < deadline:
        time.sleep(0.02)


def _group_alive(pgid: int) -> bool:
    """Whether a process of group ``pgid`` still runs (zombies do not count)."""
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
                return True
    return False


class Cluster:
    """A started scheduler and its workers; :meth:`ready` waits until they registered."""

    def __init__(self, address: str, scheduler: subprocess.Popen,
                 workers: list[subprocess.Popen]):
        self.address = address
        self.scheduler = scheduler
        self.workers = workers

    def ready(self) -> Cluster:
        with distributed.Client(self.address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(len(self.workers), timeout=60)
        return self


@contextlib.contextmanager
def dask_cluster(tmp: Path, n_workers: int = 2, preload: Path | None = None,
                 warm: bool = True):
    """A scheduler and ``n_workers`` single-threaded workers on 127.0.0.1 (free ports: port 0,
    the scheduler's address read from its scheduler file), as a user starts them (README),
    warm-started with ``--preload purevfh.study.executors`` (``warm``), ``preload`` loaded after
    it. Yields a :class:`Cluster` right after
    starting the workers (call ``ready()`` before use: the caller can work meanwhile); stops
    every process group it started, also when the body fails."""
    procs: list[subprocess.Popen] = []
    logs = tmp / "dask-logs"
    logs.mkdir(exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    local = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0"]

    def start(name: str, args: list[str]) -> subprocess.Popen:
        with open(logs / f"{name}.log", "w") as out:
            p = subprocess.Popen([str(DASK), *args], stdout=out, stderr=subprocess.STDOUT,
                                 env=env, cwd=tmp, start_new_session=True)
        procs.append(p)
        return p

    sched_file = tmp / "scheduler.json"
    try:
        scheduler = start("scheduler", ["scheduler", "--port", "0", "--scheduler-file",
                                        str(sched_file), *local])
        deadline = time.time() + 60
        while not (sched_file.exists() and sched_file.stat().st_size) and time.time() < deadline:
            time.sleep(0.02)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:"), address
        preloads = (["--preload", "purevfh.study.executors"] if warm else []) + (
            ["--preload", str(preload)] if preload else [])
        workers = [start(f"worker{i}", ["worker", address, "--nthreads", "1", *local,
                                        *preloads]) for i in range(n_workers)]
        yield Cluster(address, scheduler, workers)
    finally:
        for p in reversed(procs):
            _kill_group(p)
        assert not [p.pid for p in procs if _group_alive(p.pid)]


def _metrics(root: Path, name: str = "cluster") -> pd.DataFrame:
    df = pd.read_parquet(root / name / "metrics")
    df = df.drop(columns=VOLATILE).sort_values("run_id")
    return df[sorted(df.columns)].reset_index(drop=True)


def _local(cfg: Path, root: Path, *args: str) -> pd.DataFrame:
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--record", "none", *args])
    assert r.exit_code == 0, r.output
    return _metrics(root)


def _cluster_sweep(cfg: Path, root: Path, address: str, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root", str(root),
           "--executor", "dask", "--scheduler", address, *args]
    return subprocess.Popen(cmd, env=dict(os.environ, PYTHONPATH=str(REPO)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def test_cluster_metrics_equal_the_local_pool_bit_for_bit(cfg, tmp_path):
    # 16 runs of one array shape in batches of 3 lanes (3+3+3+3+3+1) spread over 2 workers;
    # the local oracle runs the same batches on 2 processes and on 1.
    root = tmp_path / "e"
    with dask_cluster(tmp_path, 2) as cluster:
        two = _local(cfg, tmp_path / "local2", "--workers", "2", "--batch-lanes", "3")
        one = _local(cfg, tmp_path / "local1", "--workers", "1", "--batch-lanes", "3")
        pd.testing.assert_frame_equal(one, two, check_exact=True)
        address = cluster.ready().address
        p = _cluster_sweep(cfg, root, address, "--batch-lanes", "3", "--record", "sample:2")
        try:
            out, err = p.communicate(timeout=180)
        finally:
            _kill_group(p)
    assert p.returncode == 0, out + err
    assert f"2 worker threads at {address}" in out
    got = _metrics(root)
    assert len(got) == N_RUNS and got["run_id"].is_unique
    pd.testing.assert_frame_equal(got, two, check_exact=True)  # every float, every bit
    # recordings come back to the client and are written there: 2 files named by run id
    recs = sorted(p.stem for p in (root / "cluster" / "recordings").glob("*.rrd"))
    assert len(recs) == 2 and set(recs) <= set(got["run_id"])
    assert all((root / "cluster" / "recordings" / f"{r}.rrd").stat().st_size > 1000
               for r in recs)
    man = json.loads((root / "cluster" / "manifest.json").read_text())
    assert man["status"] == "complete"
    assert man["invocations"][-1]["executor"] == {"kind": "dask", "scheduler": address,
                                                 "workers": 2}


SLOW_PRELOAD = """
import time
import purevfh.study.tasks as sw
if not hasattr(sw, "_unslowed"):  # once, however often the preload is imported
    sw._unslowed = sw.execute_batch
    def execute_batch(*args, **kwargs):  # the same numbers, 0.15 s later
        time.sleep(0.15)
        return sw._unslowed(*args, **kwargs)
    sw.execute_batch = execute_batch
"""


def test_a_killed_worker_mid_sweep_leaves_one_row_per_run(cfg, tmp_path):
    # 16 one-lane batches; a test preload makes each task sleep 0.15 s first (the numbers are
    # the same: the sleep is outside the simulation), so the sweep is still running when its
    # first metrics part lands. Then one worker (nanny and worker process) gets SIGKILL; the
    # scheduler reschedules its task on the other worker. The sweep runs in this process, a
    # thread watches the store and kills.
    slow = tmp_path / "slow_tasks.py"
    slow.write_text(SLOW_PRELOAD)
    root = tmp_path / "e"
    exp = Experiment("cluster", root)
    killed = threading.Event()
    with dask_cluster(tmp_path, 2, slow) as cluster:
        reference = _local(cfg, tmp_path / "local", "--workers", "1", "--batch-lanes", "1")
        victim = cluster.ready().workers[0]

        def kill_when_a_part_lands():
            deadline = time.time() + 60
            while time.time() < deadline and not exp.parts("metrics"):
                time.sleep(0.005)
            os.killpg(victim.pid, signal.SIGKILL)
            killed.set()

        killer = threading.Thread(target=kill_when_a_part_lands, daemon=True)
        killer.start()
        r = runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--executor", "dask",
                                "--scheduler", cluster.address, "--batch-lanes", "1",
                                "--record", "none"])
        killer.join(timeout=70)
        assert killed.is_set() and victim.wait(timeout=10) == -signal.SIGKILL
    assert r.exit_code == 0, r.output
    got = _metrics(root)
    assert len(got) == N_RUNS and got["run_id"].is_unique and (got["status"] == "ok").all()
    pd.testing.assert_frame_equal(got, reference, check_exact=True)
    man = json.loads(exp.manifest_path.read_text())
    assert man["status"] == "complete" and man["invocations"][-1]["done"] == N_RUNS
    assert len(exp.parts("metrics")) == N_RUNS  # one part per batch: none written twice


def test_a_worker_with_another_purevfh_refuses_the_sweep(cfg, tmp_path):
    # The worker's preload changes its purevfh version; the client checks every worker it
    # finds before planning, so the sweep stops with one line and writes nothing.
    preload = tmp_path / "other_version.py"
    preload.write_text("import purevfh\npurevfh.__version__ = '9.9.9'\n")
    root = tmp_path / "e"
    with dask_cluster(tmp_path, 1, preload, warm=False) as cluster:
        r = runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--executor", "dask",
                                "--scheduler", cluster.ready().address, "--record", "none"])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert f"has purevfh 9.9.9 (client: {purevfh.__version__})" in lines[0]
    assert not root.exists()


def test_losing_the_scheduler_stops_the_sweep_with_one_line(cfg, tmp_path):
    # One slowed worker; the scheduler gets SIGKILL once the first metrics part lands. The
    # client's futures are cancelled: the sweep stops with one line (no Dask traceback), keeps
    # what it wrote and marks the invocation failed; the same command resumes later.
    slow = tmp_path / "slow_tasks.py"
    slow.write_text(SLOW_PRELOAD)
    root = tmp_path / "e"
    exp = Experiment("cluster", root)
    with dask_cluster(tmp_path, 1, slow) as cluster:
        cluster.ready()
        p = _cluster_sweep(cfg, root, cluster.address, "--batch-lanes", "1", "--record", "none")
        try:
            deadline = time.time() + 60
            while time.time() < deadline and p.poll() is None and not exp.parts("metrics"):
                time.sleep(0.005)
            os.killpg(cluster.scheduler.pid, signal.SIGKILL)
            out, err = p.communicate(timeout=120)
        finally:
            _kill_group(p)
    assert p.returncode == 2, out + err
    assert "Traceback" not in err and err.strip().count("\n") == 0, err
    assert err.startswith(f"error: lost the Dask scheduler {cluster.address}")
    got = pd.read_parquet(exp.metrics_dir)
    assert 1 <= len(got) < N_RUNS and got["run_id"].is_unique
    man = json.loads(exp.manifest_path.read_text())
    assert man["status"] == "failed" and "lost the Dask scheduler" in \
        man["invocations"][-1]["error"]
