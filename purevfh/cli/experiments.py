"""``purevfh ls`` (experiments in the store), ``check`` (a store's health, ``--repair``) and
``show`` (an experiment's runs, or per-group success rates and means). The answers come from
the store (:mod:`purevfh.store.queries`, :mod:`purevfh.store.check`); this module formats them."""

from __future__ import annotations

from pathlib import Path

import typer

from purevfh.model.errors import ConfigError, StoreError

from .app import EXP_ARGUMENT, ROOT_OPTION, app, console, handle_errors
from .common import at_least, one_of


@app.command("ls")
@handle_errors
def ls_(
    root: Path = ROOT_OPTION,
    as_json: bool = typer.Option(False, "--json", help="Print JSON."),
) -> None:
    """List experiments with their runs, success rate, status and date.

    \b
    Example: purevfh ls --json
    """
    import json

    from purevfh.store.queries import summaries

    if not root.is_dir():  # a mistyped --root is not an empty store
        what = "is not a directory" if root.exists() else "does not exist"
        raise StoreError(f"--root {root}: {what}, so it holds no experiment store (purevfh "
                         "sweep CONFIG --root DIR creates one)")
    rows = summaries(root)
    if as_json:
        typer.echo(json.dumps(rows, indent=2))
        return
    import pandas as pd

    from . import format as fmtmod

    frame = pd.DataFrame([{
        "name": r["name"], "runs": str(r["runs"]), "errors": str(r["errors"]),
        "success": "-" if r["success_rate"] is None else f"{100 * r['success_rate']:.1f}%",
        "status": r["status"], "date (UTC)": fmtmod.short_date(r["date"])} for r in rows],
        columns=["name", "runs", "errors", "success", "status", "date (UTC)"])
    console().print(fmtmod.with_note(*fmtmod.fit_table(
        frame, f"experiments in {root}", console().width, text_cols=("name", "status")),
        hint="purevfh ls --json"))


@app.command()
@handle_errors
def check(
    experiment: str = EXP_ARGUMENT,
    repair: bool = typer.Option(False, "--repair", help="Set damaged parts and recordings "
                                "aside (quarantine/), remove a killed writer's temporaries, "
                                "compact duplicates, fix a stale status."),
    root: Path = ROOT_OPTION,
) -> None:
    """Check an experiment's store: readable parts, schema, duplicate run ids, orphans,
    manifest vs data, every recording read to its end, temporaries anywhere below it. Exit code
    0 when clean, 1 when something is wrong.

    Example: purevfh check seed_study --repair
    """
    from purevfh.store.check import check_experiment
    from purevfh.store.check import repair as repair_store
    from purevfh.store.experiment import open_experiment

    exp = open_experiment(experiment, root)
    findings = check_experiment(exp)
    for f in findings:
        typer.echo(f.line())
    if repair and findings:
        for line in repair_store(exp):
            typer.echo(f"repaired: {line}")
        findings = [f for f in check_experiment(exp) if f.repair]
        for f in findings:
            typer.echo(f"still: {f.line()}")
    if not findings:
        typer.echo(f"{exp.name}: ok" if not repair else f"{exp.name}: ok after repair")
        return
    raise typer.Exit(1)


@app.command()
@handle_errors
def show(
    experiment: str = EXP_ARGUMENT,
    top: int = typer.Option(20, "--top", callback=at_least(1), help="Rows to show (>= 1)."),
    by: str = typer.Option(None, "--by", help="Sort by this column (ascending); with "
                           "--group-by also runs, success_rate, errors."),
    desc: bool = typer.Option(False, "--desc", help="Sort descending."),
    where: str = typer.Option(None, "--where", help="Filter, e.g. 'vfh.sectors == 180'."),
    columns: list[str] = typer.Option([], "--columns", metavar="COL,...",
                                      help="Columns to show (comma list or repeated; with "
                                      "--group-by: the metrics to average)."),
    group_by: list[str] = typer.Option([], "--group-by", metavar="COL,...",
                                       help="One row per value (combination): runs, success "
                                       "rate, errors and metric means."),
    fmt: str = typer.Option("table", "--format", callback=one_of(("table", "csv", "json")),
                            help="Output: table | csv | json."),
    as_json: bool = typer.Option(False, "--json", help="Same as --format json."),
    root: Path = ROOT_OPTION,
) -> None:
    """Print a table of an experiment's runs, or per-group means and success rates.

    \b
    Example: purevfh show seed_study --top 10 --by cte_rms_m --where 'success'
    Example: purevfh show seed_study --group-by vfh.sectors --columns cte_rms_m --format csv
    """
    from purevfh.store.experiment import open_experiment

    from . import format as fmtmod

    fmt = "json" if as_json else fmt
    exp = open_experiment(experiment, root)
    df = exp.read_metrics()
    if df.empty:
        raise StoreError(f"experiment {exp.name!r} has no metrics yet ({exp.metrics_dir} holds "
                         "no finished batch)")
    if where:
        from purevfh.store.queries import where as query

        df = query(df, where)
    cols = fmtmod.split_list(columns)
    groups = fmtmod.check_columns("--group-by", fmtmod.split_list(group_by), df.columns)
    if groups:
        metrics = fmtmod.check_columns("--columns", cols, df.columns) if cols else [
            c for c in fmtmod.GROUP_METRICS if c in df.columns]
        df = fmtmod.group_summary(df, groups, [m for m in metrics if m not in groups])
    elif cols:
        fmtmod.check_columns("--columns", cols, df.columns)
    if by:
        if by not in df.columns:
            from purevfh.model.params import closest

            raise ConfigError(f"--by: unknown column {by}{closest(by, df.columns)}")
        df = df.sort_values(by, ascending=not desc, kind="stable")
    df = df.head(top)
    if fmt != "table":
        out = df if groups or not cols else df[list(dict.fromkeys(["run_id", "label", *cols]))]
        typer.echo(fmtmod.to_csv(out) if fmt == "csv" else fmtmod.to_json(out), nl=fmt != "csv")
        return
    if groups:
        title = f"{exp.name}: {int(df['runs'].sum())} runs in {len(df)} groups (metric means)"
        console().print(fmtmod.with_note(*fmtmod.fit_table(df, title, console().width,
                                                               text_cols=tuple(groups))))
        return
    console().print(fmtmod.with_note(*fmtmod.metrics_table(
        df, f"{exp.name}: {len(df)} runs", console().width, cols or None, with_id=True)))
    swept = [c for c in exp.read_manifest().get("axes", {}) if c in df.columns]
    if swept and not cols:
        console().print(fmtmod.with_note(*fmtmod.fit_table(
            df[["run_id", *swept]], "swept parameters", console().width,
            text_cols=("run_id",))))

