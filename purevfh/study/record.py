"""Recording a sweep's chosen runs: which batches record themselves in their worker (from the
batch's own result), and recording what is still missing once the sweep has run.
"""

from __future__ import annotations

import math

from purevfh.engine.batching import group_into_batches
from purevfh.store.experiment import Experiment

from . import executors as ex
from .plan import Plan
from .tasks import RecordingBatch, record_bytes


def with_recording(p: Plan, rule: str, detail: str) -> list:
    """The plan's batches, as RecordingBatch when workers can record them (a rule with ``all``
    or an unbounded ``missed``/``failed``; either detail)."""
    parts = {q.strip() for q in str(rule).lower().split("+")}
    if not parts & {"all", "missed", "failed"}:
        return p.batches
    from purevfh.recording.run import write_shared_blueprint

    write_shared_blueprint(p.experiment.recordings_dir, detail)
    out = str(p.experiment.recordings_dir)
    return [RecordingBatch(b, out, rule, detail) for b in p.batches]


def recorded_ids(exp: Experiment) -> set[str]:
    """Runs with a recording: their own file or a place in a batch recording."""
    from purevfh.recording.batch import covered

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
    from purevfh.recording.run import record_specs, write_shared_blueprint
    from purevfh.recording.select import select_runs
    from purevfh.store.atomic import atomic_write_bytes

    exp = p.experiment
    metrics = exp.read_metrics()
    metrics = metrics[metrics["run_id"].isin({s.run_id for s in p.specs})]
    chosen = set(select_runs(metrics, rule))
    have = recorded_ids(exp)
    todo = [s for s in p.specs if s.run_id in chosen and s.run_id not in have]
    if chosen:
        write_shared_blueprint(exp.recordings_dir, detail)
    if overview is not None:  # the overview (rule all): fill in what no worker sampled
        from purevfh.recording.overview import fill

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
