"""The report's moving-obstacle section (issue 27): collisions with movers, the least
time-to-collision and success against the prediction horizon, the speed and the noise level.

Shown when the experiment has movers (some completed run has a ``mover_collision`` or a finite
``min_ttc_movers_s``, purevfh/engine/dynamic_metrics.py: a world without movers has neither)
and one of its axes is swept: ``vfh.predict_horizon_s``, ``pure_pursuit.speed_mps`` or a
``localization.*`` key (``vfh.prediction`` alone gives the horizon axis at its one horizon).
Per axis, per layout (mover mix, when several) and per ``vfh.prediction`` mode, pooled over
every other parameter and seed, at each value of the axis:

* the mover-collision rate and the success rate over independent samples
  (:func:`.aggregate.sample_ids`) with 95 % Wilson intervals;
* the mean least time-to-collision over the runs that were on a collision course with a mover
  (``min_ttc_movers_s`` finite) with a 95 % percentile-bootstrap interval, and its median (a
  collision with a mover has least TTC 0, so the median is 0 where most runs collide).

On the horizon axis ``none`` (no prediction: the horizon does nothing) is pooled over its
horizons and drawn as a horizontal reference line with its interval as a band. An oracle mode
(``*_oracle``: the true movers, the tracker's upper bound) is drawn in its tracker mode's colour,
dashed, so the gap between them is visible.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from . import aggregate as ag
from . import plots
from .render import fmt, fmt_ci

MODE = "vfh.prediction"
HORIZON = "vfh.predict_horizon_s"
SPEED = "pure_pursuit.speed_mps"
LAYOUT = "scenario.layout"
LOC_PREFIX = "localization."
NO_PREDICTION = "none"
ORACLE = "_oracle"
TTC = "min_ttc_movers_s"
#: The three panels of a figure: (rate or mean column, y label, is a rate).
PANELS = (("mover_collision", "mover-collision rate [%]", True),
          ("success", "success rate [%]", True),
          ("ttc", "mean least time-to-collision [s]", False))


def has_movers(done: pd.DataFrame) -> bool:
    """Whether any completed run met movers (module docstring: the trigger)."""
    if "mover_collision" not in done or TTC not in done:
        return False
    hit = done["mover_collision"].fillna(False).astype(bool).any()
    return bool(hit or np.isfinite(pd.to_numeric(done[TTC], errors="coerce")).any())


def axes(done: pd.DataFrame, swept: list[str]) -> list[str]:
    """The x axes of the section: the horizon (also when only the mode is swept), the speed
    and each swept localization key, in that order."""
    out = [HORIZON] if (HORIZON in swept or MODE in swept) and HORIZON in done else []
    out += [SPEED] if SPEED in swept else []
    return out + [k for k in swept if k.startswith(LOC_PREFIX)]


def _stats(g: pd.DataFrame) -> dict:
    """Collision and success counts, rates and Wilson intervals over the samples of ``g`` and
    the mean least time-to-collision with its bootstrap interval over its runs."""
    s = g.drop_duplicates(ag.SAMPLE)
    n = len(s)
    out = {"runs": len(g), "samples": n}
    for col, name in (("mover_collision", "collisions"), ("success", "goals")):
        k = int(s[col].fillna(False).astype(bool).sum())
        lo, hi = ag.wilson_interval(k, n)
        rate = col if col == "success" else "collision"
        out.update({name: k, rate: k / n if n else np.nan, f"{rate}_lo": lo, f"{rate}_hi": hi})
    ttc = pd.to_numeric(g[TTC], errors="coerce").to_numpy(float)
    ttc = ttc[np.isfinite(ttc)]
    lo, hi = ag.bootstrap_ci(ttc)
    out.update({"ttc_runs": int(ttc.size), "ttc_mean_s": float(ttc.mean()) if ttc.size
                else np.nan, "ttc_lo_s": lo, "ttc_hi_s": hi,
                "ttc_median_s": float(np.median(ttc)) if ttc.size else np.nan})
    return out


def dynamics_table(done: pd.DataFrame, x: str) -> pd.DataFrame:
    """Per layout, mode and value of ``x`` the statistics of :func:`_stats`; on the horizon
    axis ``none`` is one row per layout with the horizon NaN (module docstring)."""
    done = done.assign(**{ag.SAMPLE: ag.sample_ids(done).to_numpy()})
    if MODE not in done:
        done = done.assign(**{MODE: NO_PREDICTION})
    if x == HORIZON:
        done = done.assign(**{HORIZON: done[HORIZON].where(done[MODE] != NO_PREDICTION)})
    by = [LAYOUT, MODE, x]
    rows = [{**dict(zip(by, key, strict=True)), **_stats(g)}
            for key, g in done.groupby(by, sort=True, dropna=False)]
    return pd.DataFrame(rows)


def display(t: pd.DataFrame, x: str) -> pd.DataFrame:
    """The readable table: counts over samples, rates in percent with their intervals."""
    return pd.DataFrame({
        "layout": t[LAYOUT], "prediction": t[MODE], plots.param_label(x): [fmt(v) for v in t[x]],
        "runs": t["runs"], "samples": t["samples"],
        "mover collisions": t["collisions"],
        "collision rate [95 % CI]": [fmt_ci(r.collision, r.collision_lo, r.collision_hi,
                                            pct=True) for r in t.itertuples()],
        "success [95 % CI]": [fmt_ci(r.success, r.success_lo, r.success_hi, pct=True)
                              for r in t.itertuples()],
        "runs on course": t["ttc_runs"],
        "mean min TTC [s] [95 % CI]": [fmt_ci(r.ttc_mean_s, r.ttc_lo_s, r.ttc_hi_s, digits=2)
                                       for r in t.itertuples()],
        "median min TTC [s]": [fmt(v, 2) for v in t["ttc_median_s"]]})


def mode_style(mode: str, bases: list[str]) -> dict:
    """A tracker mode's colour and marker, solid; its oracle the same, dashed; none black."""
    if mode == NO_PREDICTION:
        return {"color": "#444444", "linestyle": (0, (1, 1)), "marker": ""}
    base = mode.removesuffix(ORACLE)
    i = bases.index(base) if base in bases else len(bases)
    return {"color": plots.OKABE_ITO[i % len(plots.OKABE_ITO)],
            "marker": plots.MARKERS[i % len(plots.MARKERS)],
            "linestyle": "--" if mode.endswith(ORACLE) else "-",
            "markerfacecolor": "white" if mode.endswith(ORACLE) else None}


def _columns(col: str) -> tuple[str, str, str, float]:
    """The mean, low and high columns of a panel and its scale (rates in percent)."""
    if col == "ttc":
        return "ttc_mean_s", "ttc_lo_s", "ttc_hi_s", 1.0
    rate = "success" if col == "success" else "collision"
    return rate, f"{rate}_lo", f"{rate}_hi", 100.0


def _panel(ax, t: pd.DataFrame, x: str, col: str, bases: list[str]) -> None:
    """One panel: each mode against ``x``; a mode without an x value (none on the horizon
    axis) a horizontal line with its interval as a band."""
    mean, lo, hi, scale = _columns(col)
    for mode, g in t.groupby(MODE, sort=True):
        st = mode_style(mode, bases)
        g = g.sort_values(x)
        if g[x].isna().all():
            r = g.iloc[0]
            ax.axhline(scale * r[mean], color=st["color"], linestyle=st["linestyle"], lw=2.0,
                       label=f"{mode} (no horizon)")
            if np.isfinite(r[lo]) and np.isfinite(r[hi]):
                ax.axhspan(scale * r[lo], scale * r[hi], color=st["color"], alpha=0.08, lw=0)
            continue
        ax.errorbar(g[x].astype(float), scale * g[mean],
                    yerr=scale * np.vstack([np.maximum(g[mean] - g[lo].fillna(g[mean]), 0),
                                            np.maximum(g[hi].fillna(g[mean]) - g[mean], 0)]),
                    capsize=2, elinewidth=0.8, label=mode, **st)


def dynamics_figure(t: pd.DataFrame, x: str):
    """Rows: layouts; columns: mover-collision rate, success rate, mean least TTC."""
    layouts = sorted(t[LAYOUT].astype(str).unique())
    bases = sorted({m.removesuffix(ORACLE) for m in t[MODE] if m != NO_PREDICTION})
    height_in = 2.9 * len(layouts) + 0.6
    fig, axs = plt.subplots(len(layouts), 3, figsize=(plots.FULL_W, height_in),
                            squeeze=False, sharex=True)
    for r, lay in enumerate(layouts):
        g = t[t[LAYOUT].astype(str) == lay]
        for c, (col, ylabel, rate) in enumerate(PANELS):
            ax = axs[r, c]
            _panel(ax, g, x, col, bases)
            ax.set_ylabel(ylabel, fontsize=8)
            if rate:
                ax.set_ylim(-3, 103)
            ax.set_title(f"layout {lay}", fontsize=9)
            if r == len(layouts) - 1:
                ax.set_xlabel(plots.param_label(x))
    handles, labels = axs[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8,
               title="vfh.prediction (dashed: oracle, the true movers)", title_fontsize=8,
               bbox_to_anchor=(0.5, -0.01))
    fig.tight_layout(rect=(0, 0.6 / height_in, 1, 1))  # the legend below: 0.6 in
    return fig


def section(doc, name: str, df: pd.DataFrame, man: dict, p: str = "", hp: str = "") -> None:
    """Add the moving-obstacle section of experiment ``name`` to ``doc`` (a ``build._Doc``)
    when it has movers and a swept axis (module docstring)."""
    df = ag.normalise(df)
    done = df[df["status"] != "error"]
    if done.empty or not has_movers(done):
        return
    xs = axes(done, ag.swept_parameters(done, man.get("axes")))
    if not xs:
        return
    doc.add("h2", f"{hp}Moving obstacles")
    doc.add("p", "Per layout (mover mix) and vfh.prediction mode (docs/tracking.md), pooled "
                 "over every other parameter and seed: mover collisions (mover_collision: the "
                 "run ended in a collision with a mover) and goals over independent samples "
                 "with 95 % Wilson intervals; the mean least time-to-collision with a mover "
                 "(min_ttc_movers_s) over the runs that were ever on a collision course, with "
                 "a 95 % bootstrap interval. On the horizon axis 'none' has no horizon: one "
                 "row, a horizontal line with its interval as a band. Oracle modes (the true "
                 "movers, the tracker's upper bound) are dashed in their tracker's colour.")
    for x in xs:
        t = dynamics_table(done, x)
        stem = f"{p}dynamics_{ag.short_name(x)}"
        doc.table(stem, t, display(t, x), f"Moving obstacles against {x}")
        doc.figure(stem, dynamics_figure(t, x),
                   f"Mover-collision rate, success rate (95 % Wilson intervals) and mean least "
                   f"time-to-collision (95 % bootstrap) against {x}, per prediction mode")
