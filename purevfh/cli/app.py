"""The ``purevfh`` command line: a thin Typer layer over the library.

Each command parses its arguments, calls library functions, formats the result and maps known
errors (bad config, missing experiment) to a one-line message and exit code 2. Option values
with a limit (``--top``, ``--batch-lanes``, ``--record`` ...) are checked by callbacks before the
command starts, so nothing runs on bad input.

Start-up stays fast (``purevfh --help``, shell completion): this module imports Typer, rich and
the light :mod:`purevfh.model.errors` only; NumPy, pandas, the model and Rerun are imported inside
the commands that use them. Help is plain text (``rich_markup_mode=None``): help strings are shown
as written (``[sweep]``, ``[m/s]``) and boolean flags without a value placeholder.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import typer

from purevfh import __version__
from purevfh.model.errors import ConfigError, PurevfhError, StoreError, SweepError

from .common import (
    EXIT_USAGE,
    at_least,
    check_record_rule,
    complete_experiment,
    complete_run_id,
    make_console,
    one_of,
    print_error,
)

HELP = """Parameter studies of Pure Pursuit + VFH navigation.

Simulate configs (configs/*.toml) in vectorized batches, sweep parameter grids into an
experiment store (experiments/<name>/), inspect, report and replay the runs.

\b
Examples:
  purevfh run configs/seed.toml                 # the 12 seed scenarios
  purevfh sweep configs/seed_study.toml         # a resumable grid sweep
  purevfh ls                                    # experiments in the store
  purevfh show seed_study --group-by vfh.sectors
  purevfh params vfh                            # parameters, defaults, units, ranges
  purevfh config seed wp1/dynamic > run.toml    # the exact config of one run
  purevfh report seed_study                     # HTML + Markdown report
  purevfh replay seed wp1/dynamic               # watch a run in Rerun
"""

app = typer.Typer(add_completion=True, no_args_is_help=True, pretty_exceptions_enable=False,
                  rich_markup_mode=None, help=HELP)
# Replaced at the start of every command (handle_errors), so each invocation gets the width of
# its own terminal or $COLUMNS. Neither interprets rich markup.
console = None  # type: ignore[assignment]
err_console = None  # type: ignore[assignment]

EXP_HELP = "Experiment name (under --root)."
ROOT_HELP = "Experiment store root."
# Options and arguments shared by several commands, declared once (Typer reads these default
# objects per command, so one instance can serve all of them).
ROOT_OPTION = typer.Option(Path("experiments"), "--root", help=ROOT_HELP)
EXP_ARGUMENT = typer.Argument(..., metavar="EXP", help=EXP_HELP,
                              autocompletion=complete_experiment)
RUN_IDS_ARGUMENT = typer.Argument(..., metavar="RUN_ID",
                                  help="Run ids (unique prefixes or labels work).",
                                  autocompletion=complete_run_id)


def handle_errors(fn):
    """Known errors -> one line on stderr and exit code 2, never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        global console, err_console
        console, err_console = make_console(), make_console(stderr=True)
        try:
            return fn(*args, **kwargs)
        except PurevfhError as e:  # ConfigError, StoreError, ViewerError, ...
            print_error(str(e))
            raise typer.Exit(EXIT_USAGE) from None
        except OSError as e:  # permission denied, disk full, read-only: one line, no traceback
            where = f": {e.filename}" if getattr(e, "filename", None) else ""
            print_error(f"{e.strerror or e}{where}")
            raise typer.Exit(EXIT_USAGE) from None

    return wrapper


def _show_version(value: bool) -> None:
    if value:
        typer.echo(f"purevfh {__version__}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", callback=_show_version,
                                       is_eager=True, help="Print the version and exit.")):
    pass


def Table(*args, **kwargs):
    """rich's Table, imported when a command draws one (keeps start-up light)."""
    from rich.table import Table as RichTable

    return RichTable(*args, **kwargs)


def metrics_table(df, title: str = ""):
    """The per-run metrics table fitted to the console (no number truncated; left-out columns
    named below it)."""
    from .format import metrics_table as fitted
    from .format import with_note

    return with_note(*fitted(df, title, width=console.width))


DETAIL_HELP = ("Recording detail: full (scans, polar histograms, guidance; from the compiled "
               "engine's capture) | summary (pose, path so far, scalars, events; from the batch's "
               "own result).")


def _check_detail(value: str) -> str:
    from purevfh.recording.run import check_detail

    try:
        return check_detail(value)
    except Exception as e:  # ConfigError: one line, exit code 2
        raise typer.BadParameter(str(e).split(": ", 1)[-1]) from None


RECORD_HELP = ("Runs to record to Rerun: missed[:N] (did not reach the goal, errors included; "
               "alias failed) | all | none | sample:N | best:N, joined with +.")


def _print_notes(specs) -> None:
    """One-line warnings about the expanded runs (goal inside an obstacle, fewer generated
    obstacles than asked, ...), on stderr before anything runs."""
    from purevfh.study.space import run_notes

    for note in run_notes(specs):
        err_console.print(f"warning: {note}")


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
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                   help="Override key=value (repeatable)."),
    name: str = typer.Option(None, "--name", help="Experiment name (default: the config's)."),
    root: Path = ROOT_OPTION,
    record: str = typer.Option("missed", "--record", callback=check_record_rule,
                               help=RECORD_HELP),
    record_detail: str = typer.Option("full", "--record-detail", callback=_check_detail,
                                      help=DETAIL_HELP),
    engine: str = typer.Option("auto", "--engine", help="Simulator: numba | numpy | auto."),
    yes: bool = typer.Option(False, "--yes", help="Allow configs that expand to more runs "
                             "than the limit (10,000)."),
    from_: tuple[str, str] | None = typer.Option(
        None, "--from", metavar="EXP RUN_ID", help="Re-run one stored run instead of a CONFIG "
        "(its exact resolved config, see purevfh config)."),
) -> None:
    """Simulate a config's scenarios in batches, print metrics, store them.

    \b
    Example: purevfh run configs/seed.toml --set pure_pursuit.lookahead_m=0.5
    """
    from purevfh.engine.dispatch import resolve_engine
    from purevfh.recording.select import check_rule
    from purevfh.store.experiment import Experiment
    from purevfh.study import plan as planmod
    from purevfh.study import sweep as sw
    from purevfh.study.space import expand, parse_overrides

    from .progress import check_run_count, goal_bar

    check_rule(record)  # a bad rule or engine fails before any work
    engine = resolve_engine(engine)
    cfg = _run_config(config, from_, root)
    exp = Experiment(cfg.name if name is None else name, root,
                     source=f"{cfg.source}: experiment name" if name is None else "--name")
    overrides = parse_overrides(set_)
    expanded = expand(cfg, overrides)  # validated before the lock: a bad config writes nothing
    check_run_count(len(expanded[0]), yes)
    _print_notes(expanded[0])
    with exp.lock("run"):
        plan = planmod.plan(cfg, overrides, exp, workers=1, expanded=expanded)
        with goal_bar(len(plan.todo), "run") as on_progress:
            summary = sw.run_sweep(plan, cfg, workers=1, trajectories="all", argv=sys.argv,
                                   engine=engine, command="run", on_progress=on_progress)
        stored = exp.read_metrics()
        order = {s.run_id: i for i, s in enumerate(plan.specs)}
        metrics = stored[stored["run_id"].isin(order)].sort_values(
            "run_id", key=lambda c: c.map(order)).reset_index(drop=True)
        console.print(metrics_table(metrics, f"{cfg.name}: {len(plan.specs)} runs"))
        ok = int(metrics["success"].sum())
        again = f"; {plan.skipped} already stored, not re-run" if plan.skipped else ""
        console.print(f"{ok}/{len(metrics)} reached the goal ({len(metrics) - ok} missed"
                      f"{again}); wrote {exp.dir}/metrics and {exp.dir}/trajectories")
        _record_selected(exp, plan.specs, metrics, record, record_detail)
    if summary.interrupted:
        err_console.print("interrupted: finished batches are saved; run the same command again "
                          "to resume")
        raise typer.Exit(130)
    if summary.failed:
        err_console.print(f"{summary.failed} errors (runs that raised; status 'error'), e.g.: "
                          f"{summary.errors[0] if summary.errors else ''}")
        raise typer.Exit(1)


# --- Rerun recording and replay ------------------------------------------------------------
def _record_selected(exp, specs, metrics, rule: str, detail: str = "full") -> None:
    """Re-simulate the runs chosen by ``rule`` and write their recordings at ``detail``."""
    from purevfh.recording.select import select_runs

    from .progress import record_with_progress

    chosen = set(select_runs(metrics, rule))
    if not chosen:
        return
    paths = record_with_progress([s for s in specs if s.run_id in chosen], exp.recordings_dir,
                                 detail=detail)
    console.print(f"recorded {len(paths)} run(s) ({rule}) to {exp.recordings_dir}; replay with: "
                  f"purevfh replay {exp.name} {paths[0].stem}")


@app.command("record")
@handle_errors
def record_cmd(
    experiment: str = EXP_ARGUMENT,
    run_ids: list[str] = typer.Argument(None, metavar="[RUN_ID]...",
                                        help="Run ids (unique prefixes or labels work); "
                                             "optional with --overview.",
                                        autocompletion=complete_run_id),
    root: Path = ROOT_OPTION,
    record_detail: str = typer.Option("full", "--record-detail", callback=_check_detail,
                                      help=DETAIL_HELP),
    overview: bool = typer.Option(False, "--overview",
                                  help="Also write recordings/overview.rrd: every finished run's "
                                       "trajectory and outcome, one view per world."),
) -> None:
    """Re-simulate runs of an experiment (deterministically) and write Rerun recordings.

    \b
    Example: purevfh record seed 7e113dcb
             purevfh record seed_study --overview
    """
    from purevfh.store.experiment import open_experiment
    from purevfh.study.rebuild import experiment_specs

    from .progress import record_with_progress

    if not run_ids and not overview:
        raise ConfigError("purevfh record: give RUN_ID... or --overview")
    exp = open_experiment(experiment, root)
    with exp.lock("record"):  # recordings are written like parts: one writer at a time
        if run_ids:
            from purevfh.recording.run import write_shared_blueprint

            write_shared_blueprint(exp.recordings_dir, record_detail)
            for p in record_with_progress(experiment_specs(exp, run_ids), exp.recordings_dir,
                                          detail=record_detail):
                console.print(str(p))
        if overview:
            from purevfh.recording.overview import record_overview
            from purevfh.study.rebuild import specs_from_metrics

            metrics = exp.read_metrics(include_errors=False)
            if not len(metrics):
                raise StoreError(f"{exp.dir}: no finished runs for an overview")
            path = record_overview(specs_from_metrics(exp, metrics), exp.recordings_dir)
            console.print(f"overview of {len(metrics)} runs: {path}")


@app.command()
@handle_errors
def replay(
    experiment: str = EXP_ARGUMENT,
    run_ids: list[str] = RUN_IDS_ARGUMENT,
    root: Path = ROOT_OPTION,
    web: bool = typer.Option(False, "--web", help="Serve the web viewer on 127.0.0.1 instead."),
    web_port: int = typer.Option(9090, "--web-port", callback=at_least(1),
                                 help="Web viewer port (with --web)."),
    grpc_port: int = typer.Option(9876, "--grpc-port", callback=at_least(1),
                                  help="Data port (with --web)."),
) -> None:
    """Open runs in the Rerun viewer (recording them first when needed).

    One run opens its recording (cut out of the sweep's batch recording the first time, or
    re-simulated when it has none); several runs are re-recorded into one comparison recording
    (recordings/compare-<ids>.rrd, runs side by side in the same world).

    \b
    Example: purevfh replay seed 7e113dcb --web
    """
    from purevfh.recording import viewer as vw
    from purevfh.recording.run import record_comparison, record_specs, simulate_captured
    from purevfh.store.experiment import open_experiment
    from purevfh.study.rebuild import experiment_specs

    if web:  # before any work: a busy or invalid port is one line, nothing recorded
        vw.check_ports({"--web-port": web_port, "--grpc-port": grpc_port})
    vw.rerun_binary()
    exp = open_experiment(experiment, root)
    specs = experiment_specs(exp, run_ids)
    if len(specs) == 1:
        path = exp.recordings_dir / f"{specs[0].run_id}.rrd"
        if not path.exists():
            from purevfh.recording.batch import covered, extract_run

            with exp.lock("replay"):  # cut out of the sweep's batch recording, else recorded
                batch = covered(exp.recordings_dir).get(specs[0].run_id)
                if batch is not None:
                    extract_run(batch, specs[0].run_id, path)
                else:
                    record_specs(specs, exp.recordings_dir)
    else:
        name = "compare-" + "-".join(s.run_id[:8] for s in specs) + ".rrd"
        with exp.lock("replay"):
            path = record_comparison(simulate_captured(specs), exp.recordings_dir / name).path
    console.print(f"recording: {path}")
    shared = exp.recordings_dir / "purevfh.rbl"  # blueprint of summary-detail recordings
    files = [path, shared] if len(specs) == 1 and shared.exists() else [path]
    if not web:
        v = vw.open_native(files)
        console.print("opened in the Rerun viewer" + (f" (pid {v.proc.pid})"
                                                      if v.proc.poll() is None else ""))
        return
    import signal

    def _stop(*_):
        raise KeyboardInterrupt

    # SIGTERM and SIGHUP (terminal closed) stop the server like Ctrl-C; so does any exit.
    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGHUP)}
    v = None
    try:
        v = vw.serve_web(files, web_port, grpc_port)
        console.print(f"web viewer (127.0.0.1 only): {v.url}\nCtrl-C to stop.", soft_wrap=True)
        code = v.proc.wait()
        if code not in (0, -signal.SIGTERM):
            raise vw.ViewerError(f"the Rerun web viewer stopped: "
                                 f"{vw.error_line(v.log, f'exit code {code}')}")
    except KeyboardInterrupt:
        pass
    finally:
        vw.stop(v)
        for sig, handler in old.items():
            signal.signal(sig, handler)
# --- end of Rerun recording and replay -----------------------------------------------------


def _progress_columns():
    from .progress import sweep_columns

    return sweep_columns()


@app.command()
@handle_errors
def sweep(
    config: Path = typer.Argument(..., metavar="CONFIG",
                                  help="TOML config with an optional [sweep] table."),
    name: str = typer.Option(None, "--name", help="Experiment name (default: the config's)."),
    set_: list[str] = typer.Option([], "--set", metavar="KEY=VALUE",
                                   help="key=v fixes a value, key=a,b,c sets an axis "
                                   "(repeatable)."),
    workers: int = typer.Option(0, "--workers", callback=at_least(0),
                                help="Worker processes (0 = all cores)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Show the grid, run nothing."),
    force: bool = typer.Option(False, "--force", help="Re-run runs that are already done."),
    yes: bool = typer.Option(False, "--yes", help="Allow grids over the size limit (10,000 "
                             "runs)."),
    trajectories: str = typer.Option("every:5", "--trajectories",
                                     help="Trajectories to store: all | failed (runs that "
                                     "missed the goal) | none | every:K (every K-th step)."),
    batch_lanes: int = typer.Option(0, "--batch-lanes", callback=at_least(0),
                                    help="Lanes per batch (0 = auto)."),
    engine: str = typer.Option("auto", "--engine", help="Simulator: numba | numpy | auto."),
    record: str = typer.Option("missed:10+sample:3", "--record", callback=check_record_rule,
                               help=RECORD_HELP),
    record_detail: str = typer.Option("full", "--record-detail", callback=_check_detail,
                                      help=DETAIL_HELP),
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
    import os
    import time

    from rich.progress import Progress

    from purevfh.store.experiment import Experiment
    from purevfh.study import config as cfgmod
    from purevfh.study import plan as planmod
    from purevfh.study import sweep as sw
    from purevfh.study.space import expand, parse_overrides

    if trajectories not in ("all", "failed", "none") and not (
            trajectories.startswith("every:") and trajectories[6:].isdigit()
            and int(trajectories[6:]) >= 1):
        raise ConfigError(f"--trajectories: expected all, failed, none or every:K, got "
                          f"{trajectories!r}")
    if workers < 0:
        raise ConfigError("--workers: must be >= 0")
    from purevfh.engine.dispatch import resolve_engine

    if record.strip().lower() != "none":  # checking imports Rerun (~0.5 s): only when used
        from purevfh.recording.select import check_rule

        check_rule(record)  # a bad rule or engine fails before any work
    engine = resolve_engine(engine)
    from purevfh.model.budget import check_batch_lanes, check_workers

    check_workers(workers)
    check_batch_lanes(batch_lanes)
    scheduler = _check_executor(executor, scheduler)
    cfg = cfgmod.load(config)
    workers = workers or os.cpu_count() or 1
    exp = Experiment(cfg.name if name is None else name, root,
                     source=f"{cfg.source}: experiment name" if name is None else "--name")
    overrides = parse_overrides(set_)
    if dry_run:  # read-only: no lock, nothing written
        plan = planmod.plan(cfg, overrides, exp, workers, force, batch_lanes or None)
        n = len(plan.specs)
        console.print(f"{exp.name}: {n} runs ({plan.skipped} already done, "
                      f"{len(plan.todo)} to run in {len(plan.batches)} batches)")
        for k, v in plan.space.describe().items():
            console.print(f"  {k}: {v}")
        rows = [dict(run_id=s.run_id, label=s.label, **s.axes) for s in plan.specs[:5]]
        if rows:
            import pandas as pd

            console.print(pd.DataFrame(rows).to_string(index=False))
        return
    expanded = expand(cfg, overrides)  # validated before the lock: a bad config writes nothing
    _print_notes(expanded[0])
    # the executor first (a bad --scheduler writes nothing), then plan with the lock held: no
    # writer can slip in between; batches are sized for the executor's workers
    with _open_executor(executor, scheduler, workers) as pool, exp.lock("sweep"):
        workers = pool.workers if pool is not None else workers
        plan = planmod.plan(cfg, overrides, exp, workers, force, batch_lanes or None, expanded,
                       min_task_s=pool.min_task_s if pool is not None else 0.0)
        n = len(plan.specs)
        if n > planmod.MAX_RUNS_WITHOUT_CONFIRM and not yes:
            raise SweepError(f"the grid has {n} runs (limit {planmod.MAX_RUNS_WITHOUT_CONFIRM}); "
                                "pass --yes to run it, or --dry-run to inspect it")
        if plan.replace:
            console.print(f"replacing all runs of {exp.dir}: {plan.replace}")
        if plan.skipped:
            console.print(f"skipping {plan.skipped} of {n} runs already in {exp.dir}")
        t0 = time.perf_counter()
        with Progress(*_progress_columns(), console=console, transient=False) as progress:
            task = progress.add_task(exp.name, total=len(plan.todo), ok=0, failed=0,
                                     skipped=plan.skipped, rate="-")

            def on_progress(s, k):
                rate = (s.done + s.failed) / max(time.perf_counter() - t0, 1e-9)
                progress.update(task, advance=k, ok=s.done, failed=s.failed, rate=f"{rate:.1f}")

            summary = sw.run_sweep(plan, cfg, workers=workers, trajectories=trajectories,
                                   force=force, argv=sys.argv, on_progress=on_progress,
                                   record=record, engine=engine, record_detail=record_detail,
                                   executor=pool)
    retried = f", {summary.retried} batches resubmitted" if summary.retried else ""
    console.print(f"{summary.done} done ({summary.reached} reached the goal, "
                  f"{summary.done - summary.reached} missed it), {summary.failed} errors, "
                  f"{summary.skipped} skipped in {summary.wall_s:.1f} s{retried} -> {exp.dir}")
    if summary.recorded:
        console.print(f"recorded {summary.recorded} run(s) ({record}) to {exp.recordings_dir}; "
                      f"replay one with: purevfh replay {exp.name} RUN_ID")
    if summary.record_error:
        err_console.print(f"recording failed (results are saved): {summary.record_error}")
    if summary.interrupted:
        err_console.print("interrupted: finished batches are saved; run the same command again "
                          "to resume")
        raise typer.Exit(130)
    if summary.failed:
        first = summary.errors[0] if summary.errors else ""
        err_console.print(f"{summary.failed} errors (runs that raised; status 'error'), e.g.: "
                          f"{first}")
    if summary.failed or summary.record_error:
        raise typer.Exit(1)


def _check_executor(executor: str, scheduler: str | None) -> str | None:
    """The scheduler address to use (--scheduler, else $PUREVFH_SCHEDULER, for dask only);
    one-line errors for --scheduler without dask and for dask without the extra."""
    import importlib.util
    import os

    from purevfh.study.executors import INSTALL_HINT, SCHEDULER_ENV

    if executor != "dask":
        if scheduler:
            raise ConfigError("--scheduler: only with --executor dask (the default, local, "
                              "runs on this machine)")
        return None
    if importlib.util.find_spec("distributed") is None:
        raise ConfigError(f"--executor dask: Dask is not installed; install it with: "
                          f"{INSTALL_HINT}")
    return scheduler or os.environ.get(SCHEDULER_ENV) or None


def _open_executor(executor: str, scheduler: str | None, workers: int):
    """A context giving the Dask pool (connected, or a LocalCluster started) or None for the
    local path (run_sweep starts its process pool itself)."""
    import contextlib

    if executor != "dask":
        return contextlib.nullcontext()
    from purevfh.study.executors import DaskPool

    pool = DaskPool(scheduler, workers)
    console.print(f"dask: {pool.workers} worker threads at {pool.address}"
                  + ("" if scheduler else " (LocalCluster)"))
    return pool


def _experiment_summary(exp) -> dict:
    """One row of ``purevfh ls``; a damaged experiment is marked, never fatal for the list."""
    damaged = exp.damaged()
    try:
        man = exp.read_manifest()
        status = exp.status(man)
    except StoreError:
        man, status, damaged = {}, "?", [*damaged, "manifest"]
    try:
        df = exp.read_metrics(strict=False)
    except StoreError:
        df, damaged = None, [*damaged, "metrics"]
    ok = df[df["status"] == "ok"] if df is not None and len(df) else None
    return {
        "name": exp.name,
        "runs": int(len(df)) if df is not None else 0,
        "planned": man.get("runs"),
        "errors": int((df["status"] != "ok").sum()) if df is not None and len(df) else 0,
        "success_rate": float(ok["success"].mean()) if ok is not None and len(ok) else None,
        "status": f"damaged ({len(damaged)} parts)" if damaged else status,
        "damaged": len(damaged),
        "date": man.get("finished_at") or man.get("written_at") or "",
        "path": str(exp.dir),
    }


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

    from purevfh.store.experiment import list_experiments

    rows = [_experiment_summary(e) for e in list_experiments(root)]
    if as_json:
        typer.echo(json.dumps(rows, indent=2))
        return
    table = Table(title=f"experiments in {root}")
    for h in ("name", "runs", "errors", "success", "status", "date"):
        table.add_column(h)
    for r in rows:
        sr = "-" if r["success_rate"] is None else f"{100 * r['success_rate']:.1f}%"
        table.add_row(r["name"], str(r["runs"]), str(r["errors"]), sr, r["status"], r["date"])
    console.print(table)


@app.command()
@handle_errors
def check(
    experiment: str = EXP_ARGUMENT,
    repair: bool = typer.Option(False, "--repair", help="Set damaged parts aside "
                                "(quarantine/), compact duplicates, fix a stale status."),
    root: Path = ROOT_OPTION,
) -> None:
    """Check an experiment's store: readable parts, schema, duplicate run ids, orphans,
    manifest vs data. Exit code 0 when clean, 1 when something is wrong.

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


def _query(df, where: str):
    """pandas query with dotted column names usable as written (`a.b > 1`)."""
    import re

    expr = where
    for col in sorted((c for c in df.columns if "." in c), key=len, reverse=True):
        expr = re.sub(rf"(?<![`\w.]){re.escape(col)}(?![\w`])", f"`{col}`", expr)
    try:
        return df.query(expr)
    except Exception as e:  # noqa: BLE001 - any bad expression is a usage error
        raise ConfigError(f"--where {where!r}: {type(e).__name__}: {e}".splitlines()[0]) from None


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
        df = _query(df, where)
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
        console.print(fmtmod.with_note(*fmtmod.fit_table(df, title, console.width,
                                                           text_cols=tuple(groups))))
        return
    console.print(fmtmod.with_note(*fmtmod.metrics_table(
        df, f"{exp.name}: {len(df)} runs", console.width, cols or None, with_id=True)))
    swept = [c for c in exp.read_manifest().get("axes", {}) if c in df.columns]
    if swept and not cols:
        console.print(fmtmod.with_note(*fmtmod.fit_table(
            df[["run_id", *swept]], "swept parameters", console.width, text_cols=("run_id",))))


@app.command()
@handle_errors
def report(
    experiments: list[str] = typer.Argument(..., metavar="EXP",
                                            help="Experiment name(s); 2+ are compared.",
                                            autocompletion=complete_experiment),
    out: Path = typer.Option(None, "-o", "--out", help="Output dir (default reports/<name>/)."),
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
    from purevfh.report.progress import progress_bar

    with progress_bar(err_console) as progress:
        res = build_report(experiments, root, out, by or None, metric or None, progress=progress)
    console.print(f"{res['runs']} runs ({res['successes']} reached the goal): wrote "
                  f"{res['html']}, {res['markdown']}, {res['figures']} figures and "
                  f"{res['tables']} tables in {res['dir']}/tables")


@app.command()
@handle_errors
def params(
    section: str = typer.Argument(None, metavar="SECTION",
                                  help="Only this section (sim, robot, sensor, pure_pursuit, vfh, "
                                  "navigator, layout, scenario)."),
    fmt: str = typer.Option("table", "--format", callback=one_of(("table", "json", "markdown")),
                            help="Output: table | json | markdown."),
) -> None:
    """List every config parameter with its default, unit, valid range and meaning.

    The names are the keys of the TOML sections ([vfh] sectors = 180), of --set
    (vfh.sectors=90) and of the metrics columns.

    \b
    Example: purevfh params vfh --format markdown
    """
    from . import params as cli_params

    items = cli_params.rows(section)
    if fmt == "json":
        typer.echo(cli_params.as_json(items))
    elif fmt == "markdown":
        typer.echo(cli_params.as_markdown(items), nl=False)
    else:
        title = f"{len(items)} parameters" + (f" of [{section}]" if section else "")
        console.print(cli_params.as_table(items, title))


@app.command("config")
@handle_errors
def config_cmd(
    experiment: str = EXP_ARGUMENT,
    run_id: str = typer.Argument(..., metavar="RUN_ID",
                                 help="Run id (a unique prefix or label works).",
                                 autocompletion=complete_run_id),
    out: Path = typer.Option(None, "-o", "--out", help="Write to this file (default: stdout)."),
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
    if out is None:
        typer.echo(text, nl=False)
        return
    try:
        out.write_text(text)
    except OSError as e:
        raise ConfigError(f"--out {out}: cannot write ({e.strerror})") from None
    err_console.print(f"wrote {out}; re-run it with: purevfh run {out}")


@app.command()
def bench(
    lanes: str = typer.Option("1,10,100,1000,4000", "--lanes", help="Lane counts (comma list)."),
    steps: int = typer.Option(200, "--steps", help="Simulated steps per lane (numba engine)."),
    world: str = typer.Option("circles", "--world", help="circles | grid."),
    workers: int = typer.Option(1, "--workers", help="2 adds the two-process figure."),
    json_: bool = typer.Option(False, "--json", help="Print the figures as JSON."),
    e2e: bool = typer.Option(True, "--e2e/--no-e2e", help="Run the end-to-end sweep case."),
    repeats: int = typer.Option(3, "--repeats", help="Measurements per figure (median)."),
) -> None:
    """Measure simulation speed on the standard scenario (see purevfh.study.bench).

    \b
    Example: purevfh bench --lanes 1,100,1000 --workers 2
    """
    from purevfh.study.bench import main as bench_main

    raise typer.Exit(bench_main(lanes, steps, world, workers, json_, e2e, repeats))


@app.command()
def version() -> None:
    """Print the purevfh version (also: purevfh --version).

    \b
    Example: purevfh version
    """
    typer.echo(__version__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
