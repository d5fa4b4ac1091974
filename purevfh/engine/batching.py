"""Batches: resolved runs that share array shapes, stacked into per-lane arrays.

A batch is what one vectorized simulation runs. Runs can share a batch when they agree on the
parameters that fix array shapes, the time grid or the beam layout (:data:`SHAPE_KEYS`, the
schema's ``scope = "batch"`` keys); every numeric parameter becomes a per-lane array of shape
(N,) under its dotted name, and every algorithm choice (``navigator.law``, ...) an int64 array of
its variants' codes (:mod:`purevfh.model.algorithms`).
"""

from __future__ import annotations

import numpy as np

from purevfh.model import algorithms
from purevfh.model.budget import MAX_BATCH_BYTES, fmt_bytes, lane_step_bytes, steps_per_run
from purevfh.model.errors import ConfigError
from purevfh.model.params import NOT_PACKED, PARAMS
from purevfh.model.spec import RunSpec
from purevfh.sim.batch import SHAPE_KEYS, Batch, shape_key
from purevfh.sim.follow.pure_pursuit import make_paths
from purevfh.sim.world import make_worlds

#: The lane array dtype of every numeric parameter, and the codes of every algorithm choice.
_NUMBER_DTYPES = {k: {int: np.int64, float: np.float64, bool: np.bool_}[p.kind]
                  for k, p in PARAMS.items()
                  if not p.choices and p.kind in (int, float, bool) and k not in NOT_PACKED}


_CODES = {k: algorithms.codes(k) for k, p in PARAMS.items() if p.choices}


def make_batch(specs: list[RunSpec]) -> Batch:
    """Stack runs that share SHAPE_KEYS into a Batch."""
    if not specs:
        raise ValueError("empty batch")
    keys = {shape_key(s) for s in specs}
    if len(keys) != 1:
        raise ValueError(f"runs with different {SHAPE_KEYS} cannot share a batch: {keys}")
    lanes = {k: np.array([s.params[k] for s in specs], dtype=dtype)
             for k, dtype in _NUMBER_DTYPES.items()}
    for k, code in _CODES.items():  # an algorithm: its registered code (purevfh.model.algorithms)
        lanes[k] = np.array([code[s.params[k]] for s in specs], dtype=np.int64)
    return Batch(
        specs=list(specs),
        lanes=lanes,
        paths=make_paths([s.waypoints for s in specs]),
        world=make_worlds([s.layout for s in specs]),
        seeds=np.array([s.params["scenario.seed"] for s in specs], dtype=np.uint64),
        beams=int(specs[0].params["sensor.beams"]),
        sectors=int(specs[0].params["vfh.sectors"]),
        dt_s=float(specs[0].params["sim.dt_s"]),
    )


def group_into_batches(specs: list[RunSpec], max_lanes: int, capture: bool = False,
                       budget_bytes: int = MAX_BATCH_BYTES) -> list[list[RunSpec]]:
    """Split runs into shape-compatible groups of at most max_lanes lanes whose memory (lanes x
    rows of the longest run x bytes per lane and step, :mod:`purevfh.model.budget`; ``capture`` for
    re-simulations that keep scans and histograms) stays within ``budget_bytes``; order
    preserved. Lanes are independent, so the grouping changes no number. A run that alone
    exceeds the budget raises ConfigError (config.check_run refuses such runs when expanding)."""
    groups: dict[tuple, list[RunSpec]] = {}
    for s in specs:
        groups.setdefault(shape_key(s), []).append(s)
    out = []
    for g in groups.values():
        chunk: list[RunSpec] = []
        rows = per_step = 0
        for s in g:
            r = steps_per_run(s.params["sim.max_time_s"], s.params["sim.dt_s"]) + 1
            b = lane_step_bytes(s.params, len(s.layout.get("movers", [])), capture)
            if r * b > budget_bytes:
                raise ConfigError(f"run {s.label} ({s.run_id}): {r} recorded steps x {b} B per "
                                  f"step needs {fmt_bytes(r * b)}, over the batch budget "
                                  f"{fmt_bytes(budget_bytes)} (budget.MAX_BATCH_BYTES)")
            r2, b2 = max(rows, r), max(per_step, b)
            if chunk and (len(chunk) >= max_lanes or (len(chunk) + 1) * r2 * b2 > budget_bytes):
                out.append(chunk)
                chunk, r2, b2 = [], r, b
            chunk.append(s)
            rows, per_step = r2, b2
        if chunk:
            out.append(chunk)
    return out
