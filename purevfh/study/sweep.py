"""Parameter sweeps: plan a grid, skip finished runs, run batches in parallel, store results.

A sweep is resumable and keeps the store's promises (:mod:`purevfh.store.experiment`):

* the plan is made with the experiment's lock held (:func:`plan` under ``exp.lock()``, or
  :func:`run_sweep` re-plans), so no concurrent writer can slip runs in between;
* every run has a content-hash id (:func:`purevfh.model.spec.run_id_of`); runs whose id already has
  a row in ``metrics/`` are skipped (``force=True`` re-runs them: the new row replaces the old
  one inside its part in one atomic rewrite, :func:`place`, so there is never a moment with two
  rows of a run, nor one without it);
* an experiment keeps one config: sweeping a config whose non-axis content changed (see
  :func:`purevfh.store.experiment.config_identity`), or written by another model version, stops
  with a one-line error naming the difference; ``force=True`` replaces the whole experiment (the old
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
  (:mod:`purevfh.study.lifeline`).

Runs are grouped into shape-compatible batches (:mod:`purevfh.engine.batching`); batches go to a
pool of worker processes. Lanes are independent, so batch composition and the number of workers do
not change any number.
"""

from __future__ import annotations

import os
import shutil
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from purevfh.engine.dispatch import is_compiled
from purevfh.model.errors import StoreError
from purevfh.model.spec import MODEL_VERSION, RunSpec
from purevfh.store.atomic import atomic_write_parquet, remove_own
from purevfh.store.experiment import Experiment, ExperimentLock, part_stamps, read_part
from purevfh.store.parts import (
    clean_temporaries,
    compact,
    completed_ids,
    move_aside,
    part_index,
    place,
)
from purevfh.store.provenance import manifest, now_iso

from . import config as cfgmod
from . import executors as ex
from .plan import Plan, plan
from .pool import run_pool
from .record import record_chosen, with_recording
from .tasks import batch_part_name, execute_batch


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
    then record the runs chosen by ``record`` (see :func:`purevfh.recording.select.select_runs`).

    ``executor`` (:mod:`purevfh.study.executors`, owned by the caller): where batches and recordings
    run; None = this process when ``workers`` <= 1, else a local process pool of ``workers``
    started and stopped here. Results always come back to this process, which writes them."""
    exp = p.experiment
    with exp.lock(command):
        if p.lock_entry is None or p.lock_entry is not ExperimentLock.hold_of(exp):
            p = plan(cfg, p.overrides, exp, p.workers, p.force or force, p.batch_lanes,
                     min_task_s=p.min_task_s)
        own = executor is None and workers > 1
        pool = ex.LocalPool(workers, kernels=is_compiled(engine)) if own else executor
        try:
            return _run_locked(p, cfg, workers=workers, trajectories=trajectories, argv=argv,
                               on_progress=on_progress, engine=engine, record=record,
                               command=command, executor=pool, record_detail=record_detail)
        finally:
            if own:
                pool.close()
            remove_own(exp.dir)  # still the one writer: nothing of this process is mid-write


def _prepare_store(p: Plan) -> tuple[Path | None, dict]:
    """Before any batch runs: remove a killed writer's temporaries, set a replaced experiment
    aside (else compact duplicates), and index the parts that hold runs a ``--force`` sweep
    rewrites (kind -> {part: run ids})."""
    exp = p.experiment
    clean_temporaries(exp)
    replaced_dir = move_aside(exp) if p.replace else None
    if not p.replace:
        compact(exp)
    todo_ids = {s.run_id for s in p.todo}
    index = {k: part_index(exp, k, todo_ids) for k in ("metrics", "trajectories")} \
        if p.force and not p.replace else {"metrics": {}, "trajectories": {}}
    return replaced_dir, index


def _start_manifest(p: Plan, cfg, argv, command: str, workers: int, executor
                    ) -> tuple[dict, dict]:
    """The manifest written as the sweep starts (status running) and this invocation's entry."""
    exp = p.experiment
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
    axes.update(p.space.describe())
    man = manifest(cfg, argv or sys.argv, {
        "axes": axes, "mode": p.space.mode, "status": "running", "started_at": now_iso(),
        "config_hash": p.config_hash, "invocations": invocations, "pid": os.getpid(),
        "runs": len(completed_ids(exp)) if not p.replace else 0,
    })
    if "manifest_rebuilt" in previous:  # check --repair rebuilt it: the history says so
        man["manifest_rebuilt"] = previous["manifest_rebuilt"]
    exp.write_manifest(man)
    return man, invocation


class BatchWriter:
    """Writes each finished batch's result into the store as it arrives (idempotent: see
    :func:`unwritten`): trajectories first, then errors, metrics last (a run counts once its
    metrics land), and the batch's overview samples; keeps the summary and reports progress.

    A batch is written whole or not at all: when a part cannot be written (a full disk, a
    read-only ``metrics/``), the parts this batch created before it are removed again, so the
    error's "nothing was half-written" holds and no trajectory is left without its metrics. Rows
    a forced re-run rewrote inside older parts stay: each such rewrite is whole, and leaves its
    run with one metrics row and one trajectory (the old or the new: the same run, simulated
    deterministically). ``stamp``: the model version and config hash every part carries."""

    def __init__(self, exp: Experiment, summary: SweepSummary, index: dict, overview=None,
                 on_progress: Callable[[SweepSummary, int], None] | None = None,
                 stamp: dict[str, str] | None = None):
        self.exp, self.summary, self.index = exp, summary, index
        self.overview, self.on_progress = overview, on_progress
        self.stamp = stamp or {}
        self.written: set[str] = set()  # run ids written by this invocation

    def __call__(self, metrics: pd.DataFrame, traj: pd.DataFrame | None, specs: list[RunSpec],
                 samples: dict | None = None) -> None:
        metrics, traj = unwritten(metrics, traj, self.written)
        if not len(metrics):
            return
        metrics = metrics.copy()
        metrics["written_ns"] = np.int64(time.time_ns())
        ok = metrics["status"] == "ok"
        self._write(batch_part_name(specs), metrics, ok, traj)
        if self.overview is not None and samples is not None and ok.any():
            self.overview.add(samples, only=set(metrics.loc[ok, "run_id"]))
        failed = int((~ok).sum())
        s = self.summary
        s.reached += int(metrics.loc[ok, "success"].astype(bool).sum())
        s.done += len(metrics) - failed
        s.failed += failed
        s.errors.extend(metrics.loc[~ok, "error"].tolist())
        if self.on_progress:
            self.on_progress(s, len(metrics))

    def _write(self, name: str, metrics: pd.DataFrame, ok: pd.Series,
               traj: pd.DataFrame | None) -> None:
        """The batch's parts, in order; on a StoreError the new ones are taken back first."""
        exp, created = self.exp, []

        def new_part(kind: str, write) -> None:
            path = exp.part_path(kind, name)
            fresh = not path.exists()
            write()
            if fresh and path.exists():
                created.append(path)

        try:
            if traj is not None and len(traj):
                new_part("trajectories", lambda: place(exp, "trajectories", traj, name,
                                                       self.index["trajectories"], self.stamp))
            if (~ok).any():
                new_part("errors", lambda: exp.write_part("errors", name, metrics[~ok],
                                                          self.stamp))
            if ok.any():
                rows = metrics[ok].drop(columns=["attempt"], errors="ignore")
                place(exp, "metrics", rows, name, self.index["metrics"], self.stamp)
        except StoreError as e:
            left = take_back(exp, created)
            if left:
                raise StoreError(f"{str(e).removesuffix('; nothing was half-written')}; "
                                 f"{left} is left with rows of runs without metrics (purevfh "
                                 f"check {exp.name} --repair drops them)") from None
            raise


def take_back(exp: Experiment, created: list[Path]) -> Path | None:
    """Remove the parts a batch created before one of its writes failed. A trajectories part
    keeps the rows of runs whose metrics did land (a forced re-run's, rewritten inside an
    older part before the failure). The part that could not be taken back, or None."""
    done = None
    for path in created:
        try:
            if path.parent == exp.trajectories_dir:
                done = completed_ids(exp) if done is None else done
                keep = read_part(path, "trajectories")
                keep = keep[keep["run_id"].isin(done)] if isinstance(keep, pd.DataFrame) else []
                if len(keep):
                    atomic_write_parquet(path, keep, {**part_stamps(path),
                                                      "experiment": exp.name,
                                                      "kind": "trajectories"})
                    continue
            path.unlink(missing_ok=True)
        except (OSError, StoreError):
            return path
    return None


def _open_overview(p: Plan, record: str):
    """The overview recording's writer when ``record`` includes ``all``: runs of earlier
    sweeps come from the existing overview, this sweep's as their batches finish; the file
    is written when the writer closes."""
    if "all" not in {q.strip() for q in str(record).lower().split("+")}:
        return None
    from purevfh.recording.overview import OverviewWriter

    todo_ids = {s.run_id for s in p.todo}
    return OverviewWriter(p.experiment.recordings_dir, p.specs,
                          carry={s.run_id for s in p.specs} - todo_ids)


def _run_batches(p: Plan, write: BatchWriter, executor, trajectories: str, engine: str,
                 record: str, record_detail: str, workers: int) -> None:
    """Run the plan's batches (here, or on ``executor``), then record the chosen runs; a
    failure to record is kept in the summary (the results are saved)."""
    summary = write.summary
    if executor is None:
        for b in p.batches:
            res = execute_batch(b, trajectories, engine)
            write(res[0], res[1], b, *res[2:])
    else:
        summary.retried = run_pool(p.batches, executor, trajectories, engine, write)
    if record != "none":
        try:
            summary.recorded = record_chosen(p, record, executor or workers, record_detail,
                                             write.overview)
            write.overview = None  # closed by record_chosen
        except KeyboardInterrupt:
            raise
        except Exception as e:  # noqa: BLE001 - results are saved; report and go on
            summary.record_error = f"{type(e).__name__}: {e}".splitlines()[0]


def _remove_replaced(replaced_dir: Path) -> None:
    shutil.rmtree(replaced_dir, ignore_errors=True)
    parent = replaced_dir.parent
    if parent.exists() and not any(parent.iterdir()):
        parent.rmdir()


def _run_locked(p: Plan, cfg, *, workers, trajectories, argv, on_progress, engine, record,
                command, executor, record_detail="full") -> SweepSummary:
    exp = p.experiment
    summary = SweepSummary(total=len(p.specs), skipped=p.skipped)
    t0 = time.perf_counter()
    replaced_dir, index = _prepare_store(p)
    man, invocation = _start_manifest(p, cfg, argv, command, workers, executor)
    write = BatchWriter(exp, summary, index, _open_overview(p, record), on_progress,
                        stamp={"model_version": MODEL_VERSION, "config_hash": p.config_hash})
    old_signals = _install_stop_signals()
    status = "running"
    if executor is None or executor.kind == "local":  # workers on this machine's filesystem
        p.batches = with_recording(p, record, record_detail)
    try:
        _run_batches(p, write, executor, trajectories, engine, record, record_detail, workers)
        status = "failed" if summary.failed else "complete"
    except KeyboardInterrupt:
        summary.interrupted = True
        status = "interrupted"
    except StoreError as e:  # the store cannot be written (disk full, permissions)
        summary.error = str(e)
        status = "failed"
        raise
    finally:
        if write.overview is not None:  # interrupted or failed: keep what finished
            try:
                write.overview.abort() if summary.error else write.overview.close()
            except Exception:  # noqa: BLE001 - the results matter, not their overview
                pass
        for sig, handler in old_signals.items():
            signal.signal(sig, handler)
        summary.wall_s = time.perf_counter() - t0
        _finish_manifest(exp, man, invocation, summary, status)
    if replaced_dir is not None and status == "complete":
        _remove_replaced(replaced_dir)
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
