"""The report's section for algorithm axes: the swept choice parameters compared side by side.

A *choice parameter* names an algorithm (``config.PARAMS[k].choices``, the registry in
:mod:`purevfh.model.algorithms`: ``vfh.variant``, ``pure_pursuit.variant``, ``navigator.law``, ...).
When an experiment sweeps one or more of them, this section shows, per *variant* (one
combination of the swept choice axes, pooled over every other parameter, scenario and seed):

* runs, goals and the success rate with its 95 % Wilson interval;
* the means of tracking error, smoothness and clearance (:data:`METRICS`) with 95 % bootstrap
  intervals (:func:`purevfh.report.aggregate.summarize`);
* the paired difference against the *default variant* (the config file's own values of the
  swept choice axes, see :func:`purevfh.report.barn.default_point`) on the same scenarios and
  seeds: success with Newcombe's paired interval, metrics as the mean per-pair difference with
  a bootstrap interval (:func:`purevfh.report.aggregate.compare`, the comparison the report
  already uses between experiments);
* the same per scenario group (``scenario.name``) when the experiment has several, so e.g. the
  seed scenarios and a robustness set are not pooled unseen.
"""

from __future__ import annotations

import pandas as pd

from purevfh.model.algorithms import names
from purevfh.model.params import PARAMS

from . import aggregate as ag
from . import plots
from .barn import default_point
from .render import fmt_ci, paired_cells

#: Tracking error, two smoothness measures not dominated by the start-up (docs/metrics.md),
#: clearance: the means the section compares.
METRICS = ("cte_rms_m", "curvature_rate_rms_pm_s", "jerk_rms_tracking_mps3", "min_clearance_m")
GROUP = "scenario.name"
DEFAULT = "default"


def choice_axes(df: pd.DataFrame, man: dict) -> list[str]:
    """The swept parameters of the experiment that choose an algorithm by name, in the order of
    the sweep's axes (the config's), then the data's."""
    axes = list(man.get("axes") or {})
    keys = [k for k in ag.swept_parameters(df, man.get("axes"))
            if k in PARAMS and PARAMS[k].choices and k in df]
    return sorted(keys, key=lambda k: (axes.index(k) if k in axes else len(axes), keys.index(k)))


def variant_label(row, axes: list[str]) -> str:
    """``vfh_plus + matlab``: the values of the choice axes, in the axes' order."""
    return " + ".join(str(row[k]) for k in axes)


def _select(df: pd.DataFrame, point: dict) -> pd.Series:
    sel = pd.Series(True, index=df.index)
    for k, v in point.items():
        sel &= df[k] == v
    return sel


def _registry_order(frame: pd.DataFrame, by: list[str], axes: list[str]) -> pd.DataFrame:
    """Rows sorted by group, then by each axis in the registry's order (its default first)."""
    def rank(k: str):
        order = {v: i for i, v in enumerate(names(k))}
        return lambda col: col.map(lambda v: order.get(v, len(order)))

    keys = {**{b: None for b in by}, **{k: rank(k) for k in axes}}
    return frame.sort_values(list(keys), key=lambda col: keys[col.name](col)
                             if keys[col.name] else col, kind="stable").reset_index(drop=True)


def paired_vs_default(done: pd.DataFrame, axes: list[str], default: dict,
                      metrics: list[str], by: list[str]) -> pd.DataFrame:
    """Each variant other than the default against the default, per group of ``by`` (overall
    if empty): :func:`aggregate.compare` rows (success and each metric, other - default, paired
    on waypoint set, layout, seed and the shared parameter values) with the variant's axis
    values. Empty when the default variant was not run."""
    base = done[_select(done, default)]
    if base.empty:
        return pd.DataFrame()
    frames = []
    for key, g in done.groupby(axes, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        point = dict(zip(axes, key, strict=True))
        if point == default:
            continue
        c = ag.compare({DEFAULT: base, variant_label(point, axes): g}, by, metrics)
        frames.append(c.assign(**point))
    return _registry_order(pd.concat(frames, ignore_index=True), by, axes) if frames else \
        pd.DataFrame()


def variants_table(done: pd.DataFrame, axes: list[str], default: dict, metrics: list[str],
                   by: list[str]) -> pd.DataFrame:
    """Per group of ``by`` and variant: :func:`aggregate.summarize`'s counts, success rate and
    metric means with intervals, ``variant`` (label), ``default`` (flag) and the paired success
    difference against the default (``success_diff``, ``success_diff_ci_lo/hi``,
    ``n_pairs``; NaN for the default itself)."""
    s = _registry_order(ag.summarize(done, [*by, *axes], metrics), by, axes)
    s.insert(len(by), "variant", [variant_label(r, axes) for _, r in s.iterrows()])
    s["default"] = _select(s, default).to_numpy()
    c = paired_vs_default(done, axes, default, [], by)
    cols = ["success_diff", "success_diff_ci_lo", "success_diff_ci_hi", "paired", "n_pairs"]
    if c.empty:
        for col in cols:
            s[col] = float("nan")
        return s
    c = c[c["metric"] == "success_rate"].rename(columns={
        "difference": "success_diff", "diff_ci_lo": "success_diff_ci_lo",
        "diff_ci_hi": "success_diff_ci_hi"})
    return s.merge(c[[*by, *axes, *cols]], on=[*by, *axes], how="left")


def _display(s: pd.DataFrame, axes: list[str], metrics: list[str], by: list[str]
             ) -> pd.DataFrame:
    """Readable table: group, axis values, runs, goals, success [CI], failure causes, paired
    difference, metric means [CI]."""
    d = pd.DataFrame({("group" if b == GROUP else ag.short_name(b)): s[b] for b in by})
    for k in axes:
        d[k] = s[k].to_numpy()
    d["runs"] = s["n_completed"].to_numpy()
    if (s["n_error"] > 0).any():
        d["errors"] = s["n_error"].to_numpy()
    d["goals"] = s["n_success"].to_numpy()
    d["success % [95% CI]"] = [fmt_ci(r.success_rate, r.success_ci_lo, r.success_ci_hi,
                                      pct=True) for r in s.itertuples()]
    d["missed: collision / timeout / stuck"] = [
        f"{r.n_collision} / {r.n_timeout} / {r.n_stuck}" for r in s.itertuples()]
    d["Δ success vs default, paired [%-points, 95% CI]"] = [
        "default" if r.default else
        (fmt_ci(100 * r.success_diff, 100 * r.success_diff_ci_lo, 100 * r.success_diff_ci_hi)
         + (f" ({int(r.n_pairs)} pairs)" if r.n_pairs > 0 else " (unpaired)")
         if pd.notna(r.success_diff) else "–")
        for r in s.itertuples()]
    for m in metrics:
        d[ag.metric_label(m)] = [fmt_ci(r[f"{m}_mean"], r[f"{m}_ci_lo"], r[f"{m}_ci_hi"])
                                 for _, r in s.iterrows()]
    return d


def _display_diffs(c: pd.DataFrame, axes: list[str], by: list[str]) -> pd.DataFrame:
    """Readable paired-difference table, one row per variant, group and measure."""
    d = pd.DataFrame({("group" if b == GROUP else ag.short_name(b)): c[b] for b in by})
    for k in axes:
        d[k] = c[k].to_numpy()
    cells = paired_cells(c)
    d["measure"], d["default"], d["variant"] = (cells["measure"], cells["baseline"],
                                                cells["other"])
    for k in ("difference [95% CI]", "exceeds seed noise", "paired"):
        d[k] = cells[k]
    return d


def section(doc, name: str, df: pd.DataFrame, man: dict, p: str = "", hp: str = "") -> None:
    """Add the "Algorithms" section of experiment ``name`` to the report ``doc`` (a
    ``build._Doc``); nothing when no choice parameter is swept. ``p`` / ``hp``: the file-name
    and heading prefixes of a multi-experiment report."""
    df = ag.normalise(df)
    axes = choice_axes(df, man)
    if not axes:
        return
    done = df[df["status"] != "error"]
    if done.empty:
        return
    metrics = [m for m in METRICS if m in done]
    default = default_point(man, axes)
    groups = sorted(done[GROUP].astype(str).unique()) if GROUP in done else []
    by_group = [GROUP] if len(groups) > 1 else []
    doc.add("h2", f"{hp}Algorithms")
    doc.add("p", "Swept algorithm choices: " + ", ".join(
        f"{k} ∈ {{{', '.join(v for v in names(k) if v in set(done[k]))}}}" for k in axes)
        + f". A variant is one combination of them (written {' + '.join(axes)}), pooled over "
        "every other parameter, waypoint set, layout and seed. The default variant is the "
        f"config file's ({variant_label(default, axes)}). Success rates with 95 % Wilson "
        "intervals; metric means over completed runs with 95 % bootstrap intervals. The "
        "difference to the default is paired: each run against the default variant's run on "
        "the same waypoint set, layout, seed and other parameters (success: Newcombe's paired "
        "interval; metrics: bootstrap of the per-pair differences); it exceeds the seed noise "
        "when its interval excludes 0."
        + (f" Scenario groups (scenario.name): {', '.join(groups)}." if by_group else ""))
    if not _select(done, default).any():
        doc.add("note", f"The default variant ({variant_label(default, axes)}) was not run: no "
                        "paired differences.")
    s = variants_table(done, axes, default, metrics, [])
    doc.table(f"{p}algorithms", s, _display(s, axes, metrics, []),
              "Per variant (all scenarios)")
    sg = variants_table(done, axes, default, metrics, by_group) if by_group else None
    if sg is not None:
        doc.table(f"{p}algorithms_by_group", sg, _display(sg, axes, metrics, by_group),
                  "Per scenario group and variant")
    doc.figure(f"{p}algorithms", plots.variants_plot(s, sg, GROUP, metrics[:2],
                                                            " + ".join(axes)),
               "Success rate (95 % Wilson intervals) and mean "
               + " and ".join(ag.metric_label(m) for m in metrics[:2])
               + " (95 % bootstrap intervals) per variant"
               + (", over all runs and per scenario group" if sg is not None else "") + ".")
    c = paired_vs_default(done, axes, default, metrics, by_group)
    if not c.empty:
        doc.table(f"{p}algorithms_vs_default", c, _display_diffs(c, axes, by_group),
                  "Each variant against the default on the same runs (variant − default)")
