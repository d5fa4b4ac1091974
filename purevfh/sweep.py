"""Parameter sweeps: plan a grid, skip finished runs, run batches in parallel, store results.

A sweep is resumable by construction:

* every run has a content-hash id (:func:`purevfh.grid.run_id_of`); runs whose id already has an
  ``ok`` row in the experiment's metrics are skipped (``force=True`` re-runs them); runs stored
  by another model version (the manifest's ``model_version``) are never mixed with new ones: the
  plan refuses them, ``force=True`` replaces them all;
* results are written one atomic Parquet part per batch, so a crash (even SIGKILL) loses at most
  the batches in flight, never corrupts a file, and never leaves half a batch;
* one sweep at a time holds the experiment's lock (``flock``, released by the OS when the process
  dies, so a killed sweep leaves no stale lock);
* Ctrl-C stops submitting work, lets running batches finish and be written, and exits with a hint.

Runs are grouped into shape-compatible batches (:mod:`purevfh.batch`); batches go to a pool of
worker processes. Lanes are independent, so batch composition and the number of workers do not
change any number.
"""

from __future__ import annotations

import fcntl
import hashlib
import math
import os
import signal
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np
import pandas as pd

from . import config as cfgmod
from .batch import group_into_batches
from .grid import MODEL_VERSION, Grid, RunSpec, expand
from .metrics import METRIC_COLUMNS, METRIC_DTYPES
from .provenance import manifest, now_iso
from .runner import param_columns, run_batch
from .store import Experiment, StoreError, atomic_write_parquet

#: Grids larger than this need an explicit yes (``--yes``).
MAX_RUNS_WITHOUT_CONFIRM = 10_000
#: Upper bound of lanes per batch (memory: ~0.1 MB per lane and 1,000 steps in the reference).
MAX_LANES = 256
MIN_LANES = 8


class SweepError(StoreError):
    """A sweep cannot start (grid too large, experiment locked, ...)."""


@dataclass
class Plan:
    """What a sweep would do: all runs, the ones still to run, and their batches."""

    experiment: Experiment
    specs: list[RunSpec]
    todo: list[RunSpec]
    skipped: int
    grid: Grid
    batches: list[list[RunSpec]]
    replace_stale: bool = False  # the stored runs are of another model version: drop them all


@dataclass
class SweepSummary:
    total: int = 0
    done: int = 0
    failed: int = 0
    skipped: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)
    recorded: int = 0
    record_error: str = ""


def completed_ids(exp: Experiment) -> set[str]:
    """Run ids with an ``ok`` row in the experiment."""
    df = exp.read_metrics()
    if df.empty:
        return set()
    return set(df.loc[df["status"] == "ok", "run_id"])


def choose_batch_lanes(n_runs: int, workers: int) -> int:
    """Lanes per batch: enough batches to keep every worker busy (about 4 each, for load balance
    and a useful progress bar), each large enough to amortise process overhead (>= MIN_LANES:
    a batch of even one lane simulates for well over 0.2 s)."""
    per = math.ceil(n_runs / max(1, 4 * workers))
    return int(min(MAX_LANES, max(MIN_LANES, per)))


def plan(cfg: cfgmod.Config, overrides: dict[str, Any] | None, exp: Experiment,
         workers: int = 1, force: bool = False, batch_lanes: int | None = None) -> Plan:
    specs, grid = expand(cfg, overrides)
    stale = stale_model_version(exp)
    if stale is not None and not force:
        raise SweepError(f"experiment {exp.dir} holds runs of model version {stale}, this purevfh "
                         f"simulates model version {MODEL_VERSION}: sweep into a new --name, or "
                         f"add --force to replace them")
    done = set() if force else completed_ids(exp)
    todo = [s for s in specs if s.run_id not in done]
    lanes = batch_lanes or choose_batch_lanes(len(todo), workers)
    return Plan(exp, specs, todo, len(specs) - len(todo), grid, group_into_batches(todo, lanes),
                replace_stale=stale is not None)


def stale_model_version(exp: Experiment) -> str | None:
    """The model version of the runs stored in ``exp`` when it is not this purevfh's
    (grid.MODEL_VERSION), else None. Run ids include the model version, so such runs would
    never be skipped and would sit beside the new ones; manifests without the field predate
    version 2."""
    if not exp.parts("metrics"):
        return None
    stored = str(exp.read_manifest().get("model_version", "1"))
    return None if stored == MODEL_VERSION else stored


class ExperimentLock:
    """Exclusive, non-blocking flock on ``<experiment>/.lock``."""

    def __init__(self, exp: Experiment):
        self.path = exp.dir / ".lock"
        self.fd: int | None = None

    def __enter__(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self.fd, 64, 0).decode(errors="replace").strip() or "?"
            os.close(self.fd)
            self.fd = None
            raise SweepError(f"experiment {self.path.parent} is being written by another sweep "
                             f"(pid {holder}); wait for it or use another --name") from None
        os.ftruncate(self.fd, 0)
        os.pwrite(self.fd, str(os.getpid()).encode(), 0)
        return self

    def __exit__(self, *exc):
        if self.fd is not None:
            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _batch_part_name(specs: list[RunSpec]) -> str:
    h = hashlib.sha256("".join(sorted(s.run_id for s in specs)).encode()).hexdigest()[:12]
    return f"{time.time_ns():020d}-{h}"


def _error_rows(specs: list[RunSpec], message: str) -> pd.DataFrame:
    """Rows for runs that raised: the same columns and types as successful rows (metrics null),
    so every part of the metrics dataset has one schema."""
    df = param_columns(specs)
    for col in METRIC_COLUMNS:
        kind = METRIC_DTYPES.get(col, "float64")
        df[col] = pd.array([None] * len(df), dtype=kind)
    df["outcome"] = "error"
    df["success"] = False
    df["status"] = "error"
    df["error"] = message
    df["wall_time_s"] = np.nan
    return df


def execute_batch(specs: list[RunSpec], trajectories: str, engine: str = "auto"):
    """Worker entry point: run one batch; if it raises, run its lanes one by one so only the
    failing runs are marked ``error``. Returns (metrics, trajectories or None)."""
    try:
        out = run_batch(specs, trajectories=trajectories, engine=engine)
        return out.metrics, out.trajectories
    except Exception:  # noqa: BLE001 - any failure of a run is recorded, the sweep goes on
        if len(specs) == 1:
            msg = traceback.format_exc(limit=-1).strip().splitlines()[-1]
            return _error_rows(specs, msg), None
    metrics, trajs = [], []
    for s in specs:
        m, t = execute_batch([s], trajectories, engine)
        metrics.append(m)
        if t is not None:
            trajs.append(t)
    return (pd.concat(metrics, ignore_index=True),
            pd.concat(trajs, ignore_index=True) if trajs else None)


def _worker_init():
    # Ctrl-C is handled by the parent: workers finish their batch instead of dying mid-write.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _drop_runs(exp: Experiment, run_ids: set[str]) -> None:
    """Remove rows of run_ids from existing parts (for --force), each part rewritten atomically."""
    for kind in ("metrics", "trajectories"):
        for part in exp.parts(kind):
            df = pd.read_parquet(part)
            keep = ~df["run_id"].isin(run_ids)
            if keep.all():
                continue
            if keep.any():
                atomic_write_parquet(part, df[keep], {"experiment": exp.name, "kind": kind})
            else:
                part.unlink()


def _clean_temporaries(exp: Experiment) -> None:
    """Temporary files of a killed sweep (never renamed into place) are garbage."""
    for d in (exp.metrics_dir, exp.trajectories_dir):
        if d.exists():
            for tmp in d.glob(".part-*.tmp"):
                tmp.unlink(missing_ok=True)


def run_sweep(
    p: Plan,
    cfg: cfgmod.Config,
    *,
    workers: int = 1,
    trajectories: str = "every:5",
    force: bool = False,
    argv: list[str] | None = None,
    on_progress: Callable[[SweepSummary, int], None] | None = None,
    engine: str = "auto",
    record: str = "none",
) -> SweepSummary:
    """Run a plan: write parts as batches finish, update the manifest, honour Ctrl-C; then
    record the runs chosen by ``record`` (see :func:`purevfh.recording.select_runs`) to Rerun,
    in the worker processes, one stream and file per run."""
    exp = p.experiment
    summary = SweepSummary(total=len(p.specs), skipped=p.skipped)
    t0 = time.perf_counter()
    with ExperimentLock(exp):
        _clean_temporaries(exp)
        if p.replace_stale:  # runs of another model version: replaced as a whole
            for kind in ("metrics", "trajectories"):
                for part in exp.parts(kind):
                    part.unlink()
            if exp.recordings_dir.exists():
                for rrd in exp.recordings_dir.glob("*.rrd"):
                    rrd.unlink()
        elif force and p.todo:
            _drop_runs(exp, {s.run_id for s in p.todo})
        previous = exp.read_manifest()
        man = manifest(cfg, argv or sys.argv, {
            "axes": p.grid.describe(), "mode": p.grid.mode, "runs": len(p.specs),
            "status": "running", "started_at": now_iso(),
            "invocations": previous.get("invocations", []) + [{
                "command": argv or sys.argv, "started_at": now_iso(), "to_run": len(p.todo),
                "skipped": p.skipped, "workers": workers}],
        })
        exp.write_manifest(man)

        def write(metrics: pd.DataFrame, traj: pd.DataFrame | None, specs: list[RunSpec]):
            metrics = metrics.copy()
            metrics["written_ns"] = np.int64(time.time_ns())
            name = _batch_part_name(specs)
            if traj is not None and len(traj):
                exp.write_part("trajectories", name, traj)
            exp.write_part("metrics", name, metrics)  # last: a run counts once its metrics land
            failed = int((metrics["status"] != "ok").sum())
            summary.done += len(metrics) - failed
            summary.failed += failed
            summary.errors.extend(metrics.loc[metrics["status"] != "ok", "error"].tolist())
            if on_progress:
                on_progress(summary, len(metrics))

        try:
            if workers <= 1:
                for b in p.batches:
                    write(*execute_batch(b, trajectories, engine), b)
            else:
                _run_pool(p.batches, workers, trajectories, engine, write)
            if record != "none":
                try:
                    summary.recorded = record_chosen(p, record, workers)
                except KeyboardInterrupt:
                    raise
                except Exception as e:  # noqa: BLE001 - results are saved; report and go on
                    summary.record_error = f"{type(e).__name__}: {e}".splitlines()[0]
        except KeyboardInterrupt:
            summary.interrupted = True
        summary.wall_s = time.perf_counter() - t0
        man.update({"status": "interrupted" if summary.interrupted else (
            "failed" if summary.failed else "complete"), "finished_at": now_iso(),
            "wall_time_s": summary.wall_s,
            "last_summary": {"done": summary.done, "failed": summary.failed,
                             "skipped": summary.skipped}})
        exp.write_manifest(man)
    return summary


def record_chosen(p: Plan, rule: str, workers: int) -> int:
    """Record the runs of this sweep chosen by ``rule`` that have no recording yet."""
    from .recording import record_specs, select_runs

    exp = p.experiment
    metrics = exp.read_metrics()
    metrics = metrics[metrics["run_id"].isin({s.run_id for s in p.specs})]
    chosen = set(select_runs(metrics, rule))
    todo = [s for s in p.specs if s.run_id in chosen
            and not (exp.recordings_dir / f"{s.run_id}.rrd").exists()]
    if not todo:
        return 0
    groups = group_into_batches(todo, max(1, math.ceil(len(todo) / max(1, 2 * workers))))
    if workers <= 1 or len(groups) == 1:
        for g in groups:
            record_specs(g, exp.recordings_dir)
    else:
        ctx = get_context("forkserver")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                 initializer=_worker_init) as pool:
            for f in [pool.submit(record_specs, g, exp.recordings_dir) for g in groups]:
                f.result()
    return len(todo)


def _run_pool(batches, workers, trajectories, engine, write):
    ctx = get_context("forkserver")
    ctx.set_forkserver_preload(["purevfh.sweep"])
    pending = list(batches)
    pending.reverse()
    running: dict[Future, list[RunSpec]] = {}
    interrupted = False
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=_worker_init) as pool:
        try:
            while pending or running:
                while pending and not interrupted and len(running) < 2 * workers:
                    b = pending.pop()
                    running[pool.submit(execute_batch, b, trajectories, engine)] = b
                if not running:
                    break
                finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for f in finished:
                    b = running.pop(f)
                    try:
                        write(*f.result(), b)
                    except KeyboardInterrupt:
                        raise
                    except Exception as e:  # noqa: BLE001 - a worker crash marks its batch
                        write(_error_rows(b, f"worker failed: {e!r}"), None, b)
        except KeyboardInterrupt:
            interrupted = True
            # Let in-flight batches finish and be written; submit nothing new.
            for f in list(running):
                try:
                    write(*f.result(), running.pop(f))
                except Exception:  # noqa: BLE001
                    pass
    if interrupted:
        raise KeyboardInterrupt
