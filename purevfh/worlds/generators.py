"""Layout generators and seeded perturbations: obstacle layouts as a sweep axis.

A layout may carry a ``generate`` table; at expansion time it is replaced by concrete obstacles,
so the resolved layout (and hence the run id) holds the actual geometry::

    [layouts.forest]
    bounds = [-3, -3, 17, 15]
    generate = { kind = "circles", count = 12, radius_m = [0.2, 0.5],
                 region = [1, 1, 13, 11], clearance_m = 1.0 }

``kind = "circles"`` draws ``count`` circles uniformly in ``region`` with radii uniform in
``radius_m``, rejecting any circle closer than ``clearance_m`` to a waypoint of the run's path (so
start, goal and corners stay free). Two parameters make generated and hand-made layouts sweepable
per run: ``layout.count`` (>= 0 overrides the generator's count) and ``layout.jitter_m``
(moves every static circle and rectangle by a uniform offset in [-jitter, jitter] per axis).
Both draw from a generator seeded by ``scenario.seed``, so ``seeds = N`` repeats a study over
N different obstacle arrangements, and the same seed always gives the same world.

``kind = "utrap"`` builds one U-shaped trap of three rectangles (two side walls and a bottom)
on the run's path, mouth toward the robot, so the path runs into the U's closed bottom::

    [layouts.trap]
    bounds = [-3, -4, 15, 4]
    generate = { kind = "utrap", at_m = 5.0, width_m = [1.2, 2.0], depth_m = [1.0, 2.0],
                 thickness_m = 0.2, angle_deg = [-30, 30], clearance_m = 1.0 }

Geometry (:func:`utrap_rectangles`): ``P`` is the path point at arc length ``at_m`` [m] from the
start and ``phi`` the path's direction there; the U's axis points along ``psi = phi +
angle_deg`` (0 = the mouth faces the robot coming along the path). In the U's frame (``u``
along the axis, ``w`` to its left, origin ``P``) the bottom wall's inner face is at ``u = 0``
(``P`` lies on it), the inner opening is ``width_m`` wide (``|w| <= width_m / 2``) and
``depth_m`` deep (the mouth at ``u = -depth_m``), the walls ``thickness_m`` thick: bottom
``u in [0, T]``, ``|w| <= width_m / 2 + T``; sides ``u in [-depth_m, 0]``, ``|w| in
[width_m / 2, width_m / 2 + T]``. Each of ``at_m, width_m, depth_m, angle_deg`` is a number or
``[low, high]``, drawn uniformly with the run's ``scenario.seed`` (four draws in that order, in
every run, from a stream of its own), so ``seeds = N`` gives N traps and the same seed the same
trap. The resolved layout holds the three rectangles (``[cx, cy, w, h, angle_deg]``, appended to
the layout's own) and no ``generate`` table, so run ids hash the concrete trap. A trap closer
than ``clearance_m`` (default 1 m) to the path's start or goal is refused (ConfigError naming
the layout's generator and the seed) before anything runs.

A region too crowded for ``count`` circles at that clearance yields fewer: the run records the
number drawn (``RunSpec.obtained_count``, the metrics column ``layout_obtained_count``) and
:func:`purevfh.study.space.run_notes` warns in one line. The search is bounded (see
:data:`MAX_TRIES_PER_OBSTACLE`, :data:`MAX_DISTANCES`).

``kind = "corridor"`` builds a corridor or doorway across the path (:mod:`.corridors`; its
width can be the run parameter ``layout.width_m``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError

from . import corridors, movers, ranges, schema
from .polyline import path_point
from .ranges import span

#: Rejection sampling gives up after this many candidates per circle asked for (dense layouts get
#: fewer, reported as a shortfall). Candidates are drawn and tested in blocks of NumPy arrays, so
#: the worst case (MAX_OBSTACLES circles of which none fit: 2 M candidates, or MAX_DISTANCES) takes
#: about a second (0 of 400 in a region next to the path: 10 ms, was 0.6-10 s).
MAX_TRIES_PER_OBSTACLE = 200
#: Candidate x waypoint distances computed per block (bounds the block's memory to ~8 MB).
BLOCK_ELEMENTS = 1 << 20
#: Most candidate x waypoint distances one layout may take (~0.5-1 s at 20-40 ns each): it
#: lowers the candidates per circle below MAX_TRIES_PER_OBSTACLE only when count x (waypoints
#: within reach of the region) exceeds 125,000.
MAX_DISTANCES = 25_000_000
#: The keys of a ``kind = "utrap"`` table, with their defaults (purevfh.worlds.schema).
UTRAP_DEFAULTS: dict[str, Any] = schema.generator_defaults("utrap")
#: The defaults of a ``kind = "circles"`` table (purevfh.worlds.schema).
CIRCLES_DEFAULTS: dict[str, Any] = schema.generator_defaults("circles")
#: Stream salts of the seeded draws (one stream per use, so adding one moves no other).
_SALT_CIRCLES, _SALT_JITTER, _SALT_UTRAP = 1, 2, 3


@dataclass(frozen=True)
class Resolved:
    """A run's concrete layout and, when it has a generator, how many circles were asked for
    and how many were drawn (fewer when the region has no room at that clearance)."""

    layout: dict[str, Any]
    requested: int | None = None
    obtained: int | None = None

    @property
    def short(self) -> bool:
        return self.requested is not None and (self.obtained or 0) < self.requested


def _rng(seed: int, salt: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), salt])


def requested_count(gen: dict[str, Any], count: int | None = None) -> int:
    """Circles a generator is asked for: ``count`` (the layout.count parameter) when >= 0, else
    the table's own count."""
    return int(gen.get("count", CIRCLES_DEFAULTS["count"]) if count is None or count < 0
               else count)


def generate_circles(gen: dict[str, Any], waypoints: list[list[float]], seed: int,
                     count: int | None = None) -> list[list[float]]:
    """Up to the requested number of circles, uniform in the region with radii uniform in
    radius_m, none closer than clearance_m to a waypoint: the first that pass among at most
    MAX_TRIES_PER_OBSTACLE candidates per circle (and MAX_DISTANCES distances). Each candidate
    is three uniform draws x, y, r (``low + (high - low) * u``, as ``Generator.uniform``
    computes them), in stream order."""
    rng = _rng(seed, _SALT_CIRCLES)
    n = requested_count(gen, count)
    r_lo, r_hi = (float(v) for v in gen.get("radius_m", CIRCLES_DEFAULTS["radius_m"]))
    x0, y0, x1, y1 = (float(v) for v in gen["region"])
    clear = float(gen.get("clearance_m", CIRCLES_DEFAULTS["clearance_m"]))
    wps = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    # Only waypoints near the region can reject a candidate (a farther one is more than
    # r + clearance away from every point of it); a 1 m margin keeps the test exact.
    gap_x = np.maximum(np.maximum(x0 - wps[:, 0], wps[:, 0] - x1), 0.0)
    gap_y = np.maximum(np.maximum(y0 - wps[:, 1], wps[:, 1] - y1), 0.0)
    wps = wps[np.hypot(gap_x, gap_y) <= r_hi + clear + 1.0]
    budget = MAX_TRIES_PER_OBSTACLE * max(n, 1)
    if len(wps):
        budget = min(budget, max(MAX_TRIES_PER_OBSTACLE, MAX_DISTANCES // len(wps)))
    largest = max(64, BLOCK_ELEMENTS // max(1, len(wps)))
    out: list[list[float]] = []
    tried = 0
    while len(out) < n and tried < budget:
        # twice the candidates still needed, doubling while few pass (never changes the result:
        # candidates are taken in stream order)
        k = min(largest, budget - tried, max(64, 2 * (n - len(out)), tried))
        tried += k
        u = rng.random((k, 3))
        x = x0 + (x1 - x0) * u[:, 0]
        y = y0 + (y1 - y0) * u[:, 1]
        r = r_lo + (r_hi - r_lo) * u[:, 2]
        if len(wps):
            d = np.hypot(wps[None, :, 0] - x[:, None], wps[None, :, 1] - y[:, None]).min(axis=1)
        else:
            d = np.full(k, np.inf)
        for i in np.flatnonzero(~(d < r + clear))[: n - len(out)]:
            out.append([round(float(x[i]), 6), round(float(y[i]), 6), round(float(r[i]), 6)])
    return out


def check_utrap(gen: dict[str, Any], where: str) -> None:
    """A ``kind = "utrap"`` table: its keys, and every value within its limits in
    :data:`purevfh.worlds.schema.GENERATORS` (ConfigError naming the key)."""
    ranges.check_table(gen, "utrap", where)


def utrap_rectangles(x: float, y: float, psi_rad: float, width_m: float, depth_m: float,
                     thickness_m: float) -> list[list[float]]:
    """The three rectangles ``[cx, cy, w, h, angle_deg]`` (bottom, left side, right side) of a
    U whose bottom's inner face passes through ``(x, y)``, axis ``psi_rad`` (from the mouth to
    the bottom), inner opening ``width_m`` x ``depth_m``, walls ``thickness_m`` thick (module
    docstring)."""
    t, half = float(thickness_m), 0.5 * float(width_m)
    parts = [((0.5 * t, 0.0), (t, width_m + 2 * t)),  # (u, w) centre, (along u, along w)
             ((-0.5 * depth_m, half + 0.5 * t), (depth_m, t)),
             ((-0.5 * depth_m, -half - 0.5 * t), (depth_m, t))]
    c, s = np.cos(psi_rad), np.sin(psi_rad)
    deg = float(np.degrees(psi_rad))
    return [[round(float(x + c * u - s * w), 6), round(float(y + s * u + c * w), 6),
             round(float(a), 6),
             round(float(b), 6), round(deg, 6)] for (u, w), (a, b) in parts]


def _rect_distance(px: float, py: float, r: list[float]) -> float:
    """Distance [m] from a point to a rotated rectangle ``[cx, cy, w, h, angle_deg]`` (0
    inside)."""
    a = np.radians(r[4])
    dx, dy = px - r[0], py - r[1]
    lx = abs(np.cos(a) * dx + np.sin(a) * dy) - 0.5 * r[2]
    ly = abs(-np.sin(a) * dx + np.cos(a) * dy) - 0.5 * r[3]
    return float(np.hypot(max(lx, 0.0), max(ly, 0.0)))


def generate_utrap(gen: dict[str, Any], waypoints: list[list[float]], seed: int,
                   where: str = "generate (kind utrap)") -> list[list[float]]:
    """The seeded U trap of one run: the rectangles of :func:`utrap_rectangles` for
    ``at_m, width_m, depth_m, angle_deg`` drawn uniformly in their ranges (``low + (high -
    low) * u``, four draws in that order); ConfigError when it lies within ``clearance_m`` of
    the path's start or goal."""
    g = {**UTRAP_DEFAULTS, **gen}
    u = _rng(seed, _SALT_UTRAP).random(4)
    at, width, depth, angle = (lo + (hi - lo) * q for (lo, hi), q in
                               zip((span(g[k]) for k in ("at_m", "width_m", "depth_m",
                                                          "angle_deg")), u, strict=True))
    x, y, phi = path_point(waypoints, at)
    rects = utrap_rectangles(x, y, phi + np.radians(angle), width, depth,
                             float(g["thickness_m"]))
    clear = float(g["clearance_m"])
    for name, (px, py) in (("start", waypoints[0]), ("goal", waypoints[-1])):
        d = min(_rect_distance(float(px), float(py), r) for r in rects)
        if d < clear:
            raise ConfigError(f"{where}: the U trap of seed {seed} lies {d:.2f} m from the "
                              f"path's {name} ({px:g}, {py:g}), closer than clearance_m = "
                              f"{clear:g} m; move at_m or shrink depth_m")
    return rects


def resolve(layout: dict[str, Any], waypoints: list[list[float]], seed: int, count: int = -1,
            jitter_m: float = 0.0, width_m: float = -1.0) -> Resolved:
    """The concrete layout of one run (generated obstacles added, seeded jitter applied) with
    the generator's requested and obtained counts; ``width_m`` (layout.width_m, > 0) is a
    corridor generator's width (:mod:`.corridors`)."""
    kind = layout.get("generate", {}).get("kind", schema.GENERATOR_KIND_DEFAULT)
    if width_m > 0 and ("generate" not in layout or kind != "corridor"):
        raise ConfigError(f"layout.width_m: the layout has no corridor generator, so "
                          f"layout.width_m = {width_m:g} would change nothing but the run id")
    if "generate" not in layout and jitter_m == 0.0:
        return Resolved(layout)
    lay = copy.deepcopy(layout)
    gen = lay.pop("generate", None)
    requested = obtained = None
    if gen is not None and kind == "utrap":
        lay["rectangles"] = list(lay.get("rectangles", [])) + generate_utrap(gen, waypoints, seed)
    elif gen is not None and kind == "corridor":
        lay["rectangles"] = list(lay.get("rectangles", [])) + corridors.generate_corridor(
            gen, waypoints, seed, width_m)
    elif gen is not None and gen.get("kind") == "movers":  # purevfh.worlds.movers
        lay["movers"] = list(lay.get("movers", [])) + movers.generate_movers(gen, waypoints, seed)
    elif gen is not None:
        drawn = generate_circles(gen, waypoints, seed, count)
        requested, obtained = requested_count(gen, count), len(drawn)
        lay["circles"] = list(lay.get("circles", [])) + drawn
    if jitter_m > 0.0:
        rng = _rng(seed, _SALT_JITTER)
        for key in ("circles", "rectangles"):
            rows = []
            for row in lay.get(key, []):
                dx, dy = rng.uniform(-jitter_m, jitter_m, size=2)
                rows.append([round(row[0] + float(dx), 6), round(row[1] + float(dy), 6),
                             *row[2:]])
            if rows:
                lay[key] = rows
    return Resolved(lay, requested, obtained)


def resolve_layout(layout: dict[str, Any], waypoints: list[list[float]], seed: int,
                   count: int = -1, jitter_m: float = 0.0, width_m: float = -1.0
                   ) -> dict[str, Any]:
    """The concrete layout of one run: generated obstacles added, seeded jitter applied."""
    return resolve(layout, waypoints, seed, count, jitter_m, width_m).layout
