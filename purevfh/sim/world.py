"""Geometric worlds: static obstacles, an outer boundary and moving circles, batched per lane.

A *layout* (one lane's world, as written in a config) is a mapping with optional keys

* ``bounds = [xmin, ymin, xmax, ymax]`` [m] - the outer boundary wall (required);
* ``circles = [[x, y, r], ...]`` [m];
* ``rectangles = [[cx, cy, width, height, angle_deg], ...]`` - rotated rectangles, angle
  counter-clockwise [deg];
* ``walls = [[x0, y0, x1, y1], ...]`` - zero-thickness wall segments [m];
* ``grid = {...}`` - a static occupancy grid (resolved by :mod:`purevfh.study.config`; see
  :mod:`purevfh.worlds.occupancy` and :mod:`purevfh.sim.occupancy_geometry`);
* ``movers = [{...}, ...]`` - moving circles, each either
  ``{kind = "bounce", radius = r, position = [x, y], velocity = [vx, vy]}`` (constant velocity,
  elastic reflection off the boundary) or
  ``{kind = "patrol", radius = r, a = [x, y], b = [x, y], speed_mps = s, phase = f}`` (back and
  forth between a and b at constant speed, starting the fraction ``f`` of the way from a to b).

:func:`parse_layout` is the one reader of this table (its defaults: a rectangle's angle 0 deg, a
mover's kind ``bounce``, a patrol's phase 0): the batch arrays, the recordings and the report's
world drawings all take a :class:`Layout` from it. Tables are validated before
(:mod:`purevfh.worlds.validate`).

Mover positions are closed-form functions of time (triangle waves), so they are deterministic,
independent of the step size and cost nothing to "integrate". Movers only move; they do not
react to robots or to each other.

Batched arrays (``WorldBatch``) pad each obstacle kind to a common count with NaN rows. Grids
are stored once per distinct grid (``grids``, a :class:`~purevfh.sim.occupancy_geometry.GridSet`)
and referenced by a per-lane index ``grid_index`` (-1 = no grid); ``take`` and ``lane`` select
lanes and keep sharing the same GridSet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .occupancy_geometry import GridSet, make_grid_set

#: Field widths of the batched obstacle arrays.
CIRCLE_COLS = 3  # x, y, r
RECT_COLS = 5  # cx, cy, half_w, half_h, angle_rad
WALL_COLS = 4  # x0, y0, x1, y1
BOUNCE_COLS = 5  # x0, y0, vx, vy, r
PATROL_COLS = 7  # ax, ay, bx, by, speed, r, phase


@dataclass(frozen=True)
class WorldBatch:
    """Obstacles of N lanes. Shapes: bounds (N,4), circles (N,Mc,3), rects (N,Mr,5),
    walls (N,Mw,4), bounce (N,Mb,5), patrol (N,Mp,7); padding rows are NaN."""

    bounds: np.ndarray
    circles: np.ndarray
    rects: np.ndarray
    walls: np.ndarray
    bounce: np.ndarray
    patrol: np.ndarray
    grid_index: np.ndarray | None = None  # (N,) int64, -1 = no grid; None = no grids at all
    grids: GridSet | None = None  # shared by all lanes

    @property
    def n_movers(self) -> int:
        return self.bounce.shape[1] + self.patrol.shape[1]

    @property
    def has_grids(self) -> bool:
        return self.grids is not None and self.grid_index is not None and bool(
            np.any(self.grid_index >= 0))

    def lane(self, i: int) -> WorldBatch:
        """The world of lane i as a one-lane batch."""
        return self.take(np.arange(i, i + 1))

    def take(self, idx: np.ndarray) -> WorldBatch:
        """The worlds of the lanes ``idx`` (int array) as a batch, in that order."""
        gi = None if self.grid_index is None else self.grid_index[idx]
        return WorldBatch(*(getattr(self, f)[idx] for f in _LANE_FIELDS), grid_index=gi,
                          grids=self.grids)


_LANE_FIELDS = ("bounds", "circles", "rects", "walls", "bounce", "patrol")


@dataclass(frozen=True)
class Rect:
    """A rotated rectangle: centre [m], full width and height [m], angle [deg] ccw."""

    cx: float
    cy: float
    width: float
    height: float
    angle_deg: float


@dataclass(frozen=True)
class Bounce:
    """A circle moving at constant velocity, reflected by the boundary."""

    x: float
    y: float
    vx: float
    vy: float
    radius: float


@dataclass(frozen=True)
class Patrol:
    """A circle going back and forth between a and b at speed_mps, starting the fraction phase
    of the way from a."""

    ax: float
    ay: float
    bx: float
    by: float
    speed_mps: float
    radius: float
    phase: float


@dataclass(frozen=True)
class Layout:
    """One layout table (module docstring) read once, with every default applied: bounds
    ``(xmin, ymin, xmax, ymax)`` or None, circles ``(x, y, r)`` and walls ``(x0, y0, x1, y1)``
    (the numbers as written), the grid table or None."""

    bounds: tuple[float, float, float, float] | None
    circles: tuple[tuple[float, float, float], ...]
    rects: tuple[Rect, ...]
    walls: tuple[tuple[float, float, float, float], ...]
    bounce: tuple[Bounce, ...]
    patrol: tuple[Patrol, ...]
    grid: dict[str, Any] | None


def parse_layout(layout: dict[str, Any]) -> Layout:
    """The obstacles of a (validated) layout table."""
    def floats(row, n):
        return tuple(map(float, row[:n]))

    bounce, patrol = [], []
    for m in layout.get("movers", []):
        if m.get("kind", "bounce") == "bounce":
            bounce.append(Bounce(*floats(m["position"], 2), *floats(m["velocity"], 2),
                                 float(m["radius"])))
        else:
            patrol.append(Patrol(*floats(m["a"], 2), *floats(m["b"], 2), float(m["speed_mps"]),
                                 float(m["radius"]), float(m.get("phase", 0.0))))
    b = layout.get("bounds")
    return Layout(
        bounds=floats(b, 4) if b is not None else None,
        circles=tuple(map(tuple, layout.get("circles", ()))),  # rows of 3 (validated)
        rects=tuple(Rect(*floats(r, 4), float(r[4]) if len(r) > 4 else 0.0)
                    for r in layout.get("rectangles", [])),
        walls=tuple(map(tuple, layout.get("walls", ()))),  # rows of 4 (validated)
        bounce=tuple(bounce), patrol=tuple(patrol), grid=layout.get("grid"))


def _rows(layout: dict[str, Any]) -> dict[str, list[list[float]]]:
    """The batch rows of one layout (field widths of the batched arrays)."""
    lay = parse_layout(layout)
    return {
        "circles": [list(c) for c in lay.circles],
        "rects": [[r.cx, r.cy, 0.5 * r.width, 0.5 * r.height, math.radians(r.angle_deg)]
                  for r in lay.rects],
        "walls": [list(w) for w in lay.walls],
        "bounce": [[m.x, m.y, m.vx, m.vy, m.radius] for m in lay.bounce],
        "patrol": [[m.ax, m.ay, m.bx, m.by, m.speed_mps, m.radius, m.phase]
                   for m in lay.patrol],
    }


def _stack(rows: list[list[list[float]]], cols: int) -> np.ndarray:
    m = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), m, cols), np.nan)
    for i, r in enumerate(rows):
        if r:
            out[i, : len(r)] = np.asarray(r, dtype=np.float64)
    return out


def _grids(layouts: list[dict[str, Any]]) -> tuple[np.ndarray | None, GridSet | None]:
    """Per-lane grid index and the distinct grids (by content hash) of the layouts."""
    if not any("grid" in lay for lay in layouts):
        return None, None
    from purevfh.worlds.occupancy import grid_from_table

    order: dict[str, int] = {}
    found = []
    index = np.full(len(layouts), -1, dtype=np.int64)
    for i, lay in enumerate(layouts):
        if "grid" not in lay:
            continue
        g = grid_from_table(lay["grid"])
        if g.sha256 not in order:
            order[g.sha256] = len(found)
            found.append(g)
        index[i] = order[g.sha256]
    return index, make_grid_set(found)


def make_worlds(layouts: list[dict[str, Any]]) -> WorldBatch:
    """Stack per-lane layouts (see module docstring) into NaN-padded arrays."""
    rows = [_rows(lay) for lay in layouts]
    grid_index, grids = _grids(layouts)
    return WorldBatch(
        bounds=np.asarray([lay["bounds"] for lay in layouts], dtype=np.float64).reshape(-1, 4),
        circles=_stack([r["circles"] for r in rows], CIRCLE_COLS),
        rects=_stack([r["rects"] for r in rows], RECT_COLS),
        walls=_stack([r["walls"] for r in rows], WALL_COLS),
        bounce=_stack([r["bounce"] for r in rows], BOUNCE_COLS),
        patrol=_stack([r["patrol"] for r in rows], PATROL_COLS),
        grid_index=grid_index,
        grids=grids,
    )


def triangle_wave(u: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Reflect an unbounded coordinate u into [0, span]: 0..span..0 with period 2*span."""
    span = np.maximum(span, 1e-12)
    w = np.mod(u, 2.0 * span)
    return np.where(w <= span, w, 2.0 * span - w)


def mover_circles(world: WorldBatch, t_s: float | np.ndarray) -> np.ndarray:
    """Moving obstacles at time t [s] as circles (N, Mb+Mp, 3); NaN rows stay NaN."""
    return movers_at(world.bounds, world.bounce, world.patrol, t_s)


def movers_at(bounds: np.ndarray, b: np.ndarray, p: np.ndarray,
              t_s: float | np.ndarray) -> np.ndarray:
    """:func:`mover_circles` from a batch's ``bounds`` (N, 4), ``bounce`` (N, Mb, 5) and
    ``patrol`` (N, Mp, 7) arrays: elementwise in the lanes, so any rows of them (one per
    (lane, time) pair, with ``t_s`` (N,)) give the same numbers."""
    t = np.asarray(t_s, dtype=np.float64)
    t = t[:, None] if t.ndim == 1 else t
    lo = bounds[:, None, :2] + b[..., 4:5]
    hi = bounds[:, None, 2:] - b[..., 4:5]
    pos = lo + triangle_wave(b[..., 0:2] - lo + b[..., 2:4] * t[..., None], hi - lo)
    bounce = np.concatenate([pos, b[..., 4:5]], axis=-1)
    seg = p[..., 2:4] - p[..., 0:2]
    length = np.hypot(seg[..., 0], seg[..., 1])
    s = triangle_wave(p[..., 6] * length + p[..., 4] * t, length)
    frac = s / np.maximum(length, 1e-12)
    patrol = np.concatenate([p[..., 0:2] + frac[..., None] * seg, p[..., 5:6]], axis=-1)
    return np.concatenate([bounce, patrol], axis=1)


def all_circles(world: WorldBatch, t_s: float) -> np.ndarray:
    """Static circles and movers at time t as one (N, Mc+Mb+Mp, 3) array."""
    if world.n_movers == 0:
        return world.circles
    return np.concatenate([world.circles, mover_circles(world, t_s)], axis=1)
