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
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
from matplotlib.patches import Rectangle as MplRect  # noqa: E402
from matplotlib.transforms import Bbox  # noqa: E402

from purevfh.sim.world import Patrol, parse_layout  # noqa: E402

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
#: Figure widths [in]: a single-panel plot (two fit side by side on the page) and a full-width
#: multi-panel one. At DPI 110 the full width is about the page's content width, so fonts are
#: the same size in every figure.
SINGLE = (5.0, 3.7)
FULL_W = 10.2
NOT_RUN = "#DDDDDD"

plt.rcParams.update({"font.size": 9, "axes.titlesize": 10, "axes.grid": True,
                     "grid.alpha": 0.3, "legend.fontsize": 8, "svg.fonttype": "path"})


def style(i: int) -> dict:
    return {"color": OKABE_ITO[i % len(OKABE_ITO)], "marker": MARKERS[i % len(MARKERS)],
            "linestyle": LINESTYLES[i % len(LINESTYLES)]}


def png_bytes(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight", pad_inches=0.08)
    plt.close(fig)
    return buf.getvalue()


def param_label(p: str) -> str:
    name = short_name(p)
    for suffix, unit in (("_mps", "m/s"), ("_m", "m"), ("_s", "s"), ("_deg", "deg"),
                         ("_radps", "rad/s")):
        if name.endswith(suffix):
            return f"{name[: -len(suffix)]} [{unit}]".replace("_", " ")
    return f"{name} [–]".replace("_", " ")


def _axis_label(p: str) -> str:
    """Units for parameters; scenario columns (layout, waypoint set) are categories."""
    if p.startswith("scenario."):
        return {"scenario.path": "waypoint set", "scenario.layout": "layout"}.get(
            p, p.replace("scenario.", ""))
    return param_label(p) if "." in p else p


def axis_name(p: str) -> str:
    return param_label(p).split(" [")[0] if "." in p else p.replace("scenario.", "")


def _yerr(mean, lo, hi) -> np.ndarray:
    mean, lo, hi = (np.asarray(a, dtype=float) for a in (mean, lo, hi))
    lo = np.where(np.isfinite(lo), lo, mean)
    hi = np.where(np.isfinite(hi), hi, mean)
    return np.vstack([np.maximum(mean - lo, 0), np.maximum(hi - mean, 0)])


def _numeric(s: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(s) and not pd.api.types.is_bool_dtype(s)



def _line_label(line: str, val) -> str:
    """Legend text for one line: ``speed = 0.5 m/s``, ``layout = open``."""
    if isinstance(val, int | float | np.number) and not isinstance(val, bool | np.bool_):
        unit = param_label(line).split(" [")[1].rstrip("]") if "." in line else ""
        return f"{axis_name(line)} = {val:g} {unit}".replace(" –", "").rstrip()
    return f"{axis_name(line)} = {val}"


def _maybe_log(ax, lo: np.ndarray, hi: np.ndarray, ratio: float = 30.0) -> bool:
    """Log y axis when the positive values span more than ``ratio`` (one outlier would
    otherwise flatten every other point onto the axis)."""
    v = np.concatenate([np.ravel(lo), np.ravel(hi)]).astype(float)
    v = v[np.isfinite(v)]
    if v.size and (v > 0).all() and v.max() / v.min() > ratio:
        ax.set_yscale("log")
        return True
    return False


def _draw_lines(ax, summary: pd.DataFrame, x: str, line: str | None, mean: str, lo: str,
                hi: str, scale: float = 1.0, log_ok: bool = False) -> bool:
    """Mean of ``mean`` against x, one line per value of ``line``, 95 % error bars.
    Returns whether the y axis was made logarithmic."""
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
        lbl = "all runs" if line is None else _line_label(line, val)
        ax.errorbar(xv, g[mean] * scale, yerr=_yerr(g[mean], g[lo], g[hi]) * scale, capsize=3,
                    label=lbl, markersize=6, linewidth=1.6, **style(i))
    if numeric and len(xs_all) <= 10:
        ax.set_xticks([float(v) for v in xs_all], [_tick(v) for v in xs_all])
    elif not numeric:
        ax.set_xticks(range(len(xs_all)), [str(v) for v in xs_all])
    ax.set_xlabel(_axis_label(x))
    if log_ok:
        m = summary[mean].to_numpy(float)
        return _maybe_log(ax, np.where(np.isfinite(summary[lo]), summary[lo], m),
                          np.where(np.isfinite(summary[hi]), summary[hi], m))
    return False


def _legend_below(fig: Figure, ax, title: str | None = None) -> None:
    """Legend outside the data, centred below the axes."""
    h, labels = ax.get_legend_handles_labels()
    longest = max((len(t) for t in labels), default=1)
    per_col = 0.065 * longest + 0.7  # approx. width of one legend column [in] at 8 pt
    ncol = int(min(len(labels), 4, max(1, fig.get_figwidth() // per_col)))
    fig.legend(h, labels, loc="outside lower center", ncol=max(ncol, 1), frameon=False,
               title=title)


def effect_plot(summary: pd.DataFrame, x: str, line: str | None, metric: str,
                title: str | None = None) -> Figure:
    """Success rate (metric == "success_rate") or a metric's mean against x, one line per
    value of ``line``, with 95 % error bars; the legend sits below the axes."""
    fig, ax = plt.subplots(figsize=(SINGLE[0], SINGLE[1] + (0.3 if line else 0.0)),
                           layout="constrained")
    by = f" by {axis_name(line)}" if line else ""
    if metric == "success_rate":
        _draw_lines(ax, summary, x, line, "success_rate", "success_ci_lo", "success_ci_hi",
                    scale=100.0)
        ax.set_ylabel("success rate [%]")
        ax.set_ylim(-3, 103)
        title = title or f"Success rate vs {axis_name(x)}{by}"
        note = "error bars: 95 % Wilson interval"
    else:
        log = _draw_lines(ax, summary, x, line, f"{metric}_mean", f"{metric}_ci_lo",
                          f"{metric}_ci_hi", log_ok=True)
        ax.set_ylabel(f"mean {metric_label(metric)}" + (" (log)" if log else ""))
        name = metric_label(metric).split(" [")[0]
        title = title or f"{name[0].upper()}{name[1:]} vs {axis_name(x)}{by}"
        note = "error bars: 95 % bootstrap interval of the mean"
    ax.set_title(f"{title}\n({note})")
    _legend_below(fig, ax)
    return fig


def smoothness_plot(summary: pd.DataFrame, x: str, line: str | None,
                    metrics: Sequence[str]) -> Figure:
    n = max(len(metrics), 1)
    fig, axes = plt.subplots(1, n, figsize=(FULL_W, 3.9), squeeze=False, layout="constrained")
    for ax, m in zip(axes[0], metrics, strict=True):
        log = _draw_lines(ax, summary, x, line, f"{m}_mean", f"{m}_ci_lo", f"{m}_ci_hi",
                          log_ok=True)
        ax.set_ylabel(f"mean {metric_label(m)}" + (" (log)" if log else ""))
        ax.set_title(metric_label(m).split(" [")[0] + (" (log scale)" if log else ""))
    _legend_below(fig, axes[0][0])
    fig.suptitle(f"Smoothness vs {axis_name(x)} (lower is smoother; "
                 "error bars: 95 % bootstrap interval)")
    return fig


def heatmap(summary: pd.DataFrame, row: str, col: str, title: str,
            value: str = "success_rate") -> Figure:
    """Success rate over two parameters, each cell annotated with k/n and the Wilson interval;
    combinations that were not run are grey, hatched and say so."""
    rows = sorted(summary[row].unique(), key=lambda v: (str(type(v)), v))
    cols = sorted(summary[col].unique(), key=lambda v: (str(type(v)), v))
    grid = np.full((len(rows), len(cols)), np.nan)
    text = [["not run" for _ in cols] for _ in rows]
    for _, r in summary.iterrows():
        i, j = rows.index(r[row]), cols.index(r[col])
        grid[i, j] = 100 * r[value]
        if np.isfinite(r[value]):
            text[i][j] = (f"{100 * r[value]:.0f} %\n{int(r['n_success'])}/{int(r['n_completed'])}"
                          f"\n[{100 * r['success_ci_lo']:.0f}, {100 * r['success_ci_hi']:.0f}]")
        else:
            text[i][j] = "no completed\nruns"
    width = SINGLE[0] if len(cols) <= 5 else FULL_W
    fig, ax = plt.subplots(figsize=(width, 0.62 * len(rows) + 1.5), layout="constrained")
    ax.set_facecolor(NOT_RUN)
    im = ax.imshow(grid, cmap="cividis", vmin=0, vmax=100, aspect="auto")
    for i in range(len(rows)):
        for j in range(len(cols)):
            v = grid[i, j]
            if not np.isfinite(v):
                ax.add_patch(MplRect((j - 0.5, i - 0.5), 1, 1, facecolor=NOT_RUN,
                                     edgecolor="#999999", hatch="///", linewidth=0.0))
            ax.text(j, i, text[i][j], ha="center", va="center", fontsize=7.5,
                    color="black" if not np.isfinite(v) or v > 55 else "white",
                    bbox=None if np.isfinite(v) else {"boxstyle": "round,pad=0.15",
                                                      "fc": NOT_RUN, "ec": "none"})
    ax.set_xticks(range(len(cols)), [_tick(v) for v in cols])
    ax.set_yticks(range(len(rows)), [_tick(v) for v in rows])
    ax.set_xlabel(_axis_label(col))
    ax.set_ylabel(_axis_label(row))
    ax.grid(False)
    cb = fig.colorbar(im, ax=ax, shrink=0.9)
    cb.set_label("success rate [%]")
    sub = "cell: rate, goals/completed runs, 95 % Wilson interval [%]"
    if np.isnan(grid).any():
        sub += "; grey = not run"
    ax.set_title(f"{title}\n({sub})")
    return fig


def _tick(v) -> str:
    return f"{v:g}" if isinstance(v, float | np.floating) else str(v)


def outcomes_plot(counts: pd.DataFrame, by: str) -> Figure:
    """Stacked bars of outcomes per group (e.g. per layout)."""
    labels = [str(v) for v in counts[by]]
    fig, ax = plt.subplots(figsize=(SINGLE[0], max(2.4, 0.5 * len(labels) + 1.6)),
                           layout="constrained")
    left = np.zeros(len(labels))
    for o in OUTCOME_ORDER:
        vals = counts[o].to_numpy(dtype=float) if o in counts else np.zeros(len(labels))
        colour, hatch = OUTCOME_STYLE[o]
        ax.barh(labels, vals, left=left, color=colour, hatch=hatch, edgecolor="black",
                linewidth=0.5, label=f"{o} ({int(vals.sum())})")
        for i, v in enumerate(vals):
            if v > 0:
                ax.text(left[i] + v / 2, i, f"{int(v)}", ha="center", va="center", fontsize=8,
                        color="black", bbox={"boxstyle": "round,pad=0.1", "fc": "white",
                                             "ec": "none", "alpha": 0.8})
        left += vals
    ax.set_xlabel("runs [count]")
    ax.set_ylabel(_axis_label(by))
    ax.set_title(f"Outcomes by {_axis_label(by)}")
    ax.invert_yaxis()
    ax.grid(axis="y", visible=False)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=5,
               frameon=False, fontsize=7.5, handlelength=1.5, columnspacing=1.0)
    return fig


def _overlap_area(b: Bbox, boxes: Sequence[Bbox]) -> float:
    return sum(max(0.0, min(b.x1, o.x1) - max(b.x0, o.x0))
               * max(0.0, min(b.y1, o.y1) - max(b.y0, o.y0)) for o in boxes)


def _id_key(t: str) -> tuple:
    """Natural order of ids: C2 before C10."""
    digits = "".join(ch for ch in t if ch.isdigit())
    return (t.rstrip("0123456789"), int(digits) if digits else -1, t)


def _clusters(px: np.ndarray, radius_px: float) -> list[list[int]]:
    """Groups of points each within ``radius_px`` of another of its group (single linkage),
    in order of their first point."""
    root = list(range(len(px)))

    def find(i: int) -> int:
        while root[i] != i:
            root[i] = root[root[i]]
            i = root[i]
        return i

    for i in range(len(px)):
        for j in range(i + 1, len(px)):
            if math.dist(px[i], px[j]) < radius_px:
                root[find(j)] = find(i)
    groups: dict[int, list[int]] = {}
    for i in range(len(px)):
        groups.setdefault(find(i), []).append(i)
    return list(groups.values())


def _wrap_ids(texts: Sequence[str], per_line: int = 6) -> str:
    t = sorted(texts, key=_id_key)
    return "\n".join(", ".join(t[i:i + per_line]) for i in range(0, len(t), per_line))


#: Candidate label distances from the point [pt] (nearest first) and directions per ring.
LABEL_RINGS_PT = (6, 11, 18, 28, 40, 55, 75, 100, 130, 170)
LABEL_DIRECTIONS = 16
LABEL_STYLE = {"fontweight": "bold", "color": "black", "linespacing": 1.1,
               "bbox": {"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none",
                        "alpha": 0.85}}


def label_points(ax, xs: Sequence[float], ys: Sequence[float], texts: Sequence[str],
                 fontsize: float = 8.0, merge_px: float = 11.0, draw: bool = True) -> list:
    """Short labels next to points that never overlap each other. Points whose markers touch
    (closer than ``merge_px`` on screen) share one label listing their ids (a cluster of
    near-identical configurations would otherwise need a label each in the same spot). Each
    label goes to the nearest candidate position (rings of directions around its point) that
    stays in the axes and overlaps no other label and no labelled marker; away from its point
    it gets a leader line. Labels are placed once the layout is final and left out of it
    (``draw=False``: the caller has just drawn the figure)."""
    fig = ax.figure
    if draw:
        fig.canvas.draw()
    rend = fig.canvas.get_renderer()
    px = ax.transData.transform(np.column_stack([xs, ys]).astype(float))
    frame = ax.get_window_extent(rend)
    r = 5.0
    markers = [Bbox([[x - r, y - r], [x + r, y + r]]) for x, y in px]
    pt = fig.dpi / 72.0  # display pixels per point
    placed: list[Bbox] = []
    out = []
    for g in sorted(_clusters(px, merge_px), key=lambda g: (px[g, 0].mean(), px[g, 1].mean())):
        text = _wrap_ids([texts[i] for i in g])
        cx, cy = px[g, 0].mean(), px[g, 1].mean()
        probe = ax.text(0, 0, text, fontsize=fontsize, transform=None, **LABEL_STYLE)
        ext = probe.get_window_extent(rend)
        probe.remove()
        w, h = ext.width + 4 * pt, ext.height + 4 * pt  # with the bbox patch's padding
        best = None
        for ring in LABEL_RINGS_PT:
            for k in range(LABEL_DIRECTIONS):
                ang = math.pi / 4 + 2 * math.pi * k / LABEL_DIRECTIONS
                ox = math.cos(ang) * (ring * pt + w / 2)
                oy = math.sin(ang) * (ring * pt + h / 2)
                box = Bbox([[cx + ox - w / 2, cy + oy - h / 2], [cx + ox + w / 2, cy + oy + h / 2]])
                inside = (box.x0 >= frame.x0 and box.x1 <= frame.x1 and box.y0 >= frame.y0
                          and box.y1 <= frame.y1)
                score = 1e3 * _overlap_area(box, placed) + _overlap_area(box, markers) + (
                    0.0 if inside else 1e9)
                if best is None or score < best[0]:
                    best = (score, box, ox, oy, ring)
                if score == 0:
                    break
            if best[0] == 0:
                break
        _, box, ox, oy, ring = best
        anchor = ax.transData.inverted().transform((cx, cy))
        lead = ring > LABEL_RINGS_PT[1] or len(g) > 1
        a = ax.annotate(text, anchor, textcoords="offset points", xytext=(ox / pt, oy / pt),
                        ha="center", va="center", fontsize=fontsize, **LABEL_STYLE,
                        arrowprops={"arrowstyle": "-", "color": "black", "lw": 0.6,
                                    "shrinkA": 0, "shrinkB": 3} if lead else None)
        a.set_in_layout(False)
        placed.append(box)
        out.append(a)
    return out


def tradeoff_plot(panels: dict[str, pd.DataFrame], x_metric: str, y_metric: str,
                  front_col: str = "pareto", id_col: str = "config_id",
                  eligible_col: str = "eligible", min_success: float | None = None) -> Figure:
    """One full-width panel per layout (stacked): configurations as points (means over their
    successful runs, error bars both ways), the Pareto front among the configurations that
    reach the goal often enough (``eligible_col``; ``min_success`` is stated on the plot) as a
    step line with filled markers, each front point labelled with its short configuration id
    (the report's table of the front gives the parameter values). Configurations below the
    minimum success are grey crosses, outside the ranking; those that never reached the goal
    have no successful run to place and are counted in the panel title. Legend below."""
    n = max(len(panels), 1)
    fig, axes = plt.subplots(n, 1, figsize=(FULL_W, 2.9 * n + 1.1), squeeze=False,
                             layout="constrained")
    pct = f"{100 * min_success:.0f}" if min_success is not None else None
    for ax, (name, s) in zip(axes[:, 0], panels.items(), strict=False):
        xm, ym = s[f"{x_metric}_mean"].to_numpy(float), s[f"{y_metric}_mean"].to_numpy(float)
        xe = _yerr(xm, s[f"{x_metric}_ci_lo"], s[f"{x_metric}_ci_hi"])
        ye = _yerr(ym, s[f"{y_metric}_ci_lo"], s[f"{y_metric}_ci_hi"])
        drawn = np.isfinite(xm) & np.isfinite(ym)
        el = s[eligible_col].to_numpy(bool) if eligible_col in s else drawn
        on = s[front_col].to_numpy(bool) & el
        dom, low = el & ~on, drawn & ~el
        if dom.any():
            ax.errorbar(xm[dom], ym[dom], xerr=xe[:, dom], yerr=ye[:, dom], fmt="o",
                        mfc="white", color=OKABE_ITO[0], capsize=2, elinewidth=0.7, alpha=0.75,
                        markersize=5, label="dominated configuration")
        if low.any():
            ax.plot(xm[low], ym[low], "x", color="#888888", markersize=5, linestyle="none",
                    label=f"success below {pct} % (not ranked)" if pct else "not ranked")
        if on.any():
            ax.errorbar(xm[on], ym[on], xerr=xe[:, on], yerr=ye[:, on], fmt="s",
                        color=OKABE_ITO[1], mec="black", capsize=2, elinewidth=0.9,
                        markersize=6, label="Pareto-optimal configuration (labelled with its id)")
            f = s[on].sort_values(f"{x_metric}_mean")
            ax.step(f[f"{x_metric}_mean"], f[f"{y_metric}_mean"], where="post",
                    color=OKABE_ITO[1], linestyle="--", linewidth=1.2, label="Pareto front")
        log = _maybe_log(ax, (ym - ye[0])[drawn], (ym + ye[1])[drawn])
        never = int((~drawn).sum())
        reach = f"{int(el.sum())} reach the goal in ≥ {pct} % of runs" if pct else \
            f"{int(el.sum())} ranked"
        ax.set_title(f"layout: {name} ({len(s)} configurations; {reach}, {int(on.sum())} on "
                     "the front" + (f"; {never} never reached the goal" if never else "") + ")")
        if not drawn.any():
            ax.text(0.5, 0.5, "no configuration reached the goal in this layout",
                    transform=ax.transAxes, ha="center", va="center")
        ax.set_xlabel(f"mean {metric_label(x_metric)}, successful runs")
        ax.set_ylabel(f"mean {metric_label(y_metric)}" + ("\n(log scale)" if log else ""))
    rule = f"front among configurations with success ≥ {pct} % in the layout; " if pct else ""
    fig.suptitle(f"Trade-off over the runs that reached the goal: "
                 f"{metric_label(y_metric).split(' [')[0]} vs "
                 f"{metric_label(x_metric).split(' [')[0]} per layout\n({rule}both lower = "
                 "better; 95 % bootstrap error bars)")
    handles: dict[str, object] = {}
    for ax in axes[:, 0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    if handles:
        fig.legend(list(handles.values()), list(handles), loc="outside lower center",
                   ncol=min(len(handles), 2), frameon=False)
    fig.canvas.draw()  # the final layout, once for every panel's labels
    for ax, (_, s) in zip(axes[:, 0], panels.items(), strict=False):
        el = s[eligible_col].to_numpy(bool) if eligible_col in s else np.ones(len(s), bool)
        f = s[s[front_col].to_numpy(bool) & el].sort_values(f"{x_metric}_mean")
        if not f.empty:
            ids = f[id_col] if id_col in f else f.get("config", pd.Series([""] * len(f)))
            label_points(ax, f[f"{x_metric}_mean"].to_numpy(float),
                         f[f"{y_metric}_mean"].to_numpy(float), [str(t) for t in ids],
                         draw=False)
    return fig


# --------------------------------------------------------------------------- worlds


def draw_world(ax, layout: dict) -> None:
    if "grid" in layout and "path" in layout["grid"]:  # a resolved occupancy grid
        from purevfh.worlds.occupancy import grid_from_table

        g = grid_from_table(layout["grid"])
        x0, y0, x1, y1 = g.extent
        ax.imshow(np.where(g.occupied, 0.45, 1.0), cmap="gray", vmin=0, vmax=1, origin="lower",
                  extent=(x0, x1, y0, y1), interpolation="nearest", zorder=0)
    b = layout.get("bounds")
    if b:
        ax.add_patch(MplRect((b[0], b[1]), b[2] - b[0], b[3] - b[1], fill=False,
                             edgecolor="black", linewidth=1.5))
    kw = {"facecolor": "#BBBBBB", "edgecolor": "black", "linewidth": 0.8, "hatch": "////"}
    obst = parse_layout(layout)
    for c in obst.circles:
        ax.add_patch(Circle((c[0], c[1]), c[2], gid="obstacle", **kw))
    for r in obst.rects:
        cx, cy, w, h = r.cx, r.cy, r.width, r.height
        a = math.radians(r.angle_deg)
        ca, sa = math.cos(a), math.sin(a)
        pts = [(cx + ca * dx - sa * dy, cy + sa * dx + ca * dy)
               for dx, dy in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))]
        ax.add_patch(Polygon(pts, closed=True, gid="obstacle", **kw))
    for w in obst.walls:
        ax.plot([w[0], w[2]], [w[1], w[3]], color="black", linewidth=3, solid_capstyle="butt")
    for m in (*obst.bounce, *obst.patrol):
        if isinstance(m, Patrol):
            ax.plot([m.ax, m.bx], [m.ay, m.by], color="#CC79A7", linestyle=":", linewidth=1.2)
            p = (m.ax + m.phase * (m.bx - m.ax), m.ay + m.phase * (m.by - m.ay))
        else:
            p = (m.x, m.y)
            ax.annotate("", xy=(p[0] + 2 * m.vx, p[1] + 2 * m.vy), xytext=p,
                        arrowprops={"arrowstyle": "->", "color": "#CC79A7"})
        ax.add_patch(Circle(p, m.radius, facecolor="none", edgecolor="#CC79A7", linewidth=1.2,
                            linestyle="--"))


def _world_extent(layout: dict) -> list[tuple[float, float]]:
    """Corner points of everything drawn by :func:`draw_world` except the bounds."""
    pts = []
    if "grid" in layout and "shape" in layout["grid"]:
        g = layout["grid"]
        ox, oy = g["origin"]
        h, w = g["shape"]
        pts += [(ox, oy), (ox + w * g["resolution_m"], oy + h * g["resolution_m"])]
    obst = parse_layout(layout)
    for c in obst.circles:
        pts += [(c[0] - c[2], c[1] - c[2]), (c[0] + c[2], c[1] + c[2])]
    for r in obst.rects:
        h = math.hypot(r.width, r.height) / 2
        pts += [(r.cx - h, r.cy - h), (r.cx + h, r.cy + h)]
    for w in obst.walls:
        pts += [(w[0], w[1]), (w[2], w[3])]
    ends = [((m.ax, m.ay), (m.bx, m.by), m.radius) for m in obst.patrol]
    ends += [((m.x, m.y), (m.x + 2 * m.vx, m.y + 2 * m.vy), m.radius) for m in obst.bounce]
    for a, b, rr in ends:
        for p in (a, b):
            pts += [(p[0] - rr, p[1] - rr), (p[0] + rr, p[1] + rr)]
    return pts


def _panel_bounds(worlds: Sequence[dict]) -> list[float] | None:
    """The union of the worlds' bounds (None if none has bounds)."""
    bs = [w["bounds"] for w in worlds if w.get("bounds")]
    if not bs:
        return None
    b = np.asarray(bs, float)
    return [b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()]


def trajectory_plot(layout_name: str, panels: list[dict], trajs: pd.DataFrame) -> Figure:
    """One panel per waypoint set and world, all the same size and extent with equal aspect
    (the union of the obstacles, reference paths and drawn trajectories, within the bounds):
    the world (static obstacles hatched, movers dashed at t = 0 with their patrol segment / 2 s
    velocity arrow), the reference path, and the trajectory of each run drawn in it. A run is
    only ever drawn over its own world: runs whose worlds differ (generated obstacles depend on
    the seed and the generator's parameters) get panels of their own. One legend for the
    figure, below the panels; the run labels are short (e.g. ``best configuration (C7)``) and
    the report tabulates what they stand for.

    ``panels``: dicts with ``title``, ``world`` (a resolved layout), ``waypoints`` and ``runs``
    (dicts with run_id, label (legend text), role (best|worst), outcome). ``trajs``: the
    stored trajectory rows (run_id, step, x_m, y_m).
    """
    ncols = min(len(panels), 2) or 1
    nrows = max(1, math.ceil(len(panels) / ncols))
    ids = [r["run_id"] for pn in panels for r in pn["runs"]]
    sel = trajs[trajs["run_id"].isin(ids)] if not trajs.empty else trajs
    xy = [tuple(q) for pn in panels for q in np.asarray(pn["waypoints"], float)]
    for pn in panels:
        xy += _world_extent(pn["world"])
    if not sel.empty:
        xy += list(zip(sel["x_m"].to_numpy(float), sel["y_m"].to_numpy(float), strict=True))
    a = np.asarray(xy, float).reshape(-1, 2)
    lo_x, lo_y = a.min(axis=0) - 1.0
    hi_x, hi_y = a.max(axis=0) + 1.0
    b = _panel_bounds([pn["world"] for pn in panels])
    if b:
        lo_x, lo_y = max(lo_x, b[0] - 0.3), max(lo_y, b[1] - 0.3)
        hi_x, hi_y = min(hi_x, b[2] + 0.3), min(hi_y, b[3] + 0.3)
    pw = (FULL_W - 0.9) / ncols - 0.55
    ph = pw * (hi_y - lo_y) / max(hi_x - lo_x, 1e-9)
    fig, axes = plt.subplots(nrows, ncols, figsize=(FULL_W, nrows * (ph + 0.75) + 1.5),
                             squeeze=False, sharex=True, sharey=True, layout="constrained")
    role_style = {"best": (OKABE_ITO[0], "-"), "worst": (OKABE_ITO[1], "--")}
    handles: dict[str, object] = {}
    for ax, pn in zip(axes.flat, panels, strict=False):
        draw_world(ax, pn["world"])
        wp = np.asarray(pn["waypoints"], dtype=float)
        handles["reference path"], = ax.plot(wp[:, 0], wp[:, 1], color="black", linestyle=":",
                                             marker="o", markersize=4, linewidth=1.2)
        handles["start"], = ax.plot(wp[0, 0], wp[0, 1], marker="^", color="black",
                                    markersize=7, linestyle="none")
        handles["goal"], = ax.plot(wp[-1, 0], wp[-1, 1], marker="*", color="black",
                                   markersize=11, linestyle="none")
        results = []
        for r in pn["runs"]:
            t = trajs[trajs["run_id"] == r["run_id"]].sort_values("step") \
                if not trajs.empty else trajs
            colour, ls = role_style.get(r["role"], (OKABE_ITO[2], "-."))
            if t.empty:
                handles[f"{r['label']} (no trajectory stored)"], = ax.plot(
                    [], [], color=colour, linestyle=ls)
                results.append(f"{r['role']}: no trajectory")
                continue
            handles[r["label"]], = ax.plot(t["x_m"], t["y_m"], color=colour, linestyle=ls,
                                           linewidth=1.8, gid=f"trajectory:{r['run_id']}")
            end = t.iloc[-1]
            failed = r["outcome"] != "goal"
            h, = ax.plot(end["x_m"], end["y_m"], marker="X" if failed else "o", color=colour,
                         markersize=9, markeredgecolor="black", linestyle="none")
            handles["end of a failed run" if failed else "end of a successful run"] = h
            results.append(f"{r['role']}: {r['outcome']}")
        ax.set_xlim(lo_x, hi_x)
        ax.set_ylim(lo_y, hi_y)
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(f"{pn['title']} ({', '.join(results)})")
        ax.tick_params(labelbottom=True, labelleft=True)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    worlds = [pn["world"] for pn in panels]
    if any(w.get("circles") or w.get("rectangles") for w in worlds):
        handles["static obstacle"] = Polygon([(0, 0)], facecolor="#BBBBBB", edgecolor="black",
                                             hatch="////")
    if any(w.get("walls") for w in worlds):
        handles["wall"] = Line2D([], [], color="black", linewidth=3)
    if any(w.get("movers") for w in worlds):
        handles["mover at t = 0"] = Circle((0, 0), 1, facecolor="none", edgecolor="#CC79A7",
                                           linestyle="--")
    order = sorted(handles, key=lambda k: (not k.startswith(("best", "worst")), k))
    fig.legend([handles[k] for k in order], order, loc="outside lower center", ncol=4,
               frameon=False, fontsize=8.5)
    own = len({pn.get("world_key") for pn in panels}) > 1
    fig.suptitle(f"Trajectories in layout '{layout_name}': best (solid) and worst (dashed) "
                 "configuration" + ("\n(each run over its own world: the obstacles differ "
                                    "between runs)" if own else ""))
    return fig


def variants_plot(overall: pd.DataFrame, by_group: pd.DataFrame | None, group: str,
                  metrics: Sequence[str], axis_title: str = "variant") -> Figure:
    """The report's "Algorithms" figure: one row per variant (``variant`` column, default
    first as in ``overall``), success rate and each metric's mean as points with 95 % error
    bars, over all runs and (when ``by_group`` is given) per value of ``group``."""
    labels = [str(v) + (" (default)" if d else "")
              for v, d in zip(overall["variant"], overall["default"], strict=True)]
    pos = {v: i for i, v in enumerate(overall["variant"])}
    sets = [("all runs", overall)]
    if by_group is not None:
        sets += [(f"{group} = {g}", f) for g, f in by_group.groupby(group, sort=True)]
    panels = [("success_rate", "success_ci_lo", "success_ci_hi", 100.0, "success rate [%]")]
    panels += [(f"{m}_mean", f"{m}_ci_lo", f"{m}_ci_hi", 1.0, f"mean {metric_label(m)}")
               for m in metrics]
    height = max(2.6, 0.42 * len(labels) + 1.4)
    fig, axes = plt.subplots(1, len(panels), figsize=(FULL_W, height), sharey=True,
                             squeeze=False, layout="constrained")
    for ax, (mean, lo, hi, scale, xlabel) in zip(axes[0], panels, strict=True):
        for i, (lbl, f) in enumerate(sets):
            off = (i - (len(sets) - 1) / 2) * 0.22
            y = np.array([pos[v] for v in f["variant"]], dtype=float) + off
            st = style(i)
            ax.errorbar(f[mean].to_numpy(float) * scale, y,
                        xerr=_yerr(f[mean], f[lo], f[hi]) * scale, fmt=st["marker"],
                        color=st["color"], capsize=3, markersize=5, label=lbl)
        ax.set_xlabel(xlabel)
        if mean == "success_rate":
            ax.set_xlim(-3, 103)
    axes[0][0].set_yticks(range(len(labels)), labels)
    axes[0][0].set_ylabel(axis_title)
    axes[0][0].invert_yaxis()
    if len(sets) > 1:
        _legend_below(fig, axes[0][0])
    fig.suptitle("Variants: success rate (95 % Wilson) and metric means (95 % bootstrap)")
    return fig
