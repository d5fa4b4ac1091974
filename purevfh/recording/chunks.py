"""Rerun chunks built straight from NumPy arrays: the hot path of every recording.

``rec.log`` and ``rec.send_columns`` with an archetype's ``.columns()`` convert each call
through Rerun's Python archetype layer (~0.1-0.4 ms per call, measured on 0.41). A sweep
records about ten entities per run for thousands of runs, so the recorders build the Arrow
arrays themselves, with the component descriptors and Arrow types Rerun itself uses (taken once
from the archetypes), wrap them in ``rr.chunk.Chunk.from_columns`` (~0.04 ms per chunk) and
hand whole lists of chunks to ``rec.send_chunks``. The chunks are the same as the archetype
calls would send (same entity, descriptors and values), so the viewer and the readers see no
difference.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr

Chunk = rr.chunk.Chunk


class _Arrow:
    """Minimal ComponentBatchLike around a ready pyarrow array."""

    def __init__(self, array: pa.Array):
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


@cache
def _vec_type(k: int) -> pa.DataType:
    """Rerun's type of a k-vector of float32 (Position2D, Vector2D, Translation3D, quaternion)."""
    return pa.list_(pa.field("item", pa.float32(), nullable=False), k)


def vectors(a: np.ndarray) -> pa.Array:
    """(n, k) numbers -> Arrow array of n float32 k-vectors (one zero-copy buffer)."""
    a = np.ascontiguousarray(a, dtype=np.float32)
    return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), type=_vec_type(a.shape[1]))


def floats(a: np.ndarray) -> pa.Array:
    """(n,) numbers -> float64 Arrow array (Scalars)."""
    return pa.array(np.ascontiguousarray(a, dtype=np.float64))


def column(descriptor, values: pa.Array, per_row: int | np.ndarray | None = None
           ) -> rr.ComponentColumn:
    """A component column: one value per row, ``per_row`` values per row (an int), or the given
    row lengths (an array)."""
    if per_row is None:
        return rr.ComponentColumn(descriptor, _Arrow(values))
    if np.isscalar(per_row):
        k = int(per_row)
        offsets = np.arange(0, len(values) + 1, k, dtype=np.int32) if k else np.zeros(
            1, np.int32)
        return rr.ComponentColumn(descriptor, _Arrow(values), offsets=offsets)
    offsets = np.concatenate([[0], np.cumsum(per_row)]).astype(np.int32)
    return rr.ComponentColumn(descriptor, _Arrow(values), offsets=offsets)


def temporal(path: str, steps: np.ndarray, columns: list[rr.ComponentColumn]) -> Chunk:
    """A chunk of ``path`` on the ``step`` timeline (sequence), one row per step."""
    return Chunk.from_columns(path, [rr.TimeColumn("step", sequence=steps)], columns)


def static_columns(archetype) -> list[rr.ComponentColumn]:
    """The columns of one static row of ``archetype`` (or of a list of described component
    batches); reusable: cache them where many runs log the same static values."""
    cols = []
    batches = archetype if isinstance(archetype, list) else archetype.as_component_batches()
    for b in batches:
        arr = b.as_arrow_array()
        cols.append(rr.ComponentColumn(b.component_descriptor(), _Arrow(arr),
                                       offsets=np.array([0, len(arr)], np.int32)))
    return cols


def static(path: str, archetype_or_columns) -> Chunk:
    """The static chunk ``rec.log(path, archetype, static=True)`` would send (or of columns
    from :func:`static_columns`)."""
    cols = archetype_or_columns if isinstance(archetype_or_columns, list) else \
        static_columns(archetype_or_columns)
    return Chunk.from_columns(path, [], cols)


_PA_TYPES = ((bool, pa.bool_()), (int, pa.int64()), (float, pa.float64()), (str, pa.string()))


def value_columns(**fields: Any) -> list[rr.ComponentColumn]:
    """One static row of plain values (what ``rr.AnyValues(**fields)`` logs): one component
    per field, named as the field, bool / int64 / float64 / string."""
    cols = []
    for name, v in fields.items():
        ty = next(t for py, t in _PA_TYPES if isinstance(v, py))
        cols.append(rr.ComponentColumn(rr.ComponentDescriptor(name),
                                       _Arrow(pa.array([v], type=ty)),
                                       offsets=np.array([0, 1], np.int32)))
    return cols


def values(path: str, **fields: Any) -> Chunk:
    """The static chunk of ``rr.AnyValues(**fields)`` at ``path`` (what ``send_property``
    writes at ``/__properties/<name>``)."""
    return Chunk.from_columns(path, [], value_columns(**fields))
