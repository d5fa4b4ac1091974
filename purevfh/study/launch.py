"""Starting a sweep from a loaded config (``purevfh sweep`` and ``purevfh run``), in the order
that keeps bad input from writing anything:

1. the overrides are expanded into the grid and its size checked (``--yes``) before any file
   is touched; notes on the runs (goal inside an obstacle, ...) go to ``Hooks.warn``;
2. the executor is opened (:func:`purevfh.study.executors.open_executor`: a bad scheduler
   writes nothing);
3. the plan is made with the experiment's lock held, so no other writer slips in between, and
   run by :func:`purevfh.study.sweep.run_sweep`, which writes the store and records the runs
   chosen by ``record`` from each batch's own result. ``run`` and ``sweep`` differ only in
   their arguments (``run``: one worker in this process, every trajectory step): one path for
   results and one for recordings.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from purevfh.store.experiment import Experiment

from . import config as cfgmod
from . import executors as ex
from .plan import Plan, check_run_count, plan
from .space import expand, run_notes
from .sweep import SweepSummary, run_sweep


def _ignore(line: str) -> None:
    pass


@contextlib.contextmanager
def _no_progress(p: Plan):
    yield None


@dataclass
class Hooks:
    """What the caller shows while a sweep starts and runs (each optional): ``warn(line)``
    notes on the expanded runs, ``info(line)`` the executor and the runs replaced or skipped,
    ``progress(plan)`` a context manager yielding run_sweep's ``on_progress(summary, k)``."""

    warn: Callable[[str], None] = _ignore
    info: Callable[[str], None] = _ignore
    progress: Callable[[Plan], Any] = field(default=_no_progress)


def experiment_for(cfg: cfgmod.Config, name: str | None, root: Path | str) -> Experiment:
    """The experiment a config sweeps into: ``name`` (``--name``) or the config's own; a bad
    name is a one-line error naming where it came from."""
    if name is None:
        return Experiment(cfg.name, root, source=f"{cfg.source}: experiment name")
    return Experiment(name, root, source="--name")


def worker_count(workers: int) -> int:
    """``workers``, with 0 meaning one per core."""
    return workers or os.cpu_count() or 1


def dry_run(cfg: cfgmod.Config, overrides: dict | None, exp: Experiment, workers: int = 0,
            force: bool = False, batch_lanes: int = 0) -> Plan:
    """The plan a sweep would run (read-only: no lock, nothing written)."""
    return plan(cfg, overrides, exp, worker_count(workers), force, batch_lanes or None)


def start(cfg: cfgmod.Config, overrides: dict | None, exp: Experiment, *,
          command: str = "sweep", workers: int = 0, executor: str = "local",
          scheduler: str | None = None, yes: bool = False, force: bool = False,
          batch_lanes: int = 0, trajectories: str = "every:5", engine: str = "auto",
          record: str = "none", record_detail: str = "full", argv: list[str] | None = None,
          hooks: Hooks | None = None) -> tuple[Plan, SweepSummary]:
    """Expand, check, plan under the lock and run a sweep of ``cfg`` into ``exp``; the plan
    and run_sweep's summary. ``workers`` 0 = one per core; ``executor`` local | dask (at
    ``scheduler``, else $PUREVFH_SCHEDULER, else a LocalCluster); ``batch_lanes`` 0 =
    automatic; the other arguments are run_sweep's."""
    hooks = hooks or Hooks()
    scheduler = ex.scheduler_address(executor, scheduler)
    workers = worker_count(workers)
    expanded = expand(cfg, overrides)  # validated before the lock: a bad config writes nothing
    check_run_count(len(expanded[0]), yes, command)
    for note in run_notes(expanded[0]):
        hooks.warn(note)
    with ex.open_executor(executor, scheduler, workers) as pool:
        if pool is not None:
            workers = pool.workers  # batches are sized for the executor's workers
            hooks.info(f"dask: {pool.workers} worker threads at {pool.address}"
                       + ("" if scheduler else " (LocalCluster)"))
        with exp.lock(command):
            p = plan(cfg, overrides, exp, workers, force, batch_lanes or None, expanded,
                     min_task_s=pool.min_task_s if pool is not None else 0.0)
            if p.replace:
                hooks.info(f"replacing all runs of {exp.dir}: {p.replace}")
            if p.skipped:
                hooks.info(f"skipping {p.skipped} of {len(p.specs)} runs already in {exp.dir}")
            with hooks.progress(p) as on_progress:
                summary = run_sweep(p, cfg, workers=workers, trajectories=trajectories,
                                    force=force, argv=argv, on_progress=on_progress,
                                    record=record, engine=engine, command=command,
                                    record_detail=record_detail, executor=pool)
    return p, summary
