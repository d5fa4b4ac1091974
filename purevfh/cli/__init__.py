"""The command-line interface: a thin Typer layer over the library. :mod:`.app` holds the one
Typer app and :func:`main`; importing this package registers every command family on it, in
the order ``purevfh --help`` lists them."""

# isort: off
from . import run, sweep, tune, record, experiments, manage, report, sensitivity  # noqa: F401, E501 - each registers commands
# isort: on
from .app import app, main

__all__ = ["app", "main"]
