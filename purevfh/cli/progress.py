"""Progress bars of ``purevfh run``, ``sweep`` and ``record``.

Words (the same in bars, summary lines and help texts):

* ``errors`` - runs that raised (status ``error``; their metrics are missing);
* ``missed`` - runs that simulated but did not reach the goal (collision, timeout, stuck);
* ``goal`` - runs that reached the goal; ``done`` - runs simulated without error.

Progress goes to stderr, so stdout stays the command's result (tables, CSV, JSON).
"""

from __future__ import annotations

from contextlib import contextmanager


def sweep_columns():
    """Columns of the sweep bar; its task fields are ``ok`` (runs done), ``failed`` (errors),
    ``skipped`` and ``rate``."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    return (TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
            TextColumn("done {task.fields[ok]}  [red]errors {task.fields[failed]}[/]  "
                       "skipped {task.fields[skipped]}  {task.fields[rate]} runs/s"),
            TimeRemainingColumn())


def _goal_columns():
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    return (TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
            TextColumn("goal {task.fields[goal]}  missed {task.fields[missed]}"),
            TimeRemainingColumn())


@contextmanager
def goal_bar(total: int, description: str = "run"):
    """A bar on stderr counting runs that reached the goal and runs that missed it; yields the
    ``on_progress(summary, k)`` callback of :func:`purevfh.study.sweep.run_sweep`."""
    from rich.progress import Progress

    from .common import make_console

    with Progress(*_goal_columns(), console=make_console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=total, goal=0, missed=0)

        def on_progress(summary, k):
            bar.update(task, advance=k, goal=summary.reached,
                       missed=summary.done - summary.reached)

        yield on_progress


def record_with_progress(specs: list, out_dir, chunk: int = 8, detail: str = "full") -> list:
    """Record runs (re-simulated with capture) ``chunk`` at a time with a bar on stderr; the
    recording paths in run order. Each run's recording does not depend on its batch mates."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from purevfh.recording.run import record_specs

    from .common import make_console

    paths = []
    with Progress(TextColumn("record"), BarColumn(), MofNCompleteColumn(),
                  console=make_console(stderr=True), transient=True) as bar:
        task = bar.add_task("record", total=len(specs))
        for i in range(0, len(specs), chunk):
            group = specs[i:i + chunk]
            paths.extend(record_specs(group, out_dir, detail))
            bar.update(task, advance=len(group))
    return paths
