"""The command-line interface: a thin Typer layer over the library (``purevfh.cli.app``)."""

from .app import app, main

__all__ = ["app", "main"]
