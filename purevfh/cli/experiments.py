"""``purevfh ls`` (experiments in the store), ``check`` (a store's health, ``--repair``) and
``show`` (the runs of one or more experiments, or per-group success rates and means). The
answers come from the store (:mod:`purevfh.store.queries`, :mod:`purevfh.store.check`); this
module formats them."""

from __future__ import annotations

from pathlib import Path

import typer

from purevfh.model.errors import ConfigError, StoreError

from .app import EXP_ARGUMENT, ROOT_OPTION, app, console, handle_errors
from .common import at_least, complete_experiment, one_of

EXPS_ARGUMENT = typer.Argument(..., metavar="EXP", help="Experiment name(s) under --root; "
                               "several are shown together, with an experiment column.",
                               autocompletion=complete_experiment)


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

    tagged = any(r["tags"] or r["note"] for r in rows)  # purevfh tag: columns only when used
    columns = ["name", "runs", "errors", "success", "status", "date (UTC)",
               *(("tags", "note") if tagged else ())]
    frame = pd.DataFrame([{
        "name": r["name"], "runs": str(r["runs"]), "errors": str(r["errors"]),
        "success": "-" if r["success_rate"] is None else f"{100 * r['success_rate']:.1f}%",
        "status": r["status"], "date (UTC)": fmtmod.short_date(r["date"]),
        **({"tags": ", ".join(r["tags"]), "note": r["note"]} if tagged else {})} for r in rows],
        columns=columns)
    console().print(fmtmod.with_note(*fmtmod.fit_table(
        frame, f"experiments in {root}", console().width,
        text_cols=("name", "status", *(("tags", "note") if tagged else ()))),
        hint="purevfh ls --json"))


@app.command()
@handle_errors
def check(
    experiment: str = EXP_ARGUMENT,
    repair: bool = typer.Option(False, "--repair", help="Set damaged parts and recordings "
                                "aside (quarantine/), remove a killed writer's temporaries, "
                                "compact duplicates, fix a stale status and the run count, "
                                "rebuild a lost manifest from the parts."),
    root: Path = ROOT_OPTION,
) -> None:
    """Check an experiment's store: readable parts, schema, duplicate run ids, orphans,
    manifest vs data, every recording read to its end, temporaries anywhere below it. Exit code
    0 when clean, 1 when something is wrong. Beside a live writer (a sweep holding the lock)
    it names the writer and leaves its work in progress alone.

    Example: purevfh check seed_study --repair
    """
    from purevfh.store.check import check_experiment
    from purevfh.store.check import repair as repair_store
    from purevfh.store.experiment import open_experiment

    exp = open_experiment(experiment, root)
    findings = check_experiment(exp)
    for f in findings:
        typer.echo(f.line())
    if repair and findings:  # beside a live writer: refused in one line (its lock)
        for line in repair_store(exp):
            typer.echo(f"repaired: {line}")
        findings = [f for f in check_experiment(exp) if f.repair]
        for f in findings:
            typer.echo(f"still: {f.line()}")
    if not any(f.problem for f in findings):  # nothing, or only who is writing it
        typer.echo(f"{exp.name}: ok" if not repair else f"{exp.name}: ok after repair")
        return
    raise typer.Exit(1)


@app.command()
@handle_errors
def show(
    experiments: list[str] = EXPS_ARGUMENT,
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
    """Print a table of an experiment's runs, or per-group means and success rates. Several
    experiments are read as one table with an experiment column first (--where, --by,
    --group-by work across them: --group-by experiment,vfh.sectors).

    \b
    Example: purevfh show seed_study --top 10 --by cte_rms_m --where 'success'
    Example: purevfh show seed_study --group-by vfh.sectors --columns cte_rms_m --format csv
    Example: purevfh show seed seed_study --where 'vfh.sectors == 180' --by cte_rms_m
    """
    from purevfh.store.experiment import open_experiment
    from purevfh.store.queries import metrics_across

    from . import format as fmtmod

    fmt = "json" if as_json else fmt
    exps = [open_experiment(e, root) for e in dict.fromkeys(experiments)]
    mans = [e.read_manifest() for e in exps]  # a damaged manifest stops show before it prints
    many = len(exps) > 1
    exp, man = exps[0], mans[0]
    df = metrics_across(exps) if many else exp.read_metrics()
    if df.empty:
        raise StoreError(f"experiment {exp.name!r} has no metrics yet ({exp.metrics_dir} holds "
                         "no finished batch)" if not many else "experiments "
                         f"{', '.join(e.name for e in exps)} have no metrics yet")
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
        first = ["experiment"] if many else []
        out = df if groups or not cols else df[list(dict.fromkeys([*first, "run_id", "label",
                                                                   *cols]))]
        typer.echo(fmtmod.to_csv(out) if fmt == "csv" else fmtmod.to_json(out), nl=fmt != "csv")
        return
    name = ", ".join(e.name for e in exps)
    if groups:
        title = f"{name}: {int(df['runs'].sum())} runs in {len(df)} groups (metric means)"
        console().print(fmtmod.with_note(*fmtmod.fit_table(df, title, console().width,
                                                               text_cols=tuple(groups))))
        return
    if many:
        _show_many(df, exps, f"{name}: {len(df)} runs", cols)
        return
    console().print(fmtmod.with_note(*fmtmod.metrics_table(
        df, f"{exp.name}: {len(df)} runs", console().width, cols or None, with_id=True)))
    swept = [c for c in man.get("axes", {}) if c in df.columns]
    if swept and not cols:
        console().print(fmtmod.with_note(*fmtmod.fit_table(
            df[["run_id", *swept]], "swept parameters", console().width,
            text_cols=("run_id",))))


def _show_many(df, exps, title: str, cols: list[str]) -> None:
    """The runs table of several experiments: an experiment column before the run, and the
    parameters any of them sweeps."""
    from . import format as fmtmod

    frame = fmtmod.run_frame(df, cols or None, with_id=True)
    frame.insert(0, "experiment", df["experiment"])
    console().print(fmtmod.with_note(*fmtmod.fit_table(
        frame, title, console().width, text_cols=("experiment", "label"),
        styles={"outcome": fmtmod.OUTCOME_STYLE})))
    swept = list(dict.fromkeys(c for e in exps for c in e.read_manifest().get("axes", {})
                               if c in df.columns))
    if swept and not cols:
        console().print(fmtmod.with_note(*fmtmod.fit_table(
            df[["experiment", "run_id", *swept]], "swept parameters", console().width,
            text_cols=("experiment", "run_id"))))

