"""Expanding a config into resolved runs: scenarios x sweep axes, overrides, run ids.

``[sweep]`` table (keys are dotted parameter names, quoted in TOML, or nested tables):

* explicit lists: ``"pure_pursuit.lookahead_m" = [0.5, 1.0, 1.5]``;
* ranges: ``{start = 0.25, stop = 1.0, num = 4}`` (inclusive, like linspace) or
  ``{start = 0.25, stop = 1.0, step = 0.25}`` (stop included when it lies on the grid);
* zipped axes that vary together: ``[[sweep.zip]]`` tables of equal-length lists;
* ``seeds = 10`` - repeat every point with ``scenario.seed`` = 0..9 (or a list of seeds);
* ``mode = "grid"`` (Cartesian product, default) or ``mode = "random"`` with ``samples = N`` and
  ``random_seed``: N distinct points drawn uniformly from the same product space (each then run
  with every seed);
* ``mode = "sobol"`` or ``"morris"`` with ``samples = N``: a sensitivity design drawn with SALib
  whose factors are ``{ low, high }`` ranges or lists (:mod:`purevfh.study.design`; analysed by
  :mod:`purevfh.study.sensitivity`), each point run with every seed.

Each key varies in one place: a key both an axis and zipped, in two zip groups, or
``scenario.seed`` next to ``seeds`` is refused (its values would be printed and stored in the
manifest, then vanish from the runs). ``--set`` (:func:`parse_overrides`): a list replaces an
axis, a value fixes the key; a key of a zip group cannot be overridden (the group's pairs could
not be kept) and a key is given once.

Runs that differ only in their seed while the seed drives nothing in them (:func:`seed_drives`)
get a note (:func:`run_notes`); the report counts them as one sample.

The configs' ``[[scenarios]]`` list (default: the base scenario) is crossed with the sweep.
A run's id is a stable hash of its fully resolved parameters, waypoints and layout plus
:data:`MODEL_VERSION`, so the same run always gets the same id and resumed sweeps skip it.
"""

from __future__ import annotations

import itertools
import math
import random
import sys
from dataclasses import dataclass, replace
from typing import Any

from purevfh.model.budget import MAX_GRID_RUNS
from purevfh.model.errors import ConfigError
from purevfh.model.params import PARAMS, SECTIONS, coerce, parse_value, suggest_key
from purevfh.model.spec import RunSpec, run_id_of
from purevfh.study import design as sdesign
from purevfh.study.config import Config, check_run, scenario_of
from purevfh.worlds.generators import resolve
from purevfh.worlds.validate import is_number

SWEEP_OPTIONS = {"seeds", "mode", "samples", "random_seed", "zip"}


def resolve_spec(cfg: Config, params: dict[str, Any], axes: dict[str, Any] | None = None
                 ) -> RunSpec:
    """The RunSpec of fully resolved parameters: its waypoints, its concrete layout (generated
    and jittered obstacles drawn for its seed) and its id. ``expand`` and rebuilding stored runs
    (:mod:`purevfh.study.rebuild`) both go through here, so they cannot disagree."""
    waypoints, layout = scenario_of(cfg, params)
    try:
        res = resolve(layout, waypoints, params["scenario.seed"], params["layout.count"],
                      params["layout.jitter_m"], params["layout.width_m"])
    except ConfigError as e:  # say which file and layout the generator's refusal is about
        where = f"layouts.{params['scenario.layout']}." if params["scenario.layout"] else ""
        raise ConfigError(f"{cfg.source}: {where}{e}") from None
    return RunSpec(run_id_of(params, waypoints, res.layout), params, waypoints, res.layout,
                   axes or {}, res.requested, res.obtained)


def _number(value: Any, where: str) -> float:
    if not is_number(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def _too_many(count: Any, what: str, where: str) -> ConfigError:
    return ConfigError(f"{where}: {what} gives {count} values, over the limit of {MAX_GRID_RUNS} "
                       "runs per grid (budget.MAX_GRID_RUNS)")


def _range_values(spec: dict[str, Any], where: str) -> list[float]:
    """The values of a ``{start, stop, num | step}`` range, counted before they are built."""
    unknown = set(spec) - {"start", "stop", "num", "step"}
    one_of = ("num" in spec) != ("step" in spec)
    if unknown or "start" not in spec or "stop" not in spec or not one_of:
        raise ConfigError(f"{where}: a range needs start, stop and exactly one of num or step")
    start, stop = _number(spec["start"], f"{where}.start"), _number(spec["stop"], f"{where}.stop")
    if "num" in spec:
        num = spec["num"]
        if not isinstance(num, int) or isinstance(num, bool) or num < 1:
            raise ConfigError(f"{where}.num: must be an integer >= 1")
        if num > MAX_GRID_RUNS:
            raise _too_many(num, f"num = {num}", f"{where}.num")
        if num == 1:
            return [start]
        return [round(start + (stop - start) * i / (num - 1), 12) for i in range(num)]
    step = _number(spec["step"], f"{where}.step")
    if step <= 0 or stop < start:
        raise ConfigError(f"{where}.step: need step > 0 and stop >= start")
    q = (stop - start) / step + 1e-9
    if not (q < MAX_GRID_RUNS):  # also inf
        count = int(math.floor(q)) + 1 if math.isfinite(q) else "more than 1e308"
        raise _too_many(count, f"{{start = {start:g}, stop = {stop:g}, step = {step:g}}}", where)
    n = int(math.floor(q)) + 1
    return [round(start + i * step, 12) for i in range(n)]


def _axis_values(key: str, value: Any, where: str) -> list[Any]:
    if key not in PARAMS:
        raise ConfigError(f"{where}unknown key {key}{suggest_key(key)}")
    if isinstance(value, dict):
        values = _range_values(value, f"{where}sweep.{key}")
        if PARAMS[key].kind is int:
            values = [int(round(v)) for v in values]
    elif isinstance(value, list):
        values = value
        if len(values) > MAX_GRID_RUNS:
            raise _too_many(len(values), "the list", f"{where}sweep.{key}")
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
class SweepSpace:
    """The expanded space: independent axes, zipped groups, seeds, sampling mode."""

    axes: dict[str, list[Any]]
    zips: list[dict[str, list[Any]]]
    seeds: list[int] | None
    mode: str
    samples: int | None
    random_seed: int
    design: sdesign.Design | None = None  # the drawn points of mode sobol | morris

    def describe(self) -> dict[str, list[Any]]:
        out = dict(self.axes)
        if self.design is not None:  # a factor's range [low, high] or its levels
            out.update({f.key: f.describe() for f in self.design.factors})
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
        if self.design is not None:
            idx = [()]
            factors = []
        elif self.mode == "random" and self.samples is not None and self.samples < total:
            rng = random.Random(self.random_seed)
            idx = [_unravel(i, sizes) for i in sorted(_sample(rng, total, self.samples))]
        else:
            idx = list(itertools.product(*[range(n) for n in sizes]))
        seeds = [{"scenario.seed": s} for s in self.seeds] if self.seeds is not None else [{}]
        out = []
        for combo in idx:
            point: dict[str, Any] = {}
            for f, i in zip(factors, combo, strict=True):
                point.update(f[i])
            out.extend({**point, **sd} for sd in seeds)
        if self.design is not None:
            out = [{**point, **sd} for point in self.design.points for sd in seeds]
        return out

    def size(self) -> int:
        if self.design is not None:
            return len(self.design.points) * (len(self.seeds) if self.seeds is not None else 1)
        n = math.prod(len(v) for v in self.axes.values())
        n *= math.prod(len(next(iter(z.values()))) for z in self.zips)
        if self.mode == "random" and self.samples is not None:
            n = min(n, self.samples)
        return n * (len(self.seeds) if self.seeds is not None else 1)


def _sample(rng: random.Random, total: int, k: int) -> list[int]:
    """k distinct indices of range(total): ``rng.sample`` where it can (ranges up to
    sys.maxsize), else distinct ``randrange`` draws (k is far below total there)."""
    if total <= sys.maxsize:
        return rng.sample(range(total), k)
    out: set[int] = set()
    while len(out) < k:
        out.add(rng.randrange(total))
    return list(out)


def _unravel(i: int, sizes: list[int]) -> tuple[int, ...]:
    out = []
    for n in reversed(sizes):
        out.append(i % n)
        i //= n
    return tuple(reversed(out))


def parse_overrides(items: list[str]) -> dict[str, Any]:
    """``--set key=value`` items -> {key: value}; ``a,b,c`` values become axis lists. A key
    given twice is refused (the last would win without a word)."""
    out: dict[str, Any] = {}
    texts: dict[str, str] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected key=value")
        key, text = item.split("=", 1)
        key, text = key.strip(), text.strip()
        if key in texts:
            raise ConfigError(f"--set {key}: given twice ({texts[key]} and {text}); give each "
                              "key once (a,b,c makes an axis)")
        texts[key] = text
        if "," in text and not text.startswith("["):
            out[key] = [parse_value(t.strip()) for t in text.split(",") if t.strip()]
        else:
            out[key] = parse_value(text)
    return out


def _zip_groups(table: Any, where: str) -> list[dict[str, list[Any]]]:
    """The ``[[sweep.zip]]`` groups, validated: equal lengths, and no key in two groups (the
    later group's values would overwrite the earlier's in every point)."""
    zips: list[dict[str, list[Any]]] = []
    for i, z in enumerate(table or []):
        if not isinstance(z, dict) or not z:
            raise ConfigError(f"{where}sweep.zip[{i}]: expected a table of equal-length lists")
        group = {k: _axis_values(k, v, where) for k, v in _flatten_sweep(z, where).items()}
        lengths = {len(v) for v in group.values()}
        if len(lengths) != 1:
            raise ConfigError(f"{where}sweep.zip[{i}]: zipped axes need equal lengths, got "
                              f"{ {k: len(v) for k, v in group.items()} }")
        for j, earlier in enumerate(zips):
            for k in group.keys() & earlier.keys():
                raise ConfigError(f"{where}sweep.zip[{i}].{k}: {k} is in sweep.zip[{j}] too; "
                                  "give it in one zip group")
        zips.append(group)
    return zips


def _apply_overrides(sweep: dict[str, Any], zips: list[dict[str, list[Any]]],
                     overrides: dict[str, Any], source: str) -> dict[str, Any]:
    """Apply ``--set`` overrides to the flattened ``sweep`` table (in place); returns the fixed
    values. A list replaces an axis, a value fixes the key (its axis dropped); an override of
    the seed (``seeds`` or ``scenario.seed``) replaces the config's seeds whichever way they
    were given. A key of a zip group with other keys is refused: a new list or a fixed value
    cannot keep the group's pairs, and which pairing was meant is for the config to say."""
    fixed: dict[str, Any] = {}
    if "seeds" in overrides and "scenario.seed" in overrides:
        raise ConfigError("--set seeds: --set scenario.seed sets the seeds too; give one of them")
    for key, value in overrides.items():
        if key != "seeds" and key not in PARAMS:
            raise ConfigError(f"--set: unknown key {key}{suggest_key(key)}")
        for i, group in enumerate(zips):
            if key in group:
                others = [k for k in group if k != key]
                if not others:  # a group of one key is an axis: the override replaces it
                    del zips[i]
                    break
                raise ConfigError(f"--set {key}: {key} varies together with "
                                  f"{', '.join(others)} in {source}: sweep.zip[{i}]; change the "
                                  "zip group in the config (an override cannot keep its pairs)")
        if key in ("seeds", "scenario.seed"):
            sweep.pop("seeds", None)
            sweep.pop("scenario.seed", None)
        if key == "seeds" or isinstance(value, list):
            sweep[key] = value
        else:
            fixed[key] = coerce(key, value, "--set ")
            sweep.pop(key, None)
    return fixed


def _check_axes_once(axes: dict[str, Any], zips: list[dict[str, list[Any]]], seeds: Any,
                     where: str) -> None:
    """Every key varies in one place: an axis that is also zipped, or a seed axis next to
    ``seeds``, would be printed (and stored in the manifest) while its values vanish from the
    runs."""
    for key in axes:
        for i, group in enumerate(zips):
            if key in group:
                raise ConfigError(f"{where}sweep.{key}: {key} is both a [sweep] axis and in "
                                  f"sweep.zip[{i}]; give it in one place")
    if seeds is None:
        return
    places = ["a sweep axis"] if "scenario.seed" in axes else []
    places += [f"in sweep.zip[{i}]" for i, g in enumerate(zips) if "scenario.seed" in g]
    if places:
        raise ConfigError(f"{where}sweep.seeds: scenario.seed is also {places[0]} (sweep.seeds "
                          "repeats every point with its seeds); give the seeds in one place")


def build_space(cfg: Config, overrides: dict[str, Any] | None = None) -> tuple[SweepSpace, dict]:
    """The sweep grid of a config after --set overrides; also returns the fixed overrides.
    Refuses (one line naming the key) what the grid could not run as printed: a key that is
    both an axis and zipped, or in two zip groups, seeds given twice, an override of a zipped
    key."""
    where = f"{cfg.source}: "
    sweep = _flatten_sweep(cfg.sweep, where)
    zips = _zip_groups(sweep.pop("zip", []), where)
    fixed = _apply_overrides(sweep, zips, overrides or {}, cfg.source)
    mode = sweep.pop("mode", "grid")
    if mode not in ("grid", "random", *sdesign.METHODS):
        raise ConfigError(f"{where}sweep.mode: expected 'grid', 'random', 'sobol' or 'morris', "
                          f"got {mode!r}")
    samples = sweep.pop("samples", None)
    if samples is not None and (not _is_int(samples) or not 1 <= samples <= MAX_GRID_RUNS):
        raise ConfigError(f"{where}sweep.samples: must be an integer in [1, {MAX_GRID_RUNS}] "
                          "(budget.MAX_GRID_RUNS)")
    if mode == "random" and samples is None:
        raise ConfigError(f"{where}sweep.samples: mode = 'random' needs samples = N")
    random_seed = sweep.pop("random_seed", 0)
    if not _is_int(random_seed):
        raise ConfigError(f"{where}sweep.random_seed: expected an integer, got {random_seed!r}")
    seeds = _seed_list(sweep.pop("seeds", None), where)
    _check_axes_once(sweep, zips, seeds, where)
    if mode in sdesign.METHODS:
        return _design_space(cfg, sweep, zips, seeds, mode, samples, random_seed), fixed
    axes = {k: _axis_values(k, v, where) for k, v in sweep.items()}
    grid = SweepSpace(axes, zips, seeds, mode, samples, random_seed)
    check_space_size(grid, len(cfg.scenarios), where)
    return grid, fixed


def _design_space(cfg: Config, sweep: dict[str, Any], zips: list, seeds: list[int] | None,
                  mode: str, samples: Any, random_seed: int) -> SweepSpace:
    """The space of a sensitivity study: its factors' design (:mod:`purevfh.study.design`),
    counted before it is drawn."""
    where = f"{cfg.source}: "
    if zips:
        raise ConfigError(f"{where}sweep.zip: a sensitivity study (mode = {mode!r}) draws its "
                          "factors independently; give each key as a range or a list")
    factors = sdesign.factors_of(sweep, where)
    samples = sdesign.check_samples(mode, samples, where)
    rows = sdesign.rows_of(mode, samples, len(factors))
    total = rows * (len(seeds) if seeds is not None else 1) * len(cfg.scenarios)
    if total > MAX_GRID_RUNS:
        raise ConfigError(f"{where}sweep: the {mode} design has {total} runs ({rows} points x "
                          f"{len(seeds) if seeds else 1} seeds x {len(cfg.scenarios)} "
                          f"scenarios), over the limit of {MAX_GRID_RUNS} "
                          "(budget.MAX_GRID_RUNS); use fewer samples or seeds")
    design = sdesign.draw(mode, factors, samples, random_seed)
    return SweepSpace({}, [], seeds, mode, samples, random_seed, design)


def _seed_list(seeds: Any, where: str) -> list[int] | None:
    """``sweep.seeds`` (a count N -> 0..N-1, or a list of seeds) as a list; None when unset."""
    if seeds is None:
        return None
    if _is_int(seeds) and seeds > MAX_GRID_RUNS:
        raise _too_many(seeds, f"seeds = {seeds}", f"{where}sweep.seeds")
    if isinstance(seeds, list) and len(seeds) > MAX_GRID_RUNS:
        raise _too_many(len(seeds), "the list", f"{where}sweep.seeds")
    if _is_int(seeds) and seeds >= 1:
        return list(range(seeds))
    if isinstance(seeds, list) and seeds:
        return [coerce("scenario.seed", s, f"{where}sweep.seeds: ") for s in seeds]
    raise ConfigError(f"{where}sweep.seeds: expected a count >= 1 or a list of seeds")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def check_space_size(grid: SweepSpace, n_scenarios: int, where: str = "") -> None:
    """Refuse a grid of more than MAX_GRID_RUNS runs, counted from the axis lengths before any
    point is built."""
    total = grid.size() * n_scenarios
    if total <= MAX_GRID_RUNS:
        return
    parts = [f"{k} {len(v)}" for k, v in grid.axes.items()]
    parts += [f"zip({', '.join(z)}) {len(next(iter(z.values())))}" for z in grid.zips]
    if grid.mode == "random" and grid.samples is not None and grid.samples < math.prod(
            int(p.rsplit(" ", 1)[1]) for p in parts):
        parts = [f"samples {grid.samples}"]
    if grid.seeds is not None:
        parts.append(f"seeds {len(grid.seeds)}")
    if n_scenarios > 1:
        parts.append(f"scenarios {n_scenarios}")
    raise ConfigError(f"{where}sweep: the grid has {total} runs ({' x '.join(parts)}), over the "
                      f"limit of {MAX_GRID_RUNS} (budget.MAX_GRID_RUNS); narrow an axis, use "
                      "fewer seeds, or mode = \"random\" with samples")


def expand(cfg: Config, overrides: dict[str, Any] | None = None
           ) -> tuple[list[RunSpec], SweepSpace]:
    """All resolved runs of a config (scenarios x grid), validated, duplicates removed. The grid
    is counted before it is built (:func:`check_space_size`); every run is checked before any is
    simulated (:func:`purevfh.study.config.check_run`, :func:`check_endpoints`)."""
    grid, fixed = build_space(cfg, overrides)
    specs: dict[str, RunSpec] = {}
    points = grid.points()
    seen: dict[tuple, tuple[tuple[str, str], ...]] = {}
    seeded: set[str] = set()  # runs whose seed changes them
    for si, scen in enumerate(cfg.scenarios):
        for point in points:
            params = dict(cfg.base)
            params.update(scen)
            params.update(point)
            params.update(fixed)
            where = f"{cfg.source}: " + (f"scenarios[{si}]: " if len(cfg.scenarios) > 1 else "")
            check_run(params, cfg, where)
            spec = resolve_spec(cfg, params, {k: params[k] for k in point})
            if spec.run_id in specs:
                continue
            # a layout used as written (no generator, no jitter) is checked once per path and
            # robot radius; a resolved one (its own object) every time
            configured = scenario_of(cfg, params)[1]
            shared = spec.layout is configured
            if seed_drives(params, configured):
                seeded.add(spec.run_id)
            key = (params["scenario.path"], params["scenario.layout"], params["robot.radius_m"],
                   params["scenario.barn_world"], params["scenario.barn_mode"],
                   params["scenario.barn_geometry"], params["scenario.barn_rules"])
            notes = seen.get(key) if shared else None
            if notes is None:
                notes = (check_endpoints(spec, f"{cfg.source}: ", not shared)
                         + layout_notes(spec, f"{cfg.source}: "))
                if shared:
                    seen[key] = notes
            specs[spec.run_id] = replace(spec, notes=notes) if notes else spec
    seed_key = "sweep.seeds" if grid.seeds is not None else "scenario.seed"
    return with_seed_notes(list(specs.values()), seeded, f"{cfg.source}: {seed_key}"), grid


def layout_notes(spec: RunSpec, where: str = "") -> tuple[tuple[str, str], ...]:
    """Notes (group, one-line text) on a run's layout that is legal but almost surely a
    mistake: a patrol mover whose ends coincide stands still (a circle, not a mover)."""
    notes = []
    name = spec.params["scenario.layout"]
    for i, m in enumerate(spec.layout.get("movers", [])):
        if m.get("kind") == "patrol" and list(m["a"]) == list(m["b"]):
            (x, y), r = m["a"], m["radius"]
            notes.append((f"patrol {name} {i}",
                          f"{where}layouts.{name}.movers[{i}]: patrol a = b = ({x:g}, {y:g}), "
                          f"so the mover stands still there (a circle of radius {r:g} m); give "
                          "b another point to make it move"))
    return tuple(notes)


def seed_drives(params: dict[str, Any], layout: dict[str, Any]) -> bool:
    """Whether a run's seed changes it, given its layout as configured: sensor noise or dropout
    (:mod:`purevfh.sim.noise`), pose noise (:mod:`purevfh.sim.localization`), jitter or a
    generator (:mod:`purevfh.worlds.generators`). Movers are closed-form functions of time
    and never random. The report folds the runs of which this is False by the same rule
    (:func:`purevfh.report.aggregate.sample_ids`)."""
    return (params["sensor.noise_std_m"] > 0 or params["sensor.dropout_prob"] > 0
            or params["localization.pose_noise_xy_m"] > 0
            or params["localization.pose_noise_heading_rad"] > 0
            or params["layout.jitter_m"] > 0 or "generate" in layout)


def with_seed_notes(specs: list[RunSpec], seeded: set[str], key: str) -> list[RunSpec]:
    """``specs`` with a note on the runs that differ only in their seed while the seed drives
    nothing in them (run ids not in ``seeded``, see :func:`seed_drives`): the seeds repeat one
    run, and the report counts such runs as one sample. ``key`` starts the note (the file and
    the seeds' key)."""
    groups: dict[str, list[int]] = {}
    for i, s in enumerate(specs):
        if s.run_id not in seeded:  # the id it would have at seed 0: the run but its seed
            # (at seed 0 that is its own id: the same parameters, waypoints and layout)
            twin = s.run_id if s.params["scenario.seed"] == 0 else run_id_of(
                {**s.params, "scenario.seed": 0}, s.waypoints, s.layout)
            groups.setdefault(twin, []).append(i)
    repeated = [i for g in groups.values() if len(g) > 1 for i in g]
    note = ("seeds", f"{key}: nothing in these runs is random (sensor.noise_std_m, "
            "sensor.dropout_prob, localization.pose_noise_* and layout.jitter_m are 0 and no "
            "layout generator), so runs "
            "that differ only in scenario.seed are identical; the report counts them as one "
            "sample")
    out = list(specs)
    for i in repeated:
        out[i] = replace(out[i], notes=(*out[i].notes, note))
    return out


def check_endpoints(spec: RunSpec, where: str = "", resolved: bool = False
                    ) -> tuple[tuple[str, str], ...]:
    """Refuse a run whose robot overlaps an obstacle at its start (it would collide at t = 0);
    return notes (group, one-line text) for a goal inside a static obstacle and for a first path
    segment of zero length (the start heading is then +x, not along the path)."""
    from purevfh.sim.endpoints import endpoint_clearance_m

    p = spec.params
    path, layout, r = p["scenario.path"], p["scenario.layout"], p["robot.radius_m"]
    wps = spec.waypoints
    at = f" at scenario.seed = {p['scenario.seed']}" if resolved else ""
    start_c, goal_c = endpoint_clearance_m(spec.layout, wps[0], wps[-1], r)
    if start_c < 0:
        raise ConfigError(f"{where}paths.{path}[0]: the start ({wps[0][0]:g}, {wps[0][1]:g}) "
                          f"overlaps an obstacle of layout {layout!r}{at} (clearance "
                          f"{start_c:.3g} m with robot.radius_m = {r:g}): the run would end in "
                          "collision at t = 0")
    notes = []
    if goal_c < 0:
        notes.append((f"goal {path} {layout}",
                      f"{where}paths.{path}[{len(wps) - 1}]: the goal ({wps[-1][0]:g}, "
                      f"{wps[-1][1]:g}) lies inside a static obstacle of layout {layout!r}{at} "
                      f"(clearance {goal_c:.3g} m with robot.radius_m = {r:g}): the robot can "
                      "only stop within pure_pursuit.goal_radius_m of it"))
    if wps[1] == wps[0]:
        notes.append((f"heading {path}",
                      f"{where}paths.{path}: the first two waypoints coincide, so the robot "
                      "starts facing +x (0 rad), not along the path"))
    return tuple(notes)


def run_notes(specs: list[RunSpec]) -> list[str]:
    """One-line warnings about expanded runs, each said once: notes of :func:`check_endpoints`,
    :func:`layout_notes` and :func:`with_seed_notes` (with the number of runs when several share
    one), then one line per layout whose generator
    drew fewer circles than asked (the metrics' ``layout_obtained_count`` has each run's count).
    The CLI prints them before running."""
    groups: dict[str, list] = {}
    for s in specs:
        for group, text in s.notes:
            groups.setdefault(group, [text, 0])[1] += 1
    lines = [text + (f" ({n} runs)" if n > 1 else "") for text, n in groups.values()]
    short: dict[str, list[RunSpec]] = {}
    total: dict[str, int] = {}
    for s in specs:
        if s.requested_count is None:
            continue
        name = s.params["scenario.layout"]
        total[name] = total.get(name, 0) + 1
        if (s.obtained_count or 0) < s.requested_count:
            short.setdefault(name, []).append(s)
    for name, runs in short.items():
        worst = min(runs, key=lambda s: (s.obtained_count or 0) / max(1, s.requested_count))
        lines.append(f"layouts.{name}.generate: drew fewer circles than asked in {len(runs)} of "
                     f"{total[name]} runs (fewest: {worst.obtained_count} of "
                     f"{worst.requested_count} at scenario.seed = "
                     f"{worst.params['scenario.seed']}): the region has no room for them at "
                     "that radius_m and clearance_m; see the metrics column "
                     "layout_obtained_count")
    return lines
