"""The experiment overview recording: every run of an experiment in one ``.rrd`` of a few
large entities, which the viewer loads whole.

``recordings/overview.rrd`` (application id ``purevfh-overview``) draws each distinct world
(runs grouped by the hash of their layout, :func:`world_key`) once, static, under
``/worlds/<hash>/world/`` (bounds, obstacles, the first run's path and goal, as a run's own
recording does, :func:`purevfh.recording.run.log_static`) with every waypoint set its runs
follow (``/worlds/<hash>/waypoint_sets``), and its runs' paths as one static entity per
outcome, ``/worlds/<hash>/runs/<outcome>``: one LineStrips2D batch with a strip per run, in the
outcome's colour (goal green, collision red, timeout orange, stuck purple), each strip labelled
``<run_id> <label>`` (the viewer's hover card shows it with the strip's number). Beside it,
``/worlds/<hash>/run_facts/<outcome>`` holds per strip, in the same order, the run's id, label
and end step (RUN_FIELDS). ``/index`` is a text document with one line per run: its id,
world, outcome, strip number, end step and label, so a run is found by its id. Paths are
sampled every SAMPLE_S of sim time (and at the last step) and simplified to TOLERANCE_M
(:func:`simplify`). The blueprint has one 2D view per world (tabs) and the index.

Why batches: the web viewer loads a recording entity by entity; the seed study's overview with
two entities per run (8,640 runs: path and series, 17,296 entities, 104 MB) had shown 110 of
them after 98 s in headless Chromium on the 2-core VM. One entity per world and outcome is
O(worlds x outcomes) entities (40 in all, 3.4 MB, for the seed study: whole in that viewer at
61-95 s, of which 24-31 s is the viewer's own start-up there); a run's own steps and series stay
in its batch recording (``purevfh replay EXP RUN_ID``).

How it is written: one :class:`OverviewWriter`, in the process that holds the experiment's
lock, collects the runs as their batches finish (a sweep's workers send back each batch's
samples, :func:`lane_samples`, a few KB per run, with its metrics, so nothing is re-simulated
and nothing is read back); runs of earlier sweeps are carried over from the previous file;
runs nobody sampled (an executor whose workers do not record, a worker that failed to) are
simulated with the compiled engine at the end. :meth:`OverviewWriter.close` writes the file
(runs in run-id order within each entity) and replaces it atomically. ``purevfh record EXP
--overview`` writes it afresh the same way.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from purevfh.model.interface import OUTCOMES, SimResult
from purevfh.model.spec import RunSpec
from purevfh.store.atomic import temporary_for
from purevfh.store.recordings import damage

APP_ID = "purevfh-overview"
RECORDING_ID = "overview"
FILE = "overview.rrd"
#: Outcome -> colour of its paths.
OUTCOME_COLORS = {"goal": (60, 170, 80, 255), "collision": (220, 50, 40, 255),
                  "timeout": (240, 150, 30, 255), "stuck": (150, 60, 180, 255),
                  "running": (150, 150, 150, 255)}
#: Sim time between the overview's samples of a run's path [s]: the overview is for seeing
#: the whole study at once; a run's own recording has every step.
SAMPLE_S = 0.25
#: How far a sampled point may lie from the drawn path [m] (:func:`simplify`): the paths' own
#: line radius, so that the simplification is not visible; straight stretches and standstills
#: shrink to a few points (~5x fewer points for the seed study).
TOLERANCE_M = 0.01
#: Line radius of the paths [m]: thin, so that thousands of overlapping runs stay readable.
PATH_RADIUS_M = 0.01
#: The components of a run-facts entity: one value per strip of its runs entity, same order.
RUN_FIELDS = ("run_id", "label", "steps")


def world_key(spec: RunSpec) -> str:
    """The hash (12 hex digits) of a run's world: its layout, as resolved."""
    text = json.dumps(spec.layout, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def runs_entity(key: str, outcome: str) -> str:
    """The entity holding the paths of the runs of world ``key`` that ended in ``outcome``."""
    return f"/worlds/{key}/runs/{outcome}"


def facts_entity(key: str, outcome: str) -> str:
    """The entity holding those runs' ids, labels and end steps (RUN_FIELDS), one per strip:
    beside the strips, not on them, because the viewer's hover card lists a LineStrips2D
    entity's label only while it has no components of other archetypes."""
    return f"/worlds/{key}/run_facts/{outcome}"


def sample_steps(n: int, dt_s: float) -> np.ndarray:
    """The steps of a run of ``n`` steps (0..n-1) the overview samples: every k-th step, k the
    most steps within SAMPLE_S of sim time (5 at dt 0.05 s, 2 at dt 0.1 s), and the last."""
    stride = max(1, int(SAMPLE_S / dt_s + 1e-9))
    return np.unique(np.append(np.arange(0, n, stride), n - 1)).astype(np.int64)


def lane_samples(specs: list[RunSpec], result: SimResult) -> dict:
    """What the overview needs of every lane of a batch result, as flat arrays (small to send
    from a worker): run ids, outcome codes, end steps, and the lanes' sampled world positions
    (float32; :func:`sample_steps`, then :func:`simplify`) concatenated, lane i's at
    ``offsets[i]:offsets[i + 1]``."""
    ks = [sample_steps(int(result.end_step[i]) + 1, float(result.dt_s))
          for i in range(len(specs))]
    offsets = np.concatenate([[0], np.cumsum([len(k) for k in ks])]).astype(np.int64)
    x = np.concatenate([result.traj["x"][i, k] for i, k in enumerate(ks)])
    y = np.concatenate([result.traj["y"][i, k] for i, k in enumerate(ks)])
    xy = np.stack([x, y], axis=1).astype(np.float32)
    keep = simplify(xy, offsets)
    counts = np.add.reduceat(keep, offsets[:-1]) if len(xy) else np.zeros(len(ks), np.int64)
    return {"run_id": [s.run_id for s in specs],
            "outcome": np.asarray(result.outcome[:len(specs)], np.int8),
            "end_step": np.asarray(result.end_step[:len(specs)], np.int64),
            "offsets": np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
            "xy": xy[keep]}


def simplify(xy: np.ndarray, offsets: np.ndarray, tolerance_m: float = TOLERANCE_M
             ) -> np.ndarray:
    """The points of polylines ``xy[offsets[i]:offsets[i + 1]]`` to keep so that every
    dropped point lies within ``tolerance_m`` of its line's simplified polyline
    (Ramer-Douglas-Peucker, Douglas & Peucker 1973): each segment between kept points is
    split at its farthest interior point while that point is farther than the tolerance
    (distance to the segment, clamped at its ends). Vectorised over all lines and all
    segments of one depth at once. Returns a boolean mask over the points; each line keeps
    its first and last point."""
    n = len(xy)
    keep = np.zeros(n, bool)
    starts, ends = offsets[:-1], offsets[1:] - 1
    has = ends >= starts
    keep[starts[has]] = keep[ends[has]] = True
    p = np.asarray(xy, np.float64)
    a, b = starts[ends - starts >= 2], ends[ends - starts >= 2]
    while len(a):
        lengths = b - a - 1
        first = np.cumsum(lengths) - lengths
        seg = np.repeat(np.arange(len(a)), lengths)
        idx = a[seg] + 1 + (np.arange(lengths.sum()) - first[seg])
        d = _segment_distance(p[idx], p[a[seg]], p[b[seg]])
        far = np.maximum.reduceat(d, first)
        pos = np.where(d == far[seg], np.arange(len(d)), len(d))
        m = idx[np.minimum.reduceat(pos, first)]
        split = far > tolerance_m
        a, m, b = a[split], m[split], b[split]
        keep[m] = True
        a, b = np.concatenate([a, m]), np.concatenate([m, b])
        a, b = a[b - a >= 2], b[b - a >= 2]
    return keep


def _segment_distance(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance [m] of points q (n, 2) to segments a-b (n, 2 each), clamped at the ends."""
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.hypot(*(q - a - t[:, None] * ab).T)


@dataclass
class RunPath:
    """One run as the overview draws it: outcome, end step and path in view coordinates."""

    outcome: str
    steps: int
    view: np.ndarray  # (n, 2) float32, world y negated (purevfh.recording.run.to_view)


def strip_text(spec: RunSpec) -> str:
    """A strip's label (the viewer's hover card shows it): run id and run label (its
    parameters: ``purevfh config EXP RUN_ID``)."""
    return f"{spec.run_id} {spec.label}"


@cache
def _strip_type() -> pa.DataType:
    return rr.LineStrips2D([np.zeros((2, 2), np.float32)]).as_component_batches()[0] \
        .as_arrow_array().type


def runs_chunks(key: str, outcome: str, runs: list[tuple[RunSpec, RunPath]]
                ) -> list[rr.chunk.Chunk]:
    """The static chunks of one world's runs with one outcome: its runs entity (one row, a
    strip per run) and its run-facts entity (one row, a value per run and field)."""
    from . import chunks as rc

    n = len(runs)
    lengths = np.array([len(p.view) for _, p in runs], np.int64)
    offsets = pa.array(np.concatenate([[0], np.cumsum(lengths)]).astype(np.int32))
    points = np.concatenate([p.view for _, p in runs]) if n else np.zeros((0, 2), np.float32)
    strips = pa.ListArray.from_arrays(offsets, rc.vectors(points), type=_strip_type())
    style = rc.static_columns(rr.LineStrips2D.from_fields(
        colors=[OUTCOME_COLORS.get(outcome, OUTCOME_COLORS["running"])], radii=PATH_RADIUS_M,
        show_labels=False))
    labels = pa.array([strip_text(s) for s, _ in runs], pa.string())
    cols = style + [rc.column(rr.LineStrips2D.descriptor_strips(), strips, np.array([n])),
                    rc.column(rr.LineStrips2D.descriptor_labels(), labels, np.array([n]))]
    facts = [pa.array([s.run_id for s, _ in runs], pa.string()),
             pa.array([s.label for s, _ in runs], pa.string()),
             pa.array([p.steps for _, p in runs], pa.int64())]
    return [rc.Chunk.from_columns(runs_entity(key, outcome), [], cols),
            rc.Chunk.from_columns(facts_entity(key, outcome), [], [
                rc.column(rr.ComponentDescriptor(f), v, np.array([n]))
                for f, v in zip(RUN_FIELDS, facts, strict=True)])]


def index_text(groups: dict[tuple[str, str], list[tuple[RunSpec, RunPath]]]) -> str:
    """The ``/index`` document: a header and one line per run (sorted by run id) with its
    world, outcome, strip number in its runs entity, end step and label."""
    rows = [(s.run_id, key, outcome, i, p.steps, strip_text(s))
            for (key, outcome), runs in groups.items() for i, (s, p) in enumerate(runs)]
    lines = [f"{len(rows)} runs; strip = the run's instance in /worlds/<world>/runs/<outcome>",
             "run_id  world  outcome  strip  steps  label"]
    lines += [f"{r}  {k}  {o}  {i}  {n}  {t}" for r, k, o, i, n, t in sorted(rows)]
    return "\n".join(lines) + "\n"


class OverviewWriter:
    """Writes ``out_dir/overview.rrd`` for the runs ``specs`` as their data arrive: the runs
    in ``carry`` from the existing file first (runs of earlier sweeps), then :meth:`add` per
    batch; :meth:`close` writes the file and replaces it atomically, :meth:`abort` leaves it
    as it was."""

    def __init__(self, out_dir: str | Path, specs: list[RunSpec], carry=()):
        self.path = Path(out_dir) / FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._specs = {s.run_id: s for s in specs}
        self._runs: dict[str, RunPath] = {}
        self.covered: set[str] = set()
        carry = set(carry) & set(self._specs)
        if carry and self.path.exists() and damage(self.path, deep=False) is None:
            self._carry(carry)  # a truncated overview carries nothing: its runs are re-simulated

    def _carry(self, ids: set[str]) -> None:
        """The paths of runs ``ids`` from the existing file; an unreadable file (or one of an
        earlier format, without runs entities) carries nothing: those runs are simulated
        again at the end."""
        try:
            got = {r: p for r, p in read_paths(self.path).items() if r in ids}
        except Exception:  # noqa: BLE001 - a damaged overview is rebuilt from the runs
            return
        self._runs.update(got)
        self.covered |= set(got)

    def add(self, samples: dict, only: set[str] | None = None) -> None:
        """The runs of one batch's :func:`lane_samples` (those in ``only``, if given)."""
        from .run import to_view

        off = samples["offsets"]
        for j, run_id in enumerate(samples["run_id"]):
            if run_id not in self._specs or (only is not None and run_id not in only):
                continue
            xy = samples["xy"][off[j]:off[j + 1]]
            self._runs[run_id] = RunPath(OUTCOMES[int(samples["outcome"][j])],
                                         int(samples["end_step"][j]),
                                         to_view(xy[:, 0], xy[:, 1]).astype(np.float32))
            self.covered.add(run_id)

    def add_result(self, specs: list[RunSpec], result: SimResult) -> None:
        self.add(lane_samples(specs, result))

    def close(self) -> Path:
        """Write every collected run (worlds, one chunk per world and outcome, the index) to
        a temporary and rename it over the overview."""
        from .streams import open_stream

        groups = group_runs([(self._specs[r], p) for r, p in self._runs.items()])
        tmp = temporary_for(self.path)
        rec = open_stream(self.path, RECORDING_ID, APP_ID)
        try:
            rec.save(tmp, default_blueprint=blueprint(list(self._specs.values())))
            log_worlds(rec, [self._specs[r] for r in self._runs])
            rec.send_chunks([c for (k, o), runs in groups.items()
                             for c in runs_chunks(k, o, runs)])
            rec.log("/index", rr.TextDocument(index_text(groups), media_type="text/plain"),
                    static=True)
            rec.flush()
        finally:
            rec.disconnect()  # writes the footer
        os.replace(tmp, self.path)
        return self.path

    def abort(self) -> None:
        """Leave the existing overview as it was (nothing is written before close)."""
        self._runs.clear()


def group_runs(runs: list[tuple[RunSpec, RunPath]]
               ) -> dict[tuple[str, str], list[tuple[RunSpec, RunPath]]]:
    """(world key, outcome) -> its runs in run-id order, keys sorted."""
    groups: dict[tuple[str, str], list] = {}
    for s, p in sorted(runs, key=lambda sp: sp[0].run_id):
        groups.setdefault((world_key(s), p.outcome), []).append((s, p))
    return dict(sorted(groups.items()))


def log_worlds(rec: rr.RecordingStream, specs: list[RunSpec]) -> None:
    """Each world of ``specs`` once (that of its first run in run-id order), and every
    distinct waypoint set its runs follow as one batch of strips."""
    from .run import log_static, to_view

    by_world: dict[str, list[RunSpec]] = {}
    for s in sorted(specs, key=lambda s: s.run_id):
        by_world.setdefault(world_key(s), []).append(s)
    for key, runs in by_world.items():
        log_static(rec, f"/worlds/{key}", runs[0])
        sets = {json.dumps(s.waypoints): s.params.get("scenario.path", "") for s in runs}
        wps = [np.asarray(json.loads(w), np.float64) for w in sets]
        rec.log(f"/worlds/{key}/waypoint_sets", rr.LineStrips2D(
            [to_view(w[:, 0], w[:, 1]) for w in wps], colors=(120, 120, 120, 255), radii=0.02,
            labels=[f"path {n}" for n in sets.values()], show_labels=False), static=True)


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
    """One 2D view per world (its static world and its runs' paths, tabs when there are
    several) and the run index as the last tab."""
    by_world: dict[str, list[RunSpec]] = {}
    for s in specs:
        by_world.setdefault(world_key(s), []).append(s)
    views = []
    for key, runs in sorted(by_world.items()):
        name = runs[0].params.get("scenario.layout", "") or key
        views.append(rrb.Spatial2DView(name=f"world {name} {key[:6]} ({len(runs)} runs)",
                                       origin="/", contents=[f"+ /worlds/{key}/**"]))
    views.append(rrb.TextDocumentView(name="runs index", origin="/index"))
    return rrb.Blueprint(rrb.Tabs(*views), collapse_panels=False)


def read_batches(path: str | Path) -> dict[tuple[str, str], dict]:
    """(world key, outcome) -> its runs entity's strips (a list of point lists as one Arrow
    array) and its run-facts entity's RUN_FIELDS (Python lists), from an overview file;
    pairs missing either entity (an earlier format, a damaged file) are left out."""
    found: dict[tuple[str, str], dict] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        parts = chunk.entity_path.split("/")
        if not (len(parts) == 5 and parts[1] == "worlds" and chunk.is_static
                and parts[3] in ("runs", "run_facts")):
            continue
        rb = chunk.to_record_batch()
        last = rb.num_rows - 1
        cell = found.setdefault((parts[2], parts[4]), {})
        if parts[3] == "runs":
            cell["strips"] = rb.column("LineStrips2D:strips")[last].values
        else:
            cell.update({f: rb.column(f)[last].as_py() for f in RUN_FIELDS})
    return {k: v for k, v in found.items() if "strips" in v and "run_id" in v}


def read_paths(path: str | Path) -> dict[str, RunPath]:
    """run id -> its outcome, end step and path (view coordinates) from an overview file."""
    out: dict[str, RunPath] = {}
    for (_, outcome), b in read_batches(path).items():
        strips = b["strips"]
        pts = strips.flatten().flatten().to_numpy(zero_copy_only=False).reshape(-1, 2)
        bounds = strips.offsets.to_numpy()
        for i, r in enumerate(b["run_id"]):
            out[r] = RunPath(outcome, int(b["steps"][i]),
                             pts[bounds[i]:bounds[i + 1]].astype(np.float32))
    return out


def read_overview(path: str | Path) -> pd.DataFrame:
    """One row per run of an overview recording: run_id, label, outcome, world, steps, the
    strip number in its runs entity and the number of path points (tests, checks)."""
    rows = []
    for (key, outcome), b in read_batches(path).items():
        lengths = np.diff(b["strips"].offsets.to_numpy())
        for i, r in enumerate(b["run_id"]):
            rows.append({"run_id": r, "label": b["label"][i], "outcome": outcome, "world": key,
                         "steps": b["steps"][i], "strip": i, "points": int(lengths[i])})
    return pd.DataFrame(rows)
