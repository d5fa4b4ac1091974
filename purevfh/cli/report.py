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
    lanes: str = typer.Option(None, "--lanes", callback=checked(
        "purevfh.study.bench:check_lanes"), help="Lane counts (comma list of integers >= 1; "
        "default 1,10,100,1000,4000, with --scenario 1,100,1000)."),
    steps: int = typer.Option(200, "--steps", callback=checked(
        "purevfh.study.bench:check_steps"), help="Simulated steps per lane (numba engine)."),
    world: str = typer.Option("circles", "--world", callback=one_of(("circles", "grid")),
                              help="circles | grid (without --scenario)."),
    workers: int = typer.Option(1, "--workers", callback=at_least(1),
                                help="2 adds the two-process figure."),
    json_: bool = typer.Option(False, "--json", help="Print the figures as JSON."),
    e2e: bool = typer.Option(True, "--e2e/--no-e2e", help="Run the end-to-end sweep case(s)."),
    repeats: int = typer.Option(3, "--repeats", callback=at_least(1),
                                help="Measurements per figure (median)."),
    scenario: str = typer.Option(None, "--scenario", metavar="LIST", callback=checked(
        "purevfh.study.bench_compare:check_scenarios"), help="Side-by-side figures in fresh "
        "subprocesses for standard | seed | barn (comma list); with seed/barn and --e2e also "
        "the seed study and the BARN sweep end to end."),
    against: str = typer.Option(None, "--against", metavar="PATH", callback=checked(
        "purevfh.study.bench_compare:check_checkout"), help="Another purevfh checkout to "
        "measure beside this one (alternating runs; ratios new/old)."),
    irsim: bool = typer.Option(False, "--irsim", help="Measure IR-SIM in the same run."),
    irsim_python: str = typer.Option(None, "--irsim-python", metavar="PYTHON",
                                     help="Interpreter that imports irsim (implies --irsim; "
                                     "default: this one)."),
    recording: bool = typer.Option(False, "--recording", help="Recording figures: the seed "
                                   "study subset with --record none | summary | full."),
    seed_set: list[str] = typer.Option([], "--seed-set", metavar="KEY=VALUE", help="Narrow the "
                                       "seed study of --e2e and --recording (repeatable, as "
                                       "sweep --set)."),
    barn_worlds: int = typer.Option(20, "--barn-worlds", callback=at_least(1),
                                    help="BARN sweep: evenly spaced worlds (x 16 runs; 300 = "
                                    "all 4,800 runs)."),
    sweep_workers: int = typer.Option(2, "--sweep-workers", callback=at_least(1),
                                      help="Workers of the end-to-end sweeps."),
) -> None:
    """Measure simulation speed: robot-steps per second of wall and per CPU-second.

    Without --scenario: the standard scenario in this process, both engines, stage shares,
    memory (see purevfh.study.bench). With --scenario, --against, --irsim or --recording:
    every figure in fresh subprocesses (see purevfh.study.bench_compare), side by side with
    the checkout at --against.

    \b
    Example: purevfh bench --lanes 1,100,1000 --workers 2
    Example: purevfh bench --scenario standard,seed,barn --against ../purevfh-main --recording
             --irsim-python ~/irsim-venv/bin/python
    """
    if scenario is None and not (against or irsim or irsim_python or recording):
        from purevfh.study.bench import check_size
        from purevfh.study.bench import main as bench_main

        lanes = lanes or "1,10,100,1000,4000"
        check_size(lanes, steps)
        raise typer.Exit(bench_main(lanes, steps, world, workers, json_, e2e, repeats))
    from purevfh.model.errors import ConfigError
    from purevfh.study import bench_compare as bc
    from purevfh.study.bench import check_size, parse_lanes
    from purevfh.study.space import parse_overrides

    if world != "circles":
        fail("--world grid: not with --scenario/--against/--irsim/--recording (use --scenario "
             "barn for occupancy grids side by side)")
    lanes = lanes or "1,100,1000"
    check_size(lanes, steps)
    try:  # a malformed item is refused before anything runs
        parse_overrides(seed_set)
    except ConfigError as e:
        fail(f"--seed-set: {e}")
    sets = dict(item.split("=", 1) for item in seed_set)
    py = None
    if irsim or irsim_python:
        import sys

        py = bc.check_irsim_python(irsim_python or sys.executable)
    raise typer.Exit(bc.compare_main(
        bc.parse_scenarios(scenario or "standard"), parse_lanes(lanes), steps, against=against,
        repeats=repeats, e2e=e2e, recording=recording, irsim_python=py, seed_set=sets,
        barn_worlds=min(barn_worlds, 300), sweep_workers=sweep_workers, as_json=json_))


@app.command()
def version() -> None:
    """Print the purevfh version (also: purevfh --version).

    \b
    Example: purevfh version
    """
    typer.echo(__version__)
