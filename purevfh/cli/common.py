"""Shared pieces of the command line: consoles, one-line errors, option checks, completion.

Import-light on purpose (no NumPy, pandas or model): ``purevfh --help`` and shell completion
import this module and must answer fast.

Consoles never interpret rich markup (``markup=False``): config keys, units (``time [s]``),
file names and error messages are printed as written, square brackets included. Styling is
done with ``rich.text.Text`` objects instead.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import typer

EXIT_USAGE = 2
#: Width for output that does not go to a terminal and has no $COLUMNS (pipes, files, CI).
PIPE_WIDTH = 150


def make_console(stderr: bool = False):
    """A console for stdout (or stderr): the terminal's width, or $COLUMNS, or PIPE_WIDTH."""
    from rich.console import Console

    stream = sys.stderr if stderr else sys.stdout
    tty = bool(getattr(stream, "isatty", lambda: False)())
    width = None if tty or os.environ.get("COLUMNS", "").isdigit() else PIPE_WIDTH
    return Console(stderr=stderr, width=width, markup=False, highlight=False, emoji=False)


def print_error(message: str) -> None:
    """``error: <message>`` as one line on stderr (never wrapped, never markup)."""
    from rich.text import Text

    make_console(stderr=True).print(Text.assemble(("error:", "bold red"), " ", str(message)),
                                    soft_wrap=True)


def fail(message: str) -> None:
    """Print a one-line error and stop with exit code 2 (bad input)."""
    print_error(message)
    raise typer.Exit(EXIT_USAGE)


# --- option checks (click callbacks: they run before the command, so nothing runs) ----------
def at_least(minimum: int):
    """Callback refusing integers below ``minimum``, naming the option and the limit."""

    def check(ctx: typer.Context, param: typer.CallbackParam, value: int | None):
        if ctx.resilient_parsing or value is None:
            return value
        if value < minimum:
            fail(f"{param.opts[0]}: must be >= {minimum}, got {value}")
        return value

    return check


def one_of(choices: tuple[str, ...]):
    """Callback refusing values outside ``choices``, listing them."""

    def check(ctx: typer.Context, param: typer.CallbackParam, value: str | None):
        if ctx.resilient_parsing or value is None:
            return value
        if value not in choices:
            fail(f"{param.opts[0]}: expected {' | '.join(choices)}, got {value!r}")
        return value

    return check


def checked(check: str):
    """Callback running the library's own check of an option, named ``"module:function"``
    (imported when the command runs, so start-up stays light): ``function(value)`` returns the
    value to use or raises a ConfigError naming the option, which becomes one line and exit
    code 2 before the command starts. One check per option, the library's."""

    def callback(ctx: typer.Context, param: typer.CallbackParam, value):
        if ctx.resilient_parsing or value is None:
            return value
        import importlib

        from purevfh.model.errors import ConfigError

        module, name = check.split(":")
        try:
            return getattr(importlib.import_module(module), name)(value)
        except ConfigError as e:
            fail(str(e))

    return callback


def check_record_rule(ctx: typer.Context, param: typer.CallbackParam, value: str | None):
    """Callback: a bad ``--record`` rule fails before anything is simulated."""
    if ctx.resilient_parsing or value is None or value.strip().lower() == "none":
        return value  # "none" needs no check (and no Rerun import, ~0.5 s)
    from purevfh.model.errors import ConfigError
    from purevfh.recording.select import check_rule

    try:
        check_rule(value)
    except ConfigError as e:
        fail(str(e))
    return value


# --- shell completion -------------------------------------------------------------------------
def _root(ctx: typer.Context) -> Path:
    root = (ctx.params or {}).get("root")
    return Path(root) if root else Path("experiments")


def experiment_names(root: Path) -> list[str]:
    """Experiment directories under ``root`` (those with a manifest or metrics), sorted."""
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir()
                  if p.is_dir() and not p.name.startswith(".")
                  and ((p / "manifest.json").exists() or (p / "metrics").is_dir()))


def complete_experiment(ctx: typer.Context, incomplete: str) -> list[str]:
    """Experiment names under --root starting with what was typed."""
    return [n for n in experiment_names(_root(ctx)) if n.startswith(incomplete)]


def complete_run_id(ctx: typer.Context, incomplete: str) -> list[tuple[str, str]]:
    """Run ids (with their label as the help text) of the experiment named before."""
    name = (ctx.params or {}).get("experiment")
    if not name or "/" in name or name.startswith("."):
        return []
    from purevfh.store.experiment import Experiment

    try:
        runs = Experiment(name, _root(ctx)).run_labels()
    except Exception:  # noqa: BLE001 - completion must never fail
        return []
    return [(rid, label) for rid, label in runs
            if rid.startswith(incomplete)]
