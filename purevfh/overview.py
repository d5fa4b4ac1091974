"""The experiment overview recording: every run of an experiment in one ``.rrd``.

``recordings/overview.rrd`` (application id ``purevfh-overview``) holds, per run, under
``/runs/<run_id>/``: ``trajectory``, one static entity with the path as a line strip and the
end pose as a point labelled with the outcome, both coloured by outcome (goal green, collision
red, timeout orange, stuck purple), and the run's facts as plain values (run_id, label, outcome,
world, steps); and its cross-track error, speed and clearance as time series (``plots``: one
Scalars entity with the three values per step, one plot each; step timeline). Trajectory and
series are sampled every SAMPLE_S of sim time (and at the last step): the overview is for the
whole study at a glance, a run's own recording has every step. Each distinct world (runs
grouped by the hash of their layout) is logged once, static, under ``/worlds/<hash>/``, and the
blueprint shows one 2D view per world with that world and its runs' trajectories, plus the
three series of every run.
World y is negated like every recording (:func:`purevfh.recording.to_view`).

How it is written: the process that simulated a batch writes its part (:func:`write_part`,
``recordings/overview-parts/<batch>.rrd``: the batch's runs and worlds) from the batch's own
result, so nothing is re-simulated; :func:`assemble` streams every part's chunks and the
blueprint into ``overview.rrd`` (a part written again by a resumed or forced sweep replaces its
file, so its runs' data are there once), atomically, by the process holding the experiment's
lock. ``purevfh record EXP --overview`` re-simulates the
experiment's runs with the compiled engine (no capture) to write the parts first.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache, lru_cache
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


#: Sim time between the overview's samples of a run (trajectory points and series) [s]: the
#: overview is for seeing the whole study at once; a run's own recording has every step.
SAMPLE_S = 0.25


def sample_steps(n: int, dt_s: float) -> np.ndarray:
    """The steps of a run of ``n`` steps (0..n-1) the overview samples: every k-th step, k the
    most steps within SAMPLE_S of sim time (5 at dt 0.05 s, 2 at dt 0.1 s), and the last."""
    stride = max(1, int(SAMPLE_S / dt_s + 1e-9))
    return np.unique(np.append(np.arange(0, n, stride), n - 1)).astype(np.int64)


@cache
def _outcome_columns(outcome: str) -> list:
    from . import rrd_chunks as rc

    color = OUTCOME_COLORS.get(outcome, OUTCOME_COLORS["running"])
    return (rc.static_columns(rr.LineStrips2D.from_fields(colors=[color], radii=0.01))
            + rc.static_columns(rr.Points2D.from_fields(colors=[color], radii=0.05)))


@lru_cache(maxsize=1)
def _strip_type():
    return rr.LineStrips2D([np.zeros((2, 2), np.float32)]).as_component_batches()[0] \
        .as_arrow_array().type


def run_chunks(spec: RunSpec, result: SimResult, i: int) -> list:
    """Lane ``i``'s chunks: ``/runs/<id>/trajectory`` (static: the sampled path as a line
    strip and the end pose as a labelled point, both in the outcome's colour, and the run's
    facts as plain values: run_id, label, outcome, world, steps) and the sampled series."""
    import pyarrow as pa

    from . import rrd_chunks as rc
    from .recording import to_view

    n = int(result.end_step[i]) + 1
    outcome = OUTCOMES[int(result.outcome[i])]
    ks = sample_steps(n, float(result.dt_s))
    p = f"/runs/{spec.run_id}"
    xy = to_view(result.traj["x"][i, ks], result.traj["y"][i, ks]).astype(np.float32)
    strip = pa.ListArray.from_arrays(pa.array([0, len(ks)], pa.int32()), rc.vectors(xy),
                                     type=_strip_type())
    cols = _outcome_columns(outcome) + [
        rc.column(rr.LineStrips2D.descriptor_strips(), strip, 1),
        rc.column(rr.Points2D.descriptor_positions(), rc.vectors(xy[-1:]), 1),
        rc.column(rr.Points2D.descriptor_labels(), pa.array([f"{spec.label}: {outcome}"]), 1)]
    cols += rc.value_columns(run_id=spec.run_id, label=spec.label, outcome=outcome,
                             world=world_key(spec), steps=n - 1)
    out = [rc.Chunk.from_columns(f"{p}/trajectory", [], cols)]
    vals = np.stack([result.traj[key][i, ks] for key, _ in SERIES], axis=1).reshape(-1)
    out.append(rc.temporal(f"{p}/plots", ks, [
        rc.column(rr.Scalars.descriptor_scalars(), rc.floats(vals), len(SERIES))]))
    return out


def _log_runs(rec: rr.RecordingStream, specs: list[RunSpec], result: SimResult) -> None:
    from .recording import _log_static

    worlds = {}
    for s in specs:
        worlds.setdefault(world_key(s), s)
    for key, s in worlds.items():
        _log_static(rec, f"/worlds/{key}", s)
    rec.send_chunks([c for i, s in enumerate(specs) for c in run_chunks(s, result, i)])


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
        contents = [f"+ /worlds/{key}/**"] + [f"+ /runs/{s.run_id}/trajectory" for s in runs]
        name = runs[0].params.get("scenario.layout", "") or key
        views.append(rrb.Spatial2DView(name=f"world {name} {key[:6]} ({len(runs)} runs)",
                                       origin="/", contents=contents))
    from .recording import series_views

    series = series_views(SERIES, [f"/runs/{s.run_id}/plots" for s in specs])
    worlds = views[0] if len(views) == 1 else rrb.Tabs(*views)
    return rrb.Blueprint(rrb.Horizontal(worlds, rrb.Vertical(*series), column_shares=[3, 2]),
                         collapse_panels=False)


def assemble(specs: list[RunSpec], out_dir: str | Path) -> Path:
    """Stream the chunks of every part in ``out_dir/overview-parts`` into one recording with
    the blueprint of ``specs``, ``out_dir/overview.rrd`` (temporary file, then rename); the
    caller holds the experiment's lock. Chunks pass through as they are: ``rerun rrd merge``
    also compacts them and took 6.3 s instead of ~2 s for the seed study's parts. A run in two
    parts (a batch re-run with other batch sizes) is there twice with the same values; static
    data of the later part wins. StoreError when no part exists or one cannot be read."""
    out_dir = Path(out_dir)
    parts = sorted((out_dir / PARTS_DIR).glob("*.rrd"))
    if not parts:
        raise StoreError(f"{out_dir / PARTS_DIR}: no overview parts to assemble")
    path = out_dir / FILE
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    rec = _stream()
    try:
        rec.save(tmp, default_blueprint=blueprint(specs))
        for part in parts:
            try:
                chunks = [c for c in rr.chunk.RrdReader(part).stream()
                          if not c.entity_path.startswith("/__properties")]
            except Exception as e:  # noqa: BLE001 - a damaged part: one line, nothing replaced
                raise StoreError(f"{part}: cannot read this overview part "
                                 f"({str(e).splitlines()[0] if str(e) else type(e).__name__});"
                                 f" delete it and run `purevfh record EXP --overview`"
                                 ) from None
            rec.send_chunks(chunks)
        rec.flush()
        rec.disconnect()  # writes the footer
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            rec.disconnect()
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
        if leaf != "trajectory":
            continue
        for c in rb.schema.names:
            if ":" not in c and not c.startswith("rerun."):  # the run's facts
                row[c] = rb.column(c)[rb.num_rows - 1].as_py()[0]
            if c.endswith("LineStrips2D:strips"):
                row["points"] = len(rb.column(c)[rb.num_rows - 1].as_py()[0])
    return pd.DataFrame(list(rows.values()))
