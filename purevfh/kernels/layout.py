"""The compiled kernels' data layout, derived from the schema and the recorded fields.

**Parameters.** A batch's lane parameters reach the kernels as one ``(N, P)`` float64 matrix:
column ``j`` holds :data:`purevfh.model.params.LANE_KEYS` ``[j]`` for every lane (ints, bools and
algorithm codes as exact small floats). Nothing here lists parameters by hand: :data:`P` names
every column after its dotted key with ``.`` replaced by ``_``
(``p[P.pure_pursuit_lookahead_m]``), so a parameter added to ``config.PARAMS`` is packed and
readable in a kernel without another edit. numba freezes ``P`` into the compiled code as
constants; :mod:`purevfh.kernels` drops the on-disk cache when this layout changes
(:func:`layout_signature`).

**Algorithms.** A lane's algorithm choices are columns too, holding the variant's code
(:mod:`purevfh.model.algorithms`); :data:`V` names the codes per choice parameter
(``p[P.navigator_law] == V.navigator_law.blend``), so the compiled loop branches on small
integers and one cached kernel serves every variant.

**Records.** The kernels write the recorded per-step fields (:data:`purevfh.model.interface.FIELDS`)
into one ``(N_REC, N, T+1)`` float64 array, row ``R.<name>`` for field ``<name>``
(``rec[R.theta, i, k]``), in the order of ``FIELDS``.

**Inputs.** The batch reaches the loop as a few named groups of arrays (:class:`Lanes`,
:class:`World`, :class:`Grids`, :class:`Paths`, :class:`Beams`, :class:`CellTables`; built by
:func:`purevfh.kernels.pack.pack`) and the results leave it in :class:`Records`.
"""

from __future__ import annotations

from collections import namedtuple
from typing import NamedTuple

import numpy as np

from purevfh.model import algorithms
from purevfh.model.interface import TRAJ_FIELDS
from purevfh.model.params import LANE_KEYS


def column_name(key: str) -> str:
    """The attribute of :data:`P` for a dotted key (``vfh.d_max_m`` -> ``vfh_d_max_m``)."""
    return key.replace(".", "_")


#: Column of the parameter matrix of each lane parameter, by dotted key.
COLUMN = {k: j for j, k in enumerate(LANE_KEYS)}
#: The same columns as attributes, for the kernels.
P = namedtuple("ParamColumns", [column_name(k) for k in LANE_KEYS])(*range(len(LANE_KEYS)))
#: Number of columns.
N_PARAMS = len(LANE_KEYS)
assert len(set(P._fields)) == N_PARAMS, "two parameters map to the same column name"


#: Variant codes per choice parameter, as attributes: ``V.navigator_law.blend``.
V = namedtuple("VariantCodes", [column_name(k) for k in algorithms.REGISTRY])(
    *(namedtuple(column_name(k) + "_codes", list(c))(*c.values())
      for k, c in ((k, algorithms.codes(k)) for k in algorithms.REGISTRY)))

#: Row of the record array of each recorded field (purevfh.model.interface.FIELDS), as attributes.
R = namedtuple("RecordRows", TRAJ_FIELDS)(*range(len(TRAJ_FIELDS)))
#: Number of recorded rows.
N_REC = len(TRAJ_FIELDS)


def pack_params(lanes: dict[str, np.ndarray], n: int) -> np.ndarray:
    """The (n, N_PARAMS) float64 parameter matrix of a batch's lane arrays (by dotted key)."""
    fp = np.empty((n, N_PARAMS))
    for key, j in COLUMN.items():
        fp[:, j] = lanes[key]
    return fp


def layout_signature() -> str:
    """What the compiled code freezes of the data layout (part of the cache key)."""
    from purevfh.sim.localization import STREAM_POSE_NOISE
    from purevfh.sim.sense.lidar import STREAM_DROPOUT, STREAM_RANGE_NOISE

    return repr((tuple(COLUMN.items()), R._fields, V, STREAM_RANGE_NOISE, STREAM_DROPOUT,
                 STREAM_POSE_NOISE))


class Lanes(NamedTuple):
    """Per-lane inputs: ``params`` (N, N_PARAMS) float64 (columns :data:`P`), ``seeds`` (N,)
    uint64 (noise streams), ``table`` (N,) int64 (the lane's VFH cell table in CellTables)."""

    params: np.ndarray
    seeds: np.ndarray
    table: np.ndarray


class World(NamedTuple):
    """Obstacles (purevfh.sim.world.WorldBatch): bounds (N, 4), circles (N, Mc, 3), rects
    (N, Mr, 5), walls (N, Mw, 4), bounce (N, Mb, 5), patrol (N, Mp, 7); NaN padding rows."""

    bounds: np.ndarray
    circles: np.ndarray
    rects: np.ndarray
    walls: np.ndarray
    bounce: np.ndarray
    patrol: np.ndarray


class Grids(NamedTuple):
    """Occupancy grids (purevfh.kernels.occupancy_geometry, built by pack.grid_arrays):
    ``index`` (N,) int64 (-1: none), ``cells`` (G, Hm+2, Wm+2) float32, ``gf`` (G, 3)
    resolution and origin, ``gm`` (G, 3) int64 height, width, k, ``dist`` and ``feat`` the
    EDT, ``bnd`` (G, 6, K) float64 column, row and open-side flags of each grid's boundary cells
    (occupied, with a free or outside 4-neighbour; the scan's cast tests only these,
    pack.boundary_cells) and ``nbnd`` (G,) int64 their number."""

    index: np.ndarray
    cells: np.ndarray
    gf: np.ndarray
    gm: np.ndarray
    dist: np.ndarray
    feat: np.ndarray
    bnd: np.ndarray
    nbnd: np.ndarray


class Paths(NamedTuple):
    """Reference polylines (purevfh.sim.follow.pure_pursuit.PathBatch): points (N, P, 2),
    seg_len (N, P-1), cum (N, P), total (N,), n_points (N,) int64."""

    points: np.ndarray
    seg_len: np.ndarray
    cum: np.ndarray
    total: np.ndarray
    n_points: np.ndarray


class Beams(NamedTuple):
    """The batch's beam fan: robot-frame unit vectors ``cos``, ``sin`` zero-padded to a multiple
    of 32 beams (full vector loops), the beam count ``n`` and the angular layout of
    pack.beam_layout (``first`` angle [rad], ``spacing`` [rad] (0: no culling), ``period``
    [beams]) and the beam angles (B,) [rad] themselves (sim.sense.lidar.beam_angles)."""

    cos: np.ndarray
    sin: np.ndarray
    n: int
    first: float
    spacing: float
    period: float
    angles: np.ndarray


class CellTables(NamedTuple):
    """VFH cell tables (pack.cell_table): ``dist`` (Q, side, side) and ``sector`` (Q, side,
    side) int32 of every cell, ``extent`` (Q,) int64 (-1: no table), ``hash_size`` of
    certainty_histogram's hash."""

    dist: np.ndarray
    sector: np.ndarray
    extent: np.ndarray
    hash_size: int


class Records(NamedTuple):
    """The loop's results: ``rec`` (N_REC, N, T+1) rows :data:`R`, ``outcome`` (N,) int8,
    ``end_step`` (N,) int64, ``recovery_s`` (N,) total recovery time [s]."""

    rec: np.ndarray
    outcome: np.ndarray
    end_step: np.ndarray
    recovery_s: np.ndarray


class Capture(NamedTuple):
    """The per-step captured arrays of a recording (purevfh.model.interface.CAPTURE_FIELDS), written
    by the loop when ``ranges`` has rows (size 0 when capture is off: one compiled kernel, and a
    branch per step is all capture costs then). Lane i's step k is row ``i * rows + k``:
    ``ranges`` (C, B) float32, ``hist`` (C, S) float32 (smoothed), ``valley`` (C, 2) int32 (lo,
    hi; -1: none), ``lookahead`` (C, 2) float64 (world x, y [m]), ``movers`` (C, M, 3) float64
    (x, y, r [m]; NaN padding rows stay NaN), ``tracks`` (C, K, 7) float64 (the prediction's
objects, purevfh.sim.track.prediction.TRACK_COLUMNS; K = 0 without prediction), C = N * rows.
Rows after a lane's end step are not
    written (purevfh.kernels.capture explains why that keeps memory to the steps run)."""

    ranges: np.ndarray
    hist: np.ndarray
    valley: np.ndarray
    lookahead: np.ndarray
    movers: np.ndarray
    tracks: np.ndarray
    rows: int
