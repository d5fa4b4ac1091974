"""The experiment overview recording: every run of an experiment in one ``.rrd``.

``recordings/overview.rrd`` (application id ``purevfh-overview``) holds, per run, under
``/runs/<run_id>/``: ``trajectory``, one static entity with the path as a line strip in the
outcome's colour (goal green, collision red, timeout orange, stuck purple), labelled
``<label>: <outcome>``, and the run's facts as one JSON value ``info`` (run_id, label, outcome,
world, steps); and ``plots``, its cross-track error, speed and clearance as one Scalars entity
with the three values per step (one plot each; step timeline). Trajectory and series are
sampled every SAMPLE_S of sim time (and at the last step): the overview is for the whole study
at a glance, a run's own recording has every step. Each distinct world (runs grouped by the
hash of their layout) is logged once, static, under ``/worlds/<hash>/``, and the blueprint
shows one 2D view per world with that world and its runs' trajectories, plus the three series
of every run. World y is negated like every recording (:func:`purevfh.recording.run.to_view`).

Few components per run on purpose: the footer Rerun 0.41 writes indexes every (entity,
component) pair, and a file with ~110,000 of them (8,640 runs with twelve components each) has
a footer its own reader rejects ("TooManyTables"); five per run stay well under that.

How it is written: one :class:`OverviewWriter`, in the process that holds the experiment's
lock, streams the runs in as their batches finish. A sweep's workers send back each batch's
samples (:func:`lane_samples`, a few KB per run) with its metrics, so nothing is re-simulated
and nothing is read back; runs of earlier sweeps are carried over from the previous file;
runs nobody sampled (an executor whose workers do not record, a worker that failed to) are
simulated with the compiled engine at the end. The file is replaced atomically when the writer
closes. ``purevfh record EXP --overview`` writes it afresh the same way.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import rerun as rr
import rerun.blueprint as rrb

from purevfh.model.interface import OUTCOMES, SimResult
from purevfh.model.spec import RunSpec
from purevfh.store.atomic import temporary_for
from purevfh.store.recordings import damage

APP_ID = "purevfh-overview"
RECORDING_ID = "overview"
FILE = "overview.rrd"
#: Outcome -> colour of its trajectories.
OUTCOME_COLORS = {"goal": (60, 170, 80, 255), "collision": (220, 50, 40, 255),
                  "timeout": (240, 150, 30, 255), "stuck": (150, 60, 180, 255),
                  "running": (150, 150, 150, 255)}
#: The per-run time series of the overview (a subset of the single-run recording's).
SERIES = (("cte", "cross-track error [m]"), ("v", "v [m/s]"), ("clearance", "clearance [m]"))
#: Sim time between the overview's samples of a run (trajectory points and series) [s]: the
#: overview is for seeing the whole study at once; a run's own recording has every step.
SAMPLE_S = 0.25


def world_key(spec: RunSpec) -> str:
    """The hash (12 hex digits) of a run's world: its layout, as resolved."""
    text = json.dumps(spec.layout, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def sample_steps(n: int, dt_s: float) -> np.ndarray:
    """The steps of a run of ``n`` steps (0..n-1) the overview samples: every k-th step, k the
    most steps within SAMPLE_S of sim time (5 at dt 0.05 s, 2 at dt 0.1 s), and the last."""
    stride = max(1, int(SAMPLE_S / dt_s + 1e-9))
    return np.unique(np.append(np.arange(0, n, stride), n - 1)).astype(np.int64)


def lane_samples(specs: list[RunSpec], result: SimResult) -> dict:
    """What the overview needs of every lane of a batch result, as flat arrays (small to send
    from a worker): run ids, outcome codes, end steps, and per lane its sampled steps, world
    positions (float32) and series values (SERIES order), concatenated with ``offsets``."""
    ks = [sample_steps(int(result.end_step[i]) + 1, float(result.dt_s))
          for i in range(len(specs))]
    offsets = np.concatenate([[0], np.cumsum([len(k) for k in ks])]).astype(np.int64)
    x = np.concatenate([result.traj["x"][i, k] for i, k in enumerate(ks)])
    y = np.concatenate([result.traj["y"][i, k] for i, k in enumerate(ks)])
    vals = np.stack([np.concatenate([result.traj[key][i, k] for i, k in enumerate(ks)])
                     for key, _ in SERIES], axis=1)
    return {"run_id": [s.run_id for s in specs], "outcome": np.asarray(result.outcome[:len(specs)],
                                                                        np.int8),
            "end_step": np.asarray(result.end_step[:len(specs)], np.int64),
            "offsets": offsets, "steps": np.concatenate(ks),
            "xy": np.stack([x, y], axis=1).astype(np.float32), "vals": vals.astype(np.float64)}


@cache
def _outcome_columns(outcome: str) -> list:
    from . import chunks as rc

    color = OUTCOME_COLORS.get(outcome, OUTCOME_COLORS["running"])
    return rc.static_columns(rr.LineStrips2D.from_fields(colors=[color], radii=0.01))


@cache
def _strip_type():
    return rr.LineStrips2D([np.zeros((2, 2), np.float32)]).as_component_batches()[0] \
        .as_arrow_array().type


def _run_chunks(spec: RunSpec, outcome: str, end_step: int, steps: np.ndarray, xy: np.ndarray,
                vals: np.ndarray) -> list:
    """One run's two chunks: ``trajectory`` (static) and ``plots`` (its sampled steps)."""
    import pyarrow as pa

    from . import chunks as rc
    from .run import to_view

    p = f"/runs/{spec.run_id}"
    view = to_view(xy[:, 0], xy[:, 1]).astype(np.float32)
    strip = pa.ListArray.from_arrays(pa.array([0, len(view)], pa.int32()), rc.vectors(view),
                                     type=_strip_type())
    info = json.dumps({"run_id": spec.run_id, "label": spec.label, "outcome": outcome,
                       "world": world_key(spec), "steps": int(end_step)})
    cols = _outcome_columns(outcome) + [
        rc.column(rr.LineStrips2D.descriptor_strips(), strip, 1),
        rc.column(rr.LineStrips2D.descriptor_labels(), pa.array([f"{spec.label}: {outcome}"]),
                  1)] + rc.value_columns(info=info)
    return [rc.Chunk.from_columns(f"{p}/trajectory", [], cols),
            rc.temporal(f"{p}/plots", steps, [rc.column(
                rr.Scalars.descriptor_scalars(), rc.floats(vals.reshape(-1)), len(SERIES))])]


class OverviewWriter:
    """Writes ``out_dir/overview.rrd`` for the runs ``specs`` as their data arrive: the runs
    in ``carry`` from the existing file first (runs of earlier sweeps), then :meth:`add` per
    batch; :meth:`close` replaces the file atomically, :meth:`abort` leaves it as it was."""

    def __init__(self, out_dir: str | Path, specs: list[RunSpec], carry=()):
        self.path = Path(out_dir) / FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = temporary_for(self.path)
        self._specs = {s.run_id: s for s in specs}
        self._worlds: set[str] = set()
        self.covered: set[str] = set()
        from .streams import open_stream

        self._rec = open_stream(self.path, RECORDING_ID, APP_ID)
        self._rec.save(self._tmp, default_blueprint=blueprint(specs))
        carry = set(carry)
        if carry and self.path.exists() and damage(self.path, deep=False) is None:
            self._carry(carry)  # a truncated overview carries nothing: its runs are re-simulated

    def _carry(self, ids: set[str]) -> None:
        """Send the chunks of runs ``ids`` (and of the worlds) from the existing file; an
        unreadable file carries nothing (its runs are simulated again at the end)."""
        runs: dict[str, list] = {}
        got, worlds = set(), []
        try:
            for chunk in rr.chunk.RrdReader(self.path).stream():
                parts = chunk.entity_path.split("/")
                if len(parts) == 4 and parts[1] == "runs" and parts[2] in ids and (
                        parts[3] in ("trajectory", "plots")):
                    runs.setdefault(parts[2], []).append(chunk)
                    if parts[3] == "trajectory" and "info" in chunk.to_record_batch().schema.names:
                        got.add(parts[2])  # this format's run (an older file's is rebuilt)
                elif len(parts) > 3 and parts[1] == "worlds":
                    worlds.append(chunk)
                    self._worlds.add(parts[2])
        except Exception:  # noqa: BLE001 - a damaged overview is rebuilt from the runs
            self._worlds.clear()
            return
        self._rec.send_chunks(worlds + [c for r in got for c in runs[r]])
        self.covered |= got

    def add(self, samples: dict, only: set[str] | None = None) -> None:
        """The runs of one batch's :func:`lane_samples` (those in ``only``, if given)."""
        from .run import log_static

        chunks = []
        off = samples["offsets"]
        for j, run_id in enumerate(samples["run_id"]):
            spec = self._specs.get(run_id)
            if spec is None or (only is not None and run_id not in only):
                continue
            key = world_key(spec)
            if key not in self._worlds:
                log_static(self._rec, f"/worlds/{key}", spec)
                self._worlds.add(key)
            a, b = off[j], off[j + 1]
            chunks += _run_chunks(spec, OUTCOMES[int(samples["outcome"][j])],
                                  int(samples["end_step"][j]), samples["steps"][a:b],
                                  samples["xy"][a:b], samples["vals"][a:b])
            self.covered.add(run_id)
        self._rec.send_chunks(chunks)

    def add_result(self, specs: list[RunSpec], result: SimResult) -> None:
        self.add(lane_samples(specs, result))

    def close(self) -> Path:
        self._rec.flush()
        self._rec.disconnect()  # writes the footer
        os.replace(self._tmp, self.path)
        return self.path

    def abort(self) -> None:
        self._rec.disconnect()
        self._tmp.unlink(missing_ok=True)


def fill(writer: OverviewWriter, specs: list[RunSpec]) -> None:
    """Simulate the runs of ``specs`` the writer has not had (compiled engine, no capture, in
    batches) and add them."""
    from purevfh.engine.batching import group_into_batches, make_batch
    from purevfh.engine.dispatch import simulate

    for group in group_into_batches([s for s in specs if s.run_id not in writer.covered], 256):
        writer.add_result(group, simulate(make_batch(group)))


def record_overview(specs: list[RunSpec], out_dir: str | Path) -> Path:
    """``purevfh record EXP --overview``: the overview of ``specs`` written afresh, every run
    simulated with the default engine in batches."""
    writer = OverviewWriter(out_dir, specs)
    try:
        fill(writer, specs)
    except BaseException:
        writer.abort()
        raise
    return writer.close()


def blueprint(specs: list[RunSpec]) -> rrb.Blueprint:
    """One 2D view per world (its static world and its runs' trajectories) and one
    time-series view per series with every run (contents listed per run: wildcards below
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
    from .run import series_views

    series = series_views(SERIES, [f"/runs/{s.run_id}/plots" for s in specs])
    worlds = views[0] if len(views) == 1 else rrb.Tabs(*views)
    return rrb.Blueprint(rrb.Horizontal(worlds, rrb.Vertical(*series), column_shares=[3, 2]),
                         collapse_panels=False)


def read_overview(path: str | Path) -> pd.DataFrame:
    """One row per run of an overview recording: run_id, label, outcome, world, steps and the
    number of trajectory points (tests, checks)."""
    rows: dict[str, dict] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        ent = chunk.entity_path
        if not (ent.startswith("/runs/") and ent.endswith("/trajectory") and chunk.is_static):
            continue
        rb = chunk.to_record_batch()
        last = rb.num_rows - 1
        row = json.loads(rb.column("info")[last].as_py()[0])
        row["points"] = len(rb.column("LineStrips2D:strips")[last].as_py()[0])
        rows[row["run_id"]] = row
    return pd.DataFrame(list(rows.values()))
