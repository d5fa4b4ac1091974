"""``purevfh record`` (write Rerun recordings of stored runs, re-simulated deterministically)
and ``purevfh replay`` (open runs in the Rerun viewer, recording them first when needed)."""

from __future__ import annotations

from pathlib import Path

import typer

from purevfh.model.errors import ConfigError, StoreError

from .app import (
    DETAIL_OPTION,
    EXP_ARGUMENT,
    ROOT_OPTION,
    app,
    console,
    err_console,
    handle_errors,
)
from .common import at_least, complete_run_id


@app.command("record")
@handle_errors
def record_cmd(
    experiment: str = EXP_ARGUMENT,
    run_ids: list[str] = typer.Argument(None, metavar="[RUN_ID]...",
                                        help="Run ids (unique prefixes or labels work); "
                                             "optional with --overview.",
                                        autocompletion=complete_run_id),
    root: Path = ROOT_OPTION,
    record_detail: str = DETAIL_OPTION,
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
    from purevfh.study.rebuild import experiment_specs, specs_from_metrics

    from .progress import record_with_progress

    if not run_ids and not overview:
        raise ConfigError("purevfh record: give RUN_ID... or --overview")
    exp = open_experiment(experiment, root)
    # every run resolved before the lock is taken: an unknown run id writes nothing
    specs = experiment_specs(exp, run_ids) if run_ids else []
    if overview:
        metrics = exp.read_metrics(include_errors=False)
        if not len(metrics):
            raise StoreError(f"{exp.dir}: no finished runs for an overview")
        overview_specs = specs_from_metrics(exp, metrics)
    with exp.lock("record"):  # recordings are written like parts: one writer at a time
        if specs:
            from purevfh.recording.run import write_shared_blueprint

            write_shared_blueprint(exp.recordings_dir, record_detail)
            for p in record_with_progress(specs, exp.recordings_dir, detail=record_detail):
                console().print(str(p))
        if overview:
            from purevfh.recording.overview import record_overview

            path = record_overview(overview_specs, exp.recordings_dir)
            console().print(f"overview of {len(overview_specs)} runs: {path}")


@app.command()
@handle_errors
def replay(
    experiment: str = EXP_ARGUMENT,
    run_ids: list[str] = typer.Argument(None, metavar="[RUN_ID]...",
                                        help="Run ids (unique prefixes or labels work); "
                                             "none with --overview.",
                                        autocompletion=complete_run_id),
    root: Path = ROOT_OPTION,
    overview: bool = typer.Option(False, "--overview",
                                  help="Open recordings/overview.rrd instead: every run of "
                                       "the experiment (write it with `purevfh record EXP "
                                       "--overview`)."),
    web: bool = typer.Option(False, "--web", help="Serve the web viewer on 127.0.0.1 instead."),
    web_port: int = typer.Option(9090, "--web-port", callback=at_least(1),
                                 help="Web viewer port (with --web)."),
    data_port: int = typer.Option(9876, "--data-port", "--grpc-port", callback=at_least(1),
                                  help="Port that serves the recordings to the web viewer "
                                       "(with --web; --grpc-port is its old name)."),
) -> None:
    """Open runs in the Rerun viewer (recording them first when needed).

    One run opens its recording (cut out of the sweep's batch recording the first time, or
    re-simulated when it has none); several runs are re-recorded into one comparison recording
    (recordings/compare-<ids>.rrd, runs side by side in the same world); --overview opens the
    experiment's overview.

    \b
    Example: purevfh replay seed 7e113dcb --web
             purevfh replay seed_study --overview --web
    """
    from purevfh.recording import viewer as vw
    from purevfh.recording.run import record_comparison, simulate_captured
    from purevfh.store.experiment import open_experiment
    from purevfh.study.rebuild import experiment_specs
    from purevfh.study.replay import replay_files

    if bool(run_ids) == overview:
        raise ConfigError("purevfh replay: give RUN_ID... or --overview"
                          + (", not both" if overview else ""))
    if web:  # before any work: a busy or invalid port is one line, nothing recorded
        vw.check_ports({"--web-port": web_port, "--data-port": data_port})
    vw.rerun_binary()
    exp = open_experiment(experiment, root)
    specs = [] if overview else experiment_specs(exp, run_ids)
    if overview:
        from purevfh.recording.overview import FILE
        from purevfh.store.recordings import damage

        path = exp.recordings_dir / FILE
        if not path.exists():
            raise StoreError(f"{path}: no overview yet; write it with `purevfh record "
                             f"{experiment} --overview`")
        why = damage(path, deep=False)
        if why is not None:
            raise StoreError(f"{path}: {why}; write it again with `purevfh record "
                             f"{experiment} --overview`")
        files = [path]  # its blueprint is in the file
    elif len(specs) == 1:  # its file, else cut out of its batch recording, else re-simulated
        got = replay_files(exp, [specs[0].run_id])
        for note in got.notes:
            err_console().print(note, soft_wrap=True)
        path = got.files[specs[0].run_id]
        files = [path] + ([got.blueprint] if got.blueprint else [])
    else:
        name = "compare-" + "-".join(s.run_id[:8] for s in specs) + ".rrd"
        with exp.lock("replay"):
            path = record_comparison(simulate_captured(specs), exp.recordings_dir / name).path
        files = [path]
    console().print(f"recording: {path}")
    if not web:
        v = vw.open_native(files)
        console().print("opened in the Rerun viewer" + (f" (pid {v.proc.pid})"
                                                        if v.proc.poll() is None else ""))
        return
    import signal

    def _stop(*_):
        raise KeyboardInterrupt

    # SIGTERM and SIGHUP (terminal closed) stop the server like Ctrl-C; so does any exit.
    old = {sig: signal.signal(sig, _stop) for sig in (signal.SIGTERM, signal.SIGHUP)}
    v = None
    try:
        v = vw.serve_web(files, web_port, data_port)
        console().print(f"web viewer (127.0.0.1 only): {v.url}\nCtrl-C to stop.", soft_wrap=True)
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
