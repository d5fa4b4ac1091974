"""Progress of ``purevfh run``, ``sweep``, ``record`` and ``report``: a bar on a terminal, log
lines elsewhere.

Words (the same in bars, summary lines and help texts):

* ``errors`` - runs that raised (status ``error``; their metrics are missing);
* ``missed`` - runs that simulated but did not reach the goal (collision, timeout, stuck);
* ``goal`` - runs that reached the goal; ``done`` - runs simulated without error.

Progress goes to stderr, so stdout stays the command's result (tables, CSV, JSON). When stderr
is a terminal it is a rich bar redrawn in place; when it is not (a file, a pipe, a CI log) a bar
would be one final frame or nothing, so :class:`ProgressLog` writes plain lines instead: one
each time another tenth of the work is done, one at least every :data:`LOG_EVERY_S` seconds
while the command runs, and one at the end.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from contextlib import contextmanager

#: Longest silence of a progress log [s] while a command runs (a line even if nothing finished).
LOG_EVERY_S = 30.0
#: A progress log line each time this share of the total more is done.
LOG_STEP = 0.1


def _duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class ProgressLog:
    """Progress as log lines on a console that is not a terminal, driven by the calls rich's
    ``Progress`` takes (``add_task``, ``update``), one task at a time. A line reads
    ``<description>: <completed>/<total> (<percent>) <fields>, <elapsed> elapsed[, ~<left>
    left]``; ``fields(task_fields)`` writes the middle part (the bar's counters)."""

    def __init__(self, console, fields: Callable[[dict], str] = lambda f: "",
                 every_s: float = LOG_EVERY_S, clock: Callable[[], float] = time.monotonic):
        self.console, self.fields, self.every_s, self.clock = console, fields, every_s, clock
        self.description, self.total, self.completed, self.values = "", None, 0, {}
        self._t0 = self._last_t = clock()
        self._last_line = ""
        self._next_share = LOG_STEP
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ticker: threading.Thread | None = None

    def __enter__(self):
        self._ticker = threading.Thread(target=self._tick, name="purevfh-progress-log",
                                        daemon=True)
        self._ticker.start()
        return self

    def __exit__(self, exc_type, *exc):
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        with self._lock:
            line = self.line()
            if exc_type is None and line != self._last_line:  # the final state, once
                self._emit(line)

    def add_task(self, description: str, total: float | None = None, **fields) -> int:
        with self._lock:
            self.description, self.total, self.values = description, total, dict(fields)
            self.completed = 0
        return 0

    def update(self, task: int, *, advance: float | None = None, completed: float | None = None,
               total: float | None = None, description: str | None = None, **fields) -> None:
        with self._lock:
            if total is not None:
                self.total = total
            if description is not None:
                self.description = description
            if completed is not None:
                self.completed = completed
            if advance:
                self.completed += advance
            self.values.update(fields)
            share = self.completed / self.total if self.total else 0.0
            if share + 1e-12 >= self._next_share and share < 1.0:
                self._emit(self.line())
            while self._next_share <= share + 1e-12:
                self._next_share += LOG_STEP

    def line(self) -> str:
        """The current state as one line (see the class docstring)."""
        elapsed = self.clock() - self._t0
        count = f"{self.completed:g}"
        if self.total is not None:
            pct = 100.0 * self.completed / self.total if self.total else 100.0
            count += f"/{self.total:g} ({pct:.0f}%)"
        extra = self.fields(self.values)
        text = f"{self.description}: {count}" + (f" {extra}" if extra else "")
        text += f", {_duration(elapsed)} elapsed"
        if self.total and 0 < self.completed < self.total:
            text += f", ~{_duration(elapsed * (self.total - self.completed) / self.completed)} left"
        return text

    def _emit(self, line: str) -> None:
        self.console.print(line, soft_wrap=True)
        self._last_line, self._last_t = line, self.clock()

    def _tick(self) -> None:
        while not self._stop.wait(min(self.every_s, 1.0)):
            with self._lock:
                if self.clock() - self._last_t >= self.every_s:
                    self._emit(self.line())


def progress_display(columns: tuple, fields: Callable[[dict], str] = lambda f: "",
                     transient: bool = True):
    """A rich ``Progress`` with ``columns`` on stderr when it is a terminal, else a
    :class:`ProgressLog` writing ``fields`` of the task in its lines; both take the same
    ``add_task`` / ``update`` calls."""
    from rich.progress import Progress

    from .common import make_console

    console = make_console(stderr=True)
    if console.is_terminal:
        return Progress(*columns, console=console, transient=transient)
    return ProgressLog(console, fields)


def sweep_columns():
    """Columns of the sweep bar; its task fields are ``ok`` (runs done), ``failed`` (errors),
    ``skipped`` and ``rate``."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    return (TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
            TextColumn("done {task.fields[ok]}  [red]errors {task.fields[failed]}[/]  "
                       "skipped {task.fields[skipped]}  {task.fields[rate]} runs/s"),
            TimeRemainingColumn())


def sweep_fields(f: dict) -> str:
    """The sweep bar's counters in a log line."""
    return (f"done {f['ok']}, errors {f['failed']}, skipped {f['skipped']}, "
            f"{f['rate']} runs/s")


@contextmanager
def sweep_bar(name: str, total: int, skipped: int):
    """The sweep's progress on stderr (runs done, errors, skipped, rate); yields the
    ``on_progress(summary, k)`` callback of :func:`purevfh.study.sweep.run_sweep`."""
    t0 = time.perf_counter()
    with progress_display(sweep_columns(), sweep_fields, transient=False) as bar:
        task = bar.add_task(name, total=total, ok=0, failed=0, skipped=skipped, rate="-")

        def on_progress(s, k):
            rate = (s.done + s.failed) / max(time.perf_counter() - t0, 1e-9)
            bar.update(task, advance=k, ok=s.done, failed=s.failed, rate=f"{rate:.1f}")

        yield on_progress


def _goal_columns():
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn

    return (TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
            TextColumn("goal {task.fields[goal]}  missed {task.fields[missed]}"),
            TimeRemainingColumn())


@contextmanager
def goal_bar(total: int, description: str = "run"):
    """Progress on stderr counting runs that reached the goal and runs that missed it; yields
    the ``on_progress(summary, k)`` callback of :func:`purevfh.study.sweep.run_sweep`."""
    with progress_display(_goal_columns(),
                          lambda f: f"goal {f['goal']}, missed {f['missed']}") as bar:
        task = bar.add_task(description, total=total, goal=0, missed=0)

        def on_progress(summary, k):
            bar.update(task, advance=k, goal=summary.reached,
                       missed=summary.done - summary.reached)

        yield on_progress


def record_with_progress(specs: list, out_dir, chunk: int = 8, detail: str = "full") -> list:
    """Record runs (re-simulated with capture) ``chunk`` at a time with progress on stderr; the
    recording paths in run order. Each run's recording does not depend on its batch mates."""
    from rich.progress import BarColumn, MofNCompleteColumn, TextColumn

    from purevfh.recording.run import record_specs

    paths = []
    with progress_display((TextColumn("record"), BarColumn(), MofNCompleteColumn())) as bar:
        task = bar.add_task("record", total=len(specs))
        for i in range(0, len(specs), chunk):
            group = specs[i:i + chunk]
            paths.extend(record_specs(group, out_dir, detail))
            bar.update(task, advance=len(group))
    return paths


@contextmanager
def report_progress(console):
    """The ``progress(step, done, total)`` callback of
    :func:`purevfh.report.build.build_report`: the report's bar on a terminal, log lines
    naming each part elsewhere."""
    if console.is_terminal:
        from purevfh.report.progress import progress_bar

        with progress_bar(console) as update:
            yield update
        return
    with ProgressLog(console, lambda f: f.get("step", "")) as log:
        task = log.add_task("report", total=None)

        def update(step: str, done: int, total: int) -> None:
            log.update(task, completed=done, total=total, step=step)

        yield update
