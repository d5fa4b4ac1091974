"""A config's ``[tune]`` table: the search space, objectives and constraints of ``purevfh tune``.

```toml
[tune]
sampler = "tpe"          # tpe | cmaes | nsga2 | random
trials = 72              # trials in all (a resumed tune with more trials goes on)
batch = 8                # trials asked at once and run as one sweep (their runs share lanes)
seed = 0                 # the sampler's seed: trial i is sampled with seed + i
startup = 24             # tpe, cmaes: the first trials are sampled at random (default 10)
population = 8           # nsga2 only: the population size (default: batch)
objectives = [
  { metric = "success", direction = "maximize" },                  # aggregate "mean" (default)
  { metric = "cte_mean_m", aggregate = "mean_success", direction = "minimize" },
]                        # missed = 1.0: a run that missed the goal counts as 1.0

constraints = [{ metric = "success", min = 1.0 }]                 # or max = ...
[tune.space]
"pure_pursuit.lookahead_m" = { low = 0.25, high = 2.0 }           # float; log = true, step = q
"vfh.sectors" = { choices = [36, 90, 180, 360] }                  # categorical
"vfh.variant" = { choices = ["report", "vfh_plus"] }              # algorithm registry names
"vfh.s_max" = { low = 5, high = 20 }                              # an integer key: integers
```

A trial is one point of the space; its runs are every scenario x seed (x the config's other
``[sweep]`` axes) of the config with the point's values fixed. Each objective aggregates one
metrics column over a trial's runs: ``mean`` (every run), ``mean_success`` (the runs that
reached the goal; a trial with none fails), ``min``, ``max``, ``median``; ``missed = v`` counts
each run that missed the goal as ``v`` (e.g. a cross-track error of 1 m: failures then weigh in
one objective, which guides a single-objective sampler toward success). A constraint is
satisfied when the aggregate lies within ``min``/``max``.

Everything is checked when the config loads, in one line naming the key: an unknown key of
``[tune]``, a parameter not in the schema (with the closest name), a bound outside the
parameter's range, a choice the parameter does not take, a tuned key that is also a ``[sweep]``
axis, CMA-ES or random with a wrong number of objectives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from purevfh.model.errors import ConfigError
from purevfh.model.params import PARAMS, closest_or_known, coerce, is_number, suggest_key

SAMPLERS = ("tpe", "cmaes", "nsga2", "random")
TUNE_KEYS = {"sampler", "trials", "batch", "seed", "startup", "population", "objectives",
             "constraints", "space"}
AGGREGATES = ("mean", "mean_success", "min", "max", "median")
DIRECTIONS = {"maximize": "maximize", "max": "maximize", "minimize": "minimize",
              "min": "minimize"}
MAX_TRIALS = 100_000


@dataclass(frozen=True)
class Dimension:
    """One tuned parameter: a float or int range (``log``, ``step``) or a list of choices."""

    key: str
    low: float | int | None = None
    high: float | int | None = None
    log: bool = False
    step: float | int | None = None
    choices: tuple[Any, ...] = ()

    def distribution(self):
        """The Optuna distribution of this dimension."""
        from optuna.distributions import (
            CategoricalDistribution,
            FloatDistribution,
            IntDistribution,
        )

        if self.choices:
            return CategoricalDistribution(list(self.choices))
        if PARAMS[self.key].kind is int:
            return IntDistribution(int(self.low), int(self.high), log=self.log,
                                   step=int(self.step or 1))
        return FloatDistribution(float(self.low), float(self.high), log=self.log,
                                 step=self.step)

    def describe(self) -> str:
        if self.choices:
            return "{" + ", ".join(map(str, self.choices)) + "}"
        extra = (" log" if self.log else "") + (f" step {self.step:g}" if self.step else "")
        return f"[{self.low:g}, {self.high:g}]{extra}"


@dataclass(frozen=True)
class Aggregate:
    """An objective or constraint: ``aggregate`` of the metrics column ``metric`` over a
    trial's runs; ``direction`` for an objective, ``min``/``max`` bounds for a constraint."""

    metric: str
    aggregate: str = "mean"
    direction: str = "maximize"
    min: float | None = None
    max: float | None = None
    missed: float | None = None  # the value a run that missed the goal counts as (None: its own)

    @property
    def name(self) -> str:
        extra = f", missed = {self.missed:g}" if self.missed is not None else ""
        return f"{self.aggregate}({self.metric}{extra})"

    def violation(self, value: float) -> float:
        """Optuna's constraint value: <= 0 when satisfied, else how far it is off."""
        if not math.isfinite(value):
            return 1.0
        out = -math.inf
        if self.min is not None:
            out = max(out, self.min - value)
        if self.max is not None:
            out = max(out, value - self.max)
        return float(out)


@dataclass(frozen=True)
class TuneSpec:
    """A parsed ``[tune]`` table."""

    sampler: str
    trials: int
    batch: int
    seed: int
    dims: tuple[Dimension, ...]
    objectives: tuple[Aggregate, ...]
    constraints: tuple[Aggregate, ...] = ()
    population: int | None = None
    startup: int = 10
    raw: dict[str, Any] = field(default_factory=dict)

    @property
    def keys(self) -> list[str]:
        return [d.key for d in self.dims]

    @property
    def directions(self) -> list[str]:
        return [o.direction for o in self.objectives]

    def distributions(self) -> dict[str, Any]:
        return {d.key: d.distribution() for d in self.dims}


def _int(table: dict, key: str, default: int, low: int, where: str) -> int:
    v = table.get(key, default)
    if not isinstance(v, int) or isinstance(v, bool) or not low <= v <= MAX_TRIALS:
        raise ConfigError(f"{where}tune.{key}: expected an integer in [{low}, {MAX_TRIALS}], "
                          f"got {v!r}")
    return v


def _bound(key: str, value: Any, where: str) -> float | int:
    """A range end, checked against the parameter's own range (:func:`coerce`)."""
    if not is_number(value):
        raise ConfigError(f"{where}: expected a finite number, got {value!r}")
    if PARAMS[key].kind is int and not isinstance(value, int):
        raise ConfigError(f"{where}: {key} is an integer parameter, got {value!r}")
    return coerce(key, value, f"{where.rsplit('.', 1)[0]}: ")


def _dimension(key: str, spec: Any, where: str) -> Dimension:
    at = f"{where}tune.space.{key}"
    if key not in PARAMS:
        raise ConfigError(f"{where}tune.space: unknown parameter {key}{suggest_key(key)}")
    if not isinstance(spec, dict):
        raise ConfigError(f"{at}: expected {{low, high}} (log, step optional) or {{choices}}")
    p = PARAMS[key]
    if "choices" in spec:
        extra = set(spec) - {"choices"}
        if extra:
            raise ConfigError(f"{at}.{sorted(extra)[0]}: not with choices (a choice list takes "
                              "no low, high, log or step)")
        choices = spec["choices"]
        if not isinstance(choices, list) or not choices:
            raise ConfigError(f"{at}.choices: expected a non-empty list")
        values = tuple(coerce(key, c, f"{at}.choices: ") for c in choices)
        if len(set(values)) != len(values):
            raise ConfigError(f"{at}.choices: a value is given twice")
        return Dimension(key, choices=values)
    for k in spec:
        if k not in ("low", "high", "log", "step"):
            raise ConfigError(f"{at}: unknown key {k}"
                              f"{closest_or_known(k, ['low', 'high', 'log', 'step', 'choices'])}")
    if p.kind not in (int, float):
        raise ConfigError(f"{at}: {key} is not a number; give choices = [...]")
    if "low" not in spec or "high" not in spec:
        raise ConfigError(f"{at}: a range needs low and high")
    low, high = _bound(key, spec["low"], f"{at}.low"), _bound(key, spec["high"], f"{at}.high")
    if not low < high:
        raise ConfigError(f"{at}: need low < high, got {low:g} and {high:g}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(f"{at}.log: expected true or false")
    if log and low <= 0:
        raise ConfigError(f"{at}.log: a log range needs low > 0")
    step = spec.get("step")
    if step is not None:
        if not is_number(step) or step <= 0 or (p.kind is int and not isinstance(step, int)):
            raise ConfigError(f"{at}.step: expected a number > 0 (an integer for {key})")
        if log:
            raise ConfigError(f"{at}.step: not with log = true (Optuna samples either)")
    return Dimension(key, low, high, log, step)


def metric_names() -> list[str]:
    """The numeric metrics columns of every run (the engine's metrics, the BARN score and
    difficulty columns) an objective or constraint may aggregate; ``success`` counts 0/1."""
    from purevfh.engine import barn_score
    from purevfh.engine.metrics import METRIC_COLUMNS
    from purevfh.worlds.barn import MEASURES

    return [*(c for c in METRIC_COLUMNS if c != "outcome"), *barn_score.COLUMNS,
            *(f"barn_{m}" for m in MEASURES)]


def _aggregate(item: Any, where: str, objective: bool) -> Aggregate:
    keys = ("metric", "aggregate", "missed", "direction") if objective else (
        "metric", "aggregate", "missed", "min", "max")
    if not isinstance(item, dict) or "metric" not in item:
        raise ConfigError(f"{where}: expected a table with metric ({', '.join(keys)})")
    for k in item:
        if k not in keys:
            raise ConfigError(f"{where}: unknown key {k}{closest_or_known(k, keys)}")
    metric = item["metric"]
    known = metric_names()
    if metric not in known:
        raise ConfigError(f"{where}.metric: unknown metric {metric}"
                          f"{closest_or_known(str(metric), known)}")
    agg = item.get("aggregate", "mean")
    if agg not in AGGREGATES:
        raise ConfigError(f"{where}.aggregate: unknown aggregate {agg!r}"
                          f"{closest_or_known(str(agg), AGGREGATES)}")
    missed = item.get("missed")
    if missed is not None and not is_number(missed):
        raise ConfigError(f"{where}.missed: expected a finite number, got {missed!r}")
    if missed is not None and agg == "mean_success":
        raise ConfigError(f"{where}.missed: not with aggregate = \"mean_success\" (it counts "
                          "the runs that reached the goal only)")
    if objective:
        d = item.get("direction", "maximize")
        if d not in DIRECTIONS:
            raise ConfigError(f"{where}.direction: expected maximize or minimize, got {d!r}")
        return Aggregate(metric, agg, DIRECTIONS[d], missed=missed)
    lo, hi = item.get("min"), item.get("max")
    for k, v in (("min", lo), ("max", hi)):
        if v is not None and not is_number(v):
            raise ConfigError(f"{where}.{k}: expected a finite number, got {v!r}")
    if lo is None and hi is None:
        raise ConfigError(f"{where}: a constraint needs min or max")
    return Aggregate(metric, agg, min=lo, max=hi, missed=missed)


def _aggregates(table: dict, key: str, where: str, objective: bool) -> tuple[Aggregate, ...]:
    items = table.get(key, [])
    if isinstance(items, dict):
        items = [items]
    if not isinstance(items, list):
        raise ConfigError(f"{where}tune.{key}: expected a list of tables")
    return tuple(_aggregate(it, f"{where}tune.{key}[{i}]", objective)
                 for i, it in enumerate(items))


def parse_tune(table: Any, sweep_keys: set[str], where: str = "") -> TuneSpec:
    """The :class:`TuneSpec` of a config's ``[tune]`` table (``where``: the file, ``"x.toml: "``);
    ``sweep_keys``: the keys the config's ``[sweep]`` varies (a tuned key cannot be one)."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where}tune: expected a table")
    for k in table:
        if k not in TUNE_KEYS:
            raise ConfigError(f"{where}unknown key tune.{k}{closest_or_known(k, TUNE_KEYS)}")
    sampler = table.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise ConfigError(f"{where}tune.sampler: unknown sampler {sampler!r}"
                          f"{closest_or_known(str(sampler), SAMPLERS)}")
    trials = _int(table, "trials", 50, 1, where)
    batch = _int(table, "batch", 8, 1, where)
    seed = _int(table, "seed", 0, 0, where)
    startup = _int(table, "startup", 10, 0, where)
    if "startup" in table and sampler not in ("tpe", "cmaes"):
        raise ConfigError(f"{where}tune.startup: only for sampler = \"tpe\" or \"cmaes\"")
    population = table.get("population")
    if population is not None:
        population = _int(table, "population", 0, 2, where)
        if sampler != "nsga2":
            raise ConfigError(f"{where}tune.population: only for sampler = \"nsga2\"")
    space = table.get("space")
    if not isinstance(space, dict) or not space:
        raise ConfigError(f"{where}tune.space: expected a table of parameters to tune")
    dims = tuple(_dimension(k, v, where) for k, v in space.items())
    for d in dims:
        if d.key in sweep_keys or d.key == "scenario.seed":
            raise ConfigError(f"{where}tune.space.{d.key}: {d.key} is a [sweep] axis (every "
                              "trial runs the whole sweep); tune it or sweep it")
    objectives = _aggregates(table, "objectives", where, True)
    if not objectives:
        raise ConfigError(f"{where}tune.objectives: give at least one objective")
    if sampler == "cmaes" and len(objectives) > 1:
        raise ConfigError(f"{where}tune.sampler: cmaes optimises one objective, the config has "
                          f"{len(objectives)} (use tpe or nsga2)")
    if sampler == "cmaes" and all(d.choices for d in dims):
        raise ConfigError(f"{where}tune.sampler: cmaes needs a numeric range in tune.space "
                          "(every parameter there is a choice list)")
    constraints = _aggregates(table, "constraints", where, False)
    return TuneSpec(sampler, trials, batch, seed, dims, objectives, constraints, population,
                    startup, raw=dict(table))
