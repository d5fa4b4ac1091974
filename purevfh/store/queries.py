"""Questions asked of the store by ``purevfh ls`` and ``show``: one summary row per experiment
(read from the few columns it shows), the ``--where`` filter, and the stored rows of given runs.

The summary reads ``run_id``, ``status`` and ``success`` of each metrics part and ``run_id`` of
each error part, through :func:`purevfh.store.experiment.read_part`'s column selection: a
metrics row has ~120 columns, and reading all of them for three numbers took 3x as long (three
experiments of 16,200 runs in 73 parts, seed study + BARN + variants, warm cache: 1.46 s -> 0.45
s; what is left is each part's footer, which names all ~120 columns).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pandas as pd

from purevfh.model.errors import ConfigError, StoreError
from purevfh.model.outcomes import done_and_goals, success_rate

from . import experiment as store
from .manage import TAGS_FILE, read_tags

#: What the summary reads of each kind of part.
SUMMARY_COLUMNS = {"metrics": ["run_id", "status", "success"], "errors": ["run_id"]}


def _columns(exp: store.Experiment, kind: str) -> pd.DataFrame:
    """The summary's columns of every readable part of ``kind``, concatenated (damaged parts
    are skipped here: :meth:`Experiment.damaged` names them)."""
    frames = []
    for p in exp.parts(kind):
        got = store.read_part(p, kind, SUMMARY_COLUMNS[kind])
        if not isinstance(got, store.DamagedPart):
            frames.append(got)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=SUMMARY_COLUMNS[kind])


def run_counts(exp: store.Experiment) -> dict[str, Any]:
    """``runs`` (distinct run ids stored), ``errors`` (runs whose latest attempt raised and that
    have not been done since) and ``success_rate`` (:func:`purevfh.model.outcomes.success_rate`
    of the runs done; None when no run is done), counted like
    :meth:`Experiment.read_metrics` rows. A run stored twice (a crash between two writes) has
    the same outcome in both rows: its run id is its config and the simulation is
    deterministic, so any of its rows tells it."""
    m = _columns(exp, "metrics")
    ok = m[m["status"] == "ok"].drop_duplicates("run_id")
    failed = set(m.loc[m["status"] != "ok", "run_id"]) | set(_columns(exp, "errors")["run_id"])
    failed -= set(ok["run_id"])
    done, goals = done_and_goals(ok["status"], ok["success"])
    rate = success_rate(goals, done)
    return {"runs": len(ok) + len(failed), "errors": len(failed),
            "success_rate": None if rate != rate else rate}


def experiment_summary(exp: store.Experiment) -> dict[str, Any]:
    """One row of ``purevfh ls``: name, runs, planned, errors, success_rate, status, damaged
    parts, date and path. A damaged experiment is marked, never fatal for the list; a
    ``complete`` one whose data holds fewer finished runs than its manifest counts is shown
    ``incomplete``."""
    damaged = [d.path for d in exp.damaged()]
    try:
        man = exp.read_manifest()
        status = exp.status(man)
    except StoreError:
        man, status, damaged = {}, "?", [*damaged, "manifest"]
    try:
        counts = run_counts(exp)
    except (StoreError, OSError):
        counts, damaged = {"runs": 0, "errors": 0, "success_rate": None}, [*damaged, "metrics"]
    try:
        tags = read_tags(exp)
    except StoreError:
        tags = {"tags": [], "note": f"({TAGS_FILE} unreadable)"}
    if status == "complete" and isinstance(man.get("runs"), int) \
            and counts["runs"] - counts["errors"] < man["runs"]:
        status = "incomplete"  # finished runs were set aside or removed since
    return {
        "name": exp.name,
        "runs": counts["runs"],
        "planned": man.get("runs"),
        "errors": counts["errors"],
        "success_rate": counts["success_rate"],
        "status": f"damaged ({len(damaged)} parts)" if damaged else status,
        "damaged": len(damaged),
        "date": man.get("finished_at") or man.get("written_at") or "",
        "path": str(exp.dir),
        "tags": tags["tags"],
        "note": tags["note"],
    }


def summaries(root: Path | str) -> list[dict[str, Any]]:
    """:func:`experiment_summary` of every experiment under ``root``, by name."""
    return [experiment_summary(e) for e in store.list_experiments(root)]


def where(df: pd.DataFrame, expr: str) -> pd.DataFrame:
    """The rows of ``df`` where the pandas query ``expr`` holds; dotted column names are usable
    as written (``vfh.sectors == 180``). A bad expression is a one-line ConfigError naming
    ``--where``."""
    quoted = expr
    for col in sorted((c for c in df.columns if "." in c), key=len, reverse=True):
        quoted = re.sub(rf"(?<![`\w.]){re.escape(col)}(?![\w`])", f"`{col}`", quoted)
    try:
        return df.query(quoted)
    except Exception as e:  # noqa: BLE001 - any bad expression is a usage error
        raise ConfigError(f"--where {expr!r}: {type(e).__name__}: {e}".splitlines()[0]) from None


def runs_in_order(exp: store.Experiment, run_ids: list[str]) -> pd.DataFrame:
    """The stored rows (:meth:`Experiment.read_metrics`, errors included) of ``run_ids``, in
    that order; runs without a row are left out."""
    order = {r: i for i, r in enumerate(run_ids)}
    stored = exp.read_metrics()
    if not len(stored):
        return stored
    return stored[stored["run_id"].isin(order)].sort_values(
        "run_id", key=lambda c: c.map(order)).reset_index(drop=True)


def metrics_across(exps: list[store.Experiment]) -> pd.DataFrame:
    """The rows (:meth:`Experiment.read_metrics`, errors included) of several experiments in
    one frame, with their experiment's name as a first column ``experiment``; columns one of
    them lacks (another model version's metrics, BARN columns) are missing values in the
    others' rows."""
    frames = []
    for exp in exps:
        df = exp.read_metrics()
        if len(df):
            frames.append(df.assign(experiment=exp.name))
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    return df[["experiment", *(c for c in df.columns if c != "experiment")]]
