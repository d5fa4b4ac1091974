"""A batch: resolved runs that share array shapes, stacked into per-lane arrays.

A batch is what one vectorized simulation runs, in either engine. Runs can share a batch when
they agree on the parameters that fix array shapes, the time grid or the beam layout
(:data:`SHAPE_KEYS`, the schema's ``scope = "batch"`` keys); every numeric parameter is a
per-lane array of shape (N,) under its dotted name, and every algorithm choice an int64 array of
its variants' codes (:mod:`purevfh.model.algorithms`). :mod:`purevfh.engine.batching` builds
batches from runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from purevfh.model.params import BATCH_KEYS
from purevfh.model.spec import RunSpec
from purevfh.sim.follow.pure_pursuit import PathBatch

from .world import WorldBatch

#: Parameters that must be equal within a batch (array shapes, the time step, the beam layout).
SHAPE_KEYS = BATCH_KEYS


@dataclass(frozen=True)
class Batch:
    """N runs stacked for one vectorized simulation."""

    specs: list[RunSpec]
    lanes: dict[str, np.ndarray]  # dotted parameter name -> (N,) array (codes for algorithms)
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
