"""Validation of layout tables and waypoint lists: finite geometry, positive sizes, bounded
counts, well-formed movers and generators.

Every check raises :class:`~purevfh.model.errors.ConfigError` naming the key (``layouts.<name>...``,
``paths.<name>...``) and the limit, so bad geometry is refused when the config loads instead of
silently vanishing (a NaN circle matches no ray) or crashing deep in the batch arrays. Pure
Python (no NumPy): the config loader imports it. The keys, defaults and limits are those of
:mod:`purevfh.worlds.schema` (``purevfh params layouts``); the layout format itself is described in
:mod:`purevfh.sim.world`, generators in :mod:`purevfh.worlds.generators`.
"""

from __future__ import annotations

import math
from typing import Any

from purevfh.model.budget import MAX_OBSTACLES
from purevfh.model.errors import ConfigError
from purevfh.model.params import is_number

from . import corridors as _corridors
from . import generators as _generators
from . import movers as _movers
from . import schema
from .schema import MAX_COORD_M, MAX_MOVER_SPEED_MPS

#: The keys of each kind of ``generate`` table checked here (utrap: generators.check_utrap).
GENERATOR_KEYS = {"circles": {"kind", *(k.name for k in schema.GENERATORS["circles"])}}
MOVER_KEYS = schema.mover_keys()
#: The defaults of a ``kind = "circles"`` generator.
_CIRCLES = schema.generator_defaults("circles")
_C = f"|value| <= {MAX_COORD_M:g} m"


def _coord(v: Any) -> bool:
    return is_number(v) and abs(v) <= MAX_COORD_M


def _size(v: Any) -> bool:
    return is_number(v) and 0 < v <= MAX_COORD_M


def _rows(value: Any, where: str) -> list:
    if not isinstance(value, list):
        raise ConfigError(f"{where}: expected a list, got {value!r}")
    return value


def _row(r: Any, n: tuple[int, ...], where: str, what: str) -> list:
    if (not isinstance(r, list) or len(r) not in n
            or any(isinstance(c, bool) or not isinstance(c, int | float) for c in r)):
        raise ConfigError(f"{where}: expected {what}, got {r!r}")
    return r


def check_point(v: Any, where: str) -> list[float]:
    """``[x, y]``, finite and within MAX_COORD_M."""
    if (not isinstance(v, list) or len(v) != 2 or not all(_coord(c) for c in v)):
        raise ConfigError(f"{where}: expected [x, y], two finite numbers with {_C}, got {v!r}")
    return [float(v[0]), float(v[1])]


def check_bounds(v: Any, where: str) -> None:
    _row(v, (4,), where, "[xmin, ymin, xmax, ymax] numbers")
    if not all(_coord(c) for c in v):
        raise ConfigError(f"{where}: expected finite numbers with {_C}, got {v!r}")
    x0, y0, x1, y1 = v
    if not (x1 > x0 and y1 > y0):
        raise ConfigError(f"{where}: need xmin < xmax and ymin < ymax")


def check_circles(rows: Any, where: str) -> None:
    for i, c in enumerate(_rows(rows, where)):
        _row(c, (3,), f"{where}[{i}]", "3 numbers [x, y, r]")
        if not (_coord(c[0]) and _coord(c[1]) and _size(c[2])):
            raise ConfigError(f"{where}[{i}]: expected finite x, y with {_C} and radius in "
                              f"(0, {MAX_COORD_M:g}] m, got {c!r}")


def check_rectangles(rows: Any, where: str) -> None:
    for i, r in enumerate(_rows(rows, where)):
        _row(r, (4, 5), f"{where}[{i}]", "4 or 5 numbers [cx, cy, width, height, angle_deg]")
        if not (_coord(r[0]) and _coord(r[1]) and _size(r[2]) and _size(r[3])
                and (len(r) < 5 or is_number(r[4]))):
            raise ConfigError(f"{where}[{i}]: expected finite cx, cy with {_C}, width and height "
                              f"in (0, {MAX_COORD_M:g}] m and a finite angle, got {r!r}")


def check_walls(rows: Any, where: str) -> None:
    for i, w in enumerate(_rows(rows, where)):
        _row(w, (4,), f"{where}[{i}]", "4 numbers [x0, y0, x1, y1]")
        if not all(_coord(c) for c in w):
            raise ConfigError(f"{where}[{i}]: expected finite numbers with {_C}, got {w!r}")


def check_mover(m: Any, where: str, closest=None) -> None:
    """A ``bounce`` or ``patrol`` mover table (see purevfh.sim.world)."""
    if not isinstance(m, dict):
        raise ConfigError(f"{where}: expected a table")
    kind = m.get("kind", schema.MOVER_KIND_DEFAULT)
    if kind not in MOVER_KEYS:
        raise ConfigError(f"{where}.kind: expected 'bounce' or 'patrol', got {kind!r}")
    for k in m:
        if k not in MOVER_KEYS[kind]:
            hint = closest(k, MOVER_KEYS[kind]) if closest else ""
            raise ConfigError(f"unknown key {where}.{k}{hint}")
    missing = sorted(set(schema.required(schema.MOVERS[kind])) - set(m))
    if missing:
        raise ConfigError(f"{where}.{missing[0]}: missing")
    if not _size(m["radius"]):
        raise ConfigError(f"{where}.radius: must be a number in (0, {MAX_COORD_M:g}] m, got "
                          f"{m['radius']!r}")
    if kind == "bounce":
        check_point(m["position"], f"{where}.position")
        v = m["velocity"]
        if not isinstance(v, list) or len(v) != 2 or not all(is_number(c) for c in v):
            raise ConfigError(f"{where}.velocity: expected [vx, vy], two finite numbers [m/s], "
                              f"got {v!r}")
        if math.hypot(*v) > MAX_MOVER_SPEED_MPS:
            raise ConfigError(f"{where}.velocity: speed {math.hypot(*v):g} m/s is over the limit "
                              f"{MAX_MOVER_SPEED_MPS:g} m/s")
        return
    check_point(m["a"], f"{where}.a")
    check_point(m["b"], f"{where}.b")
    s = m["speed_mps"]
    if not (is_number(s) and 0 <= s <= MAX_MOVER_SPEED_MPS):
        raise ConfigError(f"{where}.speed_mps: must be a number in [0, {MAX_MOVER_SPEED_MPS:g}] "
                          f"m/s, got {s!r}")
    if "phase" in m and not (is_number(m["phase"]) and abs(m["phase"]) <= 1e6):
        raise ConfigError(f"{where}.phase: must be a finite number (fraction of a to b), got "
                          f"{m['phase']!r}")


def check_generator(gen: Any, where: str) -> None:
    """A ``generate`` table (see purevfh.worlds.generators)."""
    if not isinstance(gen, dict):
        raise ConfigError(f"{where}: expected a table")
    kind = gen.get("kind", schema.GENERATOR_KIND_DEFAULT)
    if kind == "utrap":  # one U trap on the path (purevfh.worlds.generators)
        return _generators.check_utrap(gen, where)
    if kind == "corridor":  # a corridor or doorway on the path (purevfh.worlds.corridors)
        return _corridors.check_corridor(gen, where)
    if kind == "movers":  # movers timed to meet the path (purevfh.worlds.movers)
        return _movers.check_movers(gen, where)
    if kind not in GENERATOR_KEYS:
        raise ConfigError(f"{where}.kind: unknown generator {kind!r} (known: "
                          f"{', '.join([*GENERATOR_KEYS, 'utrap', 'corridor', 'movers'])})")
    for k in gen:
        if k not in GENERATOR_KEYS[kind]:
            raise ConfigError(f"{where}: unknown key {k} (known: "
                              f"{', '.join(sorted(GENERATOR_KEYS[kind]))})")
    if "region" not in gen:
        raise ConfigError(f"{where}.region: missing [xmin, ymin, xmax, ymax]")
    reg = gen["region"]
    if (not isinstance(reg, list) or len(reg) != 4 or not all(_coord(c) for c in reg)
            or not reg[2] > reg[0] or not reg[3] > reg[1]):
        raise ConfigError(f"{where}.region: expected [xmin, ymin, xmax, ymax], finite with {_C}, "
                          f"xmin < xmax, ymin < ymax, got {reg!r}")
    rad = gen.get("radius_m", _CIRCLES["radius_m"])
    if (not isinstance(rad, list) or len(rad) != 2 or not all(_size(v) for v in rad)
            or not rad[0] <= rad[1]):
        raise ConfigError(f"{where}.radius_m: expected [min, max] with 0 < min <= max <= "
                          f"{MAX_COORD_M:g} m, got {rad!r}")
    count = gen.get("count", _CIRCLES["count"])
    if isinstance(count, bool) or not isinstance(count, int) or not 0 <= count <= MAX_OBSTACLES:
        raise ConfigError(f"{where}.count: expected an integer in [0, {MAX_OBSTACLES}] "
                          f"(worlds.validate.MAX_OBSTACLES per layout), got {count!r}")
    clear = gen.get("clearance_m", _CIRCLES["clearance_m"])
    if not (is_number(clear) and 0 <= clear <= MAX_COORD_M):
        raise ConfigError(f"{where}.clearance_m: must be a number in [0, {MAX_COORD_M:g}] m, got "
                          f"{clear!r}")


def obstacle_count(lay: dict[str, Any]) -> int:
    """Obstacles a layout holds or generates (its generator at its own count)."""
    gen = lay.get("generate")
    generated = gen.get("count", _CIRCLES["count"]) if isinstance(gen, dict) else 0
    if isinstance(gen, dict) and gen.get("kind") == "utrap":
        generated = 3  # three walls
    if isinstance(gen, dict) and gen.get("kind") == "corridor":
        generated = 2  # two wall blocks
    if isinstance(gen, dict) and gen.get("kind") == "movers":
        generated = _movers.generated_count(gen)
    return (len(lay.get("circles", [])) + len(lay.get("rectangles", []))
            + len(lay.get("walls", [])) + len(lay.get("movers", [])) + generated)


def check_layout(lay: dict[str, Any], where: str, closest=None) -> None:
    """Every value of a layout table (its keys are checked by the config loader): bounds,
    circles, rectangles, walls, movers, generator, and the obstacle count."""
    check_bounds(lay["bounds"], f"{where}.bounds")
    check_circles(lay.get("circles", []), f"{where}.circles")
    check_rectangles(lay.get("rectangles", []), f"{where}.rectangles")
    check_walls(lay.get("walls", []), f"{where}.walls")
    for i, m in enumerate(_rows(lay.get("movers", []), f"{where}.movers")):
        check_mover(m, f"{where}.movers[{i}]", closest)
    if "generate" in lay:
        check_generator(lay["generate"], f"{where}.generate")
    n = obstacle_count(lay)
    if n > MAX_OBSTACLES:
        raise ConfigError(f"{where}: {n} obstacles (circles, rectangles, walls, movers and "
                          f"generated) is over the limit {MAX_OBSTACLES} per layout "
                          "(worlds.validate.MAX_OBSTACLES)")


def check_waypoints(value: Any, where: str) -> list[list[float]]:
    """A waypoint list: at least two finite ``[x, y]`` points within MAX_COORD_M, not all at one
    place (a path of zero length has no direction and no progress to measure)."""
    if not isinstance(value, list) or len(value) < 2:
        raise ConfigError(f"{where}: expected a list of at least two [x, y] points")
    pts = [check_point(p, f"{where}[{i}]") for i, p in enumerate(value)]
    if all(p == pts[0] for p in pts):
        raise ConfigError(f"{where}: the path has zero length (every waypoint is "
                          f"({pts[0][0]:g}, {pts[0][1]:g})); give at least two distinct points")
    return pts
