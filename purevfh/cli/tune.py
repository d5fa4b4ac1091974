"""``purevfh tune``: an Optuna study over a config's ``[tune]`` space, each batch of trials run
as a sweep into the experiment store. The library does the work (:mod:`purevfh.study.tune`);
this module parses the options, prints a line per batch and the best trials."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from .app import ENGINE_OPTION, NAME_OPTION, ROOT_OPTION, app, console, err_console, handle_errors
from .common import checked, one_of


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _batch_line(name: str, spec):
    def line(s) -> None:
        err_console().print(f"{name}: {s.trials}/{spec.trials} trials ({s.failed} failed), "
                            f"{s.runs.done} runs done, {s.runs.skipped} skipped, "
                            f"{s.wall_s:.0f} s", soft_wrap=True)

    return line


def _print_best(exp, spec) -> None:
    from purevfh.study import tune as tn

    table = tn.trials_table(exp)
    best = tn.best_trials(table, spec.directions)
    names = [o.name for o in spec.objectives]
    if not len(best):
        console().print("no trial satisfies the constraints yet")
        return
    console().print("best trials" + (" (Pareto front)" if len(names) > 1 else "") + ":")
    for _, r in best.iterrows():
        vals = ", ".join(f"{n} = {_fmt(r[f'value_{i}'])}" for i, n in enumerate(names))
        params = ", ".join(f"{k.removeprefix('param.')} = {_fmt(r[k])}" for k in r.index
                           if k.startswith("param."))
        console().print(f"  trial {r['trial']}: {vals}; {params}; {r['reached']}/{r['runs']} "
                        "reached the goal", soft_wrap=True)
        console().print(f"    {tn.replay_command(exp.name, r['run_ids'], 3)}", soft_wrap=True)


@app.command()
@handle_errors
def tune(
    config: Path = typer.Argument(..., metavar="CONFIG", help="TOML config with a [tune] table."),
    name: str = NAME_OPTION,
    trials: int = typer.Option(0, "--trials", min=0, help="Trials in all (0 = tune.trials); a "
                               "finished tune goes on to the new number."),
    workers: int = typer.Option(0, "--workers", callback=checked(
        "purevfh.model.budget:check_workers"), help="Worker processes (0 = all cores)."),
    trajectories: str = typer.Option(
        "every:5", "--trajectories", callback=checked("purevfh.engine.runner:check_trajectories"),
        help="Trajectories to store: all | failed | none | every:K (every K-th step)."),
    sampler: str = typer.Option(None, "--sampler", help="Replace tune.sampler: tpe | cmaes | "
                                "nsga2 | random (e.g. random as the baseline, into another "
                                "--name)."),
    engine: str = ENGINE_OPTION,
    root: Path = ROOT_OPTION,
    executor: str = typer.Option("local", "--executor", callback=one_of(("local", "dask")),
                                 help="Where batches run: local | dask (as for purevfh sweep)."),
    scheduler: str = typer.Option(None, "--scheduler", metavar="ADDRESS",
                                  help="Dask scheduler address (--executor dask only)."),
) -> None:
    """Optimise a config's [tune] parameters with Optuna (TPE, CMA-ES, NSGA-II or random).

    Each trial runs every scenario and seed of the config with the trial's values; tune.batch
    trials are asked at once and run as one sweep, into the experiment store (content-hash run
    ids: show, replay and report work on them). The study is kept in
    experiments/<name>/tune/journal.log (optuna-dashboard opens it); a killed tune resumes
    when started again, with the same trials.

    \b
    Example: purevfh tune configs/tune_seed.toml
    Dashboard: optuna-dashboard experiments/tune_seed/tune/journal.log
    """
    from purevfh.study import config as cfgmod
    from purevfh.study import launch
    from purevfh.study import tune as tn

    cfg = cfgmod.load(config)
    overrides = {k: v for k, v in (("trials", trials), ("sampler", sampler)) if v}
    _, spec = tn.load_tune(cfg, overrides)  # a bad [tune] is refused before anything is written
    exp = launch.experiment_for(cfg, name, root)
    s = tn.run_tune(cfg, exp, workers=launch.worker_count(workers), executor=executor,
                    scheduler=scheduler, trajectories=trajectories, engine=engine,
                    argv=sys.argv, on_batch=_batch_line(exp.name, spec), overrides=overrides)
    console().print(f"{exp.name}: {s.trials} trials ({s.told} told now, {s.resumed} resumed, "
                    f"{s.failed} failed), {s.runs.done} runs done, {s.runs.skipped} skipped, "
                    f"in {s.wall_s:.1f} s -> {exp.dir}")
    _print_best(exp, spec)
    if s.interrupted:
        err_console().print("interrupted: finished trials are saved; run the same command "
                            "again to resume")
        raise typer.Exit(130)
    if s.runs.failed:
        err_console().print(f"{s.runs.failed} errors (runs that raised; status 'error')")
        raise typer.Exit(1)
