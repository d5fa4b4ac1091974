"""A run's Rerun recording: what it holds, built as chunks from a simulated run's arrays.

A run's own ``.rrd`` file is written through its own explicit ``rr.RecordingStream("purevfh",
recording_id=run_id)`` (never the global stream, so recording works the same inside worker
processes); a sweep's workers put the same entities of many runs into one batch recording
(:mod:`purevfh.recording.batch`), from which ``replay`` cuts a run's file. A recording holds:

* static: the world (boundary, circles as discs, rotated rectangles and wall segments as line
  strips), the reference path, waypoints and the goal circle; the run's parameters, waypoints,
  layout and outcome as the recording property ``config``; how coordinates are stored.
* per step, on the ``step`` timeline (sequence; t = step x dt_s), built as chunks straight from
  the per-step arrays (:mod:`purevfh.recording.chunks`; no log call per step): the robot's frame
  (pose, and its four signals), the trajectory so far, range hits and rays, movers, the
  lookahead point, target and steering arrows, the candidate valley and the smoothed polar
  histogram (full detail: every ``scan_stride`` steps).
* events (text log): start, waypoint reached, recovery started/ended and the final outcome
  (goal | collision | timeout | stuck) at the last step.

Entity paths (``P`` = ``""`` for a single run, ``/runs/<run_id>`` in a comparison recording)::

    P/world/...            2D world view
    P/vfh/{histogram,valley,threshold}   bar charts over the robot-frame sector angle [deg]
    P/world/robot/frame    the pose (transform: translation and a rotation about z) and four
                           Scalars values per step: cte, v, omega, clearance (one plot each;
                           progress and heading error: trajectory files); at full detail also
                           the guidance arrows (lookahead, target, steer) of the step
    P/world/robot/frame/heading   the heading arrow (static, moved by the frame)
    P/events               text log

**World y up.** Rerun's 2D view is y-down, so every world coordinate is logged with its y
negated (:func:`to_view`): ``view = (x, -y)``. Nothing else is transformed; readers that want
world coordinates negate y back (see :func:`read_recording`).

**BarChart columns.** ``rr.BarChart.columns`` rejects 2-D input in 0.41 and a batch of
``TensorData`` raises, so :func:`_tensor_column` builds the Arrow ``TensorData`` struct array for
all steps directly (one zero-copy buffer) and sends it as an ``rr.ComponentColumn``: ~1 ms for
800 steps x 180 sectors instead of ~0.6 s for 800 row-wise ``rec.log`` calls.

**Comparison.** :func:`record_comparison` re-records several runs into one stream (application
id ``purevfh-compare``, so its blueprint does not replace the single-run one) under
``/runs/<run_id>/...``: one world view per run side by side, plus, when the runs share a world,
an overlay view with every robot in that world, and shared time-series views.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from purevfh.model.errors import (
    StoreError,  # noqa: F401 - re-exported
)
from purevfh.model.interface import OUTCOMES, SimResult
from purevfh.model.spec import RunSpec
from purevfh.sim.simulate import beam_angles
from purevfh.sim.world import parse_layout
from purevfh.store.atomic import replacing
from purevfh.store.experiment import Experiment, open_experiment  # noqa: F401 - re-exported

from . import chunks as rc
from .detail import DETAILS, check_detail  # noqa: F401 - re-exported
from .streams import APP_ID, RecordStats, finish_stream, open_stream
from .viewer import rerun_binary  # noqa: E402,F401 - the viewer binary, re-exported

COMPARE_APP_ID = "purevfh-compare"


FOOTPRINT_POINTS = 33


#: Bytes per step that full detail spends on scans, histograms and valley edges (see
#: :func:`scan_stride`): 40 B of a full recording's ~150 B per step (README).
SCAN_BUDGET_B = 40


GREY = (150, 150, 150, 255)


OBSTACLE = (200, 90, 60, 255)


ROBOT = (40, 120, 230, 255)


PALETTE = [(40, 120, 230, 255), (230, 120, 40, 255), (60, 170, 80, 255), (170, 60, 170, 255),
           (200, 60, 60, 255), (40, 170, 170, 255)]


def to_view(x, y) -> np.ndarray:
    """World (x, y) -> viewer coordinates (x, -y): the one place the y axis is flipped."""
    return np.stack([np.asarray(x, dtype=np.float64), -np.asarray(y, dtype=np.float64)], axis=-1)


_TENSOR_TYPE: pa.DataType | None = None


def _tensor_type() -> pa.DataType:
    global _TENSOR_TYPE
    if _TENSOR_TYPE is None:
        from rerun import encodings

        one = rr.components.TensorDataBatch(encodings.TensorData(array=np.zeros(2, np.float32)))
        _TENSOR_TYPE = one.as_arrow_array().type
    return _TENSOR_TYPE


def _tensor_column(rows: np.ndarray) -> pa.Array:
    """(T, S) float32 -> Arrow array of T one-dimensional TensorData values (BarChart values)."""
    rows = np.ascontiguousarray(rows, dtype=np.float32)
    t, s = rows.shape
    ty = _tensor_type()
    shape = pa.ListArray.from_arrays(pa.array(np.arange(t + 1, dtype=np.int32)),
                                     pa.array(np.full(t, s, np.uint64)),
                                     type=ty.field("shape").type)
    names = pa.nulls(t, type=ty.field("names").type)
    union = ty.field("buffer").type
    f32 = 0
    children = []
    for i in range(union.num_fields):
        f = union.field(i)
        if f.name == "F32":
            f32 = i
            children.append(pa.ListArray.from_arrays(
                pa.array(np.arange(t + 1, dtype=np.int32) * s), pa.array(rows.ravel()),
                type=f.type))
        else:
            children.append(pa.array([], type=f.type))
    code = union.type_codes[f32]
    buf = pa.Array.from_buffers(union, t, [None, pa.py_buffer(np.full(t, code, np.int8).tobytes()),
                                           pa.py_buffer(np.arange(t, dtype=np.int32).tobytes())],
                                children=children)
    return pa.StructArray.from_arrays([shape, names, buf], fields=list(ty))


def _circle(cx, cy, r, n=FOOTPRINT_POINTS) -> np.ndarray:
    """Closed circle outlines: cx, cy, r (...,) -> (..., n, 2) world coordinates."""
    a = np.linspace(0.0, 2.0 * np.pi, n)
    cx, cy, r = (np.asarray(v, dtype=np.float64)[..., None] for v in (cx, cy, r))
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], axis=-1)


def _rect_corners(cx, cy, w, h, angle_deg) -> np.ndarray:
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=np.float64)
    local = local * [0.5 * w, 0.5 * h]
    return np.stack([cx + c * local[:, 0] - s * local[:, 1],
                     cy + s * local[:, 0] + c * local[:, 1]], axis=-1)


@dataclass
class RunData:
    """Everything needed to record one lane: its spec, per-step arrays and capture."""

    spec: RunSpec
    traj: dict[str, np.ndarray]
    cap: dict[str, np.ndarray]
    outcome: str
    beam_angles: np.ndarray
    dt_s: float

    @classmethod
    def from_result(cls, spec: RunSpec, result: SimResult, lane: int, angles: np.ndarray,
                    detail: str = "full"):
        """Lane ``lane`` of a batch result; ``full`` needs ``simulate(..., capture=True)``,
        ``summary`` any engine's result (its trajectory fields only)."""
        if detail == "full" and not result.capture:
            raise ValueError("full detail needs simulate(..., capture=True)")
        n = int(result.end_step[lane]) + 1
        traj = result.lane_traj(lane)
        cap = {} if detail == "summary" else {k: v[lane, :n] for k, v in result.capture.items()}
        return cls(spec, traj, cap, OUTCOMES[int(result.outcome[lane])], angles, result.dt_s)


def _events(d: RunData) -> tuple[np.ndarray, list[str], list[str]]:
    """(steps, texts, levels) of the run's events, in step order; the outcome is last."""
    tr = d.traj
    n = len(tr["t"])
    ev: list[tuple[int, int, str, str]] = [(0, 0, f"start: {d.spec.label} ({d.spec.run_id})",
                                            "INFO")]
    wps = np.asarray(d.spec.waypoints, dtype=np.float64)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wps, axis=0).T))])
    for j in range(1, len(wps) - 1):
        hit = np.nonzero(tr["progress"] >= cum[j] - 1e-9)[0]
        if hit.size:
            k = int(hit[0])
            ev.append((k, 1, f"waypoint {j} reached ({wps[j][0]:g}, {wps[j][1]:g}) at "
                             f"t={tr['t'][k]:.2f} s", "INFO"))
    rec = tr["recovering"].astype(bool)
    edges = np.diff(rec.astype(np.int8), prepend=0)
    for k in np.nonzero(edges == 1)[0]:
        ev.append((int(k), 2, f"recovery started at t={tr['t'][k]:.2f} s (no valley)", "WARN"))
    for k in np.nonzero(edges == -1)[0]:
        ev.append((int(k), 2, f"recovery ended at t={tr['t'][k]:.2f} s", "INFO"))
    last = n - 1
    text = {"goal": "goal reached", "collision": "collision", "timeout": "timeout",
            "stuck": "stuck (no progress)", "running": "running"}[d.outcome]
    level = {"goal": "INFO", "collision": "ERROR"}.get(d.outcome, "WARN")
    ev.append((last, 9, f"{d.outcome}: {text} at t={tr['t'][last]:.2f} s, clearance "
                        f"{tr['clearance'][last]:.3f} m", level))
    ev.sort(key=lambda e: (e[0], e[1]))
    return (np.array([e[0] for e in ev], dtype=np.int64), [e[2] for e in ev],
            [e[3] for e in ev])


def log_static(rec: rr.RecordingStream, p: str, spec: RunSpec, color=ROBOT) -> None:
    lay = spec.layout
    x0, y0, x1, y1 = (float(v) for v in lay["bounds"])
    box = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]])
    rec.log(f"{p}/world/bounds", rr.LineStrips2D([to_view(box[:, 0], box[:, 1])], colors=GREY),
            static=True)
    if "grid" in lay and "path" in lay["grid"]:  # an occupancy grid: one box per occupied cell
        from purevfh.worlds.occupancy import grid_from_table

        g = grid_from_table(lay["grid"])
        rows, cols = np.nonzero(g.occupied)
        cx, cy = g.cell_center(rows, cols)
        half = np.full((len(rows), 2), 0.5 * g.resolution_m)
        rec.log(f"{p}/world/obstacles/grid",
                rr.Boxes2D(centers=to_view(cx, cy), half_sizes=half, colors=OBSTACLE),
                static=True)
    obst = parse_layout(lay)
    circles = np.asarray(obst.circles, dtype=np.float64).reshape(-1, 3)
    if len(circles):
        rec.log(f"{p}/world/obstacles/circles",
                rr.Points2D(to_view(circles[:, 0], circles[:, 1]), radii=circles[:, 2],
                            colors=OBSTACLE), static=True)
    rects = [_rect_corners(r.cx, r.cy, r.width, r.height, r.angle_deg) for r in obst.rects]
    if rects:
        rec.log(f"{p}/world/obstacles/rectangles",
                rr.LineStrips2D([to_view(r[:, 0], r[:, 1]) for r in rects], colors=OBSTACLE,
                                radii=0.04), static=True)
    walls = np.asarray(obst.walls, dtype=np.float64).reshape(-1, 4)
    if len(walls):
        rec.log(f"{p}/world/obstacles/walls",
                rr.LineStrips2D([to_view(w[[0, 2]], w[[1, 3]]) for w in walls], colors=OBSTACLE,
                                radii=0.04), static=True)
    wps = np.asarray(spec.waypoints, dtype=np.float64)
    rec.log(f"{p}/world/path", rr.LineStrips2D([to_view(wps[:, 0], wps[:, 1])],
                                               colors=(120, 120, 120, 255), radii=0.02),
            static=True)
    rec.log(f"{p}/world/waypoints",
            rr.Points2D(to_view(wps[:, 0], wps[:, 1]), radii=0.08, colors=(90, 90, 90, 255),
                        labels=[f"wp{i}" for i in range(len(wps))]), static=True)
    gr = float(spec.params["pure_pursuit.goal_radius_m"])
    ring = _circle(wps[-1, 0], wps[-1, 1], gr, 49)
    rec.log(f"{p}/world/goal", rr.LineStrips2D([to_view(ring[:, 0], ring[:, 1])],
                                               colors=(60, 170, 80, 255), radii=0.02,
                                               labels=[f"goal (r={gr:g} m)"]), static=True)


def _robot_view(u, v) -> np.ndarray:
    """Robot-frame (forward u, left v) -> the robot's view frame (u, -v), float32 (see
    :func:`to_view`; the frame's rotation is -theta, so the view shows world angles)."""
    return np.stack([np.asarray(u, np.float32), -np.asarray(v, np.float32)], axis=-1)



def scan_stride(ranges: np.ndarray, range_max_m: float, sectors: int) -> int:
    """Steps between logged scans, histograms and valley edges at full detail: the smallest
    stride whose scan data (8 B per hit beam, 4 B per sector, 16 B of valley edges) stays
    within SCAN_BUDGET_B per step."""
    hits = float((ranges < range_max_m - 1e-9).sum(axis=1).mean()) if ranges.size else 0.0
    return max(1, math.ceil((8.0 * hits + 4.0 * sectors + 16.0) / SCAN_BUDGET_B))


@lru_cache(maxsize=256)
def _cols_cached(kind: str, *args) -> list:
    """Static columns that many runs share (cached: an archetype conversion costs ~0.2 ms)."""
    if kind == "body":  # the robot disc at its frame's origin
        r, color = args
        faint = tuple(color[:3]) + (110,)
        return rc.static_columns(rr.Points2D([[0.0, 0.0]], radii=r, colors=[faint]))
    if kind == "heading":  # the heading arrow along the frame's x axis
        r, color = args
        return rc.static_columns(rr.Arrows2D(vectors=[[1.5 * r, 0.0]], colors=[color]))
    if kind == "guidance":
        return rc.static_columns(rr.Arrows2D.from_fields(
            colors=GUIDE_COLORS[:3], radii=0.012, labels=["lookahead", "target", "steer"]))
    if kind == "valley":
        return rc.static_columns(rr.Arrows2D.from_fields(
            colors=GUIDE_COLORS[3:], radii=0.012, labels=["valley", "valley"]))
    if kind == "scan":
        return rc.static_columns(rr.Arrows2D.from_fields(colors=[(220, 40, 40, 90)],
                                                         radii=0.005))
    if kind == "movers":
        return rc.static_columns(rr.Points2D.from_fields(radii=np.asarray(args[0], np.float32),
                                                         colors=[OBSTACLE]))
    if kind == "histogram":  # abscissa [deg, robot frame] and colour of the histogram bars
        from rerun import encodings

        deg = _sector_deg(args[0])
        return rc.static_columns([
            rr.components.TensorDataBatch(encodings.TensorData(array=deg)).described(
                rr.BarChart.descriptor_abscissa()),
            rr.components.ColorBatch([(90, 90, 200, 255)]).described(
                rr.BarChart.descriptor_color())])
    if kind == "prediction":
        return rc.static_columns(rr.LineStrips2D.from_fields(radii=args[0],
                                                             colors=[(230, 120, 40, 90)]))
    if kind == "threshold":
        sectors, thr = args
        return rc.static_columns(rr.BarChart(np.full(sectors, thr, np.float32),
                                             abscissa=_sector_deg(sectors),
                                             color=(220, 40, 40, 50)))
    raise KeyError(kind)


def _sector_deg(sectors: int) -> np.ndarray:
    return (np.arange(sectors, dtype=np.float32) - sectors / 4) * np.float32(360.0 / sectors)


_D = {}


def _desc(name: str):
    """Component descriptors by short name (cached)."""
    if not _D:
        _D.update(pos=rr.Points2D.descriptor_positions(), vec=rr.Arrows2D.descriptor_vectors(),
                  tr=rr.Transform3D.descriptor_translation(),
                  rot=rr.Transform3D.descriptor_rotation_axis_angle(),
                  scalar=rr.Scalars.descriptor_scalars(), text=rr.TextLog.descriptor_text(),
                  level=rr.TextLog.descriptor_level(), bars=rr.BarChart.descriptor_values())
    return _D[name]


def z_rotations(angle_rad: np.ndarray) -> pa.Array:
    """Rotations about the z axis by ``angle_rad`` (n,) as Rerun's RotationAxisAngle (axis
    (0, 0, 1) and a float32 angle [rad]). The view's rotation of a robot frame is -theta (y is
    negated, :func:`to_view`). Cheaper in the file than the quaternion (0, 0, sin, cos): the axis
    repeats row after row (compressed to ~3 B), the angle is one float (~4 B per step less)."""
    n = len(angle_rad)
    ty = _axis_angle_type()
    axis = rc.vectors(np.broadcast_to(np.array([0.0, 0.0, 1.0], np.float32), (n, 3)))
    return pa.StructArray.from_arrays(
        [axis, pa.array(np.asarray(angle_rad, np.float32))], fields=list(ty))


@lru_cache(maxsize=1)
def _axis_angle_type() -> pa.DataType:
    one = rr.components.RotationAxisAngleBatch(rr.RotationAxisAngle(axis=[0, 0, 1], radians=0.0))
    return one.as_arrow_array().type


#: Most steps one trail row holds (see :func:`trail_row_steps`).
TRAIL_ROW_STEPS = 4


def trail_row_steps(params: dict, dt_s: float) -> int:
    """Steps of positions per row of the trail: at most TRAIL_ROW_STEPS, and few enough that
    the steps a row waits for (its last step is its time) stay under the robot's disc at the
    commanded speed (``(k - 1) v dt < radius``). A row of its own per step cost ~10 B of row id,
    step and offset per step in the file; the positions are every step's all the same."""
    prm = params
    stride_m = float(prm["pure_pursuit.speed_mps"]) * float(dt_s)
    if stride_m <= 0.0:
        return TRAIL_ROW_STEPS
    k = 1 + int(float(prm["robot.radius_m"]) / stride_m - 1e-9)
    return max(1, min(TRAIL_ROW_STEPS, k))


def trail_chunk(w: str, xy: np.ndarray, k: int) -> rc.Chunk:
    """The trail (the path so far, ``w/robot/trail``): every step's position, in rows of ``k``
    consecutive steps logged at the row's last step (and the run's last step), so the viewer's
    range up to the cursor shows every position up to the last full row."""
    n = len(xy)
    ends = np.unique(np.append(np.arange(k - 1, n, k), n - 1)).astype(np.int64)
    counts = np.diff(np.concatenate([[-1], ends]))
    return rc.temporal(f"{w}/robot/trail", ends, [rc.column(_desc("pos"), rc.vectors(xy),
                                                            counts)])


def trail_positions(rec: dict, entity: str = "/world/robot/trail") -> np.ndarray:
    """Every step's (view) position of a trail read back by :func:`read_recording`, (n, 2)."""
    rows = rec["temporal"][entity]["Points2D:positions"]
    return np.array([p for k in sorted(rows) for p in rows[k]], dtype=np.float32).reshape(-1, 2)


def pose_chunks(p: str, d: RunData, frame_columns: tuple = ()) -> list:
    """Both detail levels, per step: pose (the frame that moves the robot's disc and heading),
    the path so far (a trail entity drawn with a visible time range, see
    :func:`_world_overrides`), scalars and events; ``frame_columns``: more columns of the
    frame's rows (full detail: the guidance arrows). Step timeline only: t = step * dt_s."""
    tr = d.traj
    n = len(tr["t"])
    steps = np.arange(n, dtype=np.int64)
    x, y, th = tr["x"], tr["y"], tr["theta"]
    w = f"{p}/world"
    xy = to_view(x, y).astype(np.float32)
    signals = np.stack([tr[key] for key, _ in SERIES], axis=1).reshape(-1)
    out = [
        # The robot's frame entity: static (style_chunks), its body (a disc at the frame's
        # origin; the heading arrow is its static child ``heading``); per step, its pose (the
        # transform that moves them), its four signals (cte, v, omega, clearance: one plot
        # each, named by the blueprint, see series_views) and at full detail the guidance
        # arrows: one row per step for all (an entity's row id and step cost ~24 B per step).
        rc.temporal(f"{w}/robot/frame", steps, [
            rc.column(_desc("tr"), rc.vectors(np.column_stack([xy, np.zeros(n, np.float32)]))),
            rc.column(_desc("rot"), z_rotations(-th)),
            rc.column(_desc("scalar"), rc.floats(signals), len(SERIES)), *frame_columns]),
        trail_chunk(w, xy, trail_row_steps(d.spec.params, d.dt_s))]
    ev_steps, texts, levels = _events(d)
    out.append(rc.temporal(f"{p}/events", ev_steps, [
        rc.column(_desc("text"), pa.array(texts, pa.string())),
        rc.column(_desc("level"), pa.array(levels, pa.string()))]))
    return out


GUIDE_COLORS = [(250, 200, 0, 255), (250, 200, 0, 150), (60, 170, 80, 255), (60, 170, 80, 120),
                (60, 170, 80, 120)]


def guidance_column(d: RunData) -> rr.ComponentColumn:
    """Full detail: the robot frame's guidance arrows of every step (lookahead, target,
    steering; zero vectors when absent), three Arrows2D vectors per row of the frame entity
    (their colours and labels: its static style; an entity of their own cost ~11 B more per
    step in the file, its row id and step)."""
    tr, cap = d.traj, d.cap
    x, y, th = tr["x"], tr["y"], tr["theta"]
    c, s = np.cos(th), np.sin(th)
    la = cap["lookahead"]
    dx, dy = la[:, 0] - x, la[:, 1] - y
    steer = np.nan_to_num(tr["steer"], nan=0.0)
    ok = np.isfinite(tr["steer"]).astype(np.float64)
    guide = np.stack([
        _robot_view(c * dx + s * dy, -s * dx + c * dy),
        _robot_view(np.cos(tr["target"]), np.sin(tr["target"])),
        _robot_view(1.2 * ok * np.cos(steer), 1.2 * ok * np.sin(steer))], axis=1)  # (n, 3, 2)
    return rc.column(_desc("vec"), rc.vectors(guide.reshape(-1, 2)), 3)


def full_chunks(p: str, d: RunData, stride: int) -> list:
    """Full detail on top of :func:`pose_chunks` (and its :func:`guidance_column`): movers
    every step, and every ``stride``-th step (and the last) the candidate valley's two edges,
    the scan as robot-frame ray vectors (drawn as arrows and, through the blueprint, as hit
    points) and the smoothed polar histogram."""
    tr, cap, spec = d.traj, d.cap, d.spec
    n = len(tr["t"])
    steps = np.arange(n, dtype=np.int64)
    w = f"{p}/world"
    sectors = int(spec.params["vfh.sectors"])
    alpha = 2.0 * np.pi / sectors
    lo, hi = cap["valley_lo"].astype(np.int64), cap["valley_hi"].astype(np.int64)
    has = lo >= 0
    count = np.where(has, np.mod(hi - lo, sectors) + 1, 0)
    e0 = (lo - sectors / 4) * alpha - alpha / 2
    e1 = e0 + count * alpha
    hv = has.astype(np.float64)
    out = []
    mov = lane_movers(d)
    if mov is not None:
        m = mov.shape[1]
        out.append(rc.temporal(f"{w}/movers", steps, [rc.column(
            _desc("pos"), rc.vectors(to_view(mov[..., 0], mov[..., 1]).reshape(-1, 2)), m)]))
    # Scans, histograms and valley edges at every stride-th step and the last.
    ks = np.unique(np.append(np.arange(0, n, stride), n - 1))
    edges = np.stack([_robot_view(hv * np.cos(e0), hv * np.sin(e0)),
                      _robot_view(hv * np.cos(e1), hv * np.sin(e1))], axis=1)[ks]  # (k, 2, 2)
    out.append(rc.temporal(f"{w}/robot/frame/valley", ks,
                           [rc.column(_desc("vec"), rc.vectors(edges.reshape(-1, 2)), 2)]))
    ranges = cap["ranges"][ks].astype(np.float64)
    rmax = float(spec.params["sensor.range_max_m"])
    hit = ranges < rmax - 1e-9
    ang = np.broadcast_to(d.beam_angles[None, :], ranges.shape)
    vec = _robot_view(ranges[hit] * np.cos(ang[hit]), ranges[hit] * np.sin(ang[hit]))
    out.append(rc.temporal(f"{w}/robot/frame/scan", ks, [
        rc.column(_desc("vec"), rc.vectors(vec.reshape(-1, 2)), hit.sum(axis=1))]))
    out.append(rc.temporal(f"{p}/vfh/histogram", ks, [
        rc.column(_desc("bars"), _tensor_column(cap["hist"][ks]))]))
    return out


def lane_movers(d: RunData) -> np.ndarray | None:
    """The captured movers (T, M, 3) of this lane only (a batch pads lanes with NaN columns),
    or None when it has none."""
    mov = d.cap.get("movers")
    if mov is not None and mov.shape[1]:
        mov = mov[:, ~np.all(np.isnan(mov[..., 0]), axis=0)]
    return mov if mov is not None and mov.shape[1] else None


def lane_tracks(d: RunData) -> np.ndarray | None:
    """The captured prediction objects (T, K, 7) of this lane, or None without any."""
    tr = d.cap.get("tracks")
    return None if tr is None or tr.shape[1] == 0 else tr


@dataclass(frozen=True)
class RunStyle:
    """The values a run's static chunks (:func:`style_chunks`: what the robot, the arrows, the
    scan, movers, bars and prediction look like; its world apart) are made of, and nothing
    else: runs with equal styles have equal static chunks, so a batch recording stores each
    style once (:mod:`purevfh.recording.batch`)."""

    detail: str
    radius_m: float
    color: tuple
    sectors: int = 0
    threshold: float = 0.0
    mover_radii: tuple = ()
    track_radius_m: float | None = None

    def key(self) -> str:
        """12 hex digits naming the style (a hash of its values)."""
        import hashlib

        return hashlib.sha256(repr(self).encode()).hexdigest()[:12]


def run_style(d: RunData, detail: str, color=ROBOT) -> RunStyle:
    """The style of run ``d`` at ``detail``."""
    prm = d.spec.params
    base = RunStyle(detail, float(prm["robot.radius_m"]), tuple(color))
    if detail != "full":
        return base
    mov = lane_movers(d)
    return RunStyle(detail, base.radius_m, base.color, int(prm["vfh.sectors"]),
                    float(prm["vfh.valley_threshold"]),
                    () if mov is None else tuple(float(v) for v in mov[0, :, 2]),
                    None if lane_tracks(d) is None else float(prm["track.radius_m"]))


def style_chunks(p: str, st: RunStyle) -> list:
    """The static chunks of a run under ``p`` (its world apart, :func:`log_static`): built from
    ``st`` alone."""
    w = f"{p}/world"
    body = _cols_cached("body", st.radius_m, st.color)
    out = [rc.static(f"{w}/robot/frame/heading", _cols_cached("heading", st.radius_m,
                                                              st.color))]
    if st.detail != "full":
        return out + [rc.static(f"{w}/robot/frame", body)]
    out.append(rc.static(f"{w}/robot/frame", body + _cols_cached("guidance")))
    if st.mover_radii:
        out.append(rc.static(f"{w}/movers", _cols_cached("movers", st.mover_radii)))
    out += [rc.static(f"{w}/robot/frame/valley", _cols_cached("valley")),
            rc.static(f"{w}/robot/frame/scan", _cols_cached("scan")),
            rc.static(f"{p}/vfh/histogram", _cols_cached("histogram", st.sectors)),
            rc.static(f"{p}/vfh/threshold", _cols_cached("threshold", st.sectors,
                                                          st.threshold))]
    if st.track_radius_m is not None:
        out.append(rc.static(f"{w}/prediction", _cols_cached("prediction", st.track_radius_m)))
    return out


def track_chunks(p: str, d: RunData) -> list:
    """Full detail with ``vfh.prediction != none`` (the capture's ``tracks`` rows, none
    otherwise): every step, ``world/tracks`` the prediction's objects (tracker lanes: its
    tracks; oracle lanes: the true movers) as discs of ``track.radius_m`` coloured by id and
    labelled ``#id`` (``#id?`` before confirmation), ``world/tracks/velocity`` their velocity as
    arrows (1 s of motion) and ``world/prediction`` what the prediction inflated the scan by:
    each predicted object's path over ``vfh.predict_horizon_s`` as a line strip of the
    object's radius, the swept disc's capsule (``vo``: the path whose velocity obstacle the
    scan reads)."""
    tr = lane_tracks(d)
    if tr is None:
        return []
    n = tr.shape[0]
    steps = np.arange(n, dtype=np.int64)
    w = f"{p}/world"
    live = np.isfinite(tr[..., 0])  # (n, K)
    rows = tr[live]  # (q, 7) in step order
    count = live.sum(axis=1)
    r = float(d.spec.params["track.radius_m"])
    ident = rows[:, 4].astype(np.int64)
    colors = np.array([PALETTE[int(i) % len(PALETTE)] for i in ident], np.uint8).reshape(-1, 4)
    conf = (rows[:, 5] > 0).tolist()
    labels = [f"#{i}" if c else f"#{i}?" for i, c in zip(ident.tolist(), conf, strict=True)]
    pos = to_view(rows[:, 0], rows[:, 1])
    vel = to_view(rows[:, 2], rows[:, 3])
    comp = rr.components
    out = [rc.temporal(f"{w}/tracks", steps, [
        rc.column(rr.Points2D.descriptor_positions(), rc.vectors(pos), count),
        rc.column(rr.Points2D.descriptor_radii(), comp.RadiusBatch(
            np.full(len(rows), r, np.float32)).as_arrow_array(), count),
        rc.column(rr.Points2D.descriptor_colors(), comp.ColorBatch(colors).as_arrow_array(),
                  count),
        rc.column(rr.Points2D.descriptor_labels(), comp.TextBatch(labels).as_arrow_array(),
                  count)]),
        rc.temporal(f"{w}/tracks/velocity", steps, [
            rc.column(rr.Arrows2D.descriptor_origins(), rc.vectors(pos), count),
            rc.column(rr.Arrows2D.descriptor_vectors(), rc.vectors(vel), count),
            rc.column(rr.Arrows2D.descriptor_colors(), comp.ColorBatch(colors).as_arrow_array(),
                      count)])]
    use = live & (np.nan_to_num(tr[..., 6]) > 0)
    urows = tr[use]
    horizon = float(d.spec.params["vfh.predict_horizon_s"])
    strips = [to_view(np.array([a[0], a[0] + horizon * a[2]]), np.array([a[1], a[1] + horizon
                                                                         * a[3]]))
              for a in urows]
    out.append(rc.temporal(f"{w}/prediction", steps, [rc.column(
        rr.LineStrips2D.descriptor_strips(), comp.LineStrip2DBatch(strips).as_arrow_array(),
        use.sum(axis=1))]))
    return out


def property_chunks(root: str, d: RunData, name: str = "config", detail: str = "full") -> list:
    """The run's recording property ``name`` as a static chunk under ``root``
    (``/__properties`` in a run's file: what ``rec.send_property`` writes; ``/runs/<id>/info``
    in a batch recording, moved to ``/__properties`` when a run is extracted): the parameters
    as one JSON string (one column instead of ~70: each column's schema costs ~0.4 KB in the
    file) and, as one JSON string ``run``, the run's identity, outcome and detail level, its
    waypoints and layout (two columns: each column of a chunk costs encoding time, and this
    chunk is written for every run). How coordinates are stored is :func:`coordinates_chunk`,
    once per file."""
    import json

    spec = d.spec
    run = {"run_id": spec.run_id, "label": spec.label, "outcome": d.outcome,
           "steps": len(d.traj["t"]) - 1, "detail": detail, "dt_s": float(d.dt_s),
           "waypoints": spec.waypoints, "layout": spec.layout}
    return [rc.values(f"{root}/{name}", params=json.dumps(spec.params, sort_keys=True),
                      run=json.dumps(run, sort_keys=True, default=str))]


def run_property(rec: dict, name: str = "config") -> dict:
    """The run's facts from :func:`read_recording`'s properties (the ``run`` JSON of property
    ``name``): run_id, label, outcome, steps, detail, dt_s, waypoints, layout."""
    import json

    return json.loads(rec["properties"][name]["run"][0])


def coordinates_chunk() -> rc.Chunk:
    """The ``coordinates`` property: Rerun 0.41's 2D view is fixed y-down (ViewCoordinates only
    orients 3D views), so world positions are logged as (x, -y); the file says so, for readers
    of the .rrd."""
    return rc.values("/__properties/coordinates", frame=COORDINATES, y_negated=True)


COORDINATES = ("world positions under /world are stored as (x, -y) so the y-down 2D view "
               "shows y up; world = (x_stored, -y_stored); angles are counter-clockwise in the "
               "world")


def _side_views(p: str, title: str, thr: float) -> list:
    return [rrb.BarChartView(name=f"{title}VFH polar histogram (threshold {thr:g})",
                             origin=f"{p}/vfh"),
            rrb.TextLogView(name=f"{title}events", origin=f"{p}/events")]


#: Radius of the trail's points [m] (the path so far; styled by the blueprint).
TRAIL_RADIUS_M = 0.015


SERIES = (("cte", "cross-track error [m]"), ("v", "v [m/s]"), ("omega", "omega [rad/s]"),
          ("clearance", "clearance [m]"))


#: The entity holding a run's SERIES (four Scalars values per step): the robot's frame.
SIGNALS = "/world/robot/frame"


def series_views(series, entities: list[str]) -> list:
    """One time-series view per series of ``series`` ((key, title) pairs) over the entities
    that log them as one Scalars value each per step, in that order: each view shows its own
    value only (a one-hot ``SeriesLines.visible_series`` view default; a click on the legend
    shows the others)."""
    n = len(series)
    return [rrb.TimeSeriesView(name=title, origin="/", contents=[f"+ {e}" for e in entities],
                               defaults=[rr.SeriesLines(names=[k for k, _ in series],
                                                        visible_series=[i == j
                                                                        for i in range(n)])])
            for j, (_, title) in enumerate(series)]


def _world_overrides(w: str, detail: str, color=ROBOT) -> dict:
    """Viewer-side drawing: the trail shows every position up to the time cursor (the path so
    far from the pose data alone), in ``color`` with TRAIL_RADIUS_M (styled here, not in the
    data: a static chunk per run costs more than its bytes); the scan's ray vectors are drawn
    as arrows and, mapped onto Points2D positions, as hit points (one stored array for both)."""
    trail = [rrb.VisibleTimeRanges(timeline="step", start=rrb.TimeRangeBoundary.infinite(),
                                   end=rrb.TimeRangeBoundary.cursor_relative()),
             rr.Points2D.from_fields(radii=TRAIL_RADIUS_M, colors=[color]).visualizer()]
    out: dict = {f"{w}/robot/trail": trail}
    if detail == "full":
        from rerun.blueprint.encodings import ComponentSourceKind, VisualizerComponentMapping

        hits = rr.Points2D.from_fields(radii=0.03, colors=[(220, 40, 40, 255)]).visualizer(
            mappings=[VisualizerComponentMapping(
                target=rr.Points2D.descriptor_positions().component,
                source_kind=ComponentSourceKind.SourceComponent,
                source_component=rr.Arrows2D.descriptor_vectors().component)])
        out[f"{w}/robot/frame/scan"] = [rr.Arrows2D.from_fields().visualizer(), hits]
    return out


def run_blueprint(spec: RunSpec, detail: str = "full") -> rrb.Blueprint:
    thr = float(spec.params["vfh.valley_threshold"])
    series = series_views(SERIES, [SIGNALS])
    world = rrb.Spatial2DView(name=f"world: {spec.label} (y up)", origin="/world",
                              overrides=_world_overrides("/world", detail))
    side = _side_views("", "", thr) if detail == "full" else _side_views("", "", thr)[1:]
    return rrb.Blueprint(
        rrb.Horizontal(world, rrb.Vertical(*side, row_shares=[3, 2][:len(side)]),
                       rrb.Vertical(*series), column_shares=[5, 3, 3]),
        collapse_panels=False)


BLUEPRINT_FILE = "purevfh.rbl"


def write_shared_blueprint(out_dir: str | Path, detail: str = "summary") -> Path:
    """``out_dir/purevfh.rbl``: the blueprint for every recording of APP_ID at ``detail``
    (``full`` adds the polar histogram view and the scan's hit points; summary recordings show
    an empty histogram view under it). Written atomically by the process holding the
    experiment's lock, the last writer's detail winning; ``replay`` opens it with the
    recording. Per-run files embed no blueprint (one costs ~65-80 KB per file)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / BLUEPRINT_FILE
    side = [rrb.TextLogView(name="events", origin="/events")]
    if detail == "full":
        side.insert(0, rrb.BarChartView(name="VFH polar histogram", origin="/vfh"))
    bp = rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial2DView(name="world (y up)", origin="/world",
                          overrides=_world_overrides("/world", detail)),
        rrb.Vertical(*side, row_shares=[3, 2][:len(side)]),
        rrb.Vertical(*series_views(SERIES, [SIGNALS])),
        column_shares=[5, 3, 3]), collapse_panels=False)
    with replacing(path) as tmp:
        bp.save(APP_ID, tmp)
    return path


def run_chunks(p: str, d: RunData, detail: str, color=ROBOT) -> list:
    """Every chunk of one run under ``p`` except its world (:func:`log_static`) and its
    properties (:func:`property_chunks`): its style's static chunks and its temporal ones."""
    return style_chunks(p, run_style(d, detail, color)) + temporal_chunks(p, d, detail)


def temporal_chunks(p: str, d: RunData, detail: str) -> list:
    """The per-step chunks of one run under ``p`` (on the ``step`` timeline): what a run's
    file and a batch recording share."""
    if detail != "full":
        return pose_chunks(p, d)
    stride = scan_stride(d.cap["ranges"], float(d.spec.params["sensor.range_max_m"]),
                         int(d.spec.params["vfh.sectors"]))
    return (pose_chunks(p, d, (guidance_column(d),)) + full_chunks(p, d, stride)
            + track_chunks(p, d))


def _log_run(rec: rr.RecordingStream, p: str, d: RunData, detail: str, color=ROBOT) -> None:
    log_static(rec, p, d.spec)
    rec.send_chunks(run_chunks(p, d, detail, color))


def write_run(d: RunData, path: str | Path, detail: str = "full",
              blueprint: bool = True) -> RecordStats:
    """Write one run's recording to ``path`` atomically (temporary file, then rename); with
    ``blueprint`` a full-detail file embeds its own blueprint, else it relies on the shared
    one (:func:`write_shared_blueprint`)."""
    t0 = time.perf_counter()
    path = Path(path)
    rec = open_stream(path, d.spec.run_id)
    # A blueprint costs ~65-80 KB per file: summary files leave it to the shared one
    # (write_shared_blueprint), which the viewer applies to every recording of APP_ID.
    embed = blueprint and detail == "full"
    with replacing(path) as tmp:
        rec.save(tmp, default_blueprint=run_blueprint(d.spec, detail) if embed else None)
        rec.send_recording_name(f"{d.spec.label} {d.spec.run_id} ({d.outcome})")
        rec.send_chunks(property_chunks("/__properties", d, detail=detail)
                        + [coordinates_chunk()])
        _log_run(rec, "", d, detail)
        finish_stream(rec)
    return RecordStats(path, time.perf_counter() - t0, path.stat().st_size)


def spec_beam_angles(spec: RunSpec) -> np.ndarray:
    """The robot-frame beam angles [rad] of a run's scan (batch-wide: one fan per batch)."""
    from purevfh.sim.sense import lidar

    return lidar.beam_angles(int(spec.params["sensor.beams"]),
                             math.radians(float(spec.params["sensor.fov_deg"])))


def record_run(spec: RunSpec, result: SimResult, lane: int, path: str | Path,
               angles: np.ndarray | None = None, detail: str = "full",
               blueprint: bool = True) -> RecordStats:
    """Write one run (lane ``lane`` of a batch result; ``capture=True`` for full detail)."""
    if angles is None or len(angles) == 0:
        angles = spec_beam_angles(spec)
    return write_run(RunData.from_result(spec, result, lane, angles, detail), path, detail,
                     blueprint)


def record_lanes(specs: list[RunSpec], result: SimResult, out_dir: str | Path,
                 lanes=None, detail: str = "summary") -> list[Path]:
    """Recordings of the chosen lanes (default all) of one batch result, one file each,
    ``out_dir/<run_id>.rrd`` (full detail needs the batch run with capture; the shared
    blueprint stands for the files' own). A sweep's workers write batch recordings instead
    (:func:`purevfh.recording.batch.write_batch`)."""
    out_dir = Path(out_dir)
    lanes = range(len(specs)) if lanes is None else lanes
    angles = spec_beam_angles(specs[0]) if detail == "full" and len(specs) else np.zeros(0)
    return [record_run(specs[i], result, i, out_dir / f"{specs[i].run_id}.rrd",
                       angles, detail, blueprint=False).path for i in lanes]


def record_comparison(items: list[RunData], path: str | Path) -> RecordStats:
    """Several runs in one recording under ``/runs/<run_id>/...`` (see the module docstring)."""
    t0 = time.perf_counter()
    path = Path(path)
    ids = [d.spec.run_id for d in items]
    rec = open_stream(path, "compare-" + "-".join(i[:8] for i in ids), COMPARE_APP_ID)
    worlds, bars, logs = [], [], []
    same_world = len({repr(sorted(d.spec.layout.items())) for d in items}) == 1
    for i, d in enumerate(items):
        p = f"/runs/{d.spec.run_id}"
        color = PALETTE[i % len(PALETTE)]
        _log_run(rec, p, d, "full", color=color)
        rec.send_chunks(property_chunks("/__properties", d, name=f"run_{i}")
                        + ([coordinates_chunk()] if i == 0 else []))
        title = f"{d.spec.label} {d.spec.run_id[:8]} ({d.outcome})"
        worlds.append(rrb.Spatial2DView(name=title, origin=f"{p}/world",
                                        overrides=_world_overrides(f"{p}/world", "full",
                                                                   color)))
        thr = float(d.spec.params["vfh.valley_threshold"])
        bar, log = _side_views(p, f"{d.spec.run_id[:8]} ", thr)
        bars.append(bar)
        logs.append(log)
    if same_world:
        p0 = f"/runs/{ids[0]}/world"
        contents = [f"+ {p0}/bounds", f"+ {p0}/obstacles/**", f"+ {p0}/path", f"+ {p0}/goal",
                    f"+ {p0}/waypoints", f"+ {p0}/movers"]
        for rid in ids:
            contents += [f"+ /runs/{rid}/world/robot/**", f"+ /runs/{rid}/world/lookahead"]
        overlay = {}
        for i, rid in enumerate(ids):  # each robot's trail in its colour, as in its own view
            overlay.update(_world_overrides(f"/runs/{rid}/world", "full",
                                            PALETTE[i % len(PALETTE)]))
        worlds.insert(0, rrb.Spatial2DView(name="all runs (same world)", origin="/",
                                           contents=contents, overrides=overlay))
    series = series_views(SERIES, [f"/runs/{r}{SIGNALS}" for r in ids])
    bp = rrb.Blueprint(rrb.Vertical(
        rrb.Horizontal(*worlds),
        rrb.Horizontal(rrb.Tabs(*bars), rrb.Tabs(*logs), rrb.Vertical(*series)),
        row_shares=[3, 2]), collapse_panels=False)
    with replacing(path) as tmp:
        rec.save(tmp, default_blueprint=bp)
        rec.send_recording_name("compare " + " ".join(i[:8] for i in ids))
        finish_stream(rec)
    return RecordStats(path, time.perf_counter() - t0, path.stat().st_size)


def simulate_captured(specs: list[RunSpec]) -> list[RunData]:
    """Simulate specs with capture=True (in shape-compatible batches); one RunData per spec."""
    from purevfh.engine.batching import group_into_batches, make_batch
    from purevfh.engine.dispatch import simulate

    out: dict[str, RunData] = {}
    for group in group_into_batches(specs, 256, capture=True):
        batch = make_batch(group)
        res = simulate(batch, capture=True)
        angles = beam_angles(batch)
        for i, s in enumerate(group):
            out[s.run_id] = RunData.from_result(s, res, i, angles)
    return [out[s.run_id] for s in specs]


def record_specs(specs: list[RunSpec], out_dir: str | Path, detail: str = "full") -> list[Path]:
    """Re-simulate ``specs`` with the default engine and write ``out_dir/<run_id>.rrd`` for
    each: ``full`` with its capture, ``summary`` without (none needed).

    Each run gets its own explicit RecordingStream and file, created in the calling process, so
    this is safe to call from multiprocessing workers (fork or spawn).
    """
    from purevfh.engine.batching import group_into_batches, make_batch
    from purevfh.engine.dispatch import simulate

    check_detail(detail)
    out_dir = Path(out_dir)
    paths = []
    full = detail == "full"
    for group in group_into_batches(specs, 256, capture=full):
        batch = make_batch(group)
        res = simulate(batch, capture=full)
        angles = beam_angles(batch)
        for i, s in enumerate(group):
            paths.append(record_run(s, res, i, out_dir / f"{s.run_id}.rrd", angles,
                                    detail).path)
    return paths


def read_recording(path: str | Path) -> dict[str, Any]:
    """{entity path: {component: {step: value}}} of temporal data plus ``"static"`` (same shape
    without the step level) and ``"properties"``. Values are Python lists as stored; world
    coordinates are in viewer space (y negated, see :func:`to_view`)."""
    temporal: dict[str, dict[str, dict[int, Any]]] = {}
    static: dict[str, dict[str, Any]] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        rb = chunk.to_record_batch()
        comps = [c for c in rb.schema.names if ":" in c and not c.startswith("rerun.")]
        if chunk.is_static:
            ent = static.setdefault(chunk.entity_path, {})
            for c in rb.schema.names:  # archetype components and plain values (properties)
                if not c.startswith("rerun.") and c != "step":
                    ent[c] = rb.column(c)[rb.num_rows - 1].as_py()
            continue
        if "step" not in rb.schema.names:
            continue
        steps = rb.column("step").to_pylist()
        ent = temporal.setdefault(chunk.entity_path, {})
        for c in comps:
            col = rb.column(c).to_pylist()
            dest = ent.setdefault(c, {})
            for s, v in zip(steps, col, strict=True):
                if v is not None:
                    dest[s] = v
    props = {k[len("/__properties/"):]: v for k, v in static.items()
             if k.startswith("/__properties/")}
    return {"temporal": temporal, "static": static, "properties": props}
