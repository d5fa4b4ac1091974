"""Parameter sweeps: plan a grid, skip finished runs, run batches in parallel, store results.

A sweep is resumable and keeps the store's promises (:mod:`purevfh.store`):

* the plan is made with the experiment's lock held (:func:`plan` under ``exp.lock()``, or
  :func:`run_sweep` re-plans), so no concurrent writer can slip runs in between;
* every run has a content-hash id (:func:`purevfh.grid.run_id_of`); runs whose id already has
  a row in ``metrics/`` are skipped (``force=True`` re-runs them: the new row replaces the old
  one inside its part in one atomic rewrite, :func:`place`, so there is never a moment with two
  rows of a run, nor one without it);
* an experiment keeps one config: sweeping a config whose non-axis content changed (see
  :func:`purevfh.store.config_identity`), or written by another model version, stops with a
  one-line error naming the difference; ``force=True`` replaces the whole experiment (the old
  data is moved to ``replaced/`` and deleted only when the new sweep completes);
* results are written one atomic Parquet part per batch (trajectories, then errors, then
  metrics: a run counts once its metrics land), so a crash (even SIGKILL) loses at most the
  batches in flight; leftovers of a crash (temporaries, trajectory rows without metrics,
  duplicate rows) are cleaned under the lock when the next sweep starts;
* a worker that dies (killed, out of memory) breaks the pool: the pool is rebuilt and the batches
  in flight are resubmitted, each suspect alone, and a batch that kills its worker
  :data:`MAX_ATTEMPTS` times is marked ``error`` with the cause;
* Ctrl-C, SIGTERM and SIGHUP stop submitting work, let running batches finish and be written,
  and leave the manifest ``interrupted``; workers and the forkserver die with the sweep process
  (:mod:`purevfh.lifeline`).

Runs are grouped into shape-compatible batches (:mod:`purevfh.batch`); batches go to a pool of
worker processes. Lanes are independent, so batch composition and the number of workers do not
change any number.
"""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import config as cfgmod
from . import executors as ex
from .batch import group_into_batches
from .errors import StoreError
from .grid import MODEL_VERSION, Grid, RunSpec, expand
from .metrics import METRIC_COLUMNS, METRIC_DTYPES
from .provenance import manifest, now_iso
from .runner import param_columns, run_batch
from .store import Experiment, ExperimentLock, atomic_write_parquet, config_diff, config_hash

#: Grids larger than this need an explicit yes (``--yes``).
MAX_RUNS_WITHOUT_CONFIRM = 10_000
#: Upper bound of lanes per batch (memory: ~0.1 MB per lane and 1,000 steps in the reference).
MAX_LANES = 256
MIN_LANES = 8
#: Times a batch may kill its worker (while running alone) before its runs are marked error.
MAX_ATTEMPTS = 3
#: Environment variable of the test suite's fault injection (see :func:`_inject_fault`).
FAULT_ENV = "PUREVFH_FAULT_INJECT"


class SweepError(StoreError):
    """A sweep cannot start (grid too large, experiment locked, config changed, ...)."""


@dataclass
class Plan:
    """What a sweep would do: all runs, the ones still to run, and their batches."""

    experiment: Experiment
    specs: list[RunSpec]
    todo: list[RunSpec]
    skipped: int
    grid: Grid
    batches: list[list[RunSpec]]
    #: Why the stored runs are replaced as a whole ("" = they are kept): another model
    #: version, or a changed config, with force.
    replace: str = ""
    config_hash: str = ""
    overrides: dict[str, Any] = field(default_factory=dict)
    force: bool = False
    workers: int = 1
    batch_lanes: int | None = None
    min_task_s: float = 0.0  # seconds of simulation an automatic batch carries at least
    lock_entry: object = None  # the lock hold this plan was made under (None: no lock)

    @property
    def replace_stale(self) -> bool:  # kept for callers of the previous interface
        return bool(self.replace)


@dataclass
class SweepSummary:
    total: int = 0
    done: int = 0
    failed: int = 0  # runs that raised (status error); not runs that missed the goal
    reached: int = 0  # runs done that reached the goal (the others of ``done`` missed it)
    skipped: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    errors: list[str] = field(default_factory=list)
    recorded: int = 0
    record_error: str = ""
    retried: int = 0  # batches resubmitted after their worker died
    error: str = ""  # why the sweep itself stopped (e.g. the disk is full)


def completed_ids(exp: Experiment) -> set[str]:
    """Run ids with a finished (``ok``) row in the experiment. Reads only the ``run_id`` and
    ``status`` columns (a third of the time of whole rows on the seed study); a damaged part
    raises its one-line StoreError like :meth:`Experiment.read_metrics`."""
    ids: set[str] = set()
    for df in exp._frames("metrics", True, columns=["run_id", "status"]):
        ids.update(df.loc[df["status"] == "ok", "run_id"])
    return ids


def choose_batch_lanes(n_runs: int, workers: int, min_lanes: int = 0) -> int:
    """Lanes per batch: enough batches to keep every worker busy (about 4 each, for load balance
    and a useful progress bar), at least MIN_LANES and at most MAX_LANES; then at least
    ``min_lanes`` (an executor's per-task overhead, see :func:`lanes_for_seconds`)."""
    per = math.ceil(n_runs / max(1, 4 * workers))
    return int(max(min(MAX_LANES, max(MIN_LANES, per)), min_lanes))


#: CPU seconds a lane costs per step of its time limit (``sim.max_time_s / sim.dt_s``), end to
#: end in a worker (kernel, metrics, tables): the seed study took 21.4 CPU-s for 8,640 lanes of
#: 2,400 steps each (most end early at the goal or a collision). An estimate for sizing tasks,
#: never for results.
SECONDS_PER_LANE_STEP = 1.0e-6


def lanes_for_seconds(seconds: float, specs: list[RunSpec]) -> int:
    """Lanes whose simulation takes about ``seconds`` (SECONDS_PER_LANE_STEP times the mean
    step limit of ``specs``); 0 when ``seconds`` is 0. The recorded arrays of such a batch stay
    near 0.05 GB per second of simulation (~104 bytes per lane-step)."""
    if seconds <= 0 or not specs:
        return 0
    steps = sum(s.params["sim.max_time_s"] / s.params["sim.dt_s"] for s in specs) / len(specs)
    return max(1, math.ceil(seconds / (max(1.0, steps) * SECONDS_PER_LANE_STEP)))


def stored_model_version(exp: Experiment, man: dict | None = None) -> str | None:
    """The model version of the runs stored in ``exp`` (None when it stores none); manifests
    without the field predate version 2."""
    if not (exp.parts("metrics") or exp.parts("errors")):
        return None
    man = exp.read_manifest() if man is None else man
    return str(man.get("model_version", "1"))


def stale_model_version(exp: Experiment) -> str | None:
    """The stored model version when it is not this purevfh's (grid.MODEL_VERSION), else None.
    Run ids include the model version, so such runs would never be skipped and would sit
    beside the new ones."""
    stored = stored_model_version(exp)
    return None if stored in (None, MODEL_VERSION) else stored


def plan(cfg: cfgmod.Config, overrides: dict[str, Any] | None, exp: Experiment,
         workers: int = 1, force: bool = False, batch_lanes: int | None = None,
         expanded: tuple[list[RunSpec], Grid] | None = None, min_task_s: float = 0.0) -> Plan:
    """The plan of a sweep of ``cfg`` into ``exp``. Read-only; call it with ``exp.lock()``
    held when the plan will be run (:func:`run_sweep` re-plans otherwise).

    Raises a one-line SweepError when the experiment has damaged parts, holds runs of another
    model version or of a config whose non-axis content differs (unless ``force``).
    ``expanded``: the config's ``expand(cfg, overrides)`` when the caller validated it already
    (before taking the lock, so a bad config writes nothing). ``min_task_s``: seconds of
    simulation each automatic batch should carry at least (the executor's per-task overhead,
    see :func:`choose_batch_lanes`; 0 = the local pool's batches)."""
    if batch_lanes is not None and batch_lanes < 1:
        raise SweepError(f"--batch-lanes: must be >= 1 (or 0 for automatic), got {batch_lanes}")
    specs, grid = expanded if expanded is not None else expand(cfg, overrides)
    damaged = exp.damaged()
    if damaged:
        raise SweepError(damaged[0].line(exp.name))
    man = exp.read_manifest()
    replace = ""
    stored = stored_model_version(exp, man)
    if stored is not None and stored != MODEL_VERSION:
        if not force:
            raise SweepError(f"experiment {exp.dir} holds runs of model version {stored}, this "
                             f"purevfh simulates model version {MODEL_VERSION}: sweep into a new "
                             f"--name, or add --force to replace them")
        replace = f"model version {stored}"
    new_hash = config_hash(cfg.raw)
    if stored is not None and not replace and "config" in man:
        old_hash = man.get("config_hash") or config_hash(man["config"])
        if old_hash != new_hash:
            diff = config_diff(man["config"], cfg.raw) or "content differs"
            if not force:
                raise SweepError(f"experiment {exp.dir} was written from another config "
                                 f"({diff}): sweep into a new --name to keep both, or add "
                                 f"--force to replace its runs")
            replace = f"config changed ({diff})"
    done = set() if (force or replace) else completed_ids(exp)
    todo = [s for s in specs if s.run_id not in done]
    lanes = batch_lanes or choose_batch_lanes(len(todo), workers,
                                              lanes_for_seconds(min_task_s, todo))
    return Plan(exp, specs, todo, len(specs) - len(todo), grid, group_into_batches(todo, lanes),
                replace=replace, config_hash=new_hash, overrides=dict(overrides or {}),
                force=force, workers=workers, batch_lanes=batch_lanes, min_task_s=min_task_s,
                lock_entry=ExperimentLock._held.get(ExperimentLock(exp).key))


def _batch_part_name(specs: list[RunSpec]) -> str:
    h = hashlib.sha256("".join(sorted(s.run_id for s in specs)).encode()).hexdigest()[:12]
    return f"{time.time_ns():020d}-{h}"


def _error_rows(specs: list[RunSpec], message: str, attempt: int = 1) -> pd.DataFrame:
    """Rows for runs that raised: the parameter columns, null metrics, the error message."""
    df = param_columns(specs)
    for col in METRIC_COLUMNS:
        kind = METRIC_DTYPES.get(col, "float64")
        df[col] = pd.array([None] * len(df), dtype=kind)
    df["outcome"] = "error"
    df["success"] = False
    df["status"] = "error"
    df["error"] = message
    df["wall_time_s"] = np.nan
    df["attempt"] = np.int64(attempt)
    return df


def unwritten(metrics: pd.DataFrame, traj: pd.DataFrame | None, written: set[str]):
    """A batch result without the runs in ``written`` (run ids this invocation wrote already:
    a task that a cluster delivered twice), and ``written`` updated with the rest. Results are
    keyed by run id, so writing the same result again adds no row."""
    ids = metrics["run_id"].tolist()
    again = [r in written for r in ids]  # O(batch); Series.isin(set) is O(written) per call
    if any(again):
        metrics = metrics[~np.array(again)]
        ids = metrics["run_id"].tolist()
        if traj is not None:
            traj = traj[traj["run_id"].isin(ids)]
    written.update(ids)
    return metrics, traj


def _inject_fault(specs: list[RunSpec]) -> None:
    """Fault injection for the test suite: with ``PUREVFH_FAULT_INJECT=kill:<run id>`` a worker
    kills itself (SIGKILL) when its batch holds that run, as an out-of-memory kill would.
    Unset in normal use; costs one environment lookup per batch."""
    rule = os.environ.get(FAULT_ENV, "")
    if rule.startswith("kill:") and any(s.run_id == rule[5:] for s in specs):
        os.kill(os.getpid(), signal.SIGKILL)


def execute_batch(specs: list[RunSpec], trajectories: str, engine: str = "auto"):
    """Worker entry point: run one batch; if it raises, run its lanes one by one so only the
    failing runs are marked ``error``. Returns (metrics, trajectories or None), plus the
    overview samples of a RecordingBatch with rule ``all``."""
    _inject_fault(specs)
    try:
        out = run_batch(specs, trajectories=trajectories, engine=engine,
                        capture=getattr(specs, "capture", False))
        if isinstance(specs, RecordingBatch):
            samples = specs.write(out)
            if samples is not None:  # for the parent's experiment overview
                return out.metrics, out.trajectories, samples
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


# ---------------------------------------------------------------------------------------------
# Store maintenance under the lock


def clean_temporaries(exp: Experiment) -> int:
    """Temporary files of a killed writer (never renamed into place) are garbage."""
    n = 0
    for kind in ("metrics", "trajectories", "errors", "recordings", ""):
        d = exp.dir / kind if kind else exp.dir
        if d.exists():
            for tmp in d.glob(".*.tmp"):
                tmp.unlink(missing_ok=True)
                n += 1
    return n


def _rewrite_without(exp: Experiment, kind: str, part: Path, df: pd.DataFrame,
                     drop: pd.Series) -> None:
    """Part ``part`` (read as ``df``) without the rows where ``drop``: rewritten atomically, or
    removed when nothing is left."""
    if drop.all():
        part.unlink()
    elif drop.any():
        atomic_write_parquet(part, df[~drop], {"experiment": exp.name, "kind": kind})


def compact(exp: Experiment) -> dict[str, int]:
    """Make the datasets hold one row per run id again after a crash or an older purevfh:
    error rows found in ``metrics/`` move to ``errors/``; of duplicate metric rows the newest
    stays; trajectory rows of runs without metrics (a crash between the two writes) go, and a
    run's trajectory stays only in the newest part holding it. Each part rewritten atomically;
    counts of what was done."""
    counts = {"error_rows_moved": 0, "duplicate_rows": 0, "orphan_trajectory_rows": 0}
    good, _ = exp.scan("metrics")
    frames = []
    for part, df in good:
        bad = df["status"] != "ok"
        if bad.any():
            exp.write_part("errors", f"{time.time_ns():020d}-compact", df[bad])
            counts["error_rows_moved"] += int(bad.sum())
            _rewrite_without(exp, "metrics", part, df, bad)
            df = df[~bad]
        frames.append((part, df))
    # duplicates: the newest row of a run id (written_ns, then part order) stays
    newest: dict[str, tuple] = {}
    for i, (_part, df) in enumerate(frames):
        stamps = df["written_ns"] if "written_ns" in df else pd.Series(0, index=df.index)
        for rid, ns in zip(df["run_id"], stamps, strict=True):
            key = (int(ns) if pd.notna(ns) else 0, i)
            if rid not in newest or key >= newest[rid]:
                newest[rid] = key
    for i, (part, df) in enumerate(frames):
        keep_idx = [newest[r][1] == i for r in df["run_id"]]
        drop = ~pd.Series(keep_idx, index=df.index)
        drop |= df["run_id"].duplicated(keep="last")
        if drop.any():
            counts["duplicate_rows"] += int(drop.sum())
            _rewrite_without(exp, "metrics", part, df, drop)
    ok_ids = set(newest)
    tgood, _ = exp.scan("trajectories", columns=["run_id"])
    owner: dict[str, int] = {}
    for i, (_, df) in enumerate(tgood):
        for rid in set(df["run_id"]):
            owner[rid] = i  # parts are sorted by name = time: the last one is the newest
    for i, (part, ids) in enumerate(tgood):
        drop_ids = {r for r in set(ids["run_id"]) if r not in ok_ids or owner[r] != i}
        if drop_ids:
            full = pd.read_parquet(part)
            drop = full["run_id"].isin(drop_ids)
            counts["orphan_trajectory_rows"] += int(drop.sum())
            _rewrite_without(exp, "trajectories", part, full, drop)
    return counts


def _move_aside(exp: Experiment) -> Path | None:
    """Move all stored data to ``replaced/<time>/`` (deleted once the replacing sweep is
    complete; a user can move it back after an interrupted replacement)."""
    dest = exp.dir / "replaced" / time.strftime("%Y%m%dT%H%M%S")
    moved = False
    for kind in ("metrics", "trajectories", "errors", "recordings"):
        src = exp.dir / kind
        if src.exists():
            dest.mkdir(parents=True, exist_ok=True)
            os.replace(src, dest / kind)
            moved = True
    return dest if moved else None


def _part_index(exp: Experiment, kind: str, ids: set[str]) -> dict[Path, set[str]]:
    """Which existing parts of ``kind`` hold rows of ``ids`` (for superseding on --force)."""
    if not ids:
        return {}
    good, _ = exp.scan(kind, columns=["run_id"])
    out = {}
    for part, df in good:
        hit = set(df["run_id"]) & ids
        if hit:
            out[part] = hit
    return out


def place(exp: Experiment, kind: str, df: pd.DataFrame, name: str,
          index: dict[Path, set[str]]) -> None:
    """Write a batch's rows of ``kind``: rows of runs an older part already holds (a forced
    re-run) replace them inside that part, in one atomic rewrite per part, so no run ever has
    two rows nor none, even if the process dies between two writes; the other rows form the
    new part ``name``. ``index`` (part -> run ids it holds) is kept up to date."""
    ids = set(df["run_id"])
    meta = {"experiment": exp.name, "kind": kind}
    for part, held in list(index.items()):
        mine = held & ids
        if not mine:
            continue
        old = pd.read_parquet(part)
        fresh = df[df["run_id"].isin(mine)]
        merged = pd.concat([old[~old["run_id"].isin(mine)], fresh], ignore_index=True)
        atomic_write_parquet(part, merged, meta)
        ids -= mine
    rest = df[df["run_id"].isin(ids)]
    if len(rest):
        exp.write_part(kind, name, rest)


# ---------------------------------------------------------------------------------------------
# Running


class _Stop(Exception):
    """Raised by the signal handlers so a sweep stops like on Ctrl-C."""


def _install_stop_signals() -> dict:
    """SIGTERM and SIGHUP end a sweep like Ctrl-C (running batches finish and are written)."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum, frame):
        raise KeyboardInterrupt

    old = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        old[sig] = signal.signal(sig, stop)
    return old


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
    command: str = "sweep",
    record_detail: str = "full",
    executor: ex.LocalPool | ex.DaskPool | None = None,
) -> SweepSummary:
    """Run a plan with the experiment's lock held (re-planning when the plan was not made under
    this hold): write parts as batches finish, keep the manifest, honour Ctrl-C/SIGTERM/SIGHUP;
    then record the runs chosen by ``record`` (see :func:`purevfh.recording.select_runs`).

    ``executor`` (:mod:`purevfh.executors`, owned by the caller): where batches and recordings
    run; None = this process when ``workers`` <= 1, else a local process pool of ``workers``
    started and stopped here. Results always come back to this process, which writes them."""
    exp = p.experiment
    with exp.lock(command) as lock:
        if p.lock_entry is None or p.lock_entry is not ExperimentLock._held.get(lock.key):
            p = plan(cfg, p.overrides, exp, p.workers, p.force or force, p.batch_lanes,
                     min_task_s=p.min_task_s)
        own = executor is None and workers > 1
        pool = ex.LocalPool(workers) if own else executor
        try:
            return _run_locked(p, cfg, workers=workers, trajectories=trajectories, argv=argv,
                               on_progress=on_progress, engine=engine, record=record,
                               command=command, executor=pool, record_detail=record_detail)
        finally:
            if own:
                pool.close()


def _run_locked(p: Plan, cfg, *, workers, trajectories, argv, on_progress, engine, record,
                command, executor, record_detail="full") -> SweepSummary:
    exp = p.experiment
    summary = SweepSummary(total=len(p.specs), skipped=p.skipped)
    t0 = time.perf_counter()
    clean_temporaries(exp)
    replaced_dir = _move_aside(exp) if p.replace else None
    if not p.replace:
        compact(exp)
    todo_ids = {s.run_id for s in p.todo}
    index = {k: _part_index(exp, k, todo_ids) for k in ("metrics", "trajectories")} \
        if p.force and not p.replace else {"metrics": {}, "trajectories": {}}
    previous = {} if p.replace else exp.read_manifest()
    invocation = {"command": argv or sys.argv, "kind": command, "started_at": now_iso(),
                  "config_hash": p.config_hash, "overrides": p.overrides,
                  "to_run": len(p.todo), "skipped": p.skipped, "workers": workers,
                  "pid": os.getpid(), "status": "running"}
    if executor is not None:
        invocation["executor"] = executor.describe()
    if p.replace:
        invocation["replaced"] = p.replace
    invocations = previous.get("invocations", []) + [invocation]
    axes = dict(previous.get("axes", {})) if command == "run" else {}
    axes.update(p.grid.describe())
    man = manifest(cfg, argv or sys.argv, {
        "axes": axes, "mode": p.grid.mode, "status": "running", "started_at": now_iso(),
        "config_hash": p.config_hash, "invocations": invocations, "pid": os.getpid(),
        "runs": len(completed_ids(exp)) if not p.replace else 0,
    })
    exp.write_manifest(man)

    written: set[str] = set()  # run ids written by this invocation

    overview = None
    if "all" in {q.strip() for q in str(record).lower().split("+")}:
        from .overview import OverviewWriter

        # runs of earlier sweeps come from the existing overview, this sweep's as they finish
        overview = OverviewWriter(exp.recordings_dir, p.specs,
                                  carry={s.run_id for s in p.specs} - todo_ids)

    def write(metrics: pd.DataFrame, traj: pd.DataFrame | None, specs: list[RunSpec],
              samples: dict | None = None):
        """Write one batch's result (idempotent: see :func:`unwritten`)."""
        metrics, traj = unwritten(metrics, traj, written)
        if not len(metrics):
            return
        metrics = metrics.copy()
        metrics["written_ns"] = np.int64(time.time_ns())
        name = _batch_part_name(specs)
        ok = metrics["status"] == "ok"
        if traj is not None and len(traj):
            place(exp, "trajectories", traj, name, index["trajectories"])
        if (~ok).any():
            exp.write_part("errors", name, metrics[~ok])
        if ok.any():  # last: a run counts once its metrics land
            rows = metrics[ok].drop(columns=["attempt"], errors="ignore")
            place(exp, "metrics", rows, name, index["metrics"])
            if overview is not None and samples is not None:
                overview.add(samples, only=set(rows["run_id"]))
        failed = int((~ok).sum())
        summary.reached += int(metrics.loc[ok, "success"].astype(bool).sum())
        summary.done += len(metrics) - failed
        summary.failed += failed
        summary.errors.extend(metrics.loc[~ok, "error"].tolist())
        if on_progress:
            on_progress(summary, len(metrics))

    old_signals = _install_stop_signals()
    status = "running"
    if executor is None or executor.kind == "local":  # workers on this machine's filesystem
        p.batches = with_recording(p, record, record_detail)
    try:
        if executor is None:
            for b in p.batches:
                res = execute_batch(b, trajectories, engine)
                write(res[0], res[1], b, *res[2:])
        else:
            summary.retried = _run_pool(p.batches, executor, trajectories, engine, write)
        if record != "none":
            try:
                summary.recorded = record_chosen(p, record, executor or workers,
                                                 record_detail, overview)
                overview = None  # closed by record_chosen
            except KeyboardInterrupt:
                raise
            except Exception as e:  # noqa: BLE001 - results are saved; report and go on
                summary.record_error = f"{type(e).__name__}: {e}".splitlines()[0]
        status = "failed" if summary.failed else "complete"
    except KeyboardInterrupt:
        summary.interrupted = True
        status = "interrupted"
    except StoreError as e:  # the store cannot be written (disk full, permissions)
        summary.error = str(e)
        status = "failed"
        raise
    finally:
        if overview is not None:  # interrupted or failed: keep the overview of what finished
            try:
                overview.abort() if summary.error else overview.close()
            except Exception:  # noqa: BLE001 - the results matter, not their overview
                pass
        for sig, handler in old_signals.items():
            signal.signal(sig, handler)
        summary.wall_s = time.perf_counter() - t0
        _finish_manifest(exp, man, invocation, summary, status)
    if replaced_dir is not None and status == "complete":
        shutil.rmtree(replaced_dir, ignore_errors=True)
        parent = replaced_dir.parent
        if parent.exists() and not any(parent.iterdir()):
            parent.rmdir()
    return summary


def _finish_manifest(exp: Experiment, man: dict, invocation: dict, summary: SweepSummary,
                     status: str) -> None:
    """The manifest's final state: never ``running`` once the writer is done."""
    invocation.update(status=status, finished_at=now_iso(), done=summary.done,
                      failed=summary.failed, retried=summary.retried)
    if summary.error:
        invocation["error"] = summary.error
    try:
        runs = len(completed_ids(exp))
    except StoreError:
        runs = man.get("runs")
    man.update({"status": status, "finished_at": now_iso(), "wall_time_s": summary.wall_s,
                "runs": runs, "last_summary": {"done": summary.done, "failed": summary.failed,
                                               "skipped": summary.skipped}})
    man.pop("pid", None)
    try:
        exp.write_manifest(man)
    except StoreError:
        if not summary.error:  # a second failure while reporting the first: keep the first
            raise


def record_bytes(specs: list[RunSpec], detail: str = "full") -> dict[str, bytes]:
    """Worker entry point of recording: the ``.rrd`` of each run, as bytes for the client to
    write (workers never touch the store, so a cluster needs no shared filesystem)."""
    import tempfile

    from .recording import record_specs

    with tempfile.TemporaryDirectory(prefix="purevfh-rec-") as tmp:
        return {p.stem: p.read_bytes() for p in record_specs(specs, tmp, detail)}


class RecordingBatch(list):
    """A batch of specs whose worker also records the lanes that rule ``rule`` surely chooses
    (``all``; ``missed``/``failed`` without N) right after simulating them, from the batch's own
    result (no re-simulation), into one batch recording (:mod:`purevfh.batch_recording`): at
    ``full`` detail the batch runs with the compiled engine's capture (``capture="lanes"``: each
    lane's captured steps, no held copy). Files are written atomically (temporary + rename) into
    ``out_dir``, one writer per batch. A failure to record is left to :func:`record_chosen`,
    which records whatever is still missing."""

    def __init__(self, specs, out_dir: str, rule: str, detail: str = "summary"):
        super().__init__(specs)
        self.out_dir = out_dir
        self.rule = rule
        self.detail = detail
        self.capture = "lanes" if detail == "full" else False

    def write(self, out) -> dict | None:
        """Record the batch; returns its overview samples (rule ``all``) for the parent."""
        from .batch_recording import write_batch

        parts = {q.strip() for q in self.rule.lower().split("+")}
        samples = None
        if "all" in parts:
            lanes = list(range(len(self)))
            try:  # what the experiment overview shows of the batch (purevfh.overview)
                from .overview import lane_samples

                samples = lane_samples(list(self), out.result)
            except Exception:  # noqa: BLE001 - record_chosen simulates what has none
                samples = None
        else:
            missed = ~out.metrics["success"].astype(bool).to_numpy()
            lanes = [i for i in range(len(self)) if missed[i]]
        if lanes:
            try:
                write_batch(list(self), out.result, lanes, self.out_dir, self.detail)
            except Exception:  # noqa: BLE001 - results matter more; record_chosen retries
                pass
        return samples


def with_recording(p: Plan, rule: str, detail: str) -> list:
    """The plan's batches, as RecordingBatch when workers can record them (a rule with ``all``
    or an unbounded ``missed``/``failed``; either detail)."""
    parts = {q.strip() for q in str(rule).lower().split("+")}
    if not parts & {"all", "missed", "failed"}:
        return p.batches
    from .recording import write_shared_blueprint

    write_shared_blueprint(p.experiment.recordings_dir, detail)
    out = str(p.experiment.recordings_dir)
    return [RecordingBatch(b, out, rule, detail) for b in p.batches]


def recorded_ids(exp: Experiment) -> set[str]:
    """Runs with a recording: their own file or a place in a batch recording."""
    from .batch_recording import covered

    if not exp.recordings_dir.exists():
        return set()
    return {f.stem for f in exp.recordings_dir.glob("*.rrd")} | set(covered(exp.recordings_dir))


def record_chosen(p: Plan, rule: str, executor: ex.LocalPool | ex.DaskPool | int,
                  detail: str = "full", overview=None) -> int:
    """Record the runs of this sweep chosen by ``rule`` that have no recording yet (at
    ``summary`` detail the workers wrote most of them already, see :class:`RecordingBatch`);
    returns how many runs of the rule have a recording now. Runs on ``executor`` (or in this
    process when it is a worker count <= 1); recordings made elsewhere come back as bytes and
    are written here atomically, one file per run id (a retried task overwrites a file with
    the same bytes, never adds one). ``overview``: the sweep's open OverviewWriter (rule
    ``all``), filled with the chosen runs no worker sampled and closed here."""
    from .recording import record_specs, select_runs, write_shared_blueprint
    from .store import atomic_write_bytes

    exp = p.experiment
    metrics = exp.read_metrics()
    metrics = metrics[metrics["run_id"].isin({s.run_id for s in p.specs})]
    chosen = set(select_runs(metrics, rule))
    have = recorded_ids(exp)
    todo = [s for s in p.specs if s.run_id in chosen and s.run_id not in have]
    if chosen:
        write_shared_blueprint(exp.recordings_dir, detail)
    if overview is not None:  # the overview (rule all): fill in what no worker sampled
        from .overview import fill

        ok = set(metrics.loc[metrics["status"] == "ok", "run_id"]) if "status" in metrics \
            else chosen
        shown = chosen & ok
        try:
            fill(overview, [s for s in p.specs if s.run_id in shown])
        except BaseException:
            overview.abort()
            raise
        overview.close()
    if not todo:
        return len(chosen & have)
    local = isinstance(executor, int) or executor.kind == "local"
    workers = executor if isinstance(executor, int) else executor.workers
    groups = group_into_batches(todo, max(1, math.ceil(len(todo) / max(1, 2 * workers))),
                                capture=detail == "full")
    if local and (workers <= 1 or len(groups) == 1):  # not worth starting a pool
        for g in groups:
            record_specs(g, exp.recordings_dir, detail)
        return len(chosen & have) + len(todo)
    pool = ex.LocalPool(workers) if isinstance(executor, int) else executor
    try:
        futures = [pool.submit(record_bytes, g, detail, key=ex.task_key("record", g, detail))
                   for g in groups]
        for f in futures:
            try:
                files = f.result()
            except Exception as e:  # noqa: BLE001 - said in one line by the caller
                why = pool.classify(e).message or "a worker died while recording"
                raise RuntimeError(why) from None
            for run_id, data in files.items():
                atomic_write_bytes(exp.recordings_dir / f"{run_id}.rrd", data)
    finally:
        if pool is not executor:
            pool.close()
    return len(chosen & have) + len(todo)


@dataclass
class _Job:
    specs: list[RunSpec]
    attempts: int = 0  # times this batch was alone in a pool whose worker died
    suspect: bool = False  # was in flight when a worker died: runs alone until it resolves


def _run_pool(batches, executor, trajectories, engine, write) -> int:
    """Run batches on ``executor`` (:mod:`purevfh.executors`), writing each result as it
    arrives (the progress bar follows the completed futures). A dead local worker breaks the
    pool: it is rebuilt and the batches that were in flight become suspects, each run alone; a
    suspect that kills its worker while alone counts an attempt and is marked error after
    MAX_ATTEMPTS. A Dask scheduler resubmits a lost worker's tasks itself; a task it gives up
    is marked error. A failure that ends the sweep (a worker with other software, the
    scheduler gone) raises a one-line SweepError. Returns the number of resubmissions."""
    pending = deque(_Job(b) for b in batches)
    running: dict[Future, _Job] = {}
    retried = 0
    interrupted = False
    workers = executor.workers

    def submit_more():
        while pending and not interrupted and len(running) < 2 * workers:
            if any(j.suspect for j in running.values()):
                return
            if pending[0].suspect and running:
                return
            job = pending[0]
            future = executor.submit(execute_batch, job.specs, trajectories, engine,
                                     key=ex.task_key("batch", job.specs, trajectories, engine))
            running[future] = pending.popleft()  # only once submitted: a broken pool loses none

            if job.suspect:
                return

    def outcome(f: Future, job: _Job, broken: list[_Job]) -> None:
        """Write a finished future's result, or say what its failure means."""
        try:
            result = f.result()
        except Exception as e:  # noqa: BLE001 - every failure is classified below
            failure = executor.classify(e)
            if failure.kind == ex.LOST:
                broken.append(job)
            elif failure.kind == ex.FATAL:
                raise SweepError(failure.message) from None
            else:  # GAVE_UP or FAILED: this batch's runs are errors, the sweep goes on
                write(_error_rows(job.specs, failure.message, failure.attempts), None,
                      job.specs)
            return
        write(result[0], result[1], job.specs, *result[2:])

    try:
        while (pending and not interrupted) or running:
            broken: list[_Job] = []
            pool_broken = False
            try:
                submit_more()
            except Exception as e:  # a worker died between batches: rebuild below
                if executor.classify(e).kind != ex.LOST:
                    raise
                pool_broken = True
            finished = []
            if running:
                try:
                    finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                except KeyboardInterrupt:
                    interrupted = True
                    continue
            for f in finished:
                outcome(f, running.pop(f), broken)
            if broken or pool_broken:
                # the pool is unusable: every future still running fails the same way
                for f, job in list(running.items()):
                    del running[f]
                    outcome(f, job, broken)
                executor.restart()
                if interrupted:
                    break
                if len(broken) == 1:  # it was alone in the pool: it killed its worker
                    broken[0].attempts += 1
                for job in reversed(broken):
                    if job.attempts >= MAX_ATTEMPTS:
                        write(_error_rows(job.specs, f"worker process died (killed or out of "
                                          f"memory) on {job.attempts} attempts",
                                          job.attempts), None, job.specs)
                        continue
                    job.suspect = True
                    pending.appendleft(job)
                    retried += 1
    except KeyboardInterrupt:
        interrupted = True
        for f, job in list(running.items()):
            try:
                write(*f.result(), job.specs)
            except Exception:  # noqa: BLE001 - a batch lost in the interruption re-runs later
                pass
    finally:
        for f in running:
            f.cancel()  # a sweep that stops (error) leaves no queued task behind
    if interrupted:
        raise KeyboardInterrupt
    return retried
