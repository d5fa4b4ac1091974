"""Sensitivity analysis of a ``sobol`` or ``morris`` study (issue 29): indices per metric.

The design (:mod:`purevfh.study.design`) is drawn again from the experiment's stored config and
the overrides of its last sweep (same seed, same points). Each design point's output is the mean
of a metric over the point's completed runs (its scenarios and seeds; ``success`` gives the
success rate, ``time_to_goal_s`` the mean over the runs that reached the goal), looked up by the
factors' values, so coinciding points share their runs. SALib (1.6) estimates:

* ``sobol`` (``SALib.analyze.sobol.analyze``, Saltelli et al. 2010's estimators,
  ``calc_second_order=False``): per factor the first-order index ``S1`` (the share of the output
  variance explained by the factor alone) and the total index ``ST`` (with all its interactions);
  a factor the model ignores has ``f(A) == f(AB_i)`` at every point, so ``ST = S1 = 0`` exactly
  and its bootstrap interval is ``[0, 0]``;
* ``morris`` (``SALib.analyze.morris.analyze``): ``mu_star`` (mean absolute elementary effect, in
  the metric's unit per factor range), ``mu``, ``sigma`` (their spread: interactions or
  non-linearity).

Intervals: SALib's bootstrap over the design's base points (``NUM_RESAMPLES`` resamples, fixed
seed), given as ``index +- conf`` with ``conf = 1.96 x`` the bootstrap standard deviation (SALib's
normal approximation; 95 %). Morris's ``sigma`` has none (SALib gives none). A metric whose
output is the same at every point has all indices 0 (nothing to apportion); a metric missing at
some point (a point without a completed run, or with no run that has the metric) is left out
with a note.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import pandas as pd

from purevfh.model.errors import ConfigError, StoreError

from .config import parse as parse_config
from .design import METHODS, MORRIS_LEVELS, Design
from .space import build_space

#: Metrics analysed by default: success, tracking, the issue's two challenges, smoothness,
#: time and safety.
METRICS = ("success", "cte_rms_m", "overshoot_max_m", "oscillation_per_m",
           "curvature_rate_rms_pm_s", "time_to_goal_s", "min_clearance_m")
#: Bootstrap resamples of the intervals, and their seed (SALib ignores a seed of 0).
NUM_RESAMPLES = 1000
RESAMPLE_SEED = 20240605
CONF_LEVEL = 0.95

SOBOL_COLUMNS = ("S1", "S1_conf", "ST", "ST_conf")
MORRIS_COLUMNS = ("mu_star", "mu_star_conf", "mu", "sigma")


def is_sensitivity(manifest: dict) -> bool:
    return manifest.get("mode") in METHODS


def experiment_design(manifest: dict, source: str = "<manifest>") -> Design:
    """The design of a stored sensitivity study: its config's space drawn again with the
    overrides of its last sweep."""
    if "config" not in manifest:
        raise StoreError(f"{source}: no config in the manifest, so the design cannot be drawn "
                         "again; sweep its config again to restore it")
    sweeps = [i for i in manifest.get("invocations", []) if i.get("kind") == "sweep"]
    overrides = (sweeps[-1].get("overrides") or {}) if sweeps else {}
    try:
        cfg = parse_config(manifest["config"], str(manifest.get("config_path", source)),
                           base_dir=manifest.get("config_dir"))
        space, _ = build_space(cfg, overrides)
    except ConfigError as e:
        raise StoreError(f"{source}: the stored config no longer loads: {e}") from None
    if space.design is None:
        raise StoreError(f"{source}: not a sensitivity study (sweep.mode is {space.mode!r})")
    return space.design


def outputs(design: Design, runs: pd.DataFrame, metrics: list[str]) -> pd.DataFrame:
    """(design points x metrics) outputs: each metric's mean over the completed runs at the
    point's factor values (NaN where none has it)."""
    keys = design.keys
    done = runs[runs["status"] != "error"] if "status" in runs else runs
    missing = [k for k in keys if k not in done.columns]
    if missing:
        raise StoreError(f"the runs lack the design's factor columns {missing}")
    vals = done[metrics].astype("float64")
    means = vals.groupby([done[k] for k in keys], dropna=False, sort=False).mean()
    index = {(k if isinstance(k, tuple) else (k,)): i for i, k in enumerate(means.index)}
    rows = [index.get(tuple(p[k] for k in keys)) for p in design.points]
    table = means.to_numpy()
    out = np.full((len(rows), len(metrics)), np.nan)
    for j, r in enumerate(rows):
        if r is not None:
            out[j] = table[r]
    return pd.DataFrame(out, columns=metrics)


def indices(design: Design, y: np.ndarray) -> pd.DataFrame:
    """One metric's indices per factor (columns ``SOBOL_COLUMNS`` or ``MORRIS_COLUMNS``) from its
    outputs ``y`` at the design's points, in design order."""
    y = np.asarray(y, dtype=np.float64)
    problem = design.problem()
    if design.method == "sobol":
        if np.ptp(y) == 0.0:  # constant: SALib would divide by a zero spread
            res = {c: np.zeros(len(design.factors)) for c in SOBOL_COLUMNS}
        else:
            from SALib.analyze import sobol

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = sobol.analyze(problem, y, calc_second_order=False,
                                    num_resamples=NUM_RESAMPLES, conf_level=CONF_LEVEL,
                                    seed=RESAMPLE_SEED)
        cols = SOBOL_COLUMNS
    else:
        from SALib.analyze import morris

        res = morris.analyze(problem, design.x, y, num_resamples=NUM_RESAMPLES,
                             conf_level=CONF_LEVEL, num_levels=MORRIS_LEVELS, seed=RESAMPLE_SEED)
        cols = MORRIS_COLUMNS
    out = pd.DataFrame({c: np.asarray(res[c], dtype=np.float64) for c in cols})
    out.insert(0, "parameter", design.keys)
    for c in cols:
        if c.endswith("_conf"):
            base = c[: -len("_conf")]
            out[f"{base}_lo"] = out[base] - out[c]
            out[f"{base}_hi"] = out[base] + out[c]
    return out


def analyze(design: Design, runs: pd.DataFrame, metrics: list[str] | None = None
            ) -> tuple[pd.DataFrame, list[str]]:
    """Indices of every metric (long table: ``metric``, ``parameter``, the method's columns,
    ``points``) and notes on the metrics left out."""
    wanted = list(metrics) if metrics else [m for m in METRICS if m in runs.columns]
    unknown = [m for m in wanted if m not in runs.columns]
    if unknown:
        raise ConfigError(f"--metric {unknown[0]}: not a metric of the experiment")
    y = outputs(design, runs, wanted)
    frames, notes = [], []
    for m in wanted:
        bad = int(y[m].isna().sum())
        if bad:
            notes.append(f"{m}: left out, no value at {bad} of {len(y)} design points (no "
                         "completed run there, or none with the metric)")
            continue
        if np.ptp(y[m].to_numpy()) == 0.0:
            notes.append(f"{m}: the same at every design point ({y[m].iloc[0]:.6g}), so every "
                         "index is 0")
        t = indices(design, y[m].to_numpy())
        t.insert(0, "metric", m)
        t["points"] = len(y)
        frames.append(t)
    table = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    return table, notes


def experiment_indices(manifest: dict, runs: pd.DataFrame, metrics: list[str] | None = None,
                       source: str = "<manifest>") -> tuple[Design, pd.DataFrame, list[str]]:
    """Design, indices and notes of a stored sensitivity study (its manifest and metric rows)."""
    design = experiment_design(manifest, source)
    table, notes = analyze(design, runs, metrics)
    return design, table, notes


def summary_rows(table: pd.DataFrame, method: str) -> list[dict[str, Any]]:
    """The table as printable rows: each index with its interval, ``S [lo, hi]``."""
    rows = []
    for r in table.itertuples(index=False):
        d = r._asdict()
        if method == "sobol":
            rows.append({"metric": d["metric"], "parameter": d["parameter"],
                         "S1 [95% CI]": _ci(d["S1"], d["S1_lo"], d["S1_hi"]),
                         "ST [95% CI]": _ci(d["ST"], d["ST_lo"], d["ST_hi"])})
        else:
            rows.append({"metric": d["metric"], "parameter": d["parameter"],
                         "mu* [95% CI]": _ci(d["mu_star"], d["mu_star_lo"], d["mu_star_hi"]),
                         "mu": f"{d['mu']:.3g}", "sigma": f"{d['sigma']:.3g}"})
    return rows


def _ci(v: float, lo: float, hi: float) -> str:
    return f"{v:.3f} [{lo:.3f}, {hi:.3f}]"
