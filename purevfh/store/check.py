"""Integrity of an experiment: what ``purevfh check EXP`` finds and ``--repair`` mends.

Checked: the manifest (present, valid JSON, status not ``running`` without a writer), every part
of every dataset (readable to the last page, with the columns of its kind, one schema across
parts), one row per run id in ``metrics/``, no error rows there, no trajectory rows of runs
without metrics, no recordings of runs the store does not hold, no temporaries of a killed
writer, and the manifest's run count against the data.

Repairs never delete data: unreadable parts (with the other parts of their batch, which share
the part's name), damaged manifests and orphan recordings are moved to ``quarantine/`` (their
runs are re-run by the next sweep), duplicates and strays are compacted
(:func:`purevfh.store.parts.compact`), a stale ``running`` becomes ``interrupted``.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

from purevfh.model.errors import StoreError

from .experiment import KINDS, Experiment, lock_holder, read_part


@dataclass(frozen=True)
class Finding:
    """One problem: what it is (``code``), where, and what ``--repair`` does about it."""

    code: str
    path: Path | None
    message: str
    repair: str  # "" = nothing to repair (informational)

    def line(self) -> str:
        where = f"{self.path}: " if self.path else ""
        fix = f" [--repair: {self.repair}]" if self.repair else ""
        return f"{self.code}: {where}{self.message}{fix}"


def check_experiment(exp: Experiment) -> list[Finding]:
    """Every problem of ``exp``'s store, most serious first."""
    out: list[Finding] = []
    man: dict = {}
    if not exp.manifest_path.exists():
        out.append(Finding("manifest-missing", exp.manifest_path, "no manifest: provenance "
                           "and the config are lost; replay and record cannot rebuild runs",
                           ""))
    else:
        try:
            man = exp.read_manifest()
        except StoreError as e:
            out.append(Finding("manifest-damaged", exp.manifest_path, str(e).split(": ", 1)[-1],
                               "move it to quarantine/ (the next sweep writes a new one)"))
    frames: dict[str, list] = {}
    for kind in KINDS:
        frames[kind] = []
        schema = None
        for part in exp.parts(kind):
            got = read_part(part, kind)
            if not hasattr(got, "columns"):
                out.append(Finding("part-damaged", part, got.reason,
                                   "move it to quarantine/ (its runs are re-run by the next "
                                   "sweep)"))
                continue
            types = dict(zip(got.columns, got.dtypes.astype(str), strict=True))
            if schema is None:
                schema = types
            else:
                clash = [c for c in types if c in schema and types[c] != schema[c]
                         and "object" not in (types[c], schema[c])
                         and not (got[c].isna().all())]
                if clash:
                    out.append(Finding("schema-mismatch", part, f"column {clash[0]!r} is "
                                       f"{types[clash[0]]}, other parts have "
                                       f"{schema[clash[0]]}", ""))
            frames[kind].append((part, got))
    import pandas as pd

    metrics = (pd.concat([df for _, df in frames["metrics"]], ignore_index=True)
               if frames["metrics"] else pd.DataFrame(columns=["run_id", "status"]))
    bad = metrics[metrics["status"] != "ok"]
    if len(bad):
        out.append(Finding("error-rows-in-metrics", exp.metrics_dir,
                           f"{len(bad)} error rows beside the data (written by an older "
                           f"purevfh)", "move them to errors/"))
    ok = metrics[metrics["status"] == "ok"]
    dup = ok["run_id"][ok["run_id"].duplicated()]
    if len(dup):
        out.append(Finding("duplicate-run-ids", exp.metrics_dir,
                           f"{dup.nunique()} run ids have more than one row ({len(dup)} extra "
                           f"rows, e.g. {dup.iloc[0]})", "keep the newest row of each"))
    ok_ids = set(ok["run_id"])
    stray = set()
    seen: dict[str, int] = {}
    for _, df in frames["trajectories"]:
        ids = set(df["run_id"])
        stray |= ids - ok_ids
        for r in ids:
            seen[r] = seen.get(r, 0) + 1
    if stray:
        out.append(Finding("orphan-trajectories", exp.trajectories_dir,
                           f"trajectory rows of {len(stray)} runs without metrics (a writer was "
                           f"killed between the two parts)", "drop them (the runs re-run)"))
    multi = [r for r, n in seen.items() if n > 1 and r in ok_ids]
    if multi:
        out.append(Finding("duplicate-trajectories", exp.trajectories_dir,
                           f"{len(multi)} runs have trajectories in more than one part",
                           "keep the newest part's"))
    if exp.recordings_dir.exists():
        orphans = [p for p in sorted(exp.recordings_dir.glob("*.rrd"))
                   if not p.stem.startswith(("compare-", "overview")) and p.stem not in ok_ids]
        if orphans:
            out.append(Finding("orphan-recordings", exp.recordings_dir,
                               f"{len(orphans)} recordings of runs the store does not hold "
                               f"(e.g. {orphans[0].name})", "move them to quarantine/"))
    temps = [p for d in (exp.dir, *(exp.dir / k for k in (*KINDS, "recordings")))
             if d.exists() for p in d.glob(".*.tmp")]
    if temps:
        out.append(Finding("temporaries", temps[0].parent, f"{len(temps)} temporary files of a "
                           f"killed writer", "delete them"))
    if man.get("status") == "running" and lock_holder(exp) is None:
        out.append(Finding("stale-status", exp.manifest_path, "status 'running' but no process "
                           "holds the lock (the writer died)", "set it to 'interrupted'"))
    if isinstance(man.get("runs"), int) and man["runs"] > len(ok_ids) and not any(
            f.code == "part-damaged" for f in out):
        out.append(Finding("runs-missing", exp.metrics_dir, f"the manifest counts {man['runs']} "
                           f"finished runs, the data holds {len(ok_ids)} (parts were removed)",
                           ""))
    replaced = exp.dir / "replaced"
    if replaced.exists() and any(replaced.iterdir()):
        out.append(Finding("replaced-leftover", replaced, "data of an interrupted replacing "
                           "sweep (--force); it is deleted when that sweep completes", ""))
    return out


def _quarantine(exp: Experiment, path: Path) -> Path:
    rel = path.relative_to(exp.dir)
    dest = exp.quarantine_dir / f"{time.strftime('%Y%m%dT%H%M%S')}" / rel
    dest.parent.mkdir(parents=True, exist_ok=True)
    os.replace(path, dest)
    return dest


def repair(exp: Experiment) -> list[str]:
    """Mend what :func:`check_experiment` finds, with the experiment's lock held; lines saying
    what was done."""
    from .parts import clean_temporaries, compact

    done: list[str] = []
    try:
        with exp.lock("check --repair"):
            findings = check_experiment(exp)
            for f in findings:
                if f.code == "manifest-damaged" and f.path.exists():
                    done.append(f"moved {f.path} to {_quarantine(exp, f.path)}")
                if f.code == "part-damaged":
                    # a batch writes its parts under one name in every dataset: set the whole
                    # batch aside, so its runs count as not done and the next sweep re-runs them
                    for kind in KINDS:
                        p = exp.dir / kind / f.path.name
                        if p.exists():
                            done.append(f"moved {p} to {_quarantine(exp, p)}")
            if any(f.code == "orphan-recordings" for f in findings):
                ok_ids = set(exp.read_metrics(include_errors=False).get("run_id", []))
                for p in sorted(exp.recordings_dir.glob("*.rrd")):
                    if not p.stem.startswith(("compare-", "overview")) and p.stem not in ok_ids:
                        done.append(f"moved {p} to {_quarantine(exp, p)}")
            n = clean_temporaries(exp)
            if n:
                done.append(f"deleted {n} temporary files")
            counts = compact(exp)
            done += [f"{k.replace('_', ' ')}: {v}" for k, v in counts.items() if v]
            man = exp.read_manifest() if exp.manifest_path.exists() else {}
            if man.get("status") == "running":  # we hold the lock: its writer is gone
                man["status"] = "interrupted"
                exp.write_manifest(man)
                done.append("manifest status running -> interrupted")
    except OSError as e:
        from .experiment import os_error

        raise os_error(e, "repair", exp.dir) from None
    return done
