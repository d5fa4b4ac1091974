"""Integrity of an experiment: what ``purevfh check EXP`` finds and ``--repair`` mends.

Checked, covering every file the store writes: the manifest (present, valid JSON, status not
``running`` without a writer), every part of every dataset (readable to the last page, with the
columns of its kind, one schema across parts), one row per run id in ``metrics/``, no error rows
there, no trajectory rows of runs without metrics, every recording read to its end with its
footer (batch recordings with their index, :mod:`purevfh.store.recordings`), no recordings of
runs the store does not hold, no temporaries of a killed writer anywhere under the experiment
(a live writer's are its own), and the manifest's run count against the data. While another
process holds the experiment's lock, what a writer leaves as it works (its temporaries, a batch
half-written, its status ``running``) is its own: check names the writer instead.

Repairs never delete data (except those temporaries): unreadable parts (with the other parts of
their batch, which share the part's name), damaged manifests, damaged recordings (a batch's
with its index) and orphan recordings are moved to ``quarantine/`` (their runs are re-run by the
next sweep; a run whose recording was set aside is re-simulated by ``replay``), duplicates and
strays are compacted (:func:`purevfh.store.parts.compact`), a stale ``running`` becomes
``interrupted``, a lost manifest is rebuilt from the parts (:mod:`purevfh.store.salvage`: the
experiment stays resumable), and a manifest counting runs the data no longer holds is made to
count what it holds, with status ``incomplete`` until a sweep re-runs the rest.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from purevfh.model.errors import StoreError

from .atomic import is_stale, os_error
from .experiment import KINDS, DamagedPart, Experiment, lock_holder, read_part
from .parts import clean_temporaries, compact, completed_ids, experiment_temporaries, quarantine
from .recordings import batch_index, recording_problems, set_aside
from .salvage import manifest_from_parts

#: What a writer leaves as it works, found by a check beside it: its temporaries, a batch
#: between its trajectories and its metrics, a status ``running``, a replacing sweep's data set
#: aside, a manifest count from before its batches. Not findings while another process holds
#: the experiment's lock (its writer cleans them, or the next one does).
TRANSIENT = ("temporaries", "stale-status", "orphan-trajectories", "runs-missing",
             "replaced-leftover")
#: Findings that say something without anything being wrong (the exit code stays 0).
INFORMATIONAL = ("being-written",)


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

    @property
    def problem(self) -> bool:
        """Whether this finding is something wrong (``check`` exits 1)."""
        return self.code not in INFORMATIONAL


def live_writer(exp: Experiment) -> int | None:
    """The pid of another process holding ``exp``'s lock (-1 when its file names none), else
    None; this process's own hold (``check --repair``) does not count."""
    pid = lock_holder(exp)
    return None if pid is None or pid == os.getpid() else pid


def check_experiment(exp: Experiment) -> list[Finding]:
    """Every problem of ``exp``'s store, most serious first. Beside a live writer (another
    process holds the lock when the check starts or when it ends) what a writer leaves as it
    works (:data:`TRANSIENT`) is not a finding: one ``being-written`` line names the writer."""
    writer = live_writer(exp)
    out, man = _manifest_findings(exp)
    frames = _part_findings(exp, out)
    ok_ids = _row_findings(frames, out, exp)
    out += _recording_findings(exp, ok_ids)
    temps = [p for p in experiment_temporaries(exp) if is_stale(p) and p.exists()]
    if temps:
        out.append(Finding("temporaries", temps[0].parent, f"{len(temps)} temporary files of a "
                           f"killed writer (e.g. {temps[0].relative_to(exp.dir)})",
                           "delete them"))
    if isinstance(man.get("runs"), int) and man["runs"] > len(ok_ids) and not any(
            f.code == "part-damaged" for f in out):
        out.append(Finding("runs-missing", exp.metrics_dir, f"the manifest counts {man['runs']} "
                           f"finished runs, the data holds {len(ok_ids)} (parts were removed)",
                           "count what the data holds and mark the experiment incomplete "
                           "(the next sweep re-runs the missing runs)"))
    if exp.replaced_dir.exists() and any(exp.replaced_dir.iterdir()):
        out.append(Finding("replaced-leftover", exp.replaced_dir, "data of an interrupted "
                           "replacing sweep (--force); it is deleted when that sweep completes",
                           ""))
    writer = writer if writer is not None else live_writer(exp)
    if writer is None:
        if man.get("status") == "running":
            out.append(Finding("stale-status", exp.manifest_path, "status 'running' but no "
                               "process holds the lock (the writer died)",
                               "set it to 'interrupted'"))
        return out
    out = [f for f in out if f.code not in TRANSIENT and not _batch_in_progress(exp, f)]
    return [Finding("being-written", exp.dir, f"being written by pid {writer} (it holds the "
                    f"lock): its temporaries, status and batches in progress are its own; "
                    f"check again when it is done", ""),
            *out]


def _batch_in_progress(exp: Experiment, f: Finding) -> bool:
    """A batch recording whose index its writer has not written yet (it writes it next)."""
    return (f.code == "recording-damaged" and f.path.parent == exp.batch_recordings_dir
            and f.path.suffix == ".rrd" and not batch_index(f.path).exists())


def _manifest_findings(exp: Experiment) -> tuple[list[Finding], dict]:
    if not exp.manifest_path.exists():
        return [Finding("manifest-missing", exp.manifest_path, "no manifest: provenance and the "
                        "config are lost; replay and record cannot rebuild runs until the "
                        "experiment's config is swept again",
                        "rebuild it from the parts (runs, axes, versions)")], {}
    try:
        return [], exp.read_manifest()
    except StoreError as e:
        return [Finding("manifest-damaged", exp.manifest_path, str(e).split(": ", 1)[-1],
                        "move it to quarantine/ and rebuild it from the parts (runs, axes, "
                        "versions; the next sweep of its config restores the rest)")], {}


def _part_findings(exp: Experiment, out: list[Finding]) -> dict[str, list]:
    """Each dataset's readable parts as (path, frame); damaged parts and schema clashes are
    added to ``out``."""
    frames: dict[str, list] = {}
    for kind in KINDS:
        frames[kind] = []
        schema = None
        for part in exp.parts(kind):
            got = read_part(part, kind)
            if isinstance(got, DamagedPart):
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
    return frames


def _row_findings(frames: dict[str, list], out: list[Finding], exp: Experiment) -> set[str]:
    """Error rows, duplicates and orphan trajectories (added to ``out``); the finished run ids."""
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
    return ok_ids


def orphan_recordings(exp: Experiment, ok_ids: set[str]) -> list[Path]:
    """Run files (``recordings/<run_id>.rrd``) of runs the store does not hold."""
    if not exp.recordings_dir.exists():
        return []
    return [p for p in sorted(exp.recordings_dir.glob("*.rrd"))
            if not p.stem.startswith(("compare-", "overview")) and p.stem not in ok_ids]


def _recording_findings(exp: Experiment, ok_ids: set[str]) -> list[Finding]:
    """Orphan recordings (one finding) and each damaged recording file (one finding each; an
    orphan is set aside anyway and not read)."""
    out = []
    orphans = orphan_recordings(exp, ok_ids)
    if orphans:
        out.append(Finding("orphan-recordings", exp.recordings_dir,
                           f"{len(orphans)} recordings of runs the store does not hold "
                           f"(e.g. {orphans[0].name})", "move them to quarantine/"))
    for path, why in recording_problems(exp, skip=set(orphans)):
        out.append(Finding("recording-damaged", path, why,
                           "move it to quarantine/ (replay re-simulates its runs)"))
    return out


def repair(exp: Experiment) -> list[str]:
    """Mend what :func:`check_experiment` finds, with the experiment's lock held; lines saying
    what was done."""
    done: list[str] = []
    try:
        with exp.lock("check --repair"):
            findings = check_experiment(exp)
            for f in findings:
                if f.code == "manifest-damaged" and f.path.exists():
                    done.append(f"moved {f.path} to {quarantine(exp, f.path)}")
                if f.code == "part-damaged":
                    # a batch writes its parts under one name in every dataset: set the whole
                    # batch aside, so its runs count as not done and the next sweep re-runs them
                    for kind in KINDS:
                        p = exp.dataset_dir(kind) / f.path.name
                        if p.exists():
                            done.append(f"moved {p} to {quarantine(exp, p)}")
                if f.code == "recording-damaged":
                    done += set_aside(exp, f.path)
            if any(f.code == "orphan-recordings" for f in findings):
                ok_ids = set(exp.read_metrics(include_errors=False).get("run_id", []))
                for p in orphan_recordings(exp, ok_ids):
                    done.append(f"moved {p} to {quarantine(exp, p)}")
            n = clean_temporaries(exp)
            if n:
                done.append(f"deleted {n} temporary files")
            counts = compact(exp)
            done += [f"{k.replace('_', ' ')}: {v}" for k, v in counts.items() if v]
            done += _mend_manifest(exp, {f.code for f in findings})
    except OSError as e:
        raise os_error(e, "repair", exp.dir) from None
    return done


def _mend_manifest(exp: Experiment, codes: set[str]) -> list[str]:
    """After the parts are mended: a lost manifest rebuilt from them; else a stale
    ``running`` made ``interrupted``, and a count of runs the data no longer holds (parts set
    aside or removed) made true, with status ``incomplete`` until a sweep re-runs them."""
    if codes & {"manifest-damaged", "manifest-missing"}:
        why = "damaged" if "manifest-damaged" in codes else "missing"
        man = manifest_from_parts(exp, why)
        exp.write_manifest(man)
        lost = ", ".join(man["manifest_rebuilt"]["lost"][:3])
        return [f"rebuilt {exp.manifest_path.name} from {man['manifest_rebuilt']['from']}: "
                f"{man['runs']} runs, {len(man['axes'])} axes, model version "
                f"{man.get('model_version', 'unknown')}; lost: {lost}, ... (sweep its config "
                f"again to restore them)"]
    man = exp.read_manifest()
    done = []
    if man.get("status") == "running":  # we hold the lock: its writer is gone
        man["status"] = "interrupted"
        done.append("manifest status running -> interrupted")
    runs = len(completed_ids(exp))
    if isinstance(man.get("runs"), int) and man["runs"] > runs:
        done.append(f"manifest: {man['runs']} -> {runs} finished runs, status "
                    f"{man.get('status')} -> incomplete (the next sweep re-runs the "
                    f"{man['runs'] - runs} missing)")
        man.update(runs=runs, status="incomplete")
    if done:
        exp.write_manifest(man)
    return done
