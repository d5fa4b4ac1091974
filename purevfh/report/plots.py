"""Report figures (matplotlib, Agg backend). Each function returns a Figure.

Every figure has a title, axis labels with units and a legend. Colours come from the
Okabe-Ito colour-blind-safe palette and are doubled by markers, line styles and hatches so the
plots stay readable in greyscale print.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
from matplotlib.patches import Rectangle as MplRect  # noqa: E402

from .aggregate import OUTCOME_ORDER, metric_label, short_name  # noqa: E402

OKABE_ITO = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
             "#F0E442"]
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]
LINESTYLES = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1, 1, 1))]
OUTCOME_STYLE = {  # colour, hatch
    "goal": ("#009E73", ""),
    "collision": ("#D55E00", "//"),
    "timeout": ("#E69F00", ".."),
    "stuck": ("#56B4E9", "xx"),
    "error": ("#555555", "\\\\"),
}
DPI = 110

plt.rcParams.update({"font.size": 9, "axes.titlesize": 10, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 8, "svg.fonttype": "path"})


def style(i: int) -> dict:
    return {"color": OKABE_ITO[i % len(OKABE_ITO)], "marker": MARKERS[i % len(MARKERS)],
            "linestyle": LINESTYLES[i % len(LINESTYLES)]}


def png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def param_label(p: str) -> str:
    name = short_name(p)
    for suffix, unit in (("_mps", "m/s"), ("_m", "m"), ("_s", "s"), ("_deg", "deg"),
                         ("_radps", "rad/s")):
        if name.endswith(suffix):
            return f"{name[: -len(suffix)]} [{unit}]"
    return f"{name} [–]"


def _axis_label(p: str) -> str:
    """Units for parameters; scenario columns (layout, waypoint set) are categories."""
    if p.startswith("scenario."):
        return {"scenario.path": "waypoint set", "scenario.layout": "layout"}.get(
            p, p.replace("scenario.", ""))
    return param_label(p) if "." in p else p


def _pname(p: str) -> str:
    return param_label(p).split(" [")[0] if "." in p else p.replace("scenario.", "")


def _yerr(mean, lo, hi) -> np.ndarray:
    mean, lo, hi = (np.asarray(a, dtype=float) for a in (mean, lo, hi))
    lo = np.where(np.isfinite(lo), lo, mean)
    hi = np.where(np.isfinite(hi), hi, mean)
    return np.vstack([np.maximum(mean - lo, 0), np.maximum(hi - mean, 0)])


def _numeric(s: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(s) and not pd.api.types.is_bool_dtype(s)


def _draw_lines(ax, summary: pd.DataFrame, x: str, line: str | None, mean: str, lo: str,
                hi: str, scale: float = 1.0) -> None:
    groups = [(None, summary)] if line is None else list(summary.groupby(line, sort=True))
    xs_all = sorted(summary[x].unique(), key=lambda v: (str(type(v)), v))
    pos = {v: i for i, v in enumerate(xs_all)}
    numeric = _numeric(summary[x])
    span = (max(xs_all) - min(xs_all)) if numeric and len(xs_all) > 1 else 1.0
    for i, (val, g) in enumerate(groups):
        g = g.sort_values(x)
        # small horizontal offsets so overlapping error bars stay distinguishable
        off = (i - (len(groups) - 1) / 2) * 0.012 * span
        xv = (g[x].to_numpy(dtype=float) + off) if numeric else (
            np.array([pos[v] for v in g[x]]) + off * 5)
        st = style(i)
        lbl = "all runs" if line is None else f"{param_label(line).split(' [')[0]} = {val:g}" \
            if isinstance(val, int | float | np.number) else f"{short_name(line)} = {val}"
        if line is not None and isinstance(val, int | float | np.number):
            unit = param_label(line).split(" [")[1].rstrip("]")
            lbl = f"{short_name(line)} = {val:g} {unit}".replace(" –", "")
        ax.errorbar(xv, g[mean] * scale, yerr=_yerr(g[mean], g[lo], g[hi]) * scale, capsize=3,
                    label=lbl, markersize=6, linewidth=1.6, **st)
    if not numeric:
        ax.set_xticks(range(len(xs_all)), [str(v) for v in xs_all])
    ax.set_xlabel(param_label(x))


def effect_plot(summary: pd.DataFrame, x: str, line: str | None, metric: str) -> Figure:
    """Success rate (metric == "success_rate") or a metric's mean against x, one line per
    value of ``line``, with 95 % error bars."""
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    if metric == "success_rate":
        _draw_lines(ax, summary, x, line, "success_rate", "success_ci_lo", "success_ci_hi",
                    scale=100.0)
        ax.set_ylabel("success rate [%]")
        ax.set_ylim(-3, 103)
        title = f"Success rate vs {_pname(x)}"
        note = "error bars: 95 % Wilson interval"
    else:
        _draw_lines(ax, summary, x, line, f"{metric}_mean", f"{metric}_ci_lo",
                    f"{metric}_ci_hi")
        ax.set_ylabel(f"mean {metric_label(metric)}")
        name = metric_label(metric).split(" [")[0]
        title = f"{name[0].upper()}{name[1:]} vs {_pname(x)}"
        note = "error bars: 95 % bootstrap interval of the mean"
    ax.set_title(f"{title}\n({note})")
    ax.legend(loc="best")
    fig.tight_layout()
    return fig


def smoothness_plot(summary: pd.DataFrame, x: str, line: str | None,
                    metrics: Sequence[str]) -> Figure:
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.3 * len(metrics), 3.6), squeeze=False)
    for ax, m in zip(axes[0], metrics, strict=True):
        _draw_lines(ax, summary, x, line, f"{m}_mean", f"{m}_ci_lo", f"{m}_ci_hi")
        ax.set_ylabel(f"mean {metric_label(m)}")
        ax.set_title(metric_label(m).split(" [")[0])
    axes[0][0].legend(loc="best")
    fig.suptitle(f"Smoothness vs {_pname(x)} (lower is smoother; "
                 "error bars: 95 % bootstrap interval)")
    fig.tight_layout()
    return fig


def heatmap(summary: pd.DataFrame, row: str, col: str, title: str,
            value: str = "success_rate") -> Figure:
    """Success rate over two parameters, each cell annotated with k/n and the Wilson interval."""
    rows = sorted(summary[row].unique(), key=lambda v: (str(type(v)), v))
    cols = sorted(summary[col].unique(), key=lambda v: (str(type(v)), v))
    grid = np.full((len(rows), len(cols)), np.nan)
    text = [["" for _ in cols] for _ in rows]
    for _, r in summary.iterrows():
        i, j = rows.index(r[row]), cols.index(r[col])
        grid[i, j] = 100 * r[value]
        if np.isfinite(r[value]):
            text[i][j] = (f"{100 * r[value]:.0f} %\n{int(r['n_success'])}/{int(r['n_completed'])}"
                          f"\n[{100 * r['success_ci_lo']:.0f}, {100 * r['success_ci_hi']:.0f}]")
        else:
            text[i][j] = "no runs"
    fig, ax = plt.subplots(figsize=(max(4.8, 1.3 * len(cols) + 2.2),
                                    max(3.2, 0.85 * len(rows) + 1.6)))
    im = ax.imshow(grid, cmap="cividis", vmin=0, vmax=100, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            v = grid[i, j]
            ax.text(j, i, text[i][j], ha="center", va="center", fontsize=8,
                    color="black" if np.isfinite(v) and v > 55 else "white")
    ax.set_xticks(range(len(cols)), [_tick(v) for v in cols])
    ax.set_yticks(range(len(rows)), [_tick(v) for v in rows])
    ax.set_xlabel(_axis_label(col))
    ax.set_ylabel(_axis_label(row))
    ax.grid(False)
    cb = fig.colorbar(im, ax=ax)
    cb.set_label("success rate [%]")
    ax.set_title(f"{title}\n(cell: rate, goals/completed runs, 95 % Wilson interval [%])")
    fig.tight_layout()
    return fig


def _tick(v) -> str:
    return f"{v:g}" if isinstance(v, float | np.floating) else str(v)


def outcomes_plot(counts: pd.DataFrame, by: str) -> Figure:
    """Stacked bars of outcomes per group (e.g. per layout)."""
    labels = [str(v) for v in counts[by]]
    fig, ax = plt.subplots(figsize=(6.4, max(2.2, 0.5 * len(labels) + 1.4)))
    left = np.zeros(len(labels))
    for o in OUTCOME_ORDER:
        vals = counts[o].to_numpy(dtype=float) if o in counts else np.zeros(len(labels))
        colour, hatch = OUTCOME_STYLE[o]
        ax.barh(labels, vals, left=left, color=colour, hatch=hatch, edgecolor="black",
                linewidth=0.5, label=o)
        for i, v in enumerate(vals):
            if v > 0:
                ax.text(left[i] + v / 2, i, f"{int(v)}", ha="center", va="center", fontsize=8,
                        color="black", bbox={"boxstyle": "round,pad=0.1", "fc": "white",
                                             "ec": "none", "alpha": 0.8})
        left += vals
    ax.set_xlabel("runs [count]")
    ax.set_ylabel(by.replace("scenario.", ""))
    ax.set_title(f"Outcomes by {by.replace('scenario.', '')}")
    ax.legend(ncol=5, loc="upper center", bbox_to_anchor=(0.5, -0.25 if len(labels) < 4
                                                          else -0.15), frameon=False)
    ax.invert_yaxis()
    fig.tight_layout()
    return fig


def tradeoff_plot(panels: dict[str, pd.DataFrame], x_metric: str, y_metric: str,
                  front_col: str = "pareto") -> Figure:
    """One panel per layout: configurations as points (error bars both ways), Pareto front
    (minimising both) as a step line and filled markers."""
    n = len(panels)
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.9 * nrows), squeeze=False)
    for ax, (name, s) in zip(axes.flat, panels.items(), strict=False):
        xm, ym = s[f"{x_metric}_mean"], s[f"{y_metric}_mean"]
        xe = _yerr(xm, s[f"{x_metric}_ci_lo"], s[f"{x_metric}_ci_hi"])
        ye = _yerr(ym, s[f"{y_metric}_ci_lo"], s[f"{y_metric}_ci_hi"])
        on = s[front_col].to_numpy(bool)
        ax.errorbar(xm[~on], ym[~on], xerr=xe[:, ~on], yerr=ye[:, ~on], fmt="o", mfc="white",
                    color=OKABE_ITO[0], capsize=2, label="dominated configuration")
        ax.errorbar(xm[on], ym[on], xerr=xe[:, on], yerr=ye[:, on], fmt="s", color=OKABE_ITO[1],
                    capsize=2, label="Pareto-optimal configuration")
        if on.any():
            f = s[on].sort_values(f"{x_metric}_mean")
            ax.step(f[f"{x_metric}_mean"], f[f"{y_metric}_mean"], where="post",
                    color=OKABE_ITO[1], linestyle="--", linewidth=1.2, label="Pareto front")
            for _, r in f.iterrows():
                ax.annotate(r["config"], (r[f"{x_metric}_mean"], r[f"{y_metric}_mean"]),
                            textcoords="offset points", xytext=(4, 4), fontsize=6.5)
        ax.set_title(f"layout: {name}")
        ax.set_xlabel(f"mean {metric_label(x_metric)}")
        ax.set_ylabel(f"mean {metric_label(y_metric)}")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    axes[0][0].legend(loc="best", fontsize=7)
    fig.suptitle(f"Trade-off: {metric_label(y_metric).split(' [')[0]} vs "
                 f"{metric_label(x_metric).split(' [')[0]} (both lower = better; "
                 "95 % bootstrap error bars)")
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------- worlds


def draw_world(ax, layout: dict) -> None:
    b = layout.get("bounds")
    if b:
        ax.add_patch(MplRect((b[0], b[1]), b[2] - b[0], b[3] - b[1], fill=False,
                             edgecolor="black", linewidth=1.5))
    kw = {"facecolor": "#BBBBBB", "edgecolor": "black", "linewidth": 0.8, "hatch": "////"}
    for c in layout.get("circles", []):
        ax.add_patch(Circle((c[0], c[1]), c[2], **kw))
    for r in layout.get("rectangles", []):
        cx, cy, w, h = r[:4]
        a = math.radians(r[4] if len(r) > 4 else 0.0)
        ca, sa = math.cos(a), math.sin(a)
        pts = [(cx + ca * dx - sa * dy, cy + sa * dx + ca * dy)
               for dx, dy in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))]
        ax.add_patch(Polygon(pts, closed=True, **kw))
    for w in layout.get("walls", []):
        ax.plot([w[0], w[2]], [w[1], w[3]], color="black", linewidth=3, solid_capstyle="butt")
    for m in layout.get("movers", []):
        r = m.get("radius", 0.3)
        if m.get("kind", "bounce") == "patrol":
            a, bb = m["a"], m["b"]
            ax.plot([a[0], bb[0]], [a[1], bb[1]], color="#CC79A7", linestyle=":", linewidth=1.2)
            f = m.get("phase", 0.0)
            p = (a[0] + f * (bb[0] - a[0]), a[1] + f * (bb[1] - a[1]))
        else:
            p = m["position"]
            v = m["velocity"]
            ax.annotate("", xy=(p[0] + 2 * v[0], p[1] + 2 * v[1]), xytext=p,
                        arrowprops={"arrowstyle": "->", "color": "#CC79A7"})
        ax.add_patch(Circle(p, r, facecolor="none", edgecolor="#CC79A7", linewidth=1.2,
                            linestyle="--"))


def trajectory_plot(layout_name: str, layout: dict, paths: dict[str, list],
                    runs: list[dict], trajs: pd.DataFrame) -> Figure:
    """Panels per waypoint set: world (static obstacles hatched, movers dashed at t = 0 with
    their patrol segment / 2 s velocity arrow), reference path, and each run's trajectory.

    ``runs``: dicts with keys path, run_id, label (legend text), role (best|worst), outcome.
    """
    names = [p for p in paths if any(r["path"] == p for r in runs)]
    ncols = min(len(names), 2) or 1
    nrows = max(1, math.ceil(len(names) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.4 * ncols, 4.4 * nrows), squeeze=False)
    role_style = {"best": (OKABE_ITO[0], "-"), "worst": (OKABE_ITO[1], "--")}
    for ax, pname in zip(axes.flat, names, strict=False):
        draw_world(ax, layout)
        wp = np.asarray(paths[pname], dtype=float)
        ax.plot(wp[:, 0], wp[:, 1], color="black", linestyle=":", marker="o", markersize=4,
                linewidth=1.2, label="reference path")
        ax.plot(wp[0, 0], wp[0, 1], marker="^", color="black", markersize=7, linestyle="none")
        ax.plot(wp[-1, 0], wp[-1, 1], marker="*", color="black", markersize=10,
                linestyle="none")
        for r in (r for r in runs if r["path"] == pname):
            t = trajs[trajs["run_id"] == r["run_id"]].sort_values("step")
            colour, ls = role_style.get(r["role"], (OKABE_ITO[2], "-."))
            if t.empty:
                ax.plot([], [], color=colour, linestyle=ls,
                        label=f"{r['label']} (no trajectory stored)")
                continue
            ax.plot(t["x"], t["y"], color=colour, linestyle=ls, linewidth=1.6,
                    label=f"{r['label']}: {r['outcome']}")
            end = t.iloc[-1]
            ax.plot(end["x"], end["y"], marker="X" if r["outcome"] != "goal" else "o",
                    color=colour, markersize=8, markeredgecolor="black", linestyle="none")
        # zoom to the reference path and the drawn trajectories (within the bounds)
        sel = trajs[trajs["run_id"].isin([r["run_id"] for r in runs if r["path"] == pname])]
        xs = np.concatenate([wp[:, 0], sel["x"].to_numpy(float)])
        ys = np.concatenate([wp[:, 1], sel["y"].to_numpy(float)])
        lo_x, hi_x, lo_y, hi_y = xs.min() - 2, xs.max() + 2, ys.min() - 2, ys.max() + 2
        b = layout.get("bounds")
        if b:
            lo_x, lo_y = max(lo_x, b[0] - 0.3), max(lo_y, b[1] - 0.3)
            hi_x, hi_y = min(hi_x, b[2] + 0.3), min(hi_y, b[3] + 0.3)
        ax.set_xlim(lo_x, hi_x)
        ax.set_ylim(lo_y, hi_y)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(f"waypoint set {pname}")
        ax.legend(loc="lower right", fontsize=6.5, framealpha=0.9)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle(f"Trajectories in layout '{layout_name}': best (solid) and worst (dashed) "
                 "configuration\n(▲ start, ★ goal, ✕ end of a failed run, "
                 "hatched = static obstacle, dashed circle = mover at t = 0)")
    fig.tight_layout()
    return fig
