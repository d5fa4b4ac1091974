"""The avoidance stage: a steering direction per lane by its ``vfh.variant``.

:data:`VARIANTS` is the stage's table (:class:`purevfh.sim.variants.StageTable`): variant name
-> a function ``(q: AvoidInputs, p, angles, sectors) -> AvoidOut`` over the lanes that use it;
:func:`avoid`, the one call of the time loop (:func:`purevfh.sim.simulate.step`), runs it. What
the loop needs from a variant, per lane (:class:`AvoidOut`): the steering direction (NaN: none),
the density straight ahead (the navigator's optional speed reduction), a histogram (S,) and
valley bounds for recordings, and the variant's state for the next step (:class:`AvoidState`).

* ``report`` (:func:`report`, :mod:`.vfh`): the smoothed histogram ``h~``, its density straight
  ahead, the candidate valley; no state of its own (its previous direction is the loop's
  previous steering direction, ``AvoidInputs.prev_rel``).
* ``vfh_plus`` (:func:`vfh_plus`, :mod:`.vfh_plus`): the polar obstacle density ``h``
  (:func:`.vfh_plus.polar_density`) and its value in the sector containing the heading
  (``vfh_plus.sector_of(0)``), valley bounds -1 (no valley in this sense). For recordings ``h``
  is rolled into the report's sector order (entry k = VFH+ sector ``k + S // 4``, centred
  within half a sector of the report's sector k at ``k alpha - pi/2`` when 4 divides S), so the
  recording's bars stand at the right angles. Its state: MATLAB's previous direction (robot
  frame) and the binary histogram.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from purevfh.model import algorithms

from ..variants import StageTable
from . import vfh
from . import vfh_plus as plus


class AvoidState(NamedTuple):
    """What a variant keeps between steps, per lane: VFH+'s previous direction [rad] (N,) (0 at
    the start) and blocked sectors (N, S) (all free at the start; S columns only when a lane of
    the batch uses VFH+, :func:`initial_state`). A variant without state passes it on."""

    prev_rad: np.ndarray
    blocked: np.ndarray


class AvoidInputs(NamedTuple):
    """The stage's inputs per lane: the scan (N, B) [m], the direction to aim at [rad, robot
    frame] (the lookahead point's, or the recovery's boundary heading), the previous steering
    direction in the current robot frame [rad] (NaN: none) and the variant's state."""

    ranges: np.ndarray
    aim_rel: np.ndarray
    prev_rel: np.ndarray
    state: AvoidState


class AvoidOut(NamedTuple):
    """The stage's output per lane: steering direction [rad] (N,) (NaN: none), density straight
    ahead (N,), histogram for recordings (N, S), valley bounds (N,) int64 (-1: none) and the
    state after the step."""

    steer_rel: np.ndarray
    density_ahead: np.ndarray
    hist: np.ndarray
    valley_lo: np.ndarray
    valley_hi: np.ndarray
    state: AvoidState


def report(q: AvoidInputs, p, angles, sectors: int) -> AvoidOut:
    """``vfh.variant = "report"``: the lab report's VFH (:func:`.vfh.vfh_step`)."""
    weight = vfh.return_weight(angles.size, p["sensor.fov_deg"], p["vfh.beam_spacing_weight"])
    res = vfh.vfh_step(
        q.ranges, angles, q.aim_rel, range_max_m=p["sensor.range_max_m"], a=p["vfh.a"],
        d_max_m=p["vfh.d_max_m"], cell_size_m=p["vfh.cell_size_m"], sectors=sectors,
        smoothing_window=p["vfh.smoothing_window"], valley_threshold=p["vfh.valley_threshold"],
        s_max=p["vfh.s_max"], prev_rel=q.prev_rel,
        prev_direction_weight=p["vfh.prev_direction_weight"], return_weight=weight)
    return AvoidOut(res.steer_rel, vfh.obstacle_density_ahead(res.h_smooth, sectors),
                    res.h_smooth, res.valley_lo, res.valley_hi, q.state)


def vfh_plus(q: AvoidInputs, p, angles, sectors: int) -> AvoidOut:
    """``vfh.variant = "vfh_plus"``: VFH+ (:func:`.vfh_plus.vfh_plus_step`), its density ahead
    and histogram as the module docstring says."""
    res = plus.vfh_plus_step(
        q.ranges, angles, q.aim_rel, q.state.prev_rad, q.state.blocked,
        sectors=sectors, range_max_m=p["sensor.range_max_m"], radius_m=p["robot.radius_m"],
        **{name: p[f"vfh_plus.{name}"] for name in plus.PARAMS})
    ahead = int(plus.sector_of(0.0, sectors))
    hist = np.roll(res.h, -(sectors // 4), axis=1)  # the report's sector order (docstring)
    n = res.steer_rel.shape[0]
    return AvoidOut(res.steer_rel, res.h[:, ahead].copy(), hist, np.full(n, -1, dtype=np.int64),
                    np.full(n, -1, dtype=np.int64),
                    AvoidState(plus.next_prev(res.steer_rel), res.blocked))


#: vfh.variant -> its implementation (algorithms.REGISTRY["vfh.variant"]).
VARIANTS = StageTable("vfh.variant", {"report": report, "vfh_plus": vfh_plus})


def avoid(q: AvoidInputs, p, angles, sectors: int) -> AvoidOut:
    """Every lane's avoidance by its ``vfh.variant``, each variant on its own lanes only."""
    return VARIANTS.run(p, q, angles, sectors)


def initial_state(variant_codes, sectors: int) -> AvoidState:
    """Every lane's state at the start (AvoidState); blocked sectors have ``sectors`` columns
    when a lane uses VFH+, else none (a batch without VFH+ carries no (N, S) state)."""
    codes = np.asarray(variant_codes)
    n = codes.shape[0]
    cols = sectors if np.any(codes == algorithms.code("vfh.variant", "vfh_plus")) else 0
    return AvoidState(np.zeros(n), np.zeros((n, cols), dtype=bool))
