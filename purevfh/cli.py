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
    record: str = typer.Option("failed", "--record", help="Runs to record to Rerun: failed | all"
                               " | none | sample:N | best:N (join with +)."),  # recording
) -> None:
    """Simulate a config's scenarios in one batch, print metrics, store them.

    Example: purevfh run configs/seed.toml --set pure_pursuit.lookahead_m=0.5
    """
    from . import config as cfgmod
    from .batch import group_into_batches
    from .grid import expand, parse_overrides
    from .runner import run_batch
    from .store import Experiment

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
    _record_selected(exp, specs, metrics, record)  # recording (see the block below)


# --- Rerun recording and replay (issue 4) ---------------------------------------------------
def _record_selected(exp, specs, metrics, rule: str) -> None:
    """Re-simulate the runs chosen by ``rule`` with capture and write their recordings."""
    from .recording import record_specs, select_runs

    chosen = set(select_runs(metrics, rule))
    if not chosen:
        return
    paths = record_specs([s for s in specs if s.run_id in chosen], exp.recordings_dir)
    console.print(f"recorded {len(paths)} run(s) ({rule}) to {exp.recordings_dir}; replay with: "
                  f"purevfh replay {exp.name} {paths[0].stem}")


@app.command("record")
@handle_errors
def record_cmd(
    experiment: str = typer.Argument(..., help="Experiment name (under --root)."),
    run_ids: list[str] = typer.Argument(..., help="Run ids (unique prefixes or labels work)."),
    root: Path = typer.Option(Path("experiments"), "--root", help="Experiment store root."),
) -> None:
    """Re-simulate runs of an experiment (deterministically) and write Rerun recordings.

    Example: purevfh record seed ce31a6f2
    """
    from .recording import open_experiment, record_experiment_runs

    exp = open_experiment(experiment, root)
    for p in record_experiment_runs(exp, run_ids):
        console.print(str(p))


@app.command()
@handle_errors
def replay(
    experiment: str = typer.Argument(..., help="Experiment name (under --root)."),
    run_ids: list[str] = typer.Argument(..., help="Run ids (unique prefixes or labels work)."),
    root: Path = typer.Option(Path("experiments"), "--root", help="Experiment store root."),
    web: bool = typer.Option(False, "--web", help="Serve the web viewer on 127.0.0.1 instead."),
    web_port: int = typer.Option(9090, "--web-port", help="Web viewer port (with --web)."),
    grpc_port: int = typer.Option(9876, "--grpc-port", help="Data port (with --web)."),
) -> None:
    """Open runs in the Rerun viewer (recording them first when needed).

    One run opens its recording; several runs are re-recorded into one comparison recording
    (recordings/compare-<ids>.rrd, runs side by side in the same world).

    Example: purevfh replay seed ce31a6f2 --web
    """
    from .recording import (
        experiment_specs,
        open_experiment,
        open_native,
        record_comparison,
        record_specs,
        serve_web,
        simulate_captured,
    )

    exp = open_experiment(experiment, root)
    specs = experiment_specs(exp, run_ids)
    if len(specs) == 1:
        path = exp.recordings_dir / f"{specs[0].run_id}.rrd"
        if not path.exists():
            record_specs(specs, exp.recordings_dir)
    else:
        name = "compare-" + "-".join(s.run_id[:8] for s in specs) + ".rrd"
        path = record_comparison(simulate_captured(specs), exp.recordings_dir / name).path
    console.print(f"recording: {path}")
    if not web:
        import os

        if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY")
                                                     or os.environ.get("WAYLAND_DISPLAY")):
            err_console.print("warning: no display found; the native viewer may fail to open "
                              "(use --web)", highlight=False)
        open_native([path])
        return
    import signal

    def _stop(*_):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _stop)  # kill -TERM stops the server too, like Ctrl-C
    proc, url = serve_web([path], web_port, grpc_port)
    console.print(f"web viewer (127.0.0.1 only): {url}\nCtrl-C to stop.", soft_wrap=True)
    try:
        proc.wait()
    except KeyboardInterrupt:
        pass
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)
# --- end of Rerun recording and replay -----------------------------------------------------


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
