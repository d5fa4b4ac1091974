"""Batch recordings: every recorded run of one simulated batch in one ``.rrd`` file.

A sweep's worker records the batch it has just simulated (``--record all``, or the lanes that
missed the goal with ``--record missed``) into ``recordings/batches/<part>.rrd``, from the
batch's own result (full detail from the compiled engine's capture), so nothing is
re-simulated. One file per batch instead of one per run: a run's own file costs ~4 ms of
stream setup, flush and footer before any data (measured on the seed study, Rerun 0.41), which
was most of the recording cost. The file (application id ``purevfh-batch``, recording id
``batch-<part>``) holds::

    /worlds/<scene>/world/...             each distinct world + path of the batch once, static
    /styles/<style>/...                   each distinct run style once, static: what a run's
                                          robot, arrows, scan, bars, movers look like
                                          (purevfh.recording.run.RunStyle)
    /runs/<run_id>/world/robot/...        the run's per-step entities, as in its own file
    /runs/<run_id>/{events,vfh}/...
    /runs/<run_id>/info/config              its recording property ``config``

Beside it, ``<part>.json`` lists the runs, their scene and style (coverage without reading the
.rrd). A run has one static chunk of its own (its properties): each chunk costs ~1.8 KB of
schema and footer in a 0.41 file, and the 6-8 static chunks of a run's style, stored per run,
were ~45 B per recorded step of a seed-study batch.

**Streaming.** :class:`BatchWriter` writes a batch as it comes: each :meth:`BatchWriter.add`
sends one lane's chunks at a time, so a sweep worker simulates and records a batch at full
detail in parts (:meth:`purevfh.study.tasks.RecordingBatch.run`) and holds one part's capture
and one lane's chunks, never the whole batch's.

**A run's own file** (``recordings/<run_id>.rrd``, what ``purevfh replay`` opens) is cut out of
the batch recording on demand by :func:`extract_run`: the run's chunks, its scene's and its
style's, moved to the paths a run's file uses (``/runs/<id>/X`` -> ``/X``,
``/worlds/<scene>/X`` -> ``/X``, ``/styles/<style>/X`` -> ``/X``, ``info/<name>`` ->
``/__properties/<name>``). The result holds the same entities, components and values as
:func:`purevfh.recording.run.write_run` writes for the run (tested).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np
import rerun as rr

from purevfh.model.interface import SimResult
from purevfh.model.spec import RunSpec
from purevfh.store.atomic import atomic_write_bytes, replacing, temporary_for
from purevfh.store.experiment import BATCH_RECORDINGS as DIR
from purevfh.store.recordings import batch_index, damage, index_runs

APP_ID = "purevfh-batch"


def scene_key(spec: RunSpec) -> str:
    """The hash (12 hex digits) of what a run's static world shows: its layout, waypoints and
    goal radius."""
    text = json.dumps([spec.layout, spec.waypoints,
                       spec.params["pure_pursuit.goal_radius_m"]], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def part_name(specs: list[RunSpec]) -> str:
    """The file stem of a batch: a hash of its run ids (the same batch -> the same file)."""
    return hashlib.sha256(",".join(s.run_id for s in specs).encode()).hexdigest()[:16]


def write_batch(specs: list[RunSpec], result: SimResult, lanes, out_dir: str | Path,
                detail: str = "summary") -> Path:
    """Record lanes ``lanes`` of one batch result into ``out_dir/batches/<part>.rrd`` and its
    index, atomically (temporary files, then rename; the index last, so an index always names
    a complete file). Full detail needs the batch simulated with capture."""
    with BatchWriter(specs, out_dir, detail) as w:
        w.add(specs, result, lanes)
    return w.path


class BatchWriter:
    """One batch recording written as its runs come: :meth:`add` streams the lanes of a
    (sub-)batch result to the file, one lane's chunks at a time, so the writer holds one lane's
    chunks, never the batch's; leaving the ``with`` block without an error finishes the file
    (footer, rename) and writes its index. ``specs``: every run of the batch (they name the
    file, :func:`part_name`)."""

    def __init__(self, specs: list[RunSpec], out_dir: str | Path, detail: str = "summary"):
        d = Path(out_dir) / DIR
        d.mkdir(parents=True, exist_ok=True)
        self.stem = part_name(specs)
        self.path = d / f"{self.stem}.rrd"
        self.detail = detail
        self.index: dict[str, dict] = {}
        self._seen: set[str] = set()  # scenes and styles already in the file
        self._angles = None

    def open(self) -> BatchWriter:
        """Start the file (a temporary until :meth:`close`)."""
        from .streams import open_stream

        self._t0 = time.perf_counter()
        self._tmp = temporary_for(self.path)
        self._rec = open_stream(self.path, f"batch-{self.stem}", APP_ID)
        self._rec.save(self._tmp)
        return self

    __enter__ = open

    def add(self, specs: list[RunSpec], result: SimResult, lanes) -> None:
        """Stream lanes ``lanes`` of ``result`` (the batch of ``specs``) into the file: each new
        scene (world) and style (:class:`purevfh.recording.run.RunStyle`) once, under
        ``/worlds/<scene>`` and ``/styles/<style>``, then the run's own chunks."""
        from .run import (
            RunData,
            log_static,
            property_chunks,
            run_style,
            spec_beam_angles,
            style_chunks,
            temporal_chunks,
        )

        if self._angles is None:
            self._angles = spec_beam_angles(specs[0]) if self.detail == "full" and specs \
                else np.zeros(0)
        for i in lanes:
            s = specs[i]
            scene = scene_key(s)
            if scene not in self._seen:
                self._seen.add(scene)
                log_static(self._rec, f"/worlds/{scene}", s)
            run = RunData.from_result(s, result, i, self._angles, self.detail)
            st = run_style(run, self.detail)
            style = "s" + st.key()
            chunks = [] if style in self._seen else style_chunks(f"/styles/{style}", st)
            self._seen.add(style)
            p = f"/runs/{s.run_id}"
            chunks += temporal_chunks(p, run, self.detail)
            chunks += property_chunks(f"{p}/info", run, detail=self.detail)
            self._rec.send_chunks(chunks)
            self.index[s.run_id] = {"scene": scene, "style": style, "outcome": run.outcome,
                                    "label": s.label}

    def close(self) -> None:
        """Finish the file (footer), rename it into place, then write its index."""
        from .run import coordinates_chunk
        from .streams import finish_stream

        self._rec.send_chunks([coordinates_chunk()])
        finish_stream(self._rec)
        os.replace(self._tmp, self.path)
        atomic_write_bytes(batch_index(self.path), json.dumps(
            {"detail": self.detail, "runs": self.index,
             "wall_s": round(time.perf_counter() - self._t0, 4)}).encode())

    def abort(self) -> None:
        """Drop the file: the stream ends, the temporary goes (no index is written)."""
        try:
            self._rec.disconnect()
        finally:
            self._tmp.unlink(missing_ok=True)

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()


def indexes(out_dir: str | Path) -> list[tuple[Path, dict]]:
    """(batch recording, its index's runs) for every readable index in ``out_dir``, oldest
    index first; the recording itself may be missing or damaged (see :func:`covered`)."""
    out = []
    files = sorted((Path(out_dir) / DIR).glob("*.json"), key=lambda f: f.stat().st_mtime)
    for ix in files:
        runs = index_runs(ix)
        if runs is not None:  # a damaged index: its runs count as not recorded
            out.append((ix.with_suffix(".rrd"), runs))
    return out


def covered(out_dir: str | Path) -> dict[str, Path]:
    """Run id -> the batch recording that holds it, for every complete batch recording in
    ``out_dir`` (a run in several batches, e.g. after a sweep with other batch sizes: the
    newest file). A batch recording that is missing or lacks its footer (truncated) offers
    no run (:func:`purevfh.store.recordings.damage`, ~3 ms a 1.2 MB file)."""
    out: dict[str, Path] = {}
    for rrd, runs in indexes(out_dir):
        if rrd.exists() and damage(rrd, deep=False) is None:
            for run_id in runs:
                out[run_id] = rrd
    return out


def extract_run(batch: str | Path, run_id: str, dest: str | Path) -> Path:
    """Cut run ``run_id`` out of batch recording ``batch`` into its own file ``dest``
    (atomically), with the paths, properties and recording name of a run's file."""
    from .run import coordinates_chunk
    from .streams import APP_ID as RUN_APP_ID
    from .streams import finish_stream, open_stream

    batch, dest = Path(batch), Path(dest)
    info = json.loads(batch_index(batch).read_text())["runs"][run_id]
    run_p, world_p = f"/runs/{run_id}", f"/worlds/{info['scene']}"
    style_p = f"/styles/{info['style']}" if "style" in info else None  # older files: none
    moved = []
    for chunk in rr.chunk.RrdReader(batch).stream():
        ent = chunk.entity_path
        if ent.startswith(f"{run_p}/info/"):
            moved.append(chunk.with_entity_path("/__properties/" + ent[len(run_p) + 6:]))
        elif ent.startswith(f"{run_p}/"):
            moved.append(chunk.with_entity_path(ent[len(run_p):]))
        elif ent.startswith(f"{world_p}/"):
            moved.append(chunk.with_entity_path(ent[len(world_p):]))
        elif style_p and ent.startswith(f"{style_p}/"):
            moved.append(chunk.with_entity_path(ent[len(style_p):]))
    rec = open_stream(dest, run_id, RUN_APP_ID)
    with replacing(dest) as tmp:
        rec.save(tmp)
        rec.send_recording_name(f"{info['label']} {run_id} ({info['outcome']})")
        rec.send_chunks(moved + [coordinates_chunk()])
        finish_stream(rec)
    return dest
