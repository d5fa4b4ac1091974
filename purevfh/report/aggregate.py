"""Pure aggregation functions for reports: intervals, grouped summaries, Pareto fronts.

Conventions used throughout the report:

* A *run* is one metrics row. Rows with ``status == "error"`` count as outcome ``error``; they
  are listed in the outcome counts but excluded from success rates and metric means (a crashed
  run says nothing about the controller). Every table shows ``n_error`` next to ``n_runs``.
* ``success_rate`` = goals / completed runs (:func:`purevfh.model.outcomes.success_rate`, the
  one definition ``ls`` and ``show --group-by`` use too), with a Wilson score interval (95 %).
* Continuous metrics are averaged over completed runs with a finite value (``time_to_goal_s``
  is therefore over successful runs only); the interval is a seeded percentile bootstrap of the
  mean (deterministic: the same data always give the same interval). Fewer than two values
  give no interval (NaN).
* A *configuration* is one combination of the swept parameters (seeds, waypoint sets and
  layouts are what a configuration is evaluated on, not part of it).
* A *sample* is one independent run: runs identical in everything but their seed, where
  nothing in them is random, are one sample (:func:`sample_ids`). Counts, rates, means and
  intervals are over samples; ``n_identical`` says how many runs were folded into another.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from purevfh.model import outcomes
from purevfh.model.params import ID_OPTIONAL, PARAMS

Z95 = 1.959963984540054
BOOTSTRAP_SAMPLES = 2000
BOOTSTRAP_SEED = 20240605

#: Columns that say where a run was evaluated, not how it was configured.
SCENARIO_COLUMNS = ("scenario.name", "scenario.path", "scenario.layout", "scenario.seed",
                    "scenario.barn_world")

#: Continuous metrics shown by default, with a human label and unit.
METRIC_INFO: dict[str, tuple[str, str]] = {
    "cte_rms_m": ("RMS cross-track error", "m"),
    "cte_max_m": ("max cross-track error", "m"),
    "ang_accel_rms_radps2": ("RMS angular acceleration", "rad/s²"),
    "jerk_rms_mps3": ("RMS jerk (with start-up)", "m/s³"),
    "jerk_rms_tracking_mps3": ("RMS jerk, tracking phase", "m/s³"),
    "curvature_rate_rms_pm_s": ("RMS curvature rate", "1/(m s)"),
    "curvature_integral_rad": ("path curvature integral", "rad"),
    "heading_change_per_m_radpm": ("heading change per metre", "rad/m"),
    "omega_sign_reversals": ("ω sign reversals", "count"),
    "overshoot_max_m": ("corner overshoot, worst corner", "m"),
    "overshoot_mean_m": ("corner overshoot, mean over corners", "m"),
    "oscillation_per_m": ("oscillation (curvature sign changes)", "1/m"),
    "time_to_goal_s": ("time to goal (successful runs)", "s"),
    "min_clearance_m": ("minimum clearance", "m"),
    "path_length_ratio": ("path length ratio", "–"),
    "recovery_time_s": ("time in recovery", "s"),
}
DEFAULT_METRICS = ("cte_rms_m", "ang_accel_rms_radps2", "jerk_rms_tracking_mps3",
                   "curvature_rate_rms_pm_s", "curvature_integral_rad",
                   "heading_change_per_m_radpm", "omega_sign_reversals", "time_to_goal_s",
                   "min_clearance_m", "path_length_ratio", "overshoot_max_m", "oscillation_per_m")
#: The smoothness section's measures: none dominated by start-up (jerk_rms_mps3, which is,
#: stays readable with --metric; docs/metrics.md).
SMOOTHNESS_METRICS = ("ang_accel_rms_radps2", "jerk_rms_tracking_mps3", "curvature_rate_rms_pm_s",
                      "curvature_integral_rad", "heading_change_per_m_radpm")
OUTCOME_ORDER = ("goal", "collision", "timeout", "stuck", "error")


def metric_label(m: str) -> str:
    name, unit = METRIC_INFO.get(m, (m, ""))
    return f"{name} [{unit}]" if unit else name


def short_name(param: str) -> str:
    """``pure_pursuit.lookahead_m`` -> ``lookahead_m``."""
    return param.rsplit(".", 1)[-1]


# --------------------------------------------------------------------------- intervals


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval for k successes out of n trials; (nan, nan) when n == 0."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def newcombe_diff_interval(k1: int, n1: int, k2: int, n2: int, z: float = Z95
                           ) -> tuple[float, float]:
    """Newcombe's hybrid score interval for p2 - p1 (both from Wilson intervals)."""
    if n1 <= 0 or n2 <= 0:
        return (math.nan, math.nan)
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson_interval(k1, n1, z)
    l2, u2 = wilson_interval(k2, n2, z)
    d = p2 - p1
    lo = d - math.sqrt((p2 - l2) ** 2 + (u1 - p1) ** 2)
    hi = d + math.sqrt((u2 - p2) ** 2 + (p1 - l1) ** 2)
    return (lo, hi)


def newcombe_paired_diff_interval(both: int, first_only: int, second_only: int, neither: int,
                                  z: float = Z95) -> tuple[float, float]:
    """Newcombe's score interval (1998, method 10) for p2 - p1 from *paired* binary outcomes:
    ``both`` pairs succeeded in both, ``first_only`` / ``second_only`` in one, ``neither`` in
    none. The Wilson intervals of the two rates are combined with their correlation (phi,
    shrunk towards 0 by n/2 when positive), so outcomes shared by a pair (the same seed's
    world) do not count as independent evidence. phi = 0 gives :func:`newcombe_diff_interval`.
    """
    n = both + first_only + second_only + neither
    if n <= 0:
        return (math.nan, math.nan)
    k1, k2 = both + first_only, both + second_only
    p1, p2 = k1 / n, k2 / n
    l1, u1 = wilson_interval(k1, n, z)
    l2, u2 = wilson_interval(k2, n, z)
    margins = k1 * (n - k1) * k2 * (n - k2)
    cross = both * neither - first_only * second_only
    if margins == 0:
        phi = 0.0
    elif cross > 0:
        phi = max(cross - n / 2, 0.0) / math.sqrt(margins)
    else:
        phi = cross / math.sqrt(margins)
    d = p2 - p1
    lo = d - math.sqrt(max(0.0, (p2 - l2) ** 2 - 2 * phi * (p2 - l2) * (u1 - p1)
                           + (u1 - p1) ** 2))
    hi = d + math.sqrt(max(0.0, (u2 - p2) ** 2 - 2 * phi * (u2 - p2) * (p1 - l1)
                           + (p1 - l1) ** 2))
    return (max(-1.0, lo), min(1.0, hi))


#: Columns that say nothing about what a run did: its id and label, its seed, bookkeeping.
NOT_RESULT_COLUMNS = ("run_id", "label", "seed", "scenario.seed", "wall_time_s", "written_ns",
                      "attempt", "config_id")
#: Parameters by which the seed enters the simulation itself (:mod:`purevfh.sim.noise`); all 0
#: is needed (and a known value: a frame without them may be noisy) for runs to be folded.
SEEDED_NOISE = ("sensor.noise_std_m", "sensor.dropout_prob")
#: Seeded parameters newer than the stored experiments may be (pose noise,
#: purevfh.sim.localization): checked when their column is there, absent = 0.
SEEDED_NOISE_OPTIONAL = ("localization.pose_noise_xy_m", "localization.pose_noise_heading_rad")


def sample_ids(df: pd.DataFrame) -> pd.Series:
    """One id per row; rows with one id are one independent sample. A completed run whose
    seed drives nothing (no sensor noise or dropout, no layout jitter, no circles generator:
    ``layout_obtained_count`` empty) shares its id with the runs equal to it in every other
    column (parameters, scenario and every result: a world drawn per seed that no column
    shows, a U trap, gives other results and keeps them apart); every other row is its own
    sample. The expansion warns of such runs by the same rule
    (:func:`purevfh.study.space.seed_drives`).

    Why: with nothing random, seeds repeat one deterministic run; counting the copies as
    independent would narrow every interval by sqrt(copies) for no information."""
    ids = np.arange(len(df), dtype=np.int64)
    if df.empty or not all(c in df for c in SEEDED_NOISE):
        return pd.Series(ids, index=df.index)
    fixed = df["status"].ne("error") if "status" in df else pd.Series(True, index=df.index)
    for c in (*SEEDED_NOISE, *SEEDED_NOISE_OPTIONAL, "layout.jitter_m"):
        if c in df:
            fixed &= pd.to_numeric(df[c], errors="coerce").eq(0)
    if "layout_obtained_count" in df:
        fixed &= df["layout_obtained_count"].isna()
    pos = np.flatnonzero(fixed.to_numpy(bool))
    if pos.size:
        rows = df.iloc[pos][[c for c in df.columns if c not in NOT_RESULT_COLUMNS]]
        rows = rows.astype(object).where(rows.notna(), None)  # NaN and NA hash alike
        hashed = pd.util.hash_pandas_object(rows, index=False).to_numpy()
        _, first, inverse = np.unique(hashed, return_index=True, return_inverse=True)
        ids[pos] = pos[first[inverse]]
    return pd.Series(ids, index=df.index)


def _finite(values: Iterable[float]) -> np.ndarray:
    a = np.asarray(pd.to_numeric(pd.Series(list(values), dtype=object), errors="coerce"),
                   dtype=np.float64)
    return a[np.isfinite(a)]


def bootstrap_ci(values: Iterable[float], level: float = 0.95, n_boot: int = BOOTSTRAP_SAMPLES,
                 seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean; NaN values dropped; (nan, nan) if n < 2."""
    a = _finite(values)
    if a.size < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, size=(n_boot, a.size))].mean(axis=1)
    q = (1 - level) / 2
    lo, hi = np.quantile(means, [q, 1 - q])
    return (float(lo), float(hi))


def bootstrap_diff_ci(a: Iterable[float], b: Iterable[float], level: float = 0.95,
                      n_boot: int = BOOTSTRAP_SAMPLES, seed: int = BOOTSTRAP_SEED
                      ) -> tuple[float, float]:
    """Percentile bootstrap interval of mean(b) - mean(a), resampling each independently."""
    x, y = _finite(a), _finite(b)
    if x.size < 2 or y.size < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    mx = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    my = y[rng.integers(0, y.size, size=(n_boot, y.size))].mean(axis=1)
    q = (1 - level) / 2
    lo, hi = np.quantile(my - mx, [q, 1 - q])
    return (float(lo), float(hi))


# --------------------------------------------------------------------------- Pareto


def pareto_front(x: Sequence[float], y: Sequence[float]) -> np.ndarray:
    """Boolean mask of the points not dominated when minimising both x and y.

    A point is dominated if another is <= in both coordinates and < in at least one. NaN points
    are never on the front. Duplicated optimal points are all on the front.
    """
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    ok = np.isfinite(xa) & np.isfinite(ya)
    front = np.zeros(xa.shape, dtype=bool)
    for i in np.flatnonzero(ok):
        le = (xa[ok] <= xa[i]) & (ya[ok] <= ya[i])
        lt = (xa[ok] < xa[i]) | (ya[ok] < ya[i])
        front[i] = not np.any(le & lt)
    return front



#: A configuration enters the trade-off front only if it reached the goal in at least this
#: share of its completed runs (in that layout).
MIN_SUCCESS_RATE = 0.5


def goal_reaching_front(df: pd.DataFrame, params: Sequence[str], x_metric: str, y_metric: str,
                        min_success: float = MIN_SUCCESS_RATE) -> pd.DataFrame:
    """Per configuration of ``params``: counts and success rate over completed runs, the means
    (bootstrap intervals) of ``x_metric`` and ``y_metric`` over its *successful* runs only,
    ``eligible`` (success rate >= ``min_success`` and both means known) and ``pareto`` (not
    dominated among the eligible, minimising both).

    Why successful runs only: a run that stops at the start (stuck, early collision) has a
    tiny tracking error and little angular acceleration, so over all runs the configurations
    that never reach the goal would form the front."""
    df = normalise(df)
    done = df[df["status"] != "error"]
    params = list(params)
    s = summarize(done, params, [])
    goals = done[done["success"]]
    cols = [f"{m}_{k}" for m in (x_metric, y_metric) for k in ("mean", "ci_lo", "ci_hi", "n")]
    if goals.empty:
        for c in cols:
            s[c] = 0 if c.endswith("_n") else math.nan
    elif params:
        m = summarize(goals, params, [x_metric, y_metric])[params + cols]
        s = s.merge(m, on=params, how="left")
        for c in cols:
            if c.endswith("_n"):
                s[c] = s[c].fillna(0).astype(int)
    else:
        m = summarize(goals, [], [x_metric, y_metric])
        for c in cols:
            s[c] = m[c].iloc[0]
    xm, ym = s[f"{x_metric}_mean"].to_numpy(float), s[f"{y_metric}_mean"].to_numpy(float)
    s["eligible"] = (s["success_rate"].fillna(0.0).to_numpy() >= min_success) & \
        np.isfinite(xm) & np.isfinite(ym)
    on = np.zeros(len(s), dtype=bool)
    el = s["eligible"].to_numpy(bool)
    on[el] = pareto_front(xm[el], ym[el])
    s["pareto"] = on
    return s


# --------------------------------------------------------------------------- data shaping


def normalise(df: pd.DataFrame) -> pd.DataFrame:
    """Copy with ``status``/``error`` present and outcome ``error`` for failed runs."""
    df = df.copy()
    if "status" not in df:
        df["status"] = "ok"
    if "error" not in df:
        df["error"] = ""
    if "outcome" not in df:
        df["outcome"] = "error"
    df["status"] = df["status"].fillna("ok").astype(str)
    df["error"] = df["error"].fillna("").astype(str)
    is_err = df["status"].eq("error")
    df["outcome"] = df["outcome"].astype(object).where(~is_err, "error").fillna("error")
    df["outcome"] = df["outcome"].astype(str)
    if "success" not in df:
        df["success"] = df["outcome"].eq("goal")
    df["success"] = df["success"].fillna(False).astype(bool) & ~is_err
    for c in SCENARIO_COLUMNS:
        if c not in df:
            df[c] = {"scenario.seed": 0, "scenario.barn_world": -1}.get(c, "")
    for c in ID_OPTIONAL:  # parameters newer than some of the runs: their default
        if c in df and df[c].isna().any():
            df[c] = df[c].fillna(PARAMS[c].default)
    return df


def parameter_columns(df: pd.DataFrame) -> list[str]:
    """Dotted configuration columns, excluding the scenario columns."""
    return [c for c in df.columns if "." in c and c not in SCENARIO_COLUMNS]


def swept_parameters(df: pd.DataFrame, axes: dict | None = None) -> list[str]:
    """Parameter columns with more than one distinct value, plus the manifest's sweep axes."""
    out = []
    for c in parameter_columns(df):
        if df[c].nunique(dropna=False) > 1 or (axes and c in axes and c in df.columns):
            out.append(c)
    # order: pure pursuit first (lookahead, speed), then the rest as they appear
    prio = {"pure_pursuit.lookahead_m": 0, "pure_pursuit.speed_mps": 1}
    return sorted(out, key=lambda c: (prio.get(c, 2), out.index(c)))


def config_label(row: pd.Series | dict, params: Sequence[str]) -> str:
    if not params:
        return "all runs"
    return ", ".join(f"{short_name(p)}={_fmt_value(row[p])}" for p in params)


def config_ids(df: pd.DataFrame, params: Sequence[str]) -> pd.DataFrame:
    """Short ids ``C1``, ``C2``, ... for the configurations (combinations of ``params``) of
    ``df``, numbered in sorted parameter order: columns ``config_id`` and ``params``. The plots
    use the id; the full parameter values go in a table next to them."""
    params = list(params)
    if not params:
        return pd.DataFrame({"config_id": ["C1"]})
    c = df[params].drop_duplicates().sort_values(params, kind="stable").reset_index(drop=True)
    c.insert(0, "config_id", [f"C{i}" for i in range(1, len(c) + 1)])
    return c


def with_config_ids(frame: pd.DataFrame, ids: pd.DataFrame, params: Sequence[str]
                    ) -> pd.DataFrame:
    """``frame`` with a ``config_id`` column looked up from ``ids`` (see :func:`config_ids`)."""
    params = list(params)
    out = frame.drop(columns=["config_id"], errors="ignore")
    if not params:
        return out.assign(config_id="C1")
    m = out[params].merge(ids, on=params, how="left")
    return out.assign(config_id=m["config_id"].to_numpy())


def _fmt_value(v) -> str:
    if isinstance(v, float | np.floating):
        return f"{float(v):g}"
    return str(v)


def summarize(df: pd.DataFrame, by: Sequence[str], metrics: Sequence[str]) -> pd.DataFrame:
    """One row per group of ``by`` (one row overall if empty) with counts, success rate,
    Wilson interval, and for each metric its mean, bootstrap interval and sample size, all
    over independent samples (:func:`sample_ids`; ``n_identical`` runs folded away)."""
    df = normalise(df).reset_index(drop=True)
    by = list(by)
    ids = pd.Series(sample_ids(df).to_numpy())
    groups = df.groupby(by, sort=True, dropna=False) if by else [((), df)]
    rows = []
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        row: dict = dict(zip(by, key, strict=True))
        runs = len(g)
        g = g[~ids[g.index].duplicated().to_numpy()]
        done = g[g["status"] != "error"]
        n, k = len(done), int(done["success"].sum())
        lo, hi = wilson_interval(k, n)
        row.update(n_runs=len(g), n_error=int((g["status"] == "error").sum()), n_completed=n,
                   n_success=k, success_rate=outcomes.success_rate(k, n),
                   success_ci_lo=lo, success_ci_hi=hi, n_identical=runs - len(g))
        for o in OUTCOME_ORDER[1:]:
            row[f"n_{o}"] = int((g["outcome"] == o).sum())
        for m in metrics:
            vals = _finite(done[m]) if m in done else np.array([])
            clo, chi = bootstrap_ci(vals)
            row[f"{m}_mean"] = float(vals.mean()) if vals.size else math.nan
            row[f"{m}_ci_lo"], row[f"{m}_ci_hi"] = clo, chi
            row[f"{m}_n"] = int(vals.size)
        rows.append(row)
    return pd.DataFrame(rows)


def outcome_counts(df: pd.DataFrame, by: Sequence[str] = ()) -> pd.DataFrame:
    """Counts of each outcome (goal, collision, timeout, stuck, error) per group."""
    df = normalise(df)
    if not by:
        c = df["outcome"].value_counts()
        return pd.DataFrame([{o: int(c.get(o, 0)) for o in OUTCOME_ORDER}])
    t = pd.crosstab([df[b] for b in by], df["outcome"])
    for o in OUTCOME_ORDER:
        if o not in t:
            t[o] = 0
    return t[list(OUTCOME_ORDER)].reset_index()


def rank_configurations(summary: pd.DataFrame, metric: str = "cte_rms_m") -> pd.DataFrame:
    """Best first: higher success rate, then lower mean of ``metric``."""
    key = f"{metric}_mean"
    s = summary.copy()
    s["_sr"] = s["success_rate"].fillna(-1.0)
    s["_m"] = s[key].fillna(np.inf) if key in s else 0.0
    return s.sort_values(["_sr", "_m"], ascending=[False, True], kind="stable").drop(
        columns=["_sr", "_m"]).reset_index(drop=True)


def best_per_layout(df: pd.DataFrame, params: Sequence[str], metrics: Sequence[str],
                    top: int = 3) -> pd.DataFrame:
    """Top configurations per layout (aggregated over waypoint sets and seeds)."""
    df = normalise(df)
    frames = []
    for layout, g in df.groupby("scenario.layout", sort=True):
        s = rank_configurations(summarize(g, list(params), metrics))
        s.insert(0, "rank", np.arange(1, len(s) + 1))
        s.insert(0, "scenario.layout", layout)
        frames.append(s.head(top))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


SEVERITY = {"error": 0, "collision": 1, "stuck": 2, "timeout": 3, "goal": 4}


def worst_runs(df: pd.DataFrame, experiment: str, params: Sequence[str], n: int = 10,
               metric: str = "cte_rms_m") -> pd.DataFrame:
    """The n worst runs (errors, collisions, stuck, timeouts, then largest ``metric``) with the
    ``purevfh replay`` command that shows each."""
    df = normalise(df)
    d = df.assign(_sev=df["outcome"].map(SEVERITY).fillna(5),
                  _m=-(df[metric] if metric in df else 0).fillna(np.inf))
    d = d.sort_values(["_sev", "_m"], kind="stable").head(n)
    cols = ["run_id", "label", "scenario.layout", "scenario.path", "scenario.seed", *params,
            "outcome", metric, "min_clearance_m", "error"]
    cols = list(dict.fromkeys(c for c in cols if c in d.columns))
    out = d[cols].reset_index(drop=True)
    out["replay"] = [f"purevfh replay {experiment} {r}" for r in out["run_id"]]
    return out


def pair_keys(a: pd.DataFrame, b: pd.DataFrame) -> list[str]:
    """The columns that make a run of ``a`` and a run of ``b`` the same evaluation: waypoint
    set, layout and seed, and every parameter whose values overlap between the two (a
    parameter that differs wholesale, e.g. lookahead 1.0 in one and 1.5 in the other, is what
    is being compared, so it is not a key)."""
    keys = [c for c in SCENARIO_COLUMNS[1:] if c in a and c in b]
    for c in parameter_columns(a):
        if c in b and set(a[c].dropna().unique()) & set(b[c].dropna().unique()):
            keys.append(c)
    return keys


def _paired(a: pd.DataFrame, b: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame | None:
    """Rows of a and b matched one-to-one on ``keys`` (columns suffixed _a/_b; runs without a
    partner are left out); None unless the keys identify the runs of both and at least two
    runs pair up."""
    keys = [k for k in keys if k in a and k in b]
    if not keys or a.duplicated(keys).any() or b.duplicated(keys).any():
        return None
    m = a.merge(b, on=keys, suffixes=("_a", "_b"))
    return m if len(m) >= 2 else None


def _success_row(a: pd.DataFrame, b: pd.DataFrame, pairs: pd.DataFrame | None) -> dict:
    """Success rates and their difference: over the pairs with Newcombe's paired interval,
    else over all runs with the independent one."""
    if pairs is not None:
        sa, sb = pairs["success_a"].astype(bool), pairs["success_b"].astype(bool)
        n = len(pairs)
        lo, hi = newcombe_paired_diff_interval(int((sa & sb).sum()), int((sa & ~sb).sum()),
                                               int((~sa & sb).sum()), int((~sa & ~sb).sum()))
        va, vb = float(sa.mean()), float(sb.mean())
        return {"n_baseline": n, "n_other": n, "baseline_value": va, "other_value": vb,
                "difference": vb - va, "diff_ci_lo": lo, "diff_ci_hi": hi}
    ka, na = int(a["success"].sum()), len(a)
    kb, nb = int(b["success"].sum()), len(b)
    lo, hi = newcombe_diff_interval(ka, na, kb, nb)
    return {"n_baseline": na, "n_other": nb,
            "baseline_value": ka / na if na else math.nan,
            "other_value": kb / nb if nb else math.nan,
            "difference": (kb / nb - ka / na) if na and nb else math.nan,
            "diff_ci_lo": lo, "diff_ci_hi": hi}


def _metric_row(a: pd.DataFrame, b: pd.DataFrame, pairs: pd.DataFrame | None, m: str) -> dict:
    """A metric's means and their difference: over the pairs where both runs have a value, the
    mean paired difference with a bootstrap of those differences; else the difference of means
    with a bootstrap resampling each experiment independently."""
    if pairs is not None and f"{m}_a" in pairs and f"{m}_b" in pairs:
        xa = pd.to_numeric(pairs[f"{m}_a"], errors="coerce").to_numpy(float)
        xb = pd.to_numeric(pairs[f"{m}_b"], errors="coerce").to_numpy(float)
        ok = np.isfinite(xa) & np.isfinite(xb)
        d = xb[ok] - xa[ok]
        lo, hi = bootstrap_ci(d)
        if d.size >= 2 and np.all(d == d[0]):
            lo = hi = float(d[0])
        return {"n_baseline": int(ok.sum()), "n_other": int(ok.sum()),
                "baseline_value": float(xa[ok].mean()) if ok.any() else math.nan,
                "other_value": float(xb[ok].mean()) if ok.any() else math.nan,
                "difference": float(d.mean()) if d.size else math.nan,
                "diff_ci_lo": lo, "diff_ci_hi": hi}
    va = _finite(a[m]) if m in a else np.array([])
    vb = _finite(b[m]) if m in b else np.array([])
    lo, hi = bootstrap_diff_ci(va, vb)
    ma = float(va.mean()) if va.size else math.nan
    mb = float(vb.mean()) if vb.size else math.nan
    return {"n_baseline": int(va.size), "n_other": int(vb.size), "baseline_value": ma,
            "other_value": mb, "difference": mb - ma, "diff_ci_lo": lo, "diff_ci_hi": hi}


#: Column of a run's sample id (:func:`sample_ids`) inside :func:`compare`.
SAMPLE = "_sample"


def _with_samples(df: pd.DataFrame) -> pd.DataFrame:
    return df.assign(**{SAMPLE: sample_ids(df).to_numpy()})


def compare(dfs: dict[str, pd.DataFrame], by: Sequence[str], metrics: Sequence[str],
            pair_on: Sequence[str] | None = None) -> pd.DataFrame:
    """Each experiment against the first (the baseline), per group of ``by`` (overall if
    empty): both values, the difference (other - baseline), its 95 % interval and whether the
    interval excludes 0, i.e. the difference exceeds the noise between seeds.

    When runs of the two experiments are the same evaluations (they match one-to-one on
    ``pair_on``, by default :func:`pair_keys`: waypoint set, layout, seed and the shared
    parameter values), the comparison is paired (``paired`` True, ``n_pairs`` pairs): success
    rates over the pairs with Newcombe's paired interval, metrics as the mean per-pair
    difference with a bootstrap interval of those differences, so what the shared seeds have
    in common is not counted as noise. Otherwise the samples are independent: Newcombe's
    interval and a bootstrap of the difference of means. Runs identical but for their seed are
    one sample (:func:`sample_ids`), and a pair repeated in both experiments is one pair."""
    names = list(dfs)
    base_name = names[0]
    base = normalise(dfs[base_name])
    base = _with_samples(base[base["status"] != "error"])
    rows = []
    for other_name in names[1:]:
        other = normalise(dfs[other_name])
        other = _with_samples(other[other["status"] != "error"])
        keys_on = list(pair_on) if pair_on is not None else pair_keys(base, other)
        by_ok = [b for b in by if b in base and b in other]
        if by_ok:
            keys = sorted(set(map(tuple, base[by_ok].drop_duplicates().to_numpy().tolist()))
                          & set(map(tuple, other[by_ok].drop_duplicates().to_numpy().tolist())),
                          key=lambda t: tuple(map(str, t)))
        else:
            keys = [()]
        for key in keys:
            sel_a = np.ones(len(base), bool)
            sel_b = np.ones(len(other), bool)
            for b, v in zip(by_ok, key, strict=True):
                sel_a &= (base[b] == v).to_numpy()
                sel_b &= (other[b] == v).to_numpy()
            a, b_ = base[sel_a], other[sel_b]
            grp = dict(zip(by_ok, key, strict=True))
            pairs = _paired(a, b_, keys_on) if keys_on else None
            if pairs is not None:  # a pair repeated in both experiments is one pair
                pairs = pairs.drop_duplicates([f"{SAMPLE}_a", f"{SAMPLE}_b"])
                pairs = pairs if len(pairs) >= 2 else None
            a, b_ = a.drop_duplicates(SAMPLE), b_.drop_duplicates(SAMPLE)
            meta = {"paired": pairs is not None,
                    "n_pairs": len(pairs) if pairs is not None else 0}
            rows.append({"baseline": base_name, "other": other_name, **grp,
                         "metric": "success_rate", **_success_row(a, b_, pairs), **meta})
            for m in metrics:
                rows.append({"baseline": base_name, "other": other_name, **grp, "metric": m,
                             **_metric_row(a, b_, pairs, m), **meta})
    out = pd.DataFrame(rows)
    if not out.empty:
        out["exceeds_seed_noise"] = (out["diff_ci_lo"] > 0) | (out["diff_ci_hi"] < 0)
    return out
