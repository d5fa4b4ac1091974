"""``purevfh tune``: an Optuna study over a config's ``[tune]`` space (:mod:`.tune_space`), run
through the sweep machinery and stored in the experiment like a sweep.

How a tune runs, and why it keeps the store's promises:

* **Batches of trials are sweeps.** ``batch`` trials are asked at once; their runs (every
  scenario x seed of the config with the trial's values fixed, :func:`trial_specs`) are planned
  and run as one sweep (:func:`purevfh.study.plan.plan`, :func:`purevfh.study.sweep.run_sweep`),
  so their lanes share batches and a tune simulates as fast per run as a sweep. Every run lands in
  ``metrics/`` under its content-hash id (``show``, ``replay``, ``report`` read them as any
  sweep's); a run two trials share is simulated once.
* **Objectives come from the store.** When a batch's sweep finishes, each trial's objectives and
  constraints are aggregated over its runs' stored metrics (:func:`evaluate`) and told to the
  study; a trial with a run in error, or an objective with no run to aggregate, is told failed.
* **The study lives in the experiment**: ``tune/journal.log`` (Optuna's JournalStorage with a
  JournalFileBackend: append-only, fsync'd lines), study name = the experiment's name;
  ``optuna-dashboard tune/journal.log`` opens it. ``tune/tune.json`` keeps the ``[tune]`` table:
  resuming with another space, sampler or objectives is refused (``trials`` may grow).
* **Resumable, deterministic.** Trial ``i`` is sampled by a fresh sampler seeded with
  ``seed + i`` on the study's history, and batch ``b`` holds trials ``b*batch ..``; the history
  a trial is sampled on is the same however often the tune was stopped (all of batch ``b-1`` is
  told before batch ``b`` is asked, constant liar for the asked ones), and simulation is
  deterministic, so a killed tune (even ``kill -9``) resumes with the trials it would have had:
  asked but untold trials are run again (their stored runs are skipped by id) and told; nothing
  is asked twice or lost. The executor (local or Dask) changes no number, so no trial.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from purevfh.engine.dispatch import is_compiled
from purevfh.model.errors import ConfigError, PurevfhError, StoreError
from purevfh.model.spec import RunSpec
from purevfh.store.atomic import atomic_write_bytes
from purevfh.store.experiment import Experiment

from . import config as cfgmod
from . import executors as ex
from .plan import plan
from .space import SweepSpace, build_space, expand
from .sweep import SweepSummary, run_sweep
from .tune_space import TuneSpec, parse_tune

TUNE_DIR = "tune"
JOURNAL = "journal.log"
SPEC_FILE = "tune.json"


def journal_path(exp: Experiment) -> Path:
    return exp.dir / TUNE_DIR / JOURNAL


def has_tune(exp: Experiment) -> bool:
    return journal_path(exp).exists()


def load_tune(cfg: cfgmod.Config, overrides: dict[str, Any] | None = None
              ) -> tuple[cfgmod.Config, TuneSpec]:
    """The config the runs are made from (its ``[tune]`` table left out, so the experiment's
    config identity and run ids are those of the runs alone) and the parsed ``[tune]``, with
    ``overrides`` (``--trials``, ``--sampler``: keys of ``[tune]``) replacing its values."""
    if "tune" not in cfg.raw:
        raise ConfigError(f"{cfg.source}: tune: the config has no [tune] table (see purevfh "
                          "tune --help)")
    space, _ = build_space(cfg)
    swept = set(space.axes) | {k for z in space.zips for k in z}
    table = cfg.raw["tune"]
    if overrides and isinstance(table, dict):
        table = {**table, **overrides}
    spec = parse_tune(table, swept, f"{cfg.source}: ")
    run_cfg = replace(cfg, raw={k: v for k, v in cfg.raw.items() if k != "tune"})
    return run_cfg, spec


# --- the study -------------------------------------------------------------------------------


def make_sampler(spec: TuneSpec, seed: int, constraints: Callable | None):
    """The spec's Optuna sampler with ``seed``; constraints where the sampler takes them (TPE,
    NSGA-II); CMA-ES samples choice parameters with its independent (random) sampler."""
    import warnings

    import optuna

    # constraints_func is deprecated in Optuna 5 for Trial.set_constraint, which needs the live
    # Trial object: a killed tune's asked trials are told by a new process that has none
    warnings.filterwarnings("ignore", category=FutureWarning, module="optuna")
    if spec.sampler == "tpe":
        return optuna.samplers.TPESampler(seed=seed, constraints_func=constraints,
                                          n_startup_trials=spec.startup,
                                          multivariate=True)
    if spec.sampler == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, constraints_func=constraints,
                                             population_size=spec.population or
                                             max(2, spec.batch))
    if spec.sampler == "cmaes":
        return optuna.samplers.CmaEsSampler(
            seed=seed, popsize=max(2, spec.batch), n_startup_trials=spec.startup,
            independent_sampler=optuna.samplers.RandomSampler(seed=seed))
    return optuna.samplers.RandomSampler(seed=seed)


def _check_spec_file(exp: Experiment, spec: TuneSpec) -> None:
    """Refuse resuming a study with another ``[tune]`` (but its number of trials); write the
    spec when the study is new."""
    path = exp.dir / TUNE_DIR / SPEC_FILE
    mine = {k: v for k, v in spec.raw.items() if k != "trials"}
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise StoreError(f"{path}: unreadable ({e}); remove it to start the tune anew") \
                from None
        old = {k: v for k, v in old.items() if k != "trials"}
        if old != mine:
            diff = sorted(k for k in set(old) | set(mine) if old.get(k) != mine.get(k))
            raise StoreError(f"experiment {exp.dir} holds a tune with another tune.{diff[0]}: "
                             "tune into a new --name, or rm the experiment")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, (json.dumps(spec.raw, indent=2, sort_keys=True, default=str)
                              + "\n").encode())


def repair_journal(path: Path) -> None:
    """Undo what a writer killed mid-append left (call with the experiment's lock held, so no
    writer is appending): a last line without its newline (Optuna would read the next line
    appended to it as garbage) and Optuna's own lock file (else the next append waits out its
    30 s grace period)."""
    Path(f"{path}.lock").unlink(missing_ok=True)
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with open(path, "r+b") as f:
            f.truncate(data.rfind(b"\n") + 1)
            f.flush()
            os.fsync(f.fileno())


def open_study(exp: Experiment, spec: TuneSpec | None = None):
    """The experiment's study (created when ``spec`` is given and there is none yet)."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    path = journal_path(exp)
    if spec is None and not path.exists():
        raise StoreError(f"experiment {exp.dir} has no tune ({path} is missing)")
    path.parent.mkdir(parents=True, exist_ok=True)
    if spec is not None:  # the writer, holding the experiment's lock
        repair_journal(path)
    storage = JournalStorage(JournalFileBackend(str(path)))
    if spec is None:
        return optuna.load_study(study_name=exp.name, storage=storage)
    return optuna.create_study(storage=storage, study_name=exp.name, load_if_exists=True,
                               directions=spec.directions)


# --- trials -> runs -> values ------------------------------------------------------------------


def trial_specs(run_cfg: cfgmod.Config, params: dict[str, Any]) -> list[RunSpec]:
    """Every run of a trial: the config's scenarios x sweep with the trial's values fixed
    (validated as ``--set`` values are; a combination the model refuses raises ConfigError)."""
    return expand(run_cfg, dict(params))[0]


def aggregate(df: pd.DataFrame, metric: str, how: str, missed: float | None = None) -> float:
    """``how`` (mean, mean_success, min, max, median) of column ``metric`` over ``df``'s runs,
    each run that missed the goal counted as ``missed`` when given; NaN when there is nothing to
    aggregate (no successful run for mean_success)."""
    if how == "mean_success":
        df = df[df["success"].astype(bool)]
    if not len(df) or metric not in df:
        return math.nan
    x = pd.to_numeric(df[metric].astype(float), errors="coerce")
    if missed is not None:
        x = x.where(df["success"].astype(bool), float(missed))
    x = x.dropna()
    if not len(x):
        return math.nan
    how = "mean" if how == "mean_success" else how
    return float(getattr(x, how)())


@dataclass
class Evaluation:
    """A trial's outcome over its runs: objective values (None = the trial failed, ``error``
    says why), constraint values (Optuna's convention, <= 0 satisfied), run counts."""

    values: list[float] | None
    constraints: list[float]
    runs: int
    reached: int
    error: str = ""


def evaluate(spec: TuneSpec, rows: pd.DataFrame) -> Evaluation:
    """Objectives and constraints of one trial from its runs' metrics rows."""
    n = len(rows)
    bad = rows[rows["status"] != "ok"] if "status" in rows else rows.iloc[:0]
    reached = int(rows.loc[rows.get("status", "ok") == "ok", "success"].astype(bool).sum()) \
        if n else 0
    cons = [c.violation(aggregate(rows, c.metric, c.aggregate, c.missed))
            for c in spec.constraints]
    if len(bad):
        return Evaluation(None, cons, n, reached, f"{len(bad)} runs raised")
    values = [aggregate(rows, o.metric, o.aggregate, o.missed) for o in spec.objectives]
    for o, v in zip(spec.objectives, values, strict=True):
        if not math.isfinite(v):
            return Evaluation(None, cons, n, reached, f"{o.name}: no run to aggregate")
    return Evaluation(values, cons, n, reached)


# --- the loop --------------------------------------------------------------------------------


@dataclass
class TuneSummary:
    trials: int = 0  # trials finished (complete or failed), this invocation and earlier
    told: int = 0  # trials told by this invocation
    failed: int = 0
    resumed: int = 0  # asked-but-untold trials of a killed tune, finished now
    runs: SweepSummary = field(default_factory=SweepSummary)
    batches: int = 0
    interrupted: bool = False
    wall_s: float = 0.0


@dataclass
class _Batch:
    trials: list  # optuna Trial (asked here) or FrozenTrial (asked by a killed tune)
    specs: dict[int, list[RunSpec]]  # trial number -> its runs
    errors: dict[int, str]  # trial number -> why its runs could not be made
    resumed: int = 0  # trials asked by a killed tune (the first ones)


def _ask_batch(study, spec: TuneSpec, run_cfg, constraints) -> _Batch | None:
    """The next batch: the asked-but-untold trials of a killed tune, else ``batch`` new trials
    (each sampled with seed + its number); None when every trial is told.

    A trial's values are sampled first (:func:`_sample`) and written as one journal record
    (``enqueue_trial``) before the trial is asked, so a tune killed in the middle of an ask
    leaves a trial whose values are all known: a waiting one is asked again, a running one with
    some values missing gets them from that record (:func:`_complete`)."""
    from optuna.trial import TrialState

    dists = spec.distributions()
    trials = study.get_trials(deepcopy=False)
    running = [t for t in trials if t.state == TrialState.RUNNING]
    running = [_complete(study, t, dists) for t in running]
    waiting = [t for t in trials if t.state == TrialState.WAITING]
    running += [study.ask(dists) for _ in waiting]  # a kill between enqueue and ask
    n = len(trials)
    if not running and n >= spec.trials:
        return None
    b = (min(t.number for t in running) if running else n) // spec.batch
    batch = _Batch(list(running), {}, {}, len(running))
    for t in running:
        _make_runs(batch, run_cfg, t)
        if not any(k in t.user_attrs for k in ("run_ids", "error")):  # killed before it was set
            _note_runs(batch, t)
    for i in range(n, min((b + 1) * spec.batch, spec.trials)):
        study.sampler = make_sampler(spec, spec.seed + i, constraints)
        study.enqueue_trial(_sample(study, spec, dists, i, constraints))
        t = study.ask(dists)
        batch.trials.append(t)
        _make_runs(batch, run_cfg, t)
        _note_runs(batch, t)  # at once: a tune killed from here on finds them with the trial
    return batch


def _note_runs(batch: _Batch, t) -> None:
    """The trial's run ids (or why it has none) as a user attribute, for the report."""
    if t.number in batch.specs:
        t.set_user_attr("run_ids", [s.run_id for s in batch.specs[t.number]])
    else:
        t.set_user_attr("error", batch.errors[t.number])


def _sample(study, spec: TuneSpec, dists: dict, number: int, constraints) -> dict[str, Any]:
    """Trial ``number``'s values: sampled (sampler seeded with seed + number) in a study in
    memory holding the finished trials, which is all a sampler reads (running trials are
    ignored: TPE without constant liar, NSGA-II, CMA-ES, random)."""
    import optuna
    from optuna.trial import TrialState

    mem = optuna.create_study(directions=study.directions,
                              sampler=make_sampler(spec, spec.seed + number, constraints))
    for t in study.get_trials(deepcopy=False):
        if t.state in (TrialState.COMPLETE, TrialState.FAIL, TrialState.PRUNED):
            mem.add_trial(t)
    return dict(mem.ask(dists).params)


def _complete(study, frozen, dists: dict):
    """A running trial with every value: one a kill left with values missing gets them from
    its enqueued record (``fixed_params``); returns the trial to run and tell."""
    import optuna

    trial = optuna.trial.Trial(study, frozen._trial_id)
    for name, dist in dists.items():
        if name not in frozen.params:
            trial._suggest(name, dist)  # the fixed value of the enqueued record
    return trial


def _make_runs(batch: _Batch, run_cfg, t) -> None:
    try:
        batch.specs[t.number] = trial_specs(run_cfg, t.params)
    except ConfigError as e:
        batch.errors[t.number] = str(e)


def _batch_space(spec: TuneSpec, base: SweepSpace, study) -> SweepSpace:
    """The space the manifest describes: the config's sweep plus every value tried so far of
    each tuned key."""
    tried: dict[str, set] = {k: set() for k in spec.keys}
    for t in study.get_trials(deepcopy=False):
        for k, v in t.params.items():
            if k in tried:
                tried[k].add(v)
    axes = {**base.axes, **{k: sorted(v, key=str) for k, v in tried.items()}}
    return SweepSpace(axes, base.zips, base.seeds, "tune", None, spec.seed)


def _run_batch(batch: _Batch, run_cfg, exp: Experiment, space: SweepSpace, *, workers: int,
               pool, trajectories: str, engine: str, argv, on_progress) -> SweepSummary:
    """One sweep of the union of the batch's runs (shared runs once)."""
    union: dict[str, RunSpec] = {}
    for specs in batch.specs.values():
        for s in specs:
            union.setdefault(s.run_id, s)
    p = plan(run_cfg, None, exp, workers, False, None, (list(union.values()), space),
             min_task_s=pool.min_task_s if pool is not None else 0.0)
    return run_sweep(p, run_cfg, workers=workers, trajectories=trajectories, argv=argv,
                     on_progress=on_progress, engine=engine, record="none", command="tune",
                     executor=pool)


def _tell_batch(study, spec: TuneSpec, batch: _Batch, exp: Experiment, cache: dict) -> int:
    """Evaluate and tell every trial of the batch; the number told failed."""
    from optuna.trial import TrialState

    metrics = exp.read_metrics(strict=True)
    by_id = metrics.set_index("run_id", drop=False) if len(metrics) else metrics
    failed = 0
    for t in batch.trials:
        if t.number in batch.errors:
            ev = Evaluation(None, [1.0] * len(spec.constraints), 0, 0, batch.errors[t.number])
        else:
            ids = [s.run_id for s in batch.specs[t.number]]
            missing = [r for r in ids if r not in by_id.index] if len(by_id) else ids
            if missing:
                raise StoreError(f"experiment {exp.dir}: {len(missing)} runs of trial "
                                 f"{t.number} have no metrics after its sweep")
            ev = evaluate(spec, by_id.loc[ids])
        cache[t.number] = ev.constraints
        state = TrialState.COMPLETE if ev.values is not None else TrialState.FAIL
        failed += state == TrialState.FAIL
        study.tell(t.number, ev.values, state=state, skip_if_finished=True)
    return failed


def run_tune(cfg: cfgmod.Config, exp: Experiment, *, workers: int = 1, executor: str = "local",
             scheduler: str | None = None, trajectories: str = "none", engine: str = "auto",
             argv: list[str] | None = None, on_batch: Callable[[TuneSummary], None] | None = None,
             progress=None, overrides: dict[str, Any] | None = None) -> TuneSummary:
    """Tune ``cfg`` (which has a ``[tune]`` table) into ``exp``; resumes the experiment's
    study. ``overrides``: values replacing the ``[tune]`` table's (``{"trials": 100}``);
    ``progress(n_runs)`` is a context manager yielding run_sweep's ``on_progress`` per batch;
    ``on_batch(summary)`` after each tell."""
    run_cfg, spec = load_tune(cfg, overrides)
    base, _ = build_space(run_cfg)
    scheduler = ex.scheduler_address(executor, scheduler)
    summary = TuneSummary()
    t0 = time.perf_counter()
    cache: dict[int, list[float]] = {}

    def constraints(trial) -> list[float]:
        return cache.get(trial.number, [1.0] * len(spec.constraints))

    with ex.open_executor(executor, scheduler, workers) as dask_pool, \
            (ex.LocalPool(workers, kernels=is_compiled(engine))
             if dask_pool is None and workers > 1 else _null()) as local:
        pool = dask_pool or local  # one pool for every batch (None: in this process)
        if pool is not None:
            workers = pool.workers
        with exp.lock("tune"):
            _check_spec_file(exp, spec)
            study = open_study(exp, spec)
            while (batch := _ask_batch(study, spec, run_cfg,
                                       constraints if spec.constraints else None)) is not None:
                summary.resumed += batch.resumed
                n_runs = len({s.run_id for v in batch.specs.values() for s in v})
                with (progress(n_runs) if progress else _null()) as on_progress:
                    res = _run_batch(batch, run_cfg, exp, _batch_space(spec, base, study),
                                     workers=workers, pool=pool, trajectories=trajectories,
                                     engine=engine, argv=argv or sys.argv,
                                     on_progress=on_progress) if n_runs else SweepSummary()
                _add(summary.runs, res)
                if res.interrupted:
                    summary.interrupted = True
                    break
                summary.failed += _tell_batch(study, spec, batch, exp, cache)
                summary.told += len(batch.trials)
                summary.batches += 1
                summary.trials = _finished(study)
                summary.wall_s = time.perf_counter() - t0
                if on_batch:
                    on_batch(summary)
            summary.trials = _finished(study)
    summary.wall_s = time.perf_counter() - t0
    return summary


class _null:
    """A context that gives None (no progress bar, no pool)."""

    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _add(total: SweepSummary, res: SweepSummary) -> None:
    for k in ("total", "done", "failed", "reached", "skipped", "retried"):
        setattr(total, k, getattr(total, k) + getattr(res, k))
    total.errors.extend(res.errors)
    total.wall_s += res.wall_s


def _finished(study) -> int:
    from optuna.trial import TrialState

    return sum(t.state in (TrialState.COMPLETE, TrialState.FAIL)
               for t in study.get_trials(deepcopy=False))


# --- reading a tune back ---------------------------------------------------------------------


def trials_table(exp: Experiment) -> pd.DataFrame:
    """One row per trial of the experiment's study: number, state, the objective values
    (``value_<i>``), the parameters (``param.<key>``), its runs and how many reached the goal,
    whether it satisfies the constraints, and its run ids (``run_ids``, ``;``-joined)."""
    spec_path = exp.dir / TUNE_DIR / SPEC_FILE
    raw = json.loads(spec_path.read_text()) if spec_path.exists() else {}
    study = open_study(exp)
    metrics = exp.read_metrics(strict=False)
    by_id = metrics.set_index("run_id", drop=False) if len(metrics) else None
    try:
        spec = parse_tune(raw, set()) if raw else None
    except PurevfhError:
        spec = None
    rows = []
    for t in study.get_trials(deepcopy=False):
        ids = list(t.user_attrs.get("run_ids", []))
        row: dict[str, Any] = {"trial": t.number, "state": t.state.name.lower()}
        for i, v in enumerate(t.values or [None] * len(study.directions)):
            row[f"value_{i}"] = np.nan if v is None else float(v)
        row.update({f"param.{k}": v for k, v in t.params.items()})
        known = [r for r in ids if by_id is not None and r in by_id.index]
        sub = by_id.loc[known] if known else pd.DataFrame()
        row["runs"] = len(ids)
        row["reached"] = int(sub["success"].astype(bool).sum()) if len(sub) else 0
        cons = t.system_attrs.get("constraints")
        if cons is None and spec is not None and spec.constraints and len(sub):
            cons = evaluate(spec, sub).constraints
        row["feasible"] = bool(all(c <= 0 for c in cons)) if cons is not None else True
        row["run_ids"] = ";".join(ids)
        row["error"] = t.user_attrs.get("error", "")
        rows.append(row)
    return pd.DataFrame(rows)


def load_spec(exp: Experiment) -> TuneSpec | None:
    """The ``[tune]`` the experiment's study was made with (None when unknown or unreadable)."""
    path = exp.dir / TUNE_DIR / SPEC_FILE
    try:
        return parse_tune(json.loads(path.read_text()), set())
    except (OSError, ValueError, PurevfhError):
        return None


def best_trials(table: pd.DataFrame, directions: list[str]) -> pd.DataFrame:
    """The best trials: complete and feasible ones, then for one objective the best value (ties
    by trial number), for several the Pareto front (no other trial as good in every objective and
    better in one), ordered by the first objective."""
    ok = table[(table["state"] == "complete") & table["feasible"]] if len(table) else table
    if not len(ok):
        return ok
    cols = [f"value_{i}" for i in range(len(directions))]
    sign = np.array([-1.0 if d == "maximize" else 1.0 for d in directions])
    v = ok[cols].to_numpy(float) * sign  # smaller is better in every column
    if len(cols) == 1:
        return ok.iloc[np.lexsort((ok["trial"].to_numpy(), v[:, 0]))[:1]]
    front = [i for i in range(len(v))
             if not any((v[j] <= v[i]).all() and (v[j] < v[i]).any() for j in range(len(v)))]
    out = ok.iloc[front]
    return out.iloc[np.lexsort((out["trial"].to_numpy(), v[front, 0]))]


def replay_command(exp_name: str, run_ids: str, most: int = 0) -> str:
    """``purevfh replay EXP ID...`` for a trial's runs (``;``-joined ids, 10-character prefixes;
    ``most`` > 0 keeps the first ``most``)."""
    ids = [r[:10] for r in run_ids.split(";") if r]
    return f"purevfh replay {exp_name} " + " ".join(ids[:most] if most else ids)


def importances(exp: Experiment) -> pd.DataFrame:
    """Parameter importances of each objective over the complete trials, by Optuna's fANOVA
    and PED-ANOVA evaluators (seeded): columns objective, evaluator, parameter, importance.
    Empty when there are too few trials or a single distinct value per parameter. fANOVA needs
    scikit-learn (``pip install 'purevfh[tune]'``); without it only PED-ANOVA is reported."""
    import warnings

    import optuna
    from optuna.importance import FanovaImportanceEvaluator, PedAnovaImportanceEvaluator
    from optuna.trial import TrialState

    study = open_study(exp)
    done = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if len(done) < 3:
        return pd.DataFrame(columns=["objective", "evaluator", "parameter", "importance"])
    rows = []
    for i in range(len(study.directions)):
        for name, ev in _evaluators(FanovaImportanceEvaluator, PedAnovaImportanceEvaluator):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    imp = optuna.importance.get_param_importances(
                        study, evaluator=ev, target=lambda t, i=i: t.values[i])
            except (RuntimeError, ValueError, ZeroDivisionError):
                continue  # e.g. every trial has the same value: nothing to attribute
            rows += [{"objective": i, "evaluator": name, "parameter": k, "importance": float(v)}
                     for k, v in imp.items()]
    return pd.DataFrame(rows, columns=["objective", "evaluator", "parameter", "importance"])


def _evaluators(fanova, ped_anova) -> list[tuple[str, Any]]:
    import importlib.util

    out = [("fanova", fanova(seed=0))] if importlib.util.find_spec("sklearn") else []
    return out + [("ped_anova", ped_anova())]
