"""The ``purevfh`` command line: a thin Typer layer over the library.

Each command parses its arguments, calls library functions, formats the result and maps known
errors (bad config, missing experiment) to a one-line message and exit code 2.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from . import __version__
from .config import ConfigError
from .store import StoreError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Parameter studies of Pure Pursuit + VFH navigation.")
console = Console(width=None if sys.stdout.isatty() else 150)
err_console = Console(stderr=True)

EXIT_USAGE = 2


def handle_errors(fn):
    """Known errors -> one line on stderr and exit code 2, never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (ConfigError, StoreError) as e:
            err_console.print(f"[bold red]error:[/] {e}", highlight=False, soft_wrap=True)
            raise typer.Exit(EXIT_USAGE) from None

    return wrapper


def metrics_table(df, title: str = "") -> Table:
    table = Table(title=title or None, show_lines=False)
    cols = [("label", "run"), ("outcome", "outcome"), ("sim_time_s", "time [s]"),
            ("path_length_ratio", "path ratio"), ("cte_rms_m", "CTE rms [m]"),
            ("cte_max_m", "CTE max [m]"), ("min_clearance_m", "min clear. [m]"),
            ("ang_accel_rms_radps2", "ang.acc rms [rad/s²]"),
            ("omega_sign_reversals", "ω reversals"), ("recovery_time_s", "recovery [s]")]
    cols = [(c, h) for c, h in cols if c in df.columns]
    for _, h in cols:
        table.add_column(h, justify="left" if h in ("run", "outcome") else "right")
    style = {"goal": "green", "collision": "red", "stuck": "yellow", "timeout": "magenta",
             "error": "red"}
    for _, row in df.iterrows():
        cells = []
        for c, _ in cols:
            v = row[c]
            if c == "outcome":
                cells.append(f"[{style.get(v, 'white')}]{v}[/]")
            elif isinstance(v, float):
                cells.append(f"{v:.3f}")
            else:
                cells.append(str(v))
        table.add_row(*cells)
    return table


@app.command()
@handle_errors
def run(
    config: Path = typer.Argument(..., help="TOML config file."),
    set_: list[str] = typer.Option([], "--set", help="Override key=value (repeatable)."),
    name: str = typer.Option(None, "--name", help="Experiment name (default: the config's)."),
    root: Path = typer.Option(Path("experiments"), "--root", help="Experiment store root."),
    engine: str = typer.Option("auto", "--engine", help="Simulator: numba | numpy | auto."),
) -> None:
    """Simulate a config's scenarios in one batch, print metrics, store them.

    Example: purevfh run configs/seed.toml --set pure_pursuit.lookahead_m=0.5
    """
    from . import config as cfgmod
    from .batch import group_into_batches
    from .engine import set_default_engine
    from .grid import expand, parse_overrides
    from .runner import run_batch
    from .store import Experiment

    set_default_engine(engine)
    cfg = cfgmod.load(config)
    specs, _ = expand(cfg, parse_overrides(set_))
    exp = Experiment(name or cfg.name, root)
    outs = [run_batch(b, trajectories="all") for b in group_into_batches(specs, 10**9)]
    import pandas as pd

    metrics = pd.concat([o.metrics for o in outs], ignore_index=True)
    trajs = [o.trajectories for o in outs if o.trajectories is not None]
    exp.write_part("metrics", "run", metrics)
    if trajs:
        exp.write_part("trajectories", "run", pd.concat(trajs, ignore_index=True))
    from .provenance import manifest

    exp.write_manifest(manifest(cfg, sys.argv, {"runs": len(specs)}))
    console.print(metrics_table(metrics, f"{cfg.name}: {len(specs)} runs"))
    ok = int(metrics["success"].sum())
    console.print(f"{ok}/{len(metrics)} reached the goal; wrote {exp.dir}/metrics and "
                  f"{exp.dir}/trajectories")


@app.command()
def bench(
    lanes: str = typer.Option("1,10,100,1000,4000", "--lanes", help="Lane counts (comma list)."),
    steps: int = typer.Option(200, "--steps", help="Simulated steps per lane (numba engine)."),
    world: str = typer.Option("circles", "--world", help="circles | grid."),
    workers: int = typer.Option(1, "--workers", help="2 adds the two-process figure."),
    json_: bool = typer.Option(False, "--json", help="Print the figures as JSON."),
    e2e: bool = typer.Option(True, "--e2e/--no-e2e", help="Run the end-to-end sweep case."),
) -> None:
    """Measure simulation speed on the standard scenario (see purevfh.bench).

    Example: purevfh bench --lanes 1,100,1000 --workers 2
    """
    from .bench import main as bench_main

    raise typer.Exit(bench_main(lanes, steps, world, workers, json_, e2e))


@app.command()
def version() -> None:
    """Print the purevfh version.

    Example: purevfh version
    """
    console.print(__version__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
