"""The ``purevfh`` command line: a thin Typer layer over the library.

This module holds the one Typer ``app``, the error handling every command shares, the options
and arguments several commands declare, and :func:`main`. The commands live in one module per
family, each registering on ``app`` when :mod:`purevfh.cli` is imported: :mod:`.run` (run,
config), :mod:`.sweep`, :mod:`.record` (record, replay), :mod:`.experiments` (ls, check, show),
:mod:`.manage` (rm, mv, tag, diff) and :mod:`.report` (report, params, bench). A command
parses its arguments, calls the library, formats the result and maps known errors (bad config,
missing experiment) to a one-line message and exit code 2. Option values with a limit are
checked by callbacks before the command starts, each by the library's own check
(:func:`.common.checked`), so nothing runs on bad input.

Start-up stays fast (``purevfh --help``, shell completion): this module imports Typer, rich and
the light :mod:`purevfh.model.errors` only; NumPy, pandas, the model and Rerun are imported inside
the commands that use them. Help is plain text (``rich_markup_mode=None``): help strings are shown
as written (``[sweep]``, ``[m/s]``) and boolean flags without a value placeholder.
"""

from __future__ import annotations

import functools
from pathlib import Path

import typer

from purevfh import __version__
from purevfh.model.errors import PurevfhError

from .common import (
    EXIT_USAGE,
    check_record_rule,
    checked,
    complete_experiment,
    complete_run_id,
    make_console,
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
_consoles: dict = {"out": None, "err": None}


def console():
    """The running command's stdout console (its results: tables, CSV, JSON)."""
    return _consoles["out"]


def err_console():
    """The running command's stderr console (warnings, progress, errors)."""
    return _consoles["err"]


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
ENGINE_OPTION = typer.Option("auto", "--engine", callback=checked(
    "purevfh.engine.dispatch:resolve_engine"), help="Simulator: numba | numpy | auto.")
SET_HELP = "Override key=value (repeatable)."
NAME_OPTION = typer.Option(None, "--name", help="Experiment name (default: the config's).")


def handle_errors(fn):
    """Known errors -> one line on stderr and exit code 2, never a traceback."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        _consoles["out"], _consoles["err"] = make_console(), make_console(stderr=True)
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

    return with_note(*fitted(df, title, width=console().width))


DETAIL_HELP = ("Recording detail: full (scans, polar histograms, guidance; from the compiled "
               "engine's capture) | summary (pose, path so far, scalars, events; from the batch's "
               "own result).")


#: ``--record-detail``, checked by recording.detail.check_detail before the command starts (one
#: line naming the option and its choices, exit code 2, like every other option check; that
#: module imports no Rerun, so ``--record none`` costs none).
DETAIL_OPTION = typer.Option("full", "--record-detail",
                             callback=checked("purevfh.recording.detail:check_detail"),
                             help=DETAIL_HELP)
RECORD_HELP = ("Runs to record to Rerun: missed[:N] (did not reach the goal, errors included; "
               "alias failed) | all | none | sample:N | best:N, joined with +.")


def record_option(default: str):
    """``--record RULE`` with this command's default, checked once before the command runs."""
    return typer.Option(default, "--record", callback=check_record_rule, help=RECORD_HELP)


def warn(line: str) -> None:
    """``warning: <line>`` on stderr (notes on the expanded runs, before anything runs): one
    line, never wrapped, never read as markup (a key like ``movers[0]`` stays as written)."""
    from rich.text import Text

    err_console().print(Text(f"warning: {line}"), soft_wrap=True)


def finish(summary, exp, record: str) -> None:
    """The end every run and sweep prints: what was recorded, a recording that failed, an
    interruption (exit code 130) and the runs that raised (exit code 1)."""
    if summary.recorded:
        console().print(f"recorded {summary.recorded} run(s) ({record}) to {exp.recordings_dir}; "
                        f"replay one with: purevfh replay {exp.name} RUN_ID")
    if summary.record_error:
        err_console().print(f"recording failed (results are saved): {summary.record_error}")
    if summary.interrupted:
        err_console().print("interrupted: finished batches are saved; run the same command "
                            "again to resume")
        raise typer.Exit(130)
    if summary.failed:
        first = summary.errors[0] if summary.errors else ""
        err_console().print(f"{summary.failed} errors (runs that raised; status 'error'), "
                            f"e.g.: {first}")
    if summary.failed or summary.record_error:
        raise typer.Exit(1)


def main() -> None:
    app()
