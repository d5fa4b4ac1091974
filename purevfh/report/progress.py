"""The progress bar ``purevfh report`` draws while the report is built (rich, on stderr)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn


@contextmanager
def progress_bar(console: Console | None = None) -> Iterator:
    """A ``progress(step, done, total)`` callback for :func:`purevfh.report.build.build_report`
    that draws a bar over the report's parts on a terminal (nothing in a pipe or a log); the
    bar disappears when the report is done."""
    console = console or Console(stderr=True)
    bar = Progress(TextColumn("report"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("{task.description}"), TimeElapsedColumn(), console=console,
                   transient=True, disable=not console.is_terminal)
    with bar:
        task = bar.add_task("starting", total=None)

        def update(step: str, done: int, total: int) -> None:
            bar.update(task, description=step, completed=done, total=total)

        yield update
