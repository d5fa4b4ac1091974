"""The report's "Sensitivity" section, for an experiment swept with ``[sweep] mode = "sobol"`` or
``"morris"`` (issue 29): the design's factors, the indices of each metric per factor with their
95 % bootstrap intervals as bar charts (one panel per metric) and as tables
(``tables/sensitivity.csv``: every index, interval and note; ``tables/sensitivity_design.csv``:
the factors). The numbers are :mod:`purevfh.study.sensitivity`'s, as ``purevfh sensitivity``
prints them."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from purevfh.model.errors import StoreError
from purevfh.study import sensitivity as sens

from . import plots
from .aggregate import metric_label, short_name
from .render import fmt_ci

#: Bars per method: (column, its half-width column or None, legend label).
BARS = {"sobol": (("S1", "S1_conf", "first order S1"), ("ST", "ST_conf", "total ST")),
        "morris": (("mu_star", "mu_star_conf", "μ* (mean |effect|)"), ("sigma", None, "σ"))}


#: A factor with more distinct values than this is left out of the report's per-value sections.
MAX_BREAKDOWN_VALUES = 12


def breakdown(df: pd.DataFrame, man: dict, swept: list[str]) -> list[str]:
    """The parameters the report's per-value sections (effects, heat maps, configurations)
    break a study down by: for a sensitivity study only those with at most
    ``MAX_BREAKDOWN_VALUES`` values (its list factors), as every drawn point of a range is a
    value of its own (hundreds of one-point "configurations"); the Sensitivity section covers
    the ranges. Other studies: ``swept`` as it is."""
    if not sens.is_sensitivity(man):
        return swept
    return [k for k in swept if df[k].nunique(dropna=False) <= MAX_BREAKDOWN_VALUES]


def _label(metric: str) -> str:
    return "success rate" if metric == "success" else metric_label(metric)


def figure(table: pd.DataFrame, method: str):
    """One horizontal bar panel per metric: each factor's indices with their intervals."""
    metrics = list(dict.fromkeys(table["metric"]))
    cols = min(2, len(metrics))
    rows = math.ceil(len(metrics) / cols)
    params = list(dict.fromkeys(table["parameter"]))
    height = rows * (0.9 + 0.42 * len(params)) + 0.5
    fig, axes = plots.plt.subplots(rows, cols, figsize=(plots.FULL_W, height), squeeze=False)
    y = np.arange(len(params))
    h = 0.38
    for i, m in enumerate(metrics):
        ax = axes[i // cols][i % cols]
        t = table[table["metric"] == m].set_index("parameter").loc[params]
        for j, (col, conf, label) in enumerate(BARS[method]):
            err = t[conf].to_numpy() if conf else None
            ax.barh(y + (j - 0.5) * h, t[col].to_numpy(), height=h, xerr=err, capsize=3,
                    label=label, color=plots.style(j)["color"], alpha=0.85)
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_yticks(y, [short_name(p) for p in params])
        ax.invert_yaxis()
        ax.set_title(_label(m), fontsize=10)
        ax.grid(axis="x", alpha=0.3)
        if method == "sobol":  # the unit interval, widened to every interval drawn
            ax.set_xlim(min(-0.1, float(np.nanmin(t[["S1_lo", "ST_lo"]].to_numpy()))) - 0.03,
                        max(1.1, float(np.nanmax(t[["S1_hi", "ST_hi"]].to_numpy()))) + 0.03)
    for k in range(len(metrics), rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False)
    fig.tight_layout(rect=(0, 0.06 if rows > 1 else 0.1, 1, 1))
    return fig


def display(table: pd.DataFrame, method: str) -> pd.DataFrame:
    """The indices as the report's table shows them: each with its interval."""
    d = pd.DataFrame({"metric": [_label(m) for m in table["metric"]],
                      "parameter": table["parameter"]})
    if method == "sobol":
        d["S1 [95% CI]"] = [fmt_ci(r.S1, r.S1_lo, r.S1_hi) for r in table.itertuples()]
        d["ST [95% CI]"] = [fmt_ci(r.ST, r.ST_lo, r.ST_hi) for r in table.itertuples()]
    else:
        d["μ* [95% CI]"] = [fmt_ci(r.mu_star, r.mu_star_lo, r.mu_star_hi)
                            for r in table.itertuples()]
        d["μ"] = [f"{v:.3g}" for v in table["mu"]]
        d["σ"] = [f"{v:.3g}" for v in table["sigma"]]
    return d


def section(doc, name: str, df: pd.DataFrame, man: dict, multi: bool = False) -> None:
    """Add the sensitivity section of experiment ``name`` to the report ``doc`` (a
    ``build._Doc``); nothing unless it is a sensitivity study."""
    if not sens.is_sensitivity(man):
        return
    p = f"{name}_" if multi else ""
    hp = f"{name}: " if multi else ""
    doc.add("h2", f"{hp}Sensitivity")
    try:
        design, table, notes = sens.experiment_indices(man, df, source=name)
    except StoreError as e:
        doc.add("note", f"No sensitivity indices: {e}")
        return
    method = design.method
    factors = pd.DataFrame({"parameter": design.keys,
                            "range or values": [str(f.describe()) for f in design.factors],
                            "kind": ["levels" if f.levels else "range" for f in design.factors]})
    doc.add("p", _intro(method, design, factors))
    doc.table(f"{p}sensitivity_design", factors, factors, "The design's factors")
    for note in notes:
        doc.add("note", note)
    if table.empty:
        return
    what = ("first-order (S1) and total (ST) Sobol' indices" if method == "sobol"
            else "Morris μ* (mean absolute elementary effect, per factor range) and σ")
    doc.figure(f"{p}sensitivity", figure(table, method),
               f"{what} per metric (each averaged over a design point's runs); bars: 95 % "
               "bootstrap intervals (SALib).")
    doc.table(f"{p}sensitivity", table, display(table, method),
              f"{what} with 95 % bootstrap intervals")


def _intro(method: str, design, factors: pd.DataFrame) -> str:
    n, rows = design.samples, len(design.points)
    if method == "sobol":
        how = (f"Sobol' design (SALib, Saltelli's scheme): N = {n} base points, N (D + 2) = "
               f"{rows} points for D = {len(factors)} factors. S1 is the share of a metric's "
               "variance that a factor explains alone, ST with all its interactions; a factor "
               "the runs ignore has ST = 0 exactly. Estimates below 0 or above 1 are sampling "
               "error (their intervals say how much).")
    else:
        how = (f"Morris design (SALib): N = {n} trajectories, N (D + 1) = {rows} points for "
               f"D = {len(factors)} factors. μ* ranks the factors by influence, σ measures "
               "interaction or non-linearity.")
    return (how + " Each design point's output is the mean of the metric over its completed "
            "runs (its scenarios and seeds; success: the success rate; time to goal: over the "
            f"runs that reached it). Intervals: ±1.96 bootstrap standard deviations "
            f"({sens.NUM_RESAMPLES} resamples of the base points).")
