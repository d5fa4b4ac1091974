"""Sensitivity designs: the points a ``[sweep] mode = "sobol" | "morris"`` study runs (issue 29).

In these modes every ``[sweep]`` key is a *factor* (seeds and the config's scenarios are
crossed with the design as in any sweep):

* ``{ low = a, high = b }``: a number drawn from the range (an ``int`` parameter rounded to the
  nearest integer);
* a list ``[v1, v2, ...]``: one of the values, each equally likely (drawn as an index in
  ``[0, n)``; for choices such as ``navigator.law``, booleans, or a batch-shape key such as
  ``vfh.sectors`` whose every value costs a batch of its own).

SALib (https://salib.readthedocs.io, version 1.6) draws the design:

* ``sobol``: Saltelli's extension of a scrambled Sobol' sequence
  (``SALib.sample.sobol.sample``, ``calc_second_order=False``): ``samples = N`` base points (a
  power of 2, for the sequence's balance) give ``N (D + 2)`` points for D factors: the matrices
  A and B and, per factor i, A with column i taken from B;
* ``morris``: ``samples = N`` one-at-a-time trajectories on a grid of ``MORRIS_LEVELS`` levels
  (``SALib.sample.morris.sample``): ``N (D + 1)`` points.

``random_seed`` seeds the draw, so the same config always gives the same points (and so the same
run ids: a resumed or extended study skips what is done). Points are in design order; two that
coincide (a rounded int, a level) are one run, and the analysis
(:mod:`purevfh.study.sensitivity`) maps both to its metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError
from purevfh.model.params import PARAMS, coerce, suggest_key

#: The sensitivity modes of ``[sweep] mode``.
METHODS = ("sobol", "morris")
#: Grid levels of a Morris design (SALib's default; Saltelli et al. 2004 recommend 4).
MORRIS_LEVELS = 4
#: Decimals kept of a drawn float (like the grid's ranges), so run ids and labels stay short.
DECIMALS = 12


@dataclass(frozen=True)
class Factor:
    """One factor of a design: a range ``[low, high]`` or a list of ``levels``."""

    key: str
    low: float
    high: float
    levels: tuple[Any, ...] | None = None

    def value(self, u: float) -> Any:
        """The parameter value at the design coordinate ``u`` (in ``[low, high]``, or an index
        coordinate in ``[0, n]`` for levels)."""
        if self.levels is not None:
            return self.levels[min(int(math.floor(u)), len(self.levels) - 1)]
        if PARAMS[self.key].kind is int:
            return int(round(u))
        return round(float(u), DECIMALS)

    def describe(self) -> list[Any]:
        return list(self.levels) if self.levels is not None else [self.low, self.high]


@dataclass(frozen=True)
class Design:
    """A drawn design: its method, factors, the SALib sample ``x`` (rows x factors, in design
    coordinates) and the parameter points it maps to, one per row."""

    method: str
    factors: tuple[Factor, ...]
    samples: int
    random_seed: int
    x: np.ndarray
    points: tuple[dict[str, Any], ...]

    @property
    def keys(self) -> list[str]:
        return [f.key for f in self.factors]

    def problem(self) -> dict[str, Any]:
        return problem_of(self.factors)


def problem_of(factors: tuple[Factor, ...]) -> dict[str, Any]:
    """SALib's problem dict of the factors."""
    return {"num_vars": len(factors), "names": [f.key for f in factors],
            "bounds": [[f.low, f.high] for f in factors]}


def _factor(key: str, spec: Any, where: str) -> Factor:
    if key not in PARAMS:
        raise ConfigError(f"{where}unknown key {key}{suggest_key(key)}")
    at = f"{where}sweep.{key}"
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"{at}: a factor's list needs at least one value")
        levels = tuple(coerce(key, v, f"{where}sweep.") for v in spec)
        return Factor(key, 0.0, float(len(levels)), levels)
    if not isinstance(spec, dict) or set(spec) != {"low", "high"}:
        raise ConfigError(f"{at}: in a sensitivity study (sweep.mode sobol or morris) a factor "
                          "is { low = a, high = b } or a list of values")
    if PARAMS[key].kind not in (int, float):
        raise ConfigError(f"{at}: {key} is not a number; give its values as a list")
    low = coerce(key, spec["low"], f"{where}sweep.{key}.low: ")
    high = coerce(key, spec["high"], f"{where}sweep.{key}.high: ")
    if not low < high:
        raise ConfigError(f"{at}: need low < high, got low = {low!r}, high = {high!r}")
    return Factor(key, float(low), float(high))


def factors_of(sweep: dict[str, Any], where: str) -> tuple[Factor, ...]:
    """The factors of a sensitivity study's flattened ``[sweep]`` axes (options removed),
    validated: each key a parameter, each value a range or a list, at least one. Sorted by key,
    so the design does not depend on the order the config (or a stored manifest) lists them."""
    if not sweep:
        raise ConfigError(f"{where}sweep: a sensitivity study needs at least one factor "
                          "({ low, high } or a list)")
    return tuple(_factor(k, sweep[k], where) for k in sorted(sweep))


def check_samples(method: str, samples: Any, where: str) -> int:
    """``sweep.samples`` of a sensitivity study: required; a power of 2 for Sobol'."""
    if samples is None:
        raise ConfigError(f"{where}sweep.samples: mode = {method!r} needs samples = N")
    if method == "sobol" and samples & (samples - 1):
        raise ConfigError(f"{where}sweep.samples: mode = 'sobol' needs a power of 2 (the Sobol' "
                          f"sequence's balance), got {samples}")
    if method == "morris" and samples < 2:
        raise ConfigError(f"{where}sweep.samples: mode = 'morris' needs at least 2 trajectories")
    return int(samples)


def rows_of(method: str, samples: int, n_factors: int) -> int:
    """Design points of a method, counted before drawing: N (D + 2) or N (D + 1)."""
    return samples * (n_factors + (2 if method == "sobol" else 1))


def draw(method: str, factors: tuple[Factor, ...], samples: int, random_seed: int) -> Design:
    """Draw the design with SALib (module docstring) and map its rows to parameter points."""
    problem = problem_of(factors)
    if method == "sobol":
        from SALib.sample import sobol

        x = sobol.sample(problem, samples, calc_second_order=False, scramble=True,
                         seed=random_seed)
    else:
        from SALib.sample import morris

        x = morris.sample(problem, samples, num_levels=MORRIS_LEVELS, seed=random_seed)
    points = tuple({f.key: f.value(u) for f, u in zip(factors, row, strict=True)} for row in x)
    return Design(method, factors, samples, random_seed, np.asarray(x, dtype=np.float64), points)
