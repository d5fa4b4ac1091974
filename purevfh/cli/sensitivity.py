"""``purevfh sensitivity``: the Sobol' indices (or Morris measures) of a sensitivity study per
metric with their intervals, from :mod:`purevfh.study.sensitivity`."""

from __future__ import annotations

from pathlib import Path

import typer

from .app import EXP_ARGUMENT, ROOT_OPTION, app, console, err_console, handle_errors
from .common import fail, one_of


@app.command()
@handle_errors
def sensitivity(
    experiment: str = EXP_ARGUMENT,
    metric: list[str] = typer.Option([], "--metric", help="Metric to analyse (repeatable; "
                                     "default: success, cte_rms_m, overshoot_max_m, "
                                     "oscillation_per_m, curvature_rate_rms_pm_s, "
                                     "time_to_goal_s, min_clearance_m)."),
    fmt: str = typer.Option("table", "--format", callback=one_of(("table", "csv", "json")),
                            help="Output: table | csv | json (every column, full precision)."),
    root: Path = ROOT_OPTION,
) -> None:
    """Sensitivity indices of a study swept with [sweep] mode = "sobol" or "morris".

    Per metric (averaged over each design point's scenarios and seeds) and parameter: Sobol'
    first-order S1 and total ST indices, or Morris mu*, mu and sigma, with 95 % bootstrap
    intervals (SALib). A parameter the runs ignore has ST = 0 [0, 0].

    \b
    Example: purevfh sensitivity sobol_seed --metric overshoot_max_m
    """
    from purevfh.store.experiment import open_experiment
    from purevfh.study import sensitivity as sens

    from .format import fit_table, to_csv, to_json

    exp = open_experiment(experiment, root)
    man = exp.read_manifest()
    if not sens.is_sensitivity(man):
        fail(f"{experiment}: not a sensitivity study (its sweep.mode is "
             f"{man.get('mode', 'grid')!r}; use mode = \"sobol\" or \"morris\")")
    design, table, notes = sens.experiment_indices(man, exp.read_metrics(), metric or None,
                                                   str(exp.manifest_path))
    for note in notes:
        err_console().print(f"warning: {note}")
    if fmt == "csv":
        typer.echo(to_csv(table), nl=False)
        return
    if fmt == "json":
        typer.echo(to_json(table))
        return
    import pandas as pd

    rows = pd.DataFrame(sens.summary_rows(table, design.method))
    title = (f"{experiment}: {design.method} indices, {len(design.points)} design points "
             f"(samples = {design.samples})")
    shown, _ = fit_table(rows, title, console().width, text_cols=("metric", "parameter"))
    console().print(shown)
