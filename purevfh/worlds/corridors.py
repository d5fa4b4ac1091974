"""A corridor or doorway across the run's path: the narrow-passage generator.

``kind = "corridor"`` builds a straight passage of inner width ``width_m`` and length
``length_m`` from two wall blocks, one on each side, so the path runs through it::

    [layouts.door]
    bounds = [-2, -3, 12, 3]
    generate = { kind = "corridor", at_m = 5.0, width_m = 0.8, length_m = 0.2, wall_m = 3.0 }

A doorway is a short passage (``length_m`` the wall's thickness), a corridor a long one.

Geometry (:func:`corridor_rectangles`): ``P`` is the path point at arc length ``at_m`` [m] from
the start and ``phi`` the path's direction there; the passage's axis points along ``psi = phi +
angle_deg``. In the passage's frame (``u`` along the axis, ``w`` to its left) its centre ``O``
is ``P`` moved ``offset_m`` along ``w``; the free passage is ``|u| <= length_m / 2``, ``|w| <=
width_m / 2``, and the two blocks are ``|u| <= length_m / 2``, ``width_m / 2 <= |w| <= width_m
/ 2 + wall_m``: rectangles ``[cx, cy, length_m, wall_m, psi_deg]``. With ``wall_m`` reaching
the layout's bounds the passage is the only way to the goal.

Each of ``at_m, width_m, length_m, angle_deg, offset_m`` is a number or ``[low, high]``, drawn
uniformly with the run's ``scenario.seed`` (five draws in that order, in every run, from a
stream of its own), so ``seeds = N`` gives N passages. The parameter ``layout.width_m`` (> 0)
replaces the drawn width, which makes the width a sweep axis of one layout (the draws are taken
all the same, so the other keys keep their values). A passage closer than ``clearance_m`` to
the path's start or goal is refused (ConfigError naming the seed) before anything runs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError

from . import ranges, schema
from .polyline import path_point
from .ranges import span

__all__ = ["CORRIDOR_DEFAULTS", "check_corridor", "corridor_rectangles", "generate_corridor",
           "rect_distance"]

#: The keys of a ``kind = "corridor"`` table, with their defaults (purevfh.worlds.schema).
CORRIDOR_DEFAULTS: dict[str, Any] = schema.generator_defaults("corridor")
#: Stream salt of the corridor's draws (generators: circles 1, jitter 2, utrap 3).
SALT_CORRIDOR = 4
#: The drawn keys, in draw order.
DRAWN = ("at_m", "width_m", "length_m", "angle_deg", "offset_m")


def check_corridor(gen: dict[str, Any], where: str) -> None:
    """A ``kind = "corridor"`` table: its keys, and every value within its limits in
    :data:`purevfh.worlds.schema.GENERATORS` (ConfigError naming the key)."""
    ranges.check_table(gen, "corridor", where)


def corridor_rectangles(x: float, y: float, psi_rad: float, width_m: float, length_m: float,
                        wall_m: float, offset_m: float = 0.0) -> list[list[float]]:
    """The two wall blocks ``[cx, cy, length_m, wall_m, angle_deg]`` (left, right) of a
    passage centred ``offset_m`` to the left of ``(x, y)``, axis ``psi_rad``, inner width
    ``width_m`` (module docstring)."""
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    ox, oy = x - s * offset_m, y + c * offset_m
    w = 0.5 * width_m + 0.5 * wall_m  # the blocks' centres at u = 0, w = +-w
    deg = round(math.degrees(psi_rad), 6)
    return [[round(ox - s * side * w, 6), round(oy + c * side * w, 6), round(float(length_m), 6),
             round(float(wall_m), 6), deg] for side in (1.0, -1.0)]


def rect_distance(px: float, py: float, r: list[float]) -> float:
    """Distance [m] from a point to a rotated rectangle ``[cx, cy, w, h, angle_deg]`` (0
    inside)."""
    a = math.radians(r[4])
    dx, dy = px - r[0], py - r[1]
    lx = abs(math.cos(a) * dx + math.sin(a) * dy) - 0.5 * r[2]
    ly = abs(-math.sin(a) * dx + math.cos(a) * dy) - 0.5 * r[3]
    return math.hypot(max(lx, 0.0), max(ly, 0.0))


def generate_corridor(gen: dict[str, Any], waypoints: list[list[float]], seed: int,
                      width_m: float = -1.0, where: str = "generate (kind corridor)"
                      ) -> list[list[float]]:
    """The seeded passage of one run: the blocks of :func:`corridor_rectangles` for the keys of
    :data:`DRAWN` drawn uniformly in their ranges (``low + (high - low) * u``, five draws in
    that order), the width ``width_m`` instead when > 0 (layout.width_m); ConfigError when a
    block lies within ``clearance_m`` of the path's start or goal."""
    g = {**CORRIDOR_DEFAULTS, **gen}
    u = np.random.default_rng([int(seed), SALT_CORRIDOR]).random(len(DRAWN))
    at, width, length, angle, offset = (float(lo + (hi - lo) * q) for (lo, hi), q in
                                        zip((span(g[k]) for k in DRAWN), u, strict=True))
    if width_m > 0:
        width = float(width_m)
    x, y, phi = path_point(waypoints, at)
    rects = corridor_rectangles(x, y, phi + math.radians(angle), width, length,
                                float(g["wall_m"]), offset)
    clear = float(g["clearance_m"])
    for name, (px, py) in (("start", waypoints[0]), ("goal", waypoints[-1])):
        d = min(rect_distance(float(px), float(py), r) for r in rects)
        if d < clear:
            raise ConfigError(f"{where}: the corridor of seed {seed} lies {d:.2f} m from the "
                              f"path's {name} ({px:g}, {py:g}), closer than clearance_m = "
                              f"{clear:g} m; move at_m or shorten length_m")
    return rects
