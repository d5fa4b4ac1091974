"""Where a run starts and ends: the robot's clearance at the path's first and last waypoint.

A run whose robot overlaps an obstacle at its start ends as a collision at t = 0 (the time loop
measures clearance before anything moves), so the expansion refuses it; a goal on which the
robot cannot stand is reported as a warning (the robot may still stop within its goal radius).
The clearances are those of the time loop's own collision test (``purevfh.sim.geometry
.clearance_all`` minus the robot radius, movers at t = 0), so a refused start is exactly a run
that would collide at step 0.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from .geometry import clearance_all
from .world import make_worlds, mover_circles

#: Clearances already computed, by the content of (layout, start, goal, radius): a sweep checks
#: the same world once per waypoint set and rules (BARN: 1,200 checks on 300 grids, the two modes
#: sharing start and goal). A grid enters by its table, which holds its content hash.
_CACHE: dict[str, tuple[float, float]] = {}
_CACHE_MAX = 4096


def endpoint_clearance_m(layout: dict[str, Any], start: list[float], goal: list[float],
                         radius_m: float) -> tuple[float, float]:
    """(start clearance with the movers at t = 0, goal clearance among the static obstacles)
    of a robot of ``radius_m`` [m]; negative = overlap. A pure function of its arguments'
    content, remembered by it."""
    try:
        key = json.dumps([layout, list(start), list(goal), radius_m], sort_keys=True)
    except (TypeError, ValueError):  # not JSON content: computed every time
        return _clearances(layout, start, goal, radius_m)
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_MAX:
            _CACHE.clear()
        _CACHE[key] = _clearances(layout, start, goal, radius_m)
    return _CACHE[key]


def _clearances(layout: dict[str, Any], start: list[float], goal: list[float],
                radius_m: float) -> tuple[float, float]:
    w = make_worlds([layout]).take(np.array([0, 0]))
    circles = w.circles.copy()
    if w.n_movers:  # movers count at the start (t = 0) only; they will have moved by the end
        moving = mover_circles(w, 0.0)
        moving[1] = np.nan  # padding rows: no obstacle for the goal lane
        circles = np.concatenate([circles, moving], axis=1)
    grid = (w.grids, w.grid_index) if w.has_grids else None
    d = clearance_all(np.array([start[0], goal[0]], dtype=np.float64),
                      np.array([start[1], goal[1]], dtype=np.float64), w.bounds, circles,
                      w.rects, w.walls, grid) - radius_m
    return float(d[0]), float(d[1])
