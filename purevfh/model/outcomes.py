"""The words of outcome counts, and the one success rate every command and the report show.

A stored run is **done** when it was simulated without error (``status == "ok"``); of the runs
done some reached the **goal** (``success``) and the others **missed** it (collision, timeout,
stuck). **Errors** are runs that raised (``status == "error"``): they are counted apart and are
not runs done, so they are in no success rate (a crashed run says nothing about the
controller). README "Words used in output"; docs/metrics.md "Aggregates".
"""

from __future__ import annotations

import math

#: ``status`` of a run simulated without error (the other value is ``"error"``).
DONE = "ok"


def success_rate(goals: int, done: int) -> float:
    """Runs that reached the goal / runs done (simulated without error); NaN when no run is
    done (no rate rather than 0: nothing was measured)."""
    return goals / done if done else math.nan


def done_and_goals(status, success) -> tuple[int, int]:
    """(runs done, runs that reached the goal) of equally long ``status`` and ``success``
    columns (pandas Series or sequences): a run counts as a goal only when it is done."""
    done = goals = 0
    for st, ok in zip(status, success, strict=True):
        if st == DONE:
            done += 1
            goals += _is_true(ok)
    return done, goals


def _is_true(value) -> bool:
    """A success flag read from a table: a missing value (NaN, pandas NA) is no goal."""
    try:
        return bool(value) and value == value
    except TypeError:  # pandas NA refuses bool()
        return False
