"""The report's robustness sections (issue 27): localization error and narrow passages.

* **Localization error** (when a ``localization.*`` key is swept, docs/localization.md): per
  level of each group of localization keys that vary together (a zip group is one table), the
  runs, the independent samples (:func:`.aggregate.sample_ids`), the success rate with its
  95 % Wilson interval and the means of the localization error (``loc_err_*``) and of the
  tracking error ``cte_rms_m``; a figure of the success rate against the level.
* **Narrow passages** (when ``layout.width_m`` is swept, a corridor generator's width): per
  variant (a combination of the other swept parameters but the seed, and of the layout) the
  narrowest width any run passed and the narrowest from which every width passed with every
  seed; a figure of the success rate against the width per variant, and the robot's radius
  stated.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from . import aggregate as ag
from . import plots
from .render import fmt, fmt_ci

WIDTH = "layout.width_m"
LOC_PREFIX = "localization."
#: Mean columns of the localization table.
LOC_MEANS = ("loc_err_mean_m", "loc_err_max_m", "loc_err_heading_max_rad", "cte_rms_m")
#: Columns that never name a narrow-passage variant.
NOT_VARIANT = ("scenario.seed", WIDTH)


def _level_groups(done: pd.DataFrame, swept: list[str]) -> list[list[str]]:
    """The swept localization keys, those with the same grouping of the runs together (the
    keys of a zip group vary together: one level axis)."""
    groups: list[tuple[np.ndarray, list[str]]] = []
    for k in swept:
        codes = pd.factorize(done[k])[0]
        for c, keys in groups:
            if np.array_equal(c, codes):
                keys.append(k)
                break
        else:
            groups.append((codes, [k]))
    return [keys for _, keys in groups]


def success_table(done: pd.DataFrame, by: list[str], means: tuple[str, ...]) -> pd.DataFrame:
    """Per combination of ``by``: runs, samples, successes, the success rate and its 95 %
    Wilson interval (over samples) and the means of ``means`` over the runs."""
    done = done.assign(_sample=ag.sample_ids(done).to_numpy())
    rows = []
    for key, g in done.groupby(by, sort=True):
        s = g.drop_duplicates("_sample")
        k, n = int(s["success"].sum()), len(s)
        lo, hi = ag.wilson_interval(k, n)
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(by, key, strict=True)), "runs": len(g), "samples": n,
                     "goals": k, "success": k / n if n else np.nan, "success_lo": lo,
                     "success_hi": hi,
                     **{m: float(g[m].mean()) for m in means if m in g}})
    return pd.DataFrame(rows)


def _display(t: pd.DataFrame, by: list[str], means: tuple[str, ...]) -> pd.DataFrame:
    out = {ag.short_name(k): [fmt(v) for v in t[k]] for k in by}
    out.update({"runs": t["runs"], "samples": t["samples"],
                "success [95 % CI]": [fmt_ci(r.success, r.success_lo, r.success_hi, pct=True)
                                      for r in t.itertuples()]})
    out.update({m: [fmt(v) for v in t[m]] for m in means if m in t})
    return pd.DataFrame(out)


def _success_figure(t: pd.DataFrame, x: str, line: list[str], title: str):
    """Success rate with 95 % Wilson bars against column ``x`` of ``t``, one line per value of
    the ``line`` columns."""
    fig, ax = plt.subplots(figsize=(plots.FULL_W, 4.2) if line else plots.SINGLE)
    lines = t.groupby(line, sort=True) if line else [((), t)]
    for i, (key, g) in enumerate(lines):
        g = g.sort_values(x)
        label = ", ".join(str(v) for v in (key if isinstance(key, tuple) else (key,)))
        ax.errorbar(g[x].astype(float), 100 * g["success"],
                    yerr=100 * np.abs(np.vstack([g["success"] - g["success_lo"],
                                                 g["success_hi"] - g["success"]])),
                    capsize=2, elinewidth=0.8, label=label or None, **plots.style(i))
    ax.set_xlabel(plots.param_label(x))
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(-3, 103)
    ax.set_title(title)
    if line:
        ax.legend(fontsize=7, title=", ".join(ag.short_name(k) for k in line), title_fontsize=7,
                  loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the curves
    return fig


def localization_section(doc, done: pd.DataFrame, swept: list[str], p: str, hp: str) -> None:
    """The localization-error section (module docstring); nothing without a swept key."""
    keys = [k for k in swept if k.startswith(LOC_PREFIX)]
    if not keys:
        return
    doc.add("h2", f"{hp}Localization error")
    doc.add("p", "The controller sees an estimated pose: odometry with scale and bias errors "
                 "plus seeded white pose noise (docs/localization.md); collisions and metrics "
                 "use the true pose. Per level, pooled over every other parameter, scenario "
                 "and seed: success rate over independent samples with 95 % Wilson "
                 "intervals, means over runs of the localization error (loc_err_*) and the "
                 "tracking error cte_rms_m.")
    for i, group in enumerate(_level_groups(done, keys)):
        t = success_table(done, group, LOC_MEANS)
        name = f"{p}localization_{i}"
        doc.table(name, t, _display(t, group, LOC_MEANS),
                  "By " + " with ".join(group))
        doc.figure(name, _success_figure(t, group[0], [], "success against "
                                         + ag.short_name(group[0])),
                   "Success rate (95 % Wilson intervals) against " + " with ".join(group))


def narrowest(t: pd.DataFrame, variant: list[str]) -> pd.DataFrame:
    """Per variant of a width table (:func:`success_table` by variant + width): the narrowest
    width with any goal and the narrowest from which every width passed every sample."""
    rows = []
    for key, g in (t.groupby(variant, sort=True) if variant else [((), t)]):
        g = g.sort_values(WIDTH)
        ok = (g["goals"] == g["samples"]).to_numpy()
        widths = g[WIDTH].to_numpy()
        tail = len(ok) - int(np.argmin(ok[::-1])) if not ok.all() else 0
        always = widths[tail] if tail < len(ok) else np.nan
        anyw = widths[g["goals"].to_numpy() > 0]
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(variant, key, strict=True)),
                     "narrowest_any_m": float(anyw.min()) if len(anyw) else np.nan,
                     "narrowest_always_m": float(always)})
    return pd.DataFrame(rows)


def narrow_section(doc, done: pd.DataFrame, swept: list[str], p: str, hp: str) -> None:
    """The narrow-passage section (module docstring); nothing unless layout.width_m is swept."""
    if WIDTH not in swept:
        return
    variant = [k for k in swept if k not in NOT_VARIANT]
    if done["scenario.layout"].nunique() > 1:  # a doorway and a corridor: each its own curve
        variant = ["scenario.layout", *variant]
    t = success_table(done, [*variant, WIDTH], ())
    radii = sorted(done["robot.radius_m"].unique()) if "robot.radius_m" in done else []
    doc.add("h2", f"{hp}Narrow passages")
    doc.add("p", "Success against the inner width of the passage (layout.width_m, the corridor "
                 "generator of purevfh/worlds/corridors.py), per variant: every combination of "
                 "the other swept parameters (" + (", ".join(variant) or "none") + "). Robot "
                 "radius robot.radius_m = " + ", ".join(f"{r:g}" for r in radii) + " m.")
    n = narrowest(t, variant)
    doc.table(f"{p}narrow", n, pd.DataFrame(
        {**{ag.short_name(k): [fmt(v) for v in n[k]] for k in variant},
         "narrowest passed [m]": [fmt(v) for v in n["narrowest_any_m"]],
         "passed from, every sample [m]": [fmt(v) for v in n["narrowest_always_m"]]}),
        "Narrowest width per variant")
    doc.table(f"{p}narrow_curve", t, _display(t, [*variant, WIDTH], ()),
              "Success per variant and width")
    doc.figure(f"{p}narrow", _success_figure(t, WIDTH, variant, "success against width"),
               "Success rate (95 % Wilson intervals) against the passage width per variant")


def section(doc, name: str, df: pd.DataFrame, man: dict, p: str = "", hp: str = "") -> None:
    """Add the localization and narrow-passage sections of experiment ``name`` to ``doc`` (a
    ``build._Doc``), each only when its axis is swept."""
    df = ag.normalise(df)
    done = df[df["status"] != "error"]
    if done.empty:
        return
    swept = ag.swept_parameters(done, man.get("axes"))
    localization_section(doc, done, swept, p, hp)
    narrow_section(doc, done, swept, p, hp)
