"""Batches: resolved runs that share array shapes, stacked into per-lane arrays.

A batch is what one vectorized simulation runs. Runs can share a batch when they agree on the
parameters that fix array shapes or the time grid (:data:`SHAPE_KEYS`); everything else becomes a
per-lane array of shape (N,) under the parameter's dotted name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import PARAMS
from .grid import RunSpec
from .sim.pure_pursuit import PathBatch, make_paths
from .sim.world import WorldBatch, make_worlds

#: Parameters that must be equal within a batch (array shapes, the time step).
SHAPE_KEYS = ("sensor.beams", "vfh.sectors", "sim.dt_s")


@dataclass(frozen=True)
class Batch:
    """N runs stacked for one vectorized simulation."""

    specs: list[RunSpec]
    lanes: dict[str, np.ndarray]  # dotted parameter name -> (N,) array
    paths: PathBatch
    world: WorldBatch
    seeds: np.ndarray  # (N,) uint64
    beams: int
    sectors: int
    dt_s: float

    @property
    def n(self) -> int:
        return len(self.specs)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.lanes[key]


def shape_key(spec: RunSpec) -> tuple:
    return tuple(spec.params[k] for k in SHAPE_KEYS)


def make_batch(specs: list[RunSpec]) -> Batch:
    """Stack runs that share SHAPE_KEYS into a Batch."""
    if not specs:
        raise ValueError("empty batch")
    keys = {shape_key(s) for s in specs}
    if len(keys) != 1:
        raise ValueError(f"runs with different {SHAPE_KEYS} cannot share a batch: {keys}")
    lanes = {}
    for k, p in PARAMS.items():
        if p.kind in (int, float, bool):
            dtype = {int: np.int64, float: np.float64, bool: np.bool_}[p.kind]
            lanes[k] = np.array([s.params[k] for s in specs], dtype=dtype)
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


def group_into_batches(specs: list[RunSpec], max_lanes: int) -> list[list[RunSpec]]:
    """Split runs into shape-compatible groups of at most max_lanes, order preserved."""
    groups: dict[tuple, list[RunSpec]] = {}
    for s in specs:
        groups.setdefault(shape_key(s), []).append(s)
    out = []
    for g in groups.values():
        out.extend(g[i : i + max_lanes] for i in range(0, len(g), max_lanes))
    return out
