"""``purevfh run`` (simulate a config, or one stored run again) and ``purevfh config`` (the
exact resolved config of a stored run). Both are thin: :mod:`purevfh.study.launch` runs, the
store and :mod:`.runconfig` answer."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from purevfh.model.errors import ConfigError

from .app import (
    DETAIL_OPTION,
    ENGINE_OPTION,
    EXP_ARGUMENT,
    NAME_OPTION,
    ROOT_OPTION,
    SET_HELP,
    app,
    console,
    err_console,
    finish,
    handle_errors,
    metrics_table,
    record_option,
    warn,
)
from .common import complete_run_id


def _run_config(config: Path | None, from_: tuple[str, str] | None, root: Path):
    """The Config that ``purevfh run`` simulates: the file, or one stored run (``--from``)."""
    from purevfh.study import config as cfgmod

    if (config is None) == (from_ is None):
        raise ConfigError("run: give a CONFIG file or --from EXP RUN_ID (one of the two)")
    if config is not None:
        return cfgmod.load(config)
    from purevfh.store.experiment import open_experiment

    from .runconfig import config_from_run

    return config_from_run(open_experiment(from_[0], root), from_[1])


@app.command()
@handle_errors
def run(
    config: Path = typer.Argument(None, metavar="CONFIG", help="TOML config file (or --from)."),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE", help=SET_HELP),
    name: str = NAME_OPTION,
    root: Path = ROOT_OPTION,
    record: str = record_option("missed"),
    record_detail: str = DETAIL_OPTION,
    engine: str = ENGINE_OPTION,
    yes: bool = typer.Option(False, "--yes", help="Allow configs that expand to more runs "
                             "than the limit (10,000)."),
    from_: tuple[str, str] | None = typer.Option(
        None, "--from", metavar="EXP RUN_ID", help="Re-run one stored run instead of a CONFIG "
        "(its exact resolved config, see purevfh config)."),
) -> None:
    """Simulate a config's scenarios in batches, print metrics, store them.

    The chosen runs (--record) are recorded from the batches' own results, as purevfh sweep
    records them: one process, every trajectory step stored.

    \b
    Example: purevfh run configs/seed.toml --set pure_pursuit.lookahead_m=0.5
    """
    from purevfh.store.queries import runs_in_order
    from purevfh.study import launch
    from purevfh.study.space import parse_overrides

    from .progress import goal_bar

    cfg = _run_config(config, from_, root)
    exp = launch.experiment_for(cfg, name, root)

    def progress(p):
        return goal_bar(len(p.todo), "run")

    p, summary = launch.start(cfg, parse_overrides(set_), exp, command="run", workers=1,
                              yes=yes, trajectories="all", engine=engine, record=record,
                              record_detail=record_detail, argv=sys.argv,
                              hooks=launch.Hooks(warn=warn, progress=progress))
    metrics = runs_in_order(exp, [s.run_id for s in p.specs])
    console().print(metrics_table(metrics, f"{cfg.name}: {len(p.specs)} runs"))
    done = metrics[metrics["status"] == "ok"] if len(metrics) else metrics
    goals = int(done["success"].astype(bool).sum()) if len(done) else 0
    errors = len(metrics) - len(done)
    raised = f", {errors} errors" if errors else ""
    again = f"; {p.skipped} already stored, not re-run" if p.skipped else ""
    console().print(f"{goals}/{len(metrics)} reached the goal ({len(done) - goals} missed{raised}"
                    f"{again}); wrote {exp.dir}/metrics and {exp.dir}/trajectories")
    finish(summary, exp, record)


@app.command("config")
@handle_errors
def config_cmd(
    experiment: str = EXP_ARGUMENT,
    run_id: str = typer.Argument(..., metavar="RUN_ID",
                                 help="Run id (a unique prefix or label works).",
                                 autocompletion=complete_run_id),
    out_: Path = typer.Option(None, "-o", "--out", help="Write to this file (default: stdout)."),
    root: Path = ROOT_OPTION,
) -> None:
    """Print the exact resolved config (TOML) of one stored run; purevfh run re-runs it.

    Every parameter with its value, the run's path and its layout, nothing swept: running it
    gives the same run id and the same metrics.

    \b
    Example: purevfh config seed wp1/dynamic -o wp1_dynamic.toml
    """
    from purevfh.store.experiment import open_experiment

    from .runconfig import run_config_text

    text = run_config_text(open_experiment(experiment, root), run_id)
    if out_ is None:
        typer.echo(text, nl=False)
        return
    try:
        out_.write_text(text)
    except OSError as e:
        raise ConfigError(f"--out {out_}: cannot write ({e.strerror})") from None
    err_console().print(f"wrote {out_}; re-run it with: purevfh run {out_}")
