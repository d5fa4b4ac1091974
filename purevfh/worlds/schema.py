"""The layout schema: every key of a ``[layouts.<name>]`` table, of its movers, generators and
grid, with its type, default, unit, valid range and meaning.

This is the one table of them: the config loader's key checks (:mod:`purevfh.study.config`,
:mod:`.validate`, :mod:`.generators`, :mod:`.occupancy`) take the key sets and defaults from
here, and ``purevfh params layouts`` (and docs/layouts.md, generated from it) prints it, so the
schema a user reads is the one enforced. Numeric limits are fields (``low``, ``high``), from
which the range text is written; tests/test_layout_schema.py probes validation at each limit.

Qualified names (:func:`entries`) say where a key sits: ``bounds`` is a key of the layout
table, ``movers[].kind`` of every mover, ``movers[kind=patrol].a`` of a mover with ``kind =
"patrol"``, ``generate[kind=utrap].at_m`` of a ``generate`` table with ``kind = "utrap"``,
``grid.file`` of the ``grid`` table.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from purevfh.model.budget import MAX_OBSTACLES

#: Largest |coordinate| [m] of a bound, obstacle or waypoint (and largest size): 1,000 km. Keeps
#: squared distances far from float64 overflow and positions resolved to better than 1 nm.
MAX_COORD_M = 1e6
#: Fastest mover [m/s] (the robot's speed limit: config.MAX_SPEED_MPS).
MAX_MOVER_SPEED_MPS = 50.0
#: Largest size or distance of a U trap [m] (and |angle| [deg] of its range check).
MAX_UTRAP_M = 1000.0


class _Required:
    """The default of a key that must be given."""

    def __repr__(self) -> str:
        return "REQUIRED"


#: Marks a key without a default.
REQUIRED: Any = _Required()
#: The default of an optional table that is simply absent (``generate``, ``grid``).
ABSENT: Any = None


@dataclass(frozen=True)
class Key:
    """One key: ``type`` as written in TOML, its default (:data:`REQUIRED` when it must be
    given), unit, meaning, and numeric limits ``low``/``high`` (open when ``*_open``) with
    ``rule`` for what the limits do not say."""

    name: str
    type: str
    default: Any = REQUIRED
    unit: str = ""
    meaning: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    rule: str = ""

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def range(self) -> str:
        """The valid range as text, e.g. ``in (0, 1e+06]; a number or [low, high]``."""
        parts = []
        if self.low is not None and self.high is not None:
            parts.append(f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]")
        elif self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.rule:
            parts.append(self.rule)
        return "; ".join(parts)


_XY = f"finite, |value| <= {MAX_COORD_M:g}"

#: The keys of a layout table.
LAYOUT: tuple[Key, ...] = (
    Key("bounds", "[xmin, ymin, xmax, ymax]", REQUIRED, "m",
        "the outer boundary wall (with a grid: defaults to the grid's extent)",
        rule=f"xmin < xmax, ymin < ymax; {_XY}"),
    Key("circles", "list of [x, y, r]", [], "m", "static circles: centre and radius",
        rule=f"r in (0, {MAX_COORD_M:g}]; {_XY}"),
    Key("rectangles", "list of [cx, cy, width, height, angle_deg]", [], "m, deg",
        "static rotated rectangles: centre, full width and height, angle counter-clockwise "
        "(optional, 0)", rule=f"width, height in (0, {MAX_COORD_M:g}]; {_XY}"),
    Key("walls", "list of [x0, y0, x1, y1]", [], "m", "zero-thickness wall segments",
        rule=_XY),
    Key("movers", "list of tables", [], "",
        "moving circles, closed-form in time (keys: movers[...] below)"),
    Key("generate", "table", ABSENT, "",
        "seeded obstacles added per run (keys: generate[...] below); the resolved layout, and "
        "so the run id, holds what was drawn"),
    Key("grid", "table", ABSENT, "",
        "a static occupancy grid (keys: grid.* below); the run id holds its content's sha256"),
)

#: A mover's kind when its table has none.
MOVER_KIND_DEFAULT = "bounce"
#: The keys of a mover table, per kind (``kind`` itself included).
MOVERS: dict[str, tuple[Key, ...]] = {
    "bounce": (
        Key("radius", "number", REQUIRED, "m", "the circle's radius", 0.0, MAX_COORD_M, True),
        Key("position", "[x, y]", REQUIRED, "m", "position at t = 0", rule=_XY),
        Key("velocity", "[vx, vy]", REQUIRED, "m/s",
            "constant velocity, reflected elastically by the boundary",
            rule=f"speed |v| <= {MAX_MOVER_SPEED_MPS:g}"),
    ),
    "patrol": (
        Key("radius", "number", REQUIRED, "m", "the circle's radius", 0.0, MAX_COORD_M, True),
        Key("a", "[x, y]", REQUIRED, "m", "one end of the patrolled segment", rule=_XY),
        Key("b", "[x, y]", REQUIRED, "m", "the other end", rule=_XY),
        Key("speed_mps", "number", REQUIRED, "m/s", "constant speed back and forth from a to b",
            0.0, MAX_MOVER_SPEED_MPS),
        Key("phase", "number", 0.0, "", "where it starts: the fraction of the way from a to b "
            "at t = 0", -1e6, 1e6),
    ),
}

#: The rule of a key drawn per run.
_SEEDED = "a [low, high] range is drawn with scenario.seed"
#: A generator's kind when its table has none.
GENERATOR_KIND_DEFAULT = "circles"
#: The keys of a ``generate`` table, per kind (``kind`` itself not included).
GENERATORS: dict[str, tuple[Key, ...]] = {
    "circles": (
        Key("count", "int", 10, "", "circles to draw (the layout.count parameter, when >= 0, "
            "overrides it)", 0, MAX_OBSTACLES),
        Key("radius_m", "[min, max]", [0.2, 0.5], "m", "radii drawn uniformly in [min, max]",
            rule=f"0 < min <= max <= {MAX_COORD_M:g}"),
        Key("region", "[xmin, ymin, xmax, ymax]", REQUIRED, "m",
            "centres drawn uniformly in this rectangle", rule=f"xmin < xmax, ymin < ymax; {_XY}"),
        Key("clearance_m", "number", 1.0, "m", "a circle closer than this to a waypoint of the "
            "run's path is drawn again (so start, goal and corners stay free)", 0.0,
            MAX_COORD_M),
    ),
    "utrap": (
        Key("at_m", "number or [low, high]", 4.0, "m", "arc length along the path where the "
            "U's closed bottom crosses it", 0.0, MAX_UTRAP_M,
            rule="a [low, high] range is drawn with scenario.seed"),
        Key("width_m", "number or [low, high]", 1.6, "m", "inner width of the U's mouth", 0.0,
            MAX_UTRAP_M, True, rule="a [low, high] range is drawn with scenario.seed"),
        Key("depth_m", "number or [low, high]", 1.5, "m", "inner depth of the U", 0.0,
            MAX_UTRAP_M, True, rule="a [low, high] range is drawn with scenario.seed"),
        Key("thickness_m", "number", 0.2, "m", "thickness of the U's three walls", 0.0,
            MAX_UTRAP_M, True),
        Key("angle_deg", "number or [low, high]", 0.0, "deg", "turn of the U's axis from the "
            "path's direction (0: the mouth faces the robot)", -360.0, 360.0,
            rule="a [low, high] range is drawn with scenario.seed"),
        Key("clearance_m", "number", 1.0, "m", "a trap closer than this to the path's start or "
            "goal is refused", 0.0, MAX_UTRAP_M),
    ),
    # a corridor or doorway across the path (purevfh.worlds.corridors)
    "corridor": (
        Key("at_m", "number or [low, high]", 5.0, "m", "arc length along the path of the "
            "passage's centre", 0.0, MAX_UTRAP_M, rule=_SEEDED),
        Key("width_m", "number or [low, high]", 1.0, "m", "inner width of the passage (the "
            "layout.width_m parameter, when > 0, overrides it)", 0.0, MAX_UTRAP_M, True,
            rule=_SEEDED),
        Key("length_m", "number or [low, high]", 2.0, "m", "length of the passage along its "
            "axis (a doorway: the wall's thickness)", 0.0, MAX_UTRAP_M, True, rule=_SEEDED),
        Key("angle_deg", "number or [low, high]", 0.0, "deg", "turn of the passage's axis from "
            "the path's direction (0: along the path)", -360.0, 360.0, rule=_SEEDED),
        Key("offset_m", "number or [low, high]", 0.0, "m", "sideways shift of the passage's "
            "centre from the path (+: to the path's left)", -MAX_UTRAP_M, MAX_UTRAP_M,
            rule=_SEEDED),
        Key("wall_m", "number", 3.0, "m", "how far each wall block reaches sideways from the "
            "passage (reach the bounds so the only way is through)", 0.0, MAX_UTRAP_M, True),
        Key("clearance_m", "number", 1.0, "m", "a passage closer than this to the path's start "
            "or goal is refused", 0.0, MAX_UTRAP_M),
    ),
    "movers": (  # purevfh.worlds.movers
        Key("crossers", "int", 2, "", "movers crossing the path at right angles", 0,
            MAX_OBSTACLES),
        Key("head_on", "int", 0, "", "movers coming along the path against the robot", 0,
            MAX_OBSTACLES),
        Key("overtaking", "int", 0, "", "movers going along the path with the robot", 0,
            MAX_OBSTACLES),
        Key("speed_mps", "number or [low, high]", [0.2, 0.8], "m/s", "mover speed", 0.0,
            MAX_MOVER_SPEED_MPS, True, rule="a [low, high] range is drawn with scenario.seed"),
        Key("radius_m", "number or [low, high]", 0.3, "m", "mover radius", 0.0, MAX_COORD_M,
            True, rule="a [low, high] range is drawn with scenario.seed"),
        Key("meet_at_m", "number or [low, high]", [3.0, 12.0], "m", "arc length along the path "
            "where a mover meets it", 0.0, MAX_COORD_M,
            rule="a [low, high] range is drawn with scenario.seed"),
        Key("robot_speed_mps", "number", 0.5, "m/s", "the robot's nominal speed: a mover meets "
            "the path at arc length s at time s / robot_speed_mps + time_offset_s", 0.0,
            MAX_MOVER_SPEED_MPS, True),
        Key("time_offset_s", "number or [low, high]", [-1.0, 1.0], "s", "shift of the meeting "
            "time", -1e6, 1e6, rule="a [low, high] range is drawn with scenario.seed"),
        Key("span_m", "number", 3.0, "m", "half length of the patrolled segment centred on the "
            "meeting point", 0.0, MAX_COORD_M, True),
        Key("clearance_m", "number", 1.0, "m", "a mover within this (plus its radius) of the "
            "path's start at t = 0 is drawn again", 0.0, MAX_COORD_M),
    ),
}

#: The keys of a layout's ``grid`` table.
GRID: tuple[Key, ...] = (
    Key("file", "str", REQUIRED, "", "the map file, relative to the config file: ROS map_server "
        ".yaml (+ .pgm), BARN grid_<i>.npy, MovingAI .map"),
    Key("format", "str", ABSENT, "", "ros | barn | movingai (default: from the file's suffix: "
        ".yaml/.yml ros, .npy barn, .map movingai)"),
    Key("resolution_m", "number", ABSENT, "m", "cell size (default: the ROS yaml's, BARN's "
        "0.15; required for MovingAI)", 0.0, None, True),
    Key("origin", "[x, y]", ABSENT, "m", "lower-left corner of cell (0, 0) (default: the "
        "file's; BARN (0, 0))"),
    Key("sha256", "str", ABSENT, "", "the content hash the file must have (refused when it "
        "differs)"),
)


def mover_keys() -> dict[str, set[str]]:
    """Per mover kind, the keys its table may have (``kind`` included)."""
    return {kind: {"kind", *(k.name for k in keys)} for kind, keys in MOVERS.items()}


def required(keys: tuple[Key, ...]) -> list[str]:
    """The names of the keys that must be given, in schema order."""
    return [k.name for k in keys if k.required]


def generator_defaults(kind: str) -> dict[str, Any]:
    """The defaults of a ``generate`` table of ``kind`` (a fresh copy), ``kind`` included;
    required keys are left out."""
    out = {"kind": kind}
    out.update({k.name: copy.deepcopy(k.default) for k in GENERATORS[kind] if not k.required})
    return out


def default(group: tuple[Key, ...], name: str) -> Any:
    """The default of key ``name`` of ``group`` (a fresh copy)."""
    return copy.deepcopy(next(k.default for k in group if k.name == name))


def entries() -> Iterator[tuple[str, Key]]:
    """Every key with its qualified name (module docstring), in the order of the docs: the
    layout's keys, then the mover, generator and grid tables'."""
    for k in LAYOUT:
        yield k.name, k
    yield "movers[].kind", Key("kind", "str", MOVER_KIND_DEFAULT, "",
                               f"{' | '.join(MOVERS)}: the mover's motion")
    for kind, keys in MOVERS.items():
        for k in keys:
            yield f"movers[kind={kind}].{k.name}", k
    yield "generate.kind", Key("kind", "str", GENERATOR_KIND_DEFAULT, "",
                               f"{' | '.join(GENERATORS)}: what the generator builds")
    for kind, keys in GENERATORS.items():
        for k in keys:
            yield f"generate[kind={kind}].{k.name}", k
    for k in GRID:
        yield f"grid.{k.name}", k
