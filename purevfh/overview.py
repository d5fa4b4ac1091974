"""The experiment overview recording: every run of an experiment in one ``.rrd``.

``recordings/overview.rrd`` (application id ``purevfh-overview``) holds, per run, under
``/runs/<run_id>/``: the trajectory as one static line strip coloured by outcome (goal green,
collision red, timeout orange, stuck purple), the end pose as a point labelled with the outcome,
the run's label, outcome and world as static ``info`` values, and its cross-track error, speed
and clearance as time series (``plots/{cte,v,clearance}``, step timeline). Each distinct world
(runs grouped by the hash of their layout) is logged once, static, under ``/worlds/<hash>/``,
and the blueprint shows one 2D view per world with that world and its runs' trajectories, plus
the three series of every run. World y is negated like every recording
(:func:`purevfh.recording.to_view`).

How it is written: the process that simulated a batch writes its part (:func:`write_part`,
``recordings/overview-parts/<batch>.rrd``: the batch's runs and worlds) from the batch's own
result, so nothing is re-simulated; :func:`assemble` merges every part and the blueprint into
``overview.rrd`` with ``rerun rrd merge`` (records are keyed by entity path, so a part written
again by a resumed or forced sweep replaces its runs' data with the same values), atomically,
by the process holding the experiment's lock. ``purevfh record EXP --overview`` re-simulates the
experiment's runs with the compiled engine (no capture) to write the parts first.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from .errors import StoreError
from .grid import RunSpec
from .interface import OUTCOMES, SimResult

APP_ID = "purevfh-overview"
RECORDING_ID = "overview"
FILE = "overview.rrd"
PARTS_DIR = "overview-parts"
#: Outcome -> colour of its trajectories.
OUTCOME_COLORS = {"goal": (60, 170, 80, 255), "collision": (220, 50, 40, 255),
                  "timeout": (240, 150, 30, 255), "stuck": (150, 60, 180, 255),
                  "running": (150, 150, 150, 255)}
#: The per-run time series of the overview (a subset of the single-run recording's).
SERIES = (("cte", "cross-track error [m]"), ("v", "v [m/s]"), ("clearance", "clearance [m]"))


def world_key(spec: RunSpec) -> str:
    """The hash (12 hex digits) of a run's world: its layout, as resolved."""
    text = json.dumps(spec.layout, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def part_name(specs: list[RunSpec]) -> str:
    """The part file of a batch: a hash of its run ids (the same batch -> the same file)."""
    return hashlib.sha256(",".join(s.run_id for s in specs).encode()).hexdigest()[:16] + ".rrd"


def _stream() -> rr.RecordingStream:
    from .recording import reap_streams

    reap_streams()
    return rr.RecordingStream(APP_ID, recording_id=RECORDING_ID)


def _log_runs(rec: rr.RecordingStream, specs: list[RunSpec], result: SimResult) -> None:
    from .recording import _log_static, to_view

    worlds = {}
    for s in specs:
        worlds.setdefault(world_key(s), s)
    for key, s in worlds.items():
        _log_static(rec, f"/worlds/{key}", s)
    for i, s in enumerate(specs):
        n = int(result.end_step[i]) + 1
        outcome = OUTCOMES[int(result.outcome[i])]
        color = OUTCOME_COLORS.get(outcome, OUTCOME_COLORS["running"])
        p = f"/runs/{s.run_id}"
        xy = to_view(result.traj["x"][i, :n], result.traj["y"][i, :n]).astype(np.float32)
        rec.log(f"{p}/trajectory", rr.LineStrips2D([xy], colors=[color], radii=0.01),
                static=True)
        rec.log(f"{p}/end", rr.Points2D(xy[-1:], colors=[color], radii=0.05,
                                        labels=[f"{s.label}: {outcome}"]), static=True)
        rec.log(f"{p}/info", rr.AnyValues(run_id=s.run_id, label=s.label, outcome=outcome,
                                          world=world_key(s), steps=n - 1), static=True)
        idx = [rr.TimeColumn("step", sequence=np.arange(n, dtype=np.int64))]
        for key, _ in SERIES:
            rec.send_columns(f"{p}/plots/{key}", indexes=idx,
                             columns=rr.Scalars.columns(scalars=result.traj[key][i, :n]))


def write_part(specs: list[RunSpec], result: SimResult, out_dir: str | Path) -> Path:
    """The overview part of one batch (every lane of ``result``), atomically into
    ``out_dir/overview-parts/``; what a sweep worker writes after its batch."""
    parts = Path(out_dir) / PARTS_DIR
    parts.mkdir(parents=True, exist_ok=True)
    path = parts / part_name(specs)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    rec = _stream()
    rec.save(tmp)
    _log_runs(rec, specs, result)
    rec.flush()
    rec.disconnect()
    os.replace(tmp, path)
    ids = path.with_suffix(".ids")  # the part's run ids, so coverage needs no .rrd reading
    tmp_ids = ids.with_name(f".{ids.name}.{os.getpid()}.tmp")
    tmp_ids.write_text(json.dumps([s.run_id for s in specs]))
    os.replace(tmp_ids, ids)
    return path


def covered(out_dir: str | Path) -> set[str]:
    """Run ids that have an overview part in ``out_dir``."""
    out: set[str] = set()
    for f in (Path(out_dir) / PARTS_DIR).glob("*.ids"):
        if f.with_suffix(".rrd").exists():
            out.update(json.loads(f.read_text()))
    return out


def blueprint(specs: list[RunSpec]) -> rrb.Blueprint:
    """One 2D view per world (its static world and its runs' trajectories and end points) and
    one time-series view per series with every run (contents listed per run: wildcards below
    ``/runs`` match nothing in the 0.41 viewer)."""
    by_world: dict[str, list[RunSpec]] = {}
    for s in specs:
        by_world.setdefault(world_key(s), []).append(s)
    views = []
    for key, runs in by_world.items():
        contents = [f"+ /worlds/{key}/**"] + [f"+ /runs/{s.run_id}/{e}" for s in runs
                                              for e in ("trajectory", "end")]
        name = runs[0].params.get("scenario.layout", "") or key
        views.append(rrb.Spatial2DView(name=f"world {name} {key[:6]} ({len(runs)} runs)",
                                       origin="/", contents=contents))
    series = [rrb.TimeSeriesView(name=title, origin="/", contents=[
        f"+ /runs/{s.run_id}/plots/{k}" for s in specs]) for k, title in SERIES]
    worlds = views[0] if len(views) == 1 else rrb.Tabs(*views)
    return rrb.Blueprint(rrb.Horizontal(worlds, rrb.Vertical(*series), column_shares=[3, 2]),
                         collapse_panels=False)


def assemble(specs: list[RunSpec], out_dir: str | Path) -> Path:
    """Merge the parts of ``specs``' batches that exist in ``out_dir/overview-parts`` and the
    blueprint of ``specs`` into ``out_dir/overview.rrd`` (temporary file, then rename); the
    caller holds the experiment's lock. StoreError when no part exists or the merge fails."""
    from .viewer import rerun_binary

    out_dir = Path(out_dir)
    parts = sorted((out_dir / PARTS_DIR).glob("*.rrd"))
    if not parts:
        raise StoreError(f"{out_dir / PARTS_DIR}: no overview parts to assemble")
    path = out_dir / FILE
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    bp_path = out_dir / PARTS_DIR / f".overview.{os.getpid()}.rbl"
    blueprint(specs).save(APP_ID, bp_path)
    try:
        run = subprocess.run([rerun_binary(), "rrd", "merge", *map(str, parts), str(bp_path),
                              "-o", str(tmp)], capture_output=True, text=True, timeout=600)
        if run.returncode != 0:
            last = (run.stderr.strip().splitlines() or ["exit code " + str(run.returncode)])[-1]
            raise StoreError(f"{path}: rerun rrd merge failed: {last}")
        os.replace(tmp, path)
    finally:
        bp_path.unlink(missing_ok=True)
        if tmp.exists():
            tmp.unlink()
    return path


def record_overview(specs: list[RunSpec], out_dir: str | Path) -> Path:
    """The overview of ``specs``: the runs without a part are simulated with the default
    engine in batches and their parts written (``purevfh record EXP --overview`` and what a
    sweep's workers left out), then everything is assembled."""
    from .batch import group_into_batches, make_batch
    from .engine import simulate

    have = covered(out_dir)
    for group in group_into_batches([s for s in specs if s.run_id not in have], 256):
        write_part(group, simulate(make_batch(group)), out_dir)
    return assemble(specs, out_dir)


def read_overview(path: str | Path) -> pd.DataFrame:
    """One row per run of an overview recording: run_id, label, outcome, world, steps and the
    number of trajectory points (tests, checks)."""
    rows: dict[str, dict] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        ent = chunk.entity_path
        if not ent.startswith("/runs/") or not chunk.is_static:
            continue
        run_id, leaf = ent.split("/")[2], ent.split("/", 3)[3]
        rb = chunk.to_record_batch()
        row = rows.setdefault(run_id, {"run_id": run_id})
        for c in rb.schema.names:
            if leaf == "info" and not c.startswith("rerun."):
                row[c.split(":")[-1]] = rb.column(c)[rb.num_rows - 1].as_py()[0]
            if leaf == "trajectory" and c.endswith("LineStrips2D:strips"):
                row["points"] = len(rb.column(c)[rb.num_rows - 1].as_py()[0])
    return pd.DataFrame(list(rows.values()))
