"""Surgery on an experiment's files: placing a batch's rows, compacting duplicates, the set of
completed runs, setting a replaced experiment aside, quarantining damaged files and removing
the temporaries of killed writers.

Every write goes through an atomic write (temporary + rename, :mod:`purevfh.store.atomic`); a
run's rows are never lost or duplicated when a writer is killed between two steps (the
invariants the fault tests hold). Every part is read through
:func:`purevfh.store.experiment.read_part`, so a damaged one is named, never a traceback.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pandas as pd

from purevfh.model.errors import StoreError

from .atomic import atomic_write_parquet, remove_stale, temporaries
from .experiment import KINDS, DamagedPart, Experiment, part_stamps, read_part


def completed_ids(exp: Experiment) -> set[str]:
    """Run ids with a finished (``ok``) row in the experiment. Reads only the ``run_id`` and
    ``status`` columns (a third of the time of whole rows on the seed study); a damaged part
    raises its one-line StoreError like :meth:`Experiment.read_metrics`."""
    ids: set[str] = set()
    for df in exp.frames("metrics", True, columns=["run_id", "status"]):
        ids.update(df.loc[df["status"] == "ok", "run_id"])
    return ids


def experiment_temporaries(exp: Experiment) -> list[Path]:
    """Every temporary anywhere under the experiment (``recordings/batches/`` too), except in
    ``quarantine/``, whose files are kept as they were set aside."""
    return temporaries(exp.dir, skip=[exp.quarantine_dir])


def clean_temporaries(exp: Experiment) -> int:
    """Delete the temporaries of killed writers (never renamed into place: garbage); a live
    writer's are kept (:func:`purevfh.store.atomic.is_stale`). Called with the experiment's
    lock held."""
    return len(remove_stale(experiment_temporaries(exp)))


def quarantine(exp: Experiment, path: Path) -> Path:
    """Move ``path`` (inside the experiment) to ``quarantine/<time>/<same relative path>``."""
    rel = path.relative_to(exp.dir)
    dest = exp.quarantine_dir / time.strftime("%Y%m%dT%H%M%S") / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    os.replace(path, dest)
    return dest


def _rewrite_without(exp: Experiment, kind: str, part: Path, df: pd.DataFrame,
                     drop: pd.Series) -> None:
    """Part ``part`` (read as ``df``) without the rows where ``drop``: rewritten atomically
    with its stamps, or removed when nothing is left."""
    if drop.all():
        part.unlink()
    elif drop.any():
        atomic_write_parquet(part, df[~drop], {**part_stamps(part), "experiment": exp.name,
                                               "kind": kind})


def compact(exp: Experiment) -> dict[str, int]:
    """Make the datasets hold one row per run id again after a crash or an older purevfh:
    error rows found in ``metrics/`` move to ``errors/``; of duplicate metric rows the newest
    stays; trajectory rows of runs without metrics (a crash between the two writes) go, and a
    run's trajectory stays only in the newest part holding it. Each part rewritten atomically;
    counts of what was done."""
    counts = {"error_rows_moved": 0, "duplicate_rows": 0, "orphan_trajectory_rows": 0}
    good, _ = exp.scan("metrics")
    frames = []
    for part, df in good:
        bad = df["status"] != "ok"
        if bad.any():
            exp.write_part("errors", f"{time.time_ns():020d}-compact", df[bad],
                           part_stamps(part))
            counts["error_rows_moved"] += int(bad.sum())
            _rewrite_without(exp, "metrics", part, df, bad)
            df = df[~bad]
        frames.append((part, df))
    # duplicates: the newest row of a run id (written_ns, then part order) stays
    newest: dict[str, tuple] = {}
    for i, (_part, df) in enumerate(frames):
        stamps = df["written_ns"] if "written_ns" in df else pd.Series(0, index=df.index)
        for rid, ns in zip(df["run_id"], stamps, strict=True):
            key = (int(ns) if pd.notna(ns) else 0, i)
            if rid not in newest or key >= newest[rid]:
                newest[rid] = key
    for i, (part, df) in enumerate(frames):
        keep_idx = [newest[r][1] == i for r in df["run_id"]]
        drop = ~pd.Series(keep_idx, index=df.index)
        drop |= df["run_id"].duplicated(keep="last")
        if drop.any():
            counts["duplicate_rows"] += int(drop.sum())
            _rewrite_without(exp, "metrics", part, df, drop)
    ok_ids = set(newest)
    tgood, _ = exp.scan("trajectories", columns=["run_id"])
    owner: dict[str, int] = {}
    for i, (_, df) in enumerate(tgood):
        for rid in set(df["run_id"]):
            owner[rid] = i  # parts are sorted by name = time: the last one is the newest
    for i, (part, ids) in enumerate(tgood):
        drop_ids = {r for r in set(ids["run_id"]) if r not in ok_ids or owner[r] != i}
        if drop_ids:
            full = read_part(part, "trajectories")
            if isinstance(full, DamagedPart):  # named by check; set aside by check --repair
                continue
            drop = full["run_id"].isin(drop_ids)
            counts["orphan_trajectory_rows"] += int(drop.sum())
            _rewrite_without(exp, "trajectories", part, full, drop)
    return counts


def move_aside(exp: Experiment) -> Path | None:
    """Move all stored data to ``replaced/<time>/`` (deleted once the replacing sweep is
    complete; a user can move it back after an interrupted replacement)."""
    dest = exp.replaced_dir / time.strftime("%Y%m%dT%H%M%S")
    moved = False
    for src in (*map(exp.dataset_dir, KINDS), exp.recordings_dir):
        if src.exists():
            dest.mkdir(parents=True, exist_ok=True)
            os.replace(src, dest / src.name)
            moved = True
    return dest if moved else None


def part_index(exp: Experiment, kind: str, ids: set[str]) -> dict[Path, set[str]]:
    """Which existing parts of ``kind`` hold rows of ``ids`` (for superseding on --force)."""
    if not ids:
        return {}
    good, _ = exp.scan(kind, columns=["run_id"])
    out = {}
    for part, df in good:
        hit = set(df["run_id"]) & ids
        if hit:
            out[part] = hit
    return out


def place(exp: Experiment, kind: str, df: pd.DataFrame, name: str,
          index: dict[Path, set[str]], stamp: dict[str, str] | None = None) -> None:
    """Write a batch's rows of ``kind``: rows of runs an older part already holds (a forced
    re-run) replace them inside that part, in one atomic rewrite per part, so no run ever has
    two rows nor none, even if the process dies between two writes; the other rows form the
    new part ``name``. ``index`` (part -> run ids it holds) is kept up to date. ``stamp``: the
    sweep's (:meth:`Experiment.write_part`); its plan checked that the old rows are of the
    same model version and config."""
    ids = set(df["run_id"].unique())  # one per run, not per row (trajectories: every step)
    n_ids = len(ids)
    meta = {**(stamp or {}), "experiment": exp.name, "kind": kind}
    for part, held in list(index.items()):
        mine = held & ids
        if not mine:
            continue
        old = read_part(part, kind)
        if isinstance(old, DamagedPart):  # readable when indexed, not now: stop, said in a line
            raise StoreError(old.line(exp.name))
        fresh = df[df["run_id"].isin(mine)]
        merged = pd.concat([old[~old["run_id"].isin(mine)], fresh], ignore_index=True)
        atomic_write_parquet(part, merged, meta)
        ids -= mine
    rest = df if len(ids) == n_ids else df[df["run_id"].isin(ids)]  # no old part held any
    if len(rest):
        exp.write_part(kind, name, rest, stamp)
