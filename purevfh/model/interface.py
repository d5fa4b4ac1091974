"""The engine interface: what every simulation engine returns, in one import-light module.

An engine is a function ``simulate(batch) -> SimResult`` that runs every lane of a
:class:`purevfh.sim.batch.Batch` to its end. Two implement it: the NumPy reference
(:func:`purevfh.sim.simulate.simulate_reference`) and the compiled kernels
(:func:`purevfh.kernels.simulate_numba`); both can also capture per-step scans and histograms
for recordings (``capture=True``, the same arrays); :mod:`purevfh.engine.dispatch` chooses between
them. Both engines import this module and never :mod:`purevfh.engine.dispatch`; the reference never
imports the kernels (the kernels use a few reference helpers: the beam angles, the cell
tables' expressions, the noise streams), so no import cycle runs through the model.

Defined here, once for every consumer:

* the outcome codes (:data:`OUTCOMES`);
* the recorded per-step fields (:data:`FIELDS`): the reference's buffers, the kernels' record
  rows (:mod:`purevfh.kernels.layout`), ``SimResult.traj`` and the trajectory Parquet columns
  with their units and stored dtypes (:mod:`purevfh.engine.runner`) all derive from this list;
* the captured per-step arrays of a recording (:data:`CAPTURE_FIELDS`);
* :class:`SimResult` and :class:`Engine` (a name, its simulate function, whether it captures).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

RUNNING, GOAL, COLLISION, TIMEOUT, STUCK = 0, 1, 2, 3, 4
#: Outcome code -> name (the metrics' ``outcome`` column).
OUTCOMES = {RUNNING: "running", GOAL: "goal", COLLISION: "collision", TIMEOUT: "timeout",
            STUCK: "stuck"}


@dataclass(frozen=True)
class Field:
    """One recorded per-step value: its key in ``SimResult.traj``, its trajectory Parquet column
    (unit in the name), the dtype it is stored with and what it is."""

    name: str
    column: str
    stored: str
    doc: str


#: The recorded per-step fields, in trajectory-file column order. Every engine records each of
#: them for every lane and step ``0..end_step`` (float64 arrays (N, T+1), held after the end).
FIELDS = (
    Field("t", "t_s", "float64", "time of the step [s]"),
    Field("x", "x_m", "float32", "position x [m]"),
    Field("y", "y_m", "float32", "position y [m]"),
    Field("theta", "theta_rad", "float32", "heading [rad]"),
    Field("v", "v_mps", "float32", "applied linear velocity during the step [m/s] (0 at the end)"),
    Field("omega", "omega_radps", "float32", "applied angular velocity during the step [rad/s]"),
    Field("cte", "cte_m", "float32", "cross-track error: distance to the reference path [m]"),
    Field("steer", "steer_rad", "float32", "avoidance steering direction, robot frame [rad] "
          "(NaN: no valley)"),
    Field("target", "target_rad", "float32", "target direction (lookahead point), robot frame "
          "[rad]"),
    Field("clearance", "clearance_m", "float32", "distance footprint - nearest obstacle [m]"),
    Field("progress", "progress_m", "float32", "arc length of the path projection [m]"),
    Field("recovering", "recovering", "bool", "in recovery (no valley) during the step"),
    Field("heading_error", "heading_error_rad", "float32", "heading minus the path tangent at "
          "the projection [rad]"),
    Field("est_err_xy", "est_err_xy_m", "float32", "distance from the pose the controller saw "
          "to the true pose (localization.*; 0 without error) [m]"),
    Field("est_err_heading", "est_err_heading_rad", "float32", "the controller's heading minus "
          "the true heading, wrapped [rad]"),
)
#: The field names (``SimResult.traj`` keys), in order.
TRAJ_FIELDS = tuple(f.name for f in FIELDS)
#: Field name -> trajectory Parquet column.
TRAJ_COLUMN_OF = {f.name: f.column for f in FIELDS}

#: Captured per-step arrays of a recording run (either engine, ``capture=True``): name ->
#: (per-step shape, dtype, value before the first step), the shape in the batch's B beams, S
#: sectors, M movers and K track rows; ``SimResult.capture[name]`` is (N, T+1, *shape).
CAPTURE_FIELDS = {
    "ranges": (("B",), "float32", 0),  # the scan [m]
    "hist": (("S",), "float32", 0),  # the smoothed polar histogram
    "valley_lo": ((), "int32", -1),  # the candidate valley's first sector (-1: none)
    "valley_hi": ((), "int32", -1),  # its last sector
    "lookahead": ((2,), "float64", 0),  # the lookahead point x, y [m]
    "movers": (("M", 3), "float64", 0),  # the moving circles x, y, r [m]
    # the prediction's objects (vfh.prediction != none; K = 0 otherwise): x, y [m], vx, vy
    # [m/s], id, confirmed, predicted (purevfh.sim.track.prediction.TRACK_COLUMNS; NaN: empty)
    "tracks": (("K", 7), "float64", float("nan")),
}


@dataclass
class SimResult:
    """Outcome and per-step arrays of one batch; arrays are (N, T+1), valid to end_step."""

    outcome: Any  # (N,) int8, codes in OUTCOMES
    end_step: Any  # (N,) int64 index of the last recorded step
    traj: dict[str, Any]  # TRAJ_FIELDS -> (N, T+1) float64
    recovery_time_s: Any  # (N,)
    dt_s: float
    capture: dict[str, Any] = field(default_factory=dict)  # CAPTURE_FIELDS -> (N, T+1, ...)

    def lane_traj(self, i: int) -> dict[str, Any]:
        n = int(self.end_step[i]) + 1
        return {k: v[i, :n] for k, v in self.traj.items()}


@dataclass(frozen=True)
class Engine:
    """A simulation engine: its name, ``simulate(batch) -> SimResult`` (``capture=True`` only
    when ``can_capture``), whether it can capture per-step data, and what it is."""

    name: str
    simulate: Callable[..., SimResult]
    can_capture: bool
    doc: str
