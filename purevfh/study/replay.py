"""Which recording file ``purevfh replay`` opens for a stored run, made or mended on the way.

For each run, in this order: its own ``recordings/<run_id>.rrd`` when it reads to its end; else
the run cut out of a readable batch recording (:func:`purevfh.recording.batch.extract_run`);
else the run re-simulated (deterministically, from its stored parameters) and recorded. A
damaged file is never served: a damaged run file, or a batch recording that fails to read, is
set aside in ``quarantine/`` (like ``purevfh check --repair``) and the next source is used,
with a note saying so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from purevfh.recording.batch import covered, extract_run, indexes
from purevfh.recording.run import BLUEPRINT_FILE, record_specs
from purevfh.store.experiment import Experiment
from purevfh.store.recordings import damage, set_aside

from .rebuild import experiment_specs


@dataclass
class ReplayFiles:
    """What to open: each run's recording, the shared blueprint of summary-detail recordings
    (None when there is none, or it is damaged), and notes for the caller to print."""

    files: dict[str, Path] = field(default_factory=dict)
    blueprint: Path | None = None
    notes: list[str] = field(default_factory=list)


def replay_files(exp: Experiment, run_ids: list[str], detail: str = "full") -> ReplayFiles:
    """The recording to open for each of ``run_ids`` (full ids, unique prefixes or labels) of
    ``exp``, keyed by full run id; runs without a usable recording are re-simulated at
    ``detail``. Takes the experiment's lock only when something must be written or set aside,
    so replaying a recorded run works while a sweep writes the experiment."""
    specs = experiment_specs(exp, run_ids)
    out = ReplayFiles()
    todo = []
    for spec in specs:
        path = exp.recordings_dir / f"{spec.run_id}.rrd"
        if path.exists() and damage(path) is None:
            out.files[spec.run_id] = path
        else:
            todo.append(spec)
    if todo:
        with exp.lock("replay"):
            _make(exp, todo, detail, out)
        out.files = {s.run_id: out.files[s.run_id] for s in specs}
    shared = exp.recordings_dir / BLUEPRINT_FILE
    if shared.exists():
        why = damage(shared)
        if why is None:
            out.blueprint = shared
        else:
            out.notes.append(f"{shared}: {why}; not opened (the viewer's default layout is "
                             f"used; a sweep with --record writes it again)")
    return out


def _make(exp: Experiment, specs: list, detail: str, out: ReplayFiles) -> None:
    """Give each of ``specs`` a readable run file (the lock is held): set damaged files aside,
    cut out of a batch recording, else re-simulate."""
    resimulate = []
    for spec in specs:
        rid = spec.run_id
        path = exp.recordings_dir / f"{rid}.rrd"
        if path.exists():  # re-checked under the lock: another writer may have mended it
            why = damage(path)
            if why is None:
                out.files[rid] = path
                continue
            set_aside(exp, path)
            out.notes.append(f"{path}: {why}; set aside in {exp.quarantine_dir}")
        for batch, runs in indexes(exp.recordings_dir):  # batch files that fail to read
            if rid in runs and batch.exists() and (why := damage(batch, deep=False)):
                set_aside(exp, batch)
                out.notes.append(f"{batch}: {why}; set aside in {exp.quarantine_dir}")
        batch = covered(exp.recordings_dir).get(rid)
        if batch is not None:
            try:
                out.files[rid] = extract_run(batch, rid, path)
                continue
            except Exception as e:  # noqa: BLE001 - a batch that fails mid-read: re-simulate
                set_aside(exp, batch)
                out.notes.append(f"{batch}: {_line(e)}; set aside in {exp.quarantine_dir}")
        resimulate.append(spec)
    if resimulate:
        for p in record_specs(resimulate, exp.recordings_dir, detail):
            out.files[p.stem] = p
        out.notes.append(f"re-simulated {len(resimulate)} run(s) without a usable recording: "
                         + ", ".join(s.run_id for s in resimulate))


def _line(e: Exception) -> str:
    text = str(e).splitlines()[0] if str(e) else ""
    return f"{type(e).__name__}: {text}"[:200]
