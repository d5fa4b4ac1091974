"""Expanding a config into resolved runs: scenarios x sweep axes, overrides, run ids.

``[sweep]`` table (keys are dotted parameter names, quoted in TOML, or nested tables):

* explicit lists: ``"pure_pursuit.lookahead_m" = [0.5, 1.0, 1.5]``;
* ranges: ``{start = 0.25, stop = 1.0, num = 4}`` (inclusive, like linspace) or
  ``{start = 0.25, stop = 1.0, step = 0.25}`` (stop included when it lies on the grid);
* zipped axes that vary together: ``[[sweep.zip]]`` tables of equal-length lists;
* ``seeds = 10`` - repeat every point with ``scenario.seed`` = 0..9 (or a list of seeds);
* ``mode = "grid"`` (Cartesian product, default) or ``mode = "random"`` with ``samples = N`` and
  ``random_seed``: N distinct points drawn uniformly from the same product space (each then run
  with every seed).

The configs' ``[[scenarios]]`` list (default: the base scenario) is crossed with the sweep.
A run's id is a stable hash of its fully resolved parameters, waypoints and layout plus
:data:`MODEL_VERSION`, so the same run always gets the same id and resumed sweeps skip it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import random
from dataclasses import dataclass, field
from typing import Any

from .config import PARAMS, SECTIONS, Config, ConfigError, check_run, closest, coerce, parse_value
from .worlds.generators import resolve_layout

#: Bump when a change to the model changes results; it is part of every run id.
#: 2: histogram cells summed in order of first return, cell index by the reciprocal of the cell
#: size, binary-order window sums and free sectors as W < threshold * (2w + 1), sqrt lengths.
MODEL_VERSION = "2"
SWEEP_OPTIONS = {"seeds", "mode", "samples", "random_seed", "zip"}


@dataclass(frozen=True)
class RunSpec:
    """One fully resolved run: every parameter, its waypoints and world, and its id."""

    run_id: str
    params: dict[str, Any]
    waypoints: list[list[float]]
    layout: dict[str, Any]
    axes: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        p = self.params
        return p["scenario.name"] or f"{p['scenario.path']}/{p['scenario.layout']}"


def _identity(layout: dict[str, Any]) -> dict[str, Any]:
    """The layout as it enters the run id: a grid counts by its content hash and geometry, not
    by where its file lies on this machine."""
    if "grid" not in layout:
        return layout
    from .worlds.occupancy import LOCATION_KEYS

    return {**layout, "grid": {k: v for k, v in layout["grid"].items() if k not in LOCATION_KEYS}}


def run_id_of(params: dict[str, Any], waypoints, layout) -> str:
    blob = json.dumps({"model": MODEL_VERSION, "params": params, "waypoints": waypoints,
                       "layout": _identity(layout)}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def resolve_spec(cfg: Config, params: dict[str, Any], axes: dict[str, Any] | None = None
                 ) -> RunSpec:
    """The RunSpec of fully resolved parameters: its waypoints, its concrete layout (generated
    and jittered obstacles drawn for its seed) and its id. ``expand`` and rebuilding stored runs
    (:mod:`purevfh.rebuild`) both go through here, so they cannot disagree."""
    waypoints = cfg.paths[params["scenario.path"]]
    layout = resolve_layout(cfg.layouts[params["scenario.layout"]], waypoints,
                            params["scenario.seed"], params["layout.count"],
                            params["layout.jitter_m"])
    return RunSpec(run_id_of(params, waypoints, layout), params, waypoints, layout, axes or {})


def _range_values(spec: dict[str, Any], where: str) -> list[float]:
    unknown = set(spec) - {"start", "stop", "num", "step"}
    one_of = ("num" in spec) != ("step" in spec)
    if unknown or "start" not in spec or "stop" not in spec or not one_of:
        raise ConfigError(f"{where}: a range needs start, stop and exactly one of num or step")
    start, stop = float(spec["start"]), float(spec["stop"])
    if "num" in spec:
        num = spec["num"]
        if not isinstance(num, int) or num < 1:
            raise ConfigError(f"{where}.num: must be an integer >= 1")
        if num == 1:
            return [start]
        return [round(start + (stop - start) * i / (num - 1), 12) for i in range(num)]
    step = float(spec["step"])
    if step <= 0 or stop < start:
        raise ConfigError(f"{where}.step: need step > 0 and stop >= start")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    return [round(start + i * step, 12) for i in range(n)]


def _axis_values(key: str, value: Any, where: str) -> list[Any]:
    if key not in PARAMS:
        raise ConfigError(f"{where}unknown key {key}{closest(key, PARAMS)}")
    if isinstance(value, dict):
        values = _range_values(value, f"{where}sweep.{key}")
        if PARAMS[key].kind is int:
            values = [int(round(v)) for v in values]
    elif isinstance(value, list):
        values = value
    else:
        values = [value]
    if not values:
        raise ConfigError(f"{where}sweep.{key}: an axis needs at least one value")
    return [coerce(key, v, f"{where}sweep.") for v in values]


def _flatten_sweep(table: dict[str, Any], where: str) -> dict[str, Any]:
    """Nested ``[sweep.pure_pursuit]`` tables -> dotted keys."""
    out = {}
    for k, v in table.items():
        if k in SWEEP_OPTIONS:
            out[k] = v
        elif k in SECTIONS and isinstance(v, dict) and not {"start", "stop"} <= set(v):
            for k2, v2 in v.items():
                out[f"{k}.{k2}"] = v2
        else:
            out[k] = v
    return out


@dataclass
class Grid:
    """The expanded space: independent axes, zipped groups, seeds, sampling mode."""

    axes: dict[str, list[Any]]
    zips: list[dict[str, list[Any]]]
    seeds: list[int] | None
    mode: str
    samples: int | None
    random_seed: int

    def describe(self) -> dict[str, list[Any]]:
        out = dict(self.axes)
        for z in self.zips:
            out.update({f"{k} (zip)": v for k, v in z.items()})
        if self.seeds is not None:
            out["scenario.seed"] = self.seeds
        return out

    def points(self) -> list[dict[str, Any]]:
        """All points of the grid (or the random sample), each {dotted key: value}.

        In random mode the parameter points are sampled (without replacement) and every sampled
        point is then repeated for every seed, so seeds stay a full factor for uncertainty."""
        factors: list[list[dict[str, Any]]] = [[{k: v} for v in vals]
                                               for k, vals in self.axes.items()]
        for z in self.zips:
            n = len(next(iter(z.values())))
            factors.append([{k: vals[i] for k, vals in z.items()} for i in range(n)])
        sizes = [len(f) for f in factors]
        total = math.prod(sizes)
        if self.mode == "random" and self.samples is not None and self.samples < total:
            rng = random.Random(self.random_seed)
            idx = [_unravel(i, sizes) for i in sorted(rng.sample(range(total), self.samples))]
        else:
            idx = list(itertools.product(*[range(n) for n in sizes]))
        seeds = [{"scenario.seed": s} for s in self.seeds] if self.seeds is not None else [{}]
        out = []
        for combo in idx:
            point: dict[str, Any] = {}
            for f, i in zip(factors, combo, strict=True):
                point.update(f[i])
            out.extend({**point, **sd} for sd in seeds)
        return out

    def size(self) -> int:
        n = math.prod(len(v) for v in self.axes.values())
        n *= math.prod(len(next(iter(z.values()))) for z in self.zips)
        if self.mode == "random" and self.samples is not None:
            n = min(n, self.samples)
        return n * (len(self.seeds) if self.seeds is not None else 1)


def _unravel(i: int, sizes: list[int]) -> tuple[int, ...]:
    out = []
    for n in reversed(sizes):
        out.append(i % n)
        i //= n
    return tuple(reversed(out))


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``--set key=value`` items -> {key: value}; ``a,b,c`` values become axis lists."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected key=value")
        key, text = item.split("=", 1)
        key = key.strip()
        if "," in text and not text.strip().startswith("["):
            out[key] = [parse_value(t.strip()) for t in text.split(",") if t.strip()]
        else:
            out[key] = parse_value(text.strip())
    return out


def build_grid(cfg: Config, overrides: dict[str, Any] | None = None) -> tuple[Grid, dict]:
    """The sweep grid of a config after --set overrides; also returns the fixed overrides."""
    where = f"{cfg.source}: "
    sweep = _flatten_sweep(cfg.sweep, where)
    fixed: dict[str, Any] = {}
    for key, value in (overrides or {}).items():
        if key == "seeds":
            sweep["seeds"] = value
        elif isinstance(value, list):
            sweep[key] = value
        else:
            if key not in PARAMS:
                raise ConfigError(f"--set: unknown key {key}{closest(key, [*PARAMS, 'seeds'])}")
            fixed[key] = coerce(key, value, "--set ")
            sweep.pop(key, None)
    mode = sweep.pop("mode", "grid")
    if mode not in ("grid", "random"):
        raise ConfigError(f"{where}sweep.mode: expected 'grid' or 'random', got {mode!r}")
    samples = sweep.pop("samples", None)
    if samples is not None and (not isinstance(samples, int) or samples < 1):
        raise ConfigError(f"{where}sweep.samples: must be an integer >= 1")
    if mode == "random" and samples is None:
        raise ConfigError(f"{where}sweep.samples: mode = 'random' needs samples = N")
    random_seed = sweep.pop("random_seed", 0)
    seeds = sweep.pop("seeds", None)
    if seeds is not None:
        if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1:
            seeds = list(range(seeds))
        elif isinstance(seeds, list) and seeds:
            seeds = [coerce("scenario.seed", s, f"{where}sweep.seeds: ") for s in seeds]
        else:
            raise ConfigError(f"{where}sweep.seeds: expected a count >= 1 or a list of seeds")
    zips = []
    for i, z in enumerate(sweep.pop("zip", []) or []):
        if not isinstance(z, dict) or not z:
            raise ConfigError(f"{where}sweep.zip[{i}]: expected a table of equal-length lists")
        group = {k: _axis_values(k, v, where) for k, v in _flatten_sweep(z, where).items()}
        lengths = {len(v) for v in group.values()}
        if len(lengths) != 1:
            raise ConfigError(f"{where}sweep.zip[{i}]: zipped axes need equal lengths, got "
                              f"{ {k: len(v) for k, v in group.items()} }")
        zips.append(group)
    axes = {k: _axis_values(k, v, where) for k, v in sweep.items()}
    return Grid(axes, zips, seeds, mode, samples, random_seed), fixed


def expand(cfg: Config, overrides: dict[str, Any] | None = None) -> tuple[list[RunSpec], Grid]:
    """All resolved runs of a config (scenarios x grid), validated, duplicates removed."""
    grid, fixed = build_grid(cfg, overrides)
    specs: dict[str, RunSpec] = {}
    points = grid.points()
    for si, scen in enumerate(cfg.scenarios):
        for point in points:
            params = dict(cfg.base)
            params.update(scen)
            params.update(point)
            params.update(fixed)
            where = f"{cfg.source}: " + (f"scenarios[{si}]: " if len(cfg.scenarios) > 1 else "")
            check_run(params, cfg, where)
            spec = resolve_spec(cfg, params, {k: params[k] for k in point})
            specs.setdefault(spec.run_id, spec)
    return list(specs.values()), grid
