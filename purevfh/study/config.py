"""Config files: TOML loading and validation against the schema (:mod:`purevfh.model.params`).

A config file (``configs/*.toml``) has these parts:

* parameter sections ``[sim] [robot] [sensor] [pure_pursuit] [vfh] [navigator]`` whose keys are
  listed in :data:`purevfh.model.params.PARAMS` (with defaults, units and valid ranges);
* ``[scenario]``: the base run - ``path`` (a name in ``[paths]``), ``layout`` (a name in
  ``[layouts]``), ``seed`` and an optional ``name`` label;
* ``[paths]``: named waypoint lists ``name = [[x, y], ...]`` [m], or waypoints read from a file:
  ``name = { file = "maps/path_0.npy", format = "barn" }`` (a BARN reference path) or
  ``name = { file = "maps/x.scen", row = 3, cell_size_m = 0.5 }`` (a MovingAI scenario row: the
  straight line from its start to its goal); see :mod:`purevfh.worlds.occupancy`;
* ``[layouts.<name>]``: named worlds (see :mod:`purevfh.sim.world`), optionally with an
  occupancy grid ``grid = { file = "...", format = "ros" | "barn" | "movingai", resolution_m,
  origin = [x, y] }``; the layout's ``bounds`` then default to the grid's extent.

File names are relative to the config file's directory. A grid enters the resolved layout (and
so the run id) with the sha256 of its content and geometry, not just its file name.
* ``[[scenarios]]``: optional list of scenario tables run as they are (each overrides
  ``[scenario]``; keys may also be dotted parameter names);
* ``[sweep]``: optional grid axes (see :mod:`purevfh.study.space`);
* ``[experiment]``: ``name`` and ``description``;
* ``include``: optional list of config files whose tables this one reuses (merged key by key,
  this file winning; see :mod:`purevfh.study.compose`). ``raw`` is the composed document.

Errors are :class:`ConfigError` with the file and the key path, and for an unknown key a close
key of the same section (or the section's keys, or the list of sections:
:func:`purevfh.model.params.suggest_key`).

Bad values are refused when the config loads, never deep in a run: every numeric parameter is
in its range (:func:`purevfh.model.params.coerce`), geometry must be finite with positive sizes
and no wall of zero length (:mod:`purevfh.worlds.validate`), and :func:`check_run` refuses a
run whose values cannot work together (a step longer than the run, a smoothing window wider
than the histogram, ``layout.count`` without a generator) or whose steps or memory exceed the
budget of :mod:`purevfh.model.budget`. A start inside an obstacle is refused when the grid
expands; a goal inside a static obstacle is only a warning (the robot may still stop within its
goal radius; see :func:`purevfh.study.space.check_endpoints` and
:func:`purevfh.study.space.run_notes`), as are a standing patrol mover and seeds that change
nothing.
"""

from __future__ import annotations

import copy
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from purevfh.model import algorithms
from purevfh.model.budget import check_run_size
from purevfh.model.errors import ConfigError
from purevfh.model.params import (
    LANE_KEYS,
    PARAMS,
    SECTIONS,
    check_time_params,
    check_variant_params,
    check_vfh_params,
    check_vfh_plus_params,
    closest,
    closest_or_known,
    coerce,
    flatten,
)
from purevfh.worlds import validate as _validate
from purevfh.worlds.schema import LAYOUT as LAYOUT_SCHEMA
from purevfh.worlds.validate import MAX_OBSTACLES

from . import compose as _compose

assert all(PARAMS[k].kind in (int, float, bool) or PARAMS[k].choices for k in LANE_KEYS), \
    "a lane value is a number or an algorithm code"


assert set(algorithms.REGISTRY) == {k for k, p in PARAMS.items() if p.choices}


TOP_LEVEL = {*SECTIONS, "paths", "layouts", "scenarios", "sweep", "tune", "experiment"}


LAYOUT_KEYS = {k.name for k in LAYOUT_SCHEMA}  # purevfh.worlds.schema


MOVER_KEYS = _validate.MOVER_KEYS


@dataclass
class Config:
    """A loaded config file: base parameters, named paths and layouts, scenarios, sweep."""

    source: str
    raw: dict[str, Any]
    base: dict[str, Any]
    paths: dict[str, list[list[float]]]
    layouts: dict[str, dict[str, Any]]
    scenarios: list[dict[str, Any]]
    sweep: dict[str, Any]
    name: str
    description: str
    includes: tuple[str, ...] = ()  # resolved paths of the included files, in the order read


def _check_layout(name: str, lay: Any, where: str, base_dir: Path | None = None
                  ) -> dict[str, Any]:
    key = f"layouts.{name}"
    if not isinstance(lay, dict):
        raise ConfigError(f"{where}{key}: expected a table")
    for k in lay:
        if k not in LAYOUT_KEYS:
            raise ConfigError(f"{where}unknown key {key}.{k}{closest_or_known(k, LAYOUT_KEYS)}")
    if "grid" in lay:
        from purevfh.worlds.occupancy import grid_from_table, resolve_grid_table

        lay = dict(lay)  # the raw document keeps the table as written
        lay["grid"] = resolve_grid_table(lay["grid"], base_dir or Path("."), f"{where}{key}.grid")
        lay.setdefault("bounds", grid_from_table(lay["grid"]).extent)
    if "bounds" not in lay:
        raise ConfigError(f"{where}{key}.bounds: missing (the outer boundary [xmin, ymin, xmax, "
                          "ymax])")
    try:
        _validate.check_layout(lay, key, closest)
    except ConfigError as e:
        raise ConfigError(f"{where}{e}") from None
    for i, (x0, y0, x1, y1) in enumerate(lay.get("walls", [])):
        if x0 == x1 and y0 == y1:  # no direction, no length: a wall that blocks nothing
            raise ConfigError(f"{where}{key}.walls[{i}]: the wall has zero length (both ends at "
                              f"({x0:g}, {y0:g})); give two distinct ends")
    return lay


def _check_path(name: str, value: Any, where: str, base_dir: Path) -> list[list[float]]:
    key = f"paths.{name}"
    try:
        if isinstance(value, dict):
            from purevfh.worlds.occupancy import resolve_path_table

            points = resolve_path_table(value, base_dir, f"{where}{key}")
            _validate.check_waypoints(points, key)
            return points
        return _validate.check_waypoints(value, key)
    except ConfigError as e:
        msg = str(e)
        raise ConfigError(msg if msg.startswith(where) else f"{where}{msg}") from None


def parse(doc: dict[str, Any], source: str = "<config>", base_dir: str | Path | None = None
          ) -> Config:
    """Validate a TOML document (already parsed) into a Config. Files named in it (grids,
    path files, included configs) are relative to ``base_dir`` (default: the directory of
    ``source``). An ``include`` list is composed first (:mod:`purevfh.study.compose`); a bad
    value that comes from an included file is named with that file."""
    base = Path(base_dir) if base_dir is not None else Path(source).parent
    doc, included = _compose.compose(doc, source, base, TOP_LEVEL)
    try:
        cfg = _parse_composed(doc, source, base)
    except ConfigError as e:
        msg = str(e).removeprefix(f"{source}: ")
        for inc in included:  # the same refusal from an included file's tables alone: its own
            try:
                _parse_composed(inc.doc, inc.source, base)
            except ConfigError as own:
                if str(own).removeprefix(f"{inc.source}: ") == msg:
                    raise ConfigError(f"{inc.source}: {msg} (included by {source})") from None
        raise
    cfg.includes = tuple(str(inc.path) for inc in included)
    return cfg


def _parse_composed(doc: dict[str, Any], source: str, base: Path) -> Config:
    """:func:`parse` of a document without ``include``."""
    where = f"{source}: "
    for k in doc:
        if k not in TOP_LEVEL:
            raise ConfigError(f"{where}unknown key {k}{closest_or_known(k, TOP_LEVEL)}")
    params = {k: p.default for k, p in PARAMS.items()}
    params.update(flatten(doc, where))
    paths_doc = doc.get("paths", {})
    if not isinstance(paths_doc, dict):
        raise ConfigError(f"{where}paths: expected a table of waypoint lists")
    paths = {n: _check_path(n, v, where, base) for n, v in paths_doc.items()}
    layouts_doc = doc.get("layouts", {})
    if not isinstance(layouts_doc, dict):
        raise ConfigError(f"{where}layouts: expected a table of layouts")
    layouts = {n: _check_layout(n, v, where, base) for n, v in layouts_doc.items()}
    scen_doc = doc.get("scenarios", [])
    if not isinstance(scen_doc, list) or not all(isinstance(s, dict) for s in scen_doc):
        raise ConfigError(f"{where}scenarios: expected an array of tables ([[scenarios]])")
    scenarios = []
    for i, s in enumerate(scen_doc):
        over = {}
        for k, v in s.items():
            full = k if "." in k else f"scenario.{k}"
            over[full] = coerce(full, v, f"{where}scenarios[{i}]: ")
        scenarios.append(over)
    sweep = doc.get("sweep", {})
    if not isinstance(sweep, dict):
        raise ConfigError(f"{where}sweep: expected a table of axes")
    exp = doc.get("experiment", {})
    if not isinstance(exp, dict):
        raise ConfigError(f"{where}experiment: expected a table")
    for k in exp:
        if k not in {"name", "description"}:
            raise ConfigError(f"{where}unknown key experiment.{k}"
                              f"{closest(k, ['name', 'description'])}")
    name = exp.get("name", Path(source).stem)
    if "name" in exp:
        from purevfh.store.experiment import check_name

        try:
            check_name(name, f"{where}experiment.name")
        except Exception as e:  # StoreError -> the config's own error type
            raise ConfigError(str(e)) from None
    return Config(source=source, raw=doc, base=params, paths=paths, layouts=layouts,
                  scenarios=scenarios or [{}], sweep=copy.deepcopy(sweep), name=str(name),
                  description=str(exp.get("description", "")))


def load(path: str | Path) -> Config:
    """Read and validate a config file; raises ConfigError naming the file and key."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"{path}: cannot read config ({e.strerror})") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not a TOML config (byte {e.start} is not UTF-8 text)") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: invalid TOML: {e}") from None
    return parse(doc, str(path))


def scenario_of(cfg: Config, params: dict[str, Any], where: str = ""
                ) -> tuple[list[list[float]], dict[str, Any]]:
    """The waypoints and layout (as configured, before generators) a run names: its
    ``scenario.path`` and ``scenario.layout``, or those of BARN world ``scenario.barn_world``
    in ``scenario.barn_mode``, ``.barn_geometry`` and ``.barn_rules``
    (:func:`purevfh.worlds.barn_course.scenario`)."""
    if params["scenario.barn_world"] >= 0:
        from purevfh.worlds.barn_course import scenario

        return scenario(params, where)
    return cfg.paths[params["scenario.path"]], cfg.layouts[params["scenario.layout"]]


def _check_count_applies(count: int, lay: dict[str, Any], layout: str, barn: int,
                         where: str = "") -> None:
    """``layout.count`` (>= 0) only on a layout with a circles generator: elsewhere it changes
    the run id and nothing else, so a count axis would give identical runs under new ids."""
    if count < 0:
        return
    gen = lay.get("generate")
    if isinstance(gen, dict) and gen.get("kind", "circles") == "circles":
        return
    what = ("a BARN world's fixed grid" if barn >= 0 else
            f"it generates {'a U trap' if gen.get('kind') == 'utrap' else gen.get('kind')}"
            if isinstance(gen, dict) else f"layouts.{layout}.generate")
    raise ConfigError(f"{where}layout.count: layout {layout!r} has no circles generator ({what}), "
                      f"so layout.count = {count} would change nothing but the run id")


def check_run(params: dict[str, Any], cfg: Config, where: str) -> None:
    """Cross-key checks of one resolved run: names exist, waypoints inside the world,
    ``layout.count`` only with a circles generator, a step no longer than the run, the report
    VFH's windows within its histogram, the variants' ordered pairs, steps and memory within the
    budget (purevfh.model.budget)."""
    from purevfh.worlds.barn import check_mode
    from purevfh.worlds.barn_course import check_geometry, check_rules

    check_mode(params["scenario.barn_mode"], where)
    check_geometry(params["scenario.barn_geometry"], where)
    check_rules(params["scenario.barn_rules"], where)
    path, layout = params["scenario.path"], params["scenario.layout"]
    barn = params["scenario.barn_world"]
    if barn >= 0:
        path, layout = f"<barn {barn} {params['scenario.barn_mode']}>", f"<barn {barn}>"
    else:
        if path not in cfg.paths:
            hint = closest(path, cfg.paths) or (
                f" (known: {', '.join(sorted(cfg.paths)) or 'none'})")
            raise ConfigError(f"{where}scenario.path: unknown path {path!r}{hint}")
        if layout not in cfg.layouts:
            hint = closest(layout, cfg.layouts) or (
                f" (known: {', '.join(sorted(cfg.layouts)) or 'none'})")
            raise ConfigError(f"{where}scenario.layout: unknown layout {layout!r}{hint}")
    waypoints, lay = scenario_of(cfg, params, where)
    x0, y0, x1, y1 = lay["bounds"]
    r = params["robot.radius_m"]
    for i, (x, y) in enumerate(waypoints):
        if not (x0 + r <= x <= x1 - r and y0 + r <= y <= y1 - r):
            raise ConfigError(f"{where}paths.{path}[{i}]: waypoint ({x:g}, {y:g}) is outside the "
                              f"world of layout {layout!r} (bounds {[x0, y0, x1, y1]}, robot "
                              f"radius {r:g} m)")
    count = params["layout.count"]
    _check_count_applies(count, lay, layout, barn, where)
    if count >= 0 and "generate" in lay:
        n = _validate.obstacle_count(lay) - lay["generate"].get("count", 10) + count
        if n > MAX_OBSTACLES:
            raise ConfigError(f"{where}layout.count: {count} generated plus the layout's own "
                              f"obstacles is {n}, over the limit {MAX_OBSTACLES} per layout "
                              f"(worlds.validate.MAX_OBSTACLES)")
    check_time_params(params, where)
    check_vfh_params(params, where)
    check_variant_params(params, where)
    check_vfh_plus_params(params, where)
    msg = check_run_size(params, len(lay.get("movers", [])), where)
    if msg:
        raise ConfigError(msg)
