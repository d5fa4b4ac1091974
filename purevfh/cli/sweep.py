"""``purevfh sweep``: expand a config grid and run it in parallel batches, resumably. The
library does the work (:mod:`purevfh.study.launch`); this module parses the options, draws the
bar and prints the summary."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from .app import (
    DETAIL_OPTION,
    ENGINE_OPTION,
    NAME_OPTION,
    ROOT_OPTION,
    app,
    console,
    finish,
    handle_errors,
    record_option,
    warn,
)
from .common import checked, one_of


def _progress(name: str):
    """The sweep's progress on stderr (runs done, errors, skipped, rate) as launch's hook."""

    def progress(p):
        from .progress import sweep_bar

        return sweep_bar(name, len(p.todo), p.skipped)

    return progress


def _show_dry_run(p) -> None:
    from purevfh.study.space import run_notes

    for note in run_notes(p.specs):  # the warnings a sweep prints before it runs
        warn(note)
    console().print(f"{p.experiment.name}: {len(p.specs)} runs ({p.skipped} already done, "
                    f"{len(p.todo)} to run in {len(p.batches)} batches)")
    for k, v in p.space.describe().items():
        console().print(f"  {k}: {v}")
    rows = [dict(run_id=s.run_id, label=s.label, **s.axes) for s in p.specs[:5]]
    if rows:
        import pandas as pd

        console().print(pd.DataFrame(rows).to_string(index=False))


@app.command()
@handle_errors
def sweep(
    config: Path = typer.Argument(..., metavar="CONFIG",
                                  help="TOML config with an optional [sweep] table."),
    name: str = NAME_OPTION,
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                   help="key=v fixes a value, key=a,b,c sets an axis "
                                   "(repeatable)."),
    workers: int = typer.Option(0, "--workers", callback=checked(
        "purevfh.model.budget:check_workers"), help="Worker processes (0 = all cores)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Show the grid, run nothing."),
    force: bool = typer.Option(False, "--force", help="Re-run runs that are already done."),
    yes: bool = typer.Option(False, "--yes", help="Allow grids over the size limit (10,000 "
                             "runs)."),
    trajectories: str = typer.Option(
        "every:5", "--trajectories", callback=checked("purevfh.engine.runner:check_trajectories"),
        help="Trajectories to store: all | failed (runs that missed the goal) | none | every:K "
        "(every K-th step)."),
    batch_lanes: int = typer.Option(0, "--batch-lanes", callback=checked(
        "purevfh.model.budget:check_batch_lanes"), help="Lanes per batch (0 = auto)."),
    engine: str = ENGINE_OPTION,
    record: str = record_option("missed:10+sample:3"),
    record_detail: str = DETAIL_OPTION,
    root: Path = ROOT_OPTION,
    executor: str = typer.Option("local", "--executor", callback=one_of(("local", "dask")),
                                 help="Where batches run: local (a process pool on this "
                                 "machine) | dask (a Dask cluster: the one at --scheduler, "
                                 "else a LocalCluster of --workers processes; needs "
                                 "pip install 'purevfh[dask]')."),
    scheduler: str = typer.Option(None, "--scheduler", metavar="ADDRESS",
                                  help="Dask scheduler of an existing cluster, e.g. "
                                  "tcp://host:8786 (default: $PUREVFH_SCHEDULER; --executor "
                                  "dask only)."),
) -> None:
    """Expand a config grid and run it in parallel batches, resumably.

    Runs already in the experiment are skipped (by content hash); a killed sweep resumes where it
    stopped when started again. The bar and the summary count runs done, errors (runs that
    raised) and skipped runs; the summary also splits the runs done into those that reached the
    goal and those that missed it.

    Workers send their results back and this process writes the store, so a cluster needs no
    shared filesystem.

    \b
    Example: purevfh sweep configs/seed_study.toml --set pure_pursuit.lookahead_m=0.5,1,1.5
    Cluster: purevfh sweep configs/seed_study.toml --executor dask --scheduler tcp://host:8786
    """
    from purevfh.study import config as cfgmod
    from purevfh.study import launch
    from purevfh.study.space import parse_overrides

    cfg = cfgmod.load(config)
    exp = launch.experiment_for(cfg, name, root)
    overrides = parse_overrides(set_)
    if dry_run:  # read-only: no lock, nothing written
        _show_dry_run(launch.dry_run(cfg, overrides, exp, workers, force, batch_lanes))
        return
    _, summary = launch.start(
        cfg, overrides, exp, command="sweep", workers=workers, executor=executor,
        scheduler=scheduler, yes=yes, force=force, batch_lanes=batch_lanes,
        trajectories=trajectories, engine=engine, record=record, record_detail=record_detail,
        argv=sys.argv, hooks=launch.Hooks(warn=warn, info=console().print,
                                          progress=_progress(exp.name)))
    retried = f", {summary.retried} batches resubmitted" if summary.retried else ""
    console().print(f"{summary.done} done ({summary.reached} reached the goal, "
                    f"{summary.done - summary.reached} missed it), {summary.failed} errors, "
                    f"{summary.skipped} skipped in {summary.wall_s:.1f} s{retried} -> {exp.dir}")
    finish(summary, exp, record)
