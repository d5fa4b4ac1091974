"""``purevfh report`` (HTML + Markdown report of experiments), ``params`` (every config
parameter with its default, unit and range) and ``bench`` (simulation speed): what the library
writes or measures, printed."""

from __future__ import annotations

from pathlib import Path

import typer

from purevfh import __version__

from .app import ROOT_OPTION, app, console, err_console, handle_errors
from .common import at_least, checked, complete_experiment, fail, one_of


@app.command()
@handle_errors
def report(
    experiments: list[str] = typer.Argument(..., metavar="EXP",
                                            help="Experiment name(s); 2+ are compared.",
                                            autocompletion=complete_experiment),
    out_dir: str = typer.Option(None, "-o", "--out", metavar="DIR",
                                help="Output dir (default reports/<name>/)."),
    by: list[str] = typer.Option([], "--by", help="Parameter to break down by (repeatable; "
                                                 "default: the swept parameters)."),
    metric: list[str] = typer.Option([], "--metric", help="Metric to report (repeatable)."),
    root: Path = ROOT_OPTION,
) -> None:
    """Write an HTML + Markdown report (plots, tables as CSV/Parquet) for experiments.

    \b
    Example: purevfh report seed -o reports/seed/
    """
    from purevfh.report.build import build_report

    from .progress import report_progress

    if out_dir is not None and not out_dir.strip():  # Path("") is ".": the current directory
        fail("-o/--out: empty directory name; give the report's directory, e.g. "
             f"-o reports/{experiments[0]}")
    with report_progress(err_console()) as progress:
        res = build_report(experiments, root, None if out_dir is None else Path(out_dir),
                           by or None, metric or None, progress=progress)
    console().print(f"{res['runs']} runs ({res['successes']} reached the goal): wrote "
                    f"{res['html']}, {res['markdown']}, {res['figures']} figures and "
                    f"{res['tables']} tables in {res['dir']}/tables")


@app.command()
@handle_errors
def params(
    section: str = typer.Argument(None, metavar="SECTION",
                                  help="Only this section (sim, robot, sensor, pure_pursuit, vfh, "
                                  "navigator, layout, scenario), or layouts: the keys of a "
                                  "[layouts.<name>] table."),
    fmt: str = typer.Option("table", "--format", callback=one_of(("table", "json", "markdown")),
                            help="Output: table | json | markdown."),
) -> None:
    """List every config parameter with its default, unit, valid range and meaning.

    The names are the keys of the TOML sections ([vfh] sectors = 180), of --set
    (vfh.sectors=90) and of the metrics columns. 'purevfh params layouts' lists the keys of a
    [layouts.<name>] table (obstacles, movers, generators, grid) the same way.

    \b
    Example: purevfh params vfh --format markdown
    Example: purevfh params layouts
    """
    from . import params as cli_params

    items = cli_params.rows(section)
    first = "key" if section == cli_params.LAYOUTS else "parameter"
    if fmt == "json":
        typer.echo(cli_params.as_json(items))
    elif fmt == "markdown":
        typer.echo(cli_params.as_markdown(items, first), nl=False)
    else:
        title = (f"{len(items)} keys of a [layouts.<name>] table" if first == "key"
                 else f"{len(items)} parameters" + (f" of [{section}]" if section else ""))
        console().print(cli_params.as_table(items, title, first))


@app.command()
@handle_errors
def bench(
    lanes: str = typer.Option("1,10,100,1000,4000", "--lanes", callback=checked(
        "purevfh.study.bench:check_lanes"), help="Lane counts (comma list of integers >= 1)."),
    steps: int = typer.Option(200, "--steps", callback=checked(
        "purevfh.study.bench:check_steps"), help="Simulated steps per lane (numba engine)."),
    world: str = typer.Option("circles", "--world", callback=one_of(("circles", "grid")),
                              help="circles | grid."),
    workers: int = typer.Option(1, "--workers", callback=at_least(1),
                                help="2 adds the two-process figure."),
    json_: bool = typer.Option(False, "--json", help="Print the figures as JSON."),
    e2e: bool = typer.Option(True, "--e2e/--no-e2e", help="Run the end-to-end sweep case."),
    repeats: int = typer.Option(3, "--repeats", callback=at_least(1),
                                help="Measurements per figure (median)."),
) -> None:
    """Measure simulation speed on the standard scenario (see purevfh.study.bench).

    \b
    Example: purevfh bench --lanes 1,100,1000 --workers 2
    """
    from purevfh.study.bench import check_size
    from purevfh.study.bench import main as bench_main

    check_size(lanes, steps)
    raise typer.Exit(bench_main(lanes, steps, world, workers, json_, e2e, repeats))


@app.command()
def version() -> None:
    """Print the purevfh version (also: purevfh --version).

    \b
    Example: purevfh version
    """
    typer.echo(__version__)
