"""Assemble a report from one or more experiments: findings -> blocks + tables -> files."""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from purevfh.model.errors import StoreError
from purevfh.store.experiment import Experiment, open_experiment

from . import aggregate as ag
from . import plots
from .algorithms import section as algorithms_section
from .barn import section as barn_section
from .dynamics import section as dynamics_section
from .errors import ReportError
from .output import check_out_dir
from .render import fmt, fmt_ci, paired_cells, write_report
from .robustness import section as robustness_section
from .sensitivity import breakdown as sensitivity_breakdown
from .sensitivity import section as sensitivity_section
from .tune import default_by as tune_by
from .tune import section as tune_section

LOOKAHEAD = "pure_pursuit.lookahead_m"
SPEED = "pure_pursuit.speed_mps"
TRADEOFF_X = "ang_accel_rms_radps2"  # smoothness axis of the trade-off plot
TRADEOFF_Y = "cte_rms_m"


#: ``progress(step, done, total)``: called as each part of the report starts (``done`` parts
#: finished of ``total``) and once more with done == total when the files are written.
Progress = Callable[[str, int, int], None]

#: Parts of one experiment's sections, for the progress count.
SECTIONS = ("overview", "parameter effects", "heat maps", "layouts and waypoint sets",
            "trade-offs", "trajectory overlays")


@dataclass
class _Doc:
    blocks: list[tuple] = field(default_factory=list)
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    root: Path = Path("experiments")
    progress: Progress | None = None
    total: int = 1
    done: int = 0

    def step(self, what: str) -> None:
        """Report progress: ``what`` starts now (the previous step is finished)."""
        if self.progress is not None:
            self.progress(what, min(self.done, self.total), self.total)
        self.done += 1

    def add(self, *block) -> None:
        self.blocks.append(tuple(block))

    def table(self, name: str, raw: pd.DataFrame, display: pd.DataFrame, caption: str) -> None:
        self.tables[name] = raw
        self.add("table", name, display, f"{caption} (tables/{name}.csv)")

    def figure(self, name: str, fig, caption: str) -> None:
        self.add("figure", name, plots.png_bytes(fig), caption)


def load(names: list[str], root: Path) -> tuple[dict[str, pd.DataFrame], dict[str, dict]]:
    dfs, mans = {}, {}
    for n in names:
        e = open_experiment(n, root)
        df = e.read_metrics()
        if df.empty:
            raise StoreError(f"experiment '{n}' has no metrics in {e.metrics_dir}/")
        dfs[n] = ag.normalise(df)
        mans[n] = e.read_manifest()
    return dfs, mans


def _display_summary(s: pd.DataFrame, keys: list[str], metrics: list[str]) -> pd.DataFrame:
    """Readable table: keys, runs, success [95 % Wilson], metric means [95 % bootstrap]."""
    d = pd.DataFrame({ag.short_name(k) if "." in k else k: s[k] for k in keys})
    d["runs"] = s["n_runs"]
    if (s["n_error"] > 0).any():
        d["errors"] = s["n_error"]
    d["goals"] = s["n_success"]
    d["success % [95% CI]"] = [fmt_ci(r.success_rate, r.success_ci_lo, r.success_ci_hi,
                                      pct=True) for r in s.itertuples()]
    for m in metrics:
        d[ag.metric_label(m)] = [fmt_ci(r[f"{m}_mean"], r[f"{m}_ci_lo"], r[f"{m}_ci_hi"])
                                 for _, r in s.iterrows()]
    return d


def _config_display(frame: pd.DataFrame, params: list[str]) -> pd.DataFrame:
    """``config`` id then each parameter under its short name (with unit)."""
    d = pd.DataFrame({"config": frame["config_id"].to_numpy()})
    for sp in params:
        d[plots.param_label(sp)] = frame[sp].to_numpy()
    return d


def _heatmap_pairs(swept: list[str], limit: int = 10) -> list[tuple[str, str]]:
    """Pairs of swept parameters, the natural ones first (lookahead x speed, sectors x
    smoothing window, other pure pursuit x VFH pairs), at most ``limit``."""
    pairs = list(itertools.combinations(swept, 2))
    first = [(LOOKAHEAD, SPEED), ("vfh.sectors", "vfh.smoothing_window")]
    pri = {pr: i for i, pr in enumerate(first)}
    pairs.sort(key=lambda ab: (pri.get(ab, pri.get(ab[::-1], len(first))),))
    return pairs[:limit]


def _primary_axes(swept: list[str]) -> tuple[str | None, str | None]:
    """(lookahead, speed) when swept; speed without lookahead gets its own one-way plots."""
    x = LOOKAHEAD if LOOKAHEAD in swept else None
    line = SPEED if SPEED in swept and x is not None else None
    return x, line


def _prefix(multi: bool, name: str) -> str:
    return f"{name}_" if multi else ""


def _stem(kind: str, params: list[str]) -> str:
    """A file stem named after the parameters it is about: ``by_lookahead_m_speed_mps``."""
    return "_".join([kind, *(ag.short_name(sp) for sp in params)])


@dataclass
class _Study:
    """What every section of one experiment's report reads (computed once)."""

    doc: _Doc
    name: str
    df: pd.DataFrame  # every run, errors included
    done: pd.DataFrame  # runs that completed (no error)
    man: dict
    swept: list[str]
    metrics: list[str]
    p: str  # file-name prefix of this experiment's figures and tables
    hp: str  # heading prefix
    ids: pd.DataFrame  # short configuration ids
    x: str | None  # primary swept axis (lookahead) and the line axis (speed)
    line: str | None
    main_metric: str
    min_success: float


def experiment_sections(doc: _Doc, name: str, df: pd.DataFrame, man: dict, by: list[str] | None,
                        metrics: list[str], multi: bool,
                        min_success: float = ag.MIN_SUCCESS_RATE) -> None:
    """One experiment's sections in order: overview and provenance, effects of the swept
    parameters, algorithms (when a choice parameter is swept), heat maps, layouts and waypoint
    sets, trade-offs and best configurations, trajectory overlays (each its own function below)."""
    swept = by if by is not None else sensitivity_breakdown(
        df, man, ag.swept_parameters(df, man.get("axes")))
    x, line = _primary_axes(swept)
    c = _Study(doc, name, df, df[df["status"] != "error"], man, swept, metrics,
               _prefix(multi, name), f"{name}: " if multi else "", ag.config_ids(df, swept), x,
               line, metrics[0] if metrics else "cte_rms_m", min_success)
    overview_section(c)
    if c.done.empty:
        no_completed_runs_section(c)
        return
    effects_section(c)
    algorithms_section(doc, name, df, man, c.p, c.hp)  # only when a choice axis is swept
    robustness_section(doc, name, df, man, c.p, c.hp)  # localization.*, layout.width_m swept
    dynamics_section(doc, name, df, man, c.p, c.hp)  # movers and a horizon/speed/noise axis
    heatmap_section(c)
    layouts_section(c)
    tradeoffs_and_best_section(c)
    doc.step(f"{name}: {SECTIONS[5]}")
    doc.add("h2", f"{c.hp}Trajectory overlays")
    trajectory_section(doc, name, df, man.get("config", {}) or {}, swept, c.main_metric, c.p,
                       c.ids)


def overview_section(c: _Study) -> None:
    """Outcomes by cause, errors, outcomes per layout and provenance."""
    doc, name, df, done = c.doc, c.name, c.df, c.done
    man, metrics, p, hp = c.man, c.metrics, c.p, c.hp
    doc.step(f"{name}: {SECTIONS[0]}")
    doc.add("h2", f"{hp}Overview")
    n, k = len(done), int(done["success"].sum())
    lo, hi = ag.wilson_interval(k, n)
    counts = ag.outcome_counts(df)
    errs = int((df["status"] == "error").sum())
    wall = float(df["wall_time_s"].sum()) if "wall_time_s" in df else math.nan
    simt = float(done["sim_time_s"].sum()) if "sim_time_s" in done else math.nan
    rate = fmt_ci(k / n if n else math.nan, lo, hi, pct=True)
    doc.add("p", f"{len(df)} runs ({errs} failed with an error, {n} completed); "
                 f"{k} reached the goal: success rate {rate} "
                 "(95 % Wilson interval, over completed runs). "
                 f"Simulated time {fmt(simt)} s, compute wall time {fmt(wall)} s.")
    if k == 0:
        doc.add("note", "No run reached the goal: success rates are 0 and time-to-goal is "
                        "undefined; the other metrics are over the failed runs.")
    if len(df) == 1:
        doc.add("note", "A single run: no intervals can be computed (shown as n<2), and there "
                        "is no parameter effect to show.")
    ov = counts.copy()
    ov.insert(0, "runs", len(df))
    ov["success % [95% CI]"] = fmt_ci(k / n if n else math.nan, lo, hi, pct=True)
    ov["wall time [s]"] = wall
    ov["simulated time [s]"] = simt
    raw = ag.summarize(df, [], metrics).assign(wall_time_s=wall, sim_time_s=simt)
    doc.table(f"{p}overview", raw, ov, "Outcomes by cause")
    if errs:
        e = (df[df["status"] == "error"].groupby("error").size().rename("runs").reset_index()
             .sort_values("runs", ascending=False))
        doc.add("note", f"{errs} runs failed with an error; they are counted as outcome 'error' "
                        "and left out of success rates and metric means.")
        doc.table(f"{p}errors", e, e, "Error messages")
    by_layout = ag.outcome_counts(df, ["scenario.layout"])
    doc.figure(f"{p}outcomes_by_layout", plots.outcomes_plot(by_layout, "scenario.layout"),
               "Outcome of every run per obstacle layout (counts).")
    doc.add("h3", "Provenance")
    git = man.get("git") or {}
    cmd = man.get("command")
    kv = [("experiment", name), ("description", man.get("description", "")),
          ("config", man.get("config_path", "")),
          ("command", " ".join(map(str, cmd)) if isinstance(cmd, list) else (cmd or "")),
          ("purevfh", man.get("purevfh_version", "")),
          ("git commit", f"{git.get('commit')} (dirty: {git.get('dirty')})"),
          ("python / platform", f"{man.get('python', '')} / {man.get('platform', '')}"),
          ("host", man.get("host", "")), ("written at", man.get("written_at", "")),
          ("packages", ", ".join(f"{a} {b}" for a, b in (man.get("packages") or {}).items()))]
    for key in ("started_at", "finished_at", "wall_time_s"):
        if key in man:
            kv.append((key, man[key]))
    if man.get("axes"):
        kv.append(("sweep axes", "; ".join(f"{a} = {v}" for a, v in man["axes"].items())))
    if not man:
        doc.add("note", "No manifest.json: provenance unknown.")
    doc.add("kv", [(a, b) for a, b in kv if b not in ("", None)])



def no_completed_runs_section(c: _Study) -> None:
    """When every run raised: say so and list them with their replay commands."""
    doc, name, df, swept, p = c.doc, c.name, c.df, c.swept, c.p
    doc.add("note", "No completed runs: parameter effects, trade-offs and trajectory "
                    "overlays are skipped.")
    worst = ag.worst_runs(df, name, swept, n=10)
    doc.table(f"{p}worst_runs", worst, worst.drop(columns=["run_id"]),
              "Failed runs; replay each with the command shown")


def effects_section(c: _Study) -> None:
    """Success and metrics against each swept parameter (lookahead x speed first)."""
    doc, name, df, done = c.doc, c.name, c.df, c.done
    swept, metrics, p, hp, ids = c.swept, c.metrics, c.p, c.hp, c.ids
    x, line, main_metric = c.x, c.line, c.main_metric
    doc.step(f"{name}: {SECTIONS[1]}")
    doc.add("h2", f"{hp}Effect of the swept parameters")
    if swept:
        doc.add("p", "Swept parameters: " + ", ".join(
            f"{s} ∈ {{{', '.join(fmt(v) for v in sorted(df[s].unique()))}}}" for s in swept)
            + ". Each point aggregates all waypoint sets, layouts and seeds of that setting.")
        full = int(np.prod([df[sp].nunique() for sp in swept]))
        if len(ids) < full and len(swept) > 1:
            doc.add("note", f"{len(ids)} of the {full} combinations of the swept parameters "
                            "were run (see the table of configurations below). A point of a "
                            "one-parameter plot, or a heat-map cell, pools the configurations "
                            "that share its value(s), and those differ in the other "
                            "parameters: read the differences as indicative, and compare whole "
                            "configurations in the trade-off section.")
    else:
        doc.add("note", "No parameter takes more than one value in this experiment: there are "
                        "no parameter effects to plot.")
    if x is not None:
        s = ag.summarize(done, [x] + ([line] if line else []), metrics)
        keys = [x] + ([line] if line else [])
        doc.table(f"{p}{_stem('by', keys)}", s, _display_summary(s, keys, metrics),
                  "Per lookahead" + (" and speed" if line else ""))
        lead = "one line per speed" if line else "speed is not swept (one line)"
        xs = ag.short_name(x)
        doc.figure(f"{p}success_vs_{xs}", plots.effect_plot(s, x, line, "success_rate"),
                   f"Success rate against lookahead, {lead}; 95 % Wilson intervals.")
        doc.figure(f"{p}{main_metric}_vs_{xs}", plots.effect_plot(s, x, line, main_metric),
                   f"Mean {ag.metric_label(main_metric)} against lookahead, {lead}; 95 % "
                   "bootstrap intervals over runs (seeds, waypoint sets, layouts).")
        sm = [m for m in ag.SMOOTHNESS_METRICS if m in df]
        s2 = ag.summarize(done, keys, sm)
        doc.figure(f"{p}smoothness_vs_{xs}", plots.smoothness_plot(s2, x, line, sm),
                   "Smoothness metrics against lookahead (lower = smoother).")
        if line is None:
            doc.add("note", f"{SPEED} is not swept: one line instead of one per velocity.")
    else:
        doc.add("note", f"{LOOKAHEAD} is not swept: the plots of success rate, tracking error "
                        "and smoothness against lookahead are skipped.")
    for sp in swept:
        if sp in (x, line):
            continue
        s = ag.summarize(done, [sp], metrics)
        doc.table(f"{p}{_stem('by', [sp])}", s, _display_summary(s, [sp], metrics),
                  f"Per {sp}")
        doc.figure(f"{p}success_vs_{ag.short_name(sp)}",
                   plots.effect_plot(s, sp, None, "success_rate"),
                   f"Success rate against {sp}; 95 % Wilson intervals.")
        doc.figure(f"{p}{main_metric}_vs_{ag.short_name(sp)}",
                   plots.effect_plot(s, sp, None, main_metric),
                   f"Mean {ag.metric_label(main_metric)} against {sp}; 95 % bootstrap "
                   "intervals.")


def heatmap_section(c: _Study) -> None:
    """Success rate over each pair of swept parameters (or a note why there is none)."""
    doc, name, done, swept, p = c.doc, c.name, c.done, c.swept, c.p
    doc.step(f"{name}: {SECTIONS[2]}")
    doc.add("h3", "Success over two parameters")
    pairs = _heatmap_pairs(swept)
    if len(pairs) < math.comb(len(swept), 2):
        doc.add("note", f"{len(pairs)} of the {math.comb(len(swept), 2)} parameter pairs are "
                        "shown.")
    for a, b in pairs:
        s = ag.summarize(done, [a, b], [])
        doc.figure(f"{p}heatmap_{ag.short_name(a)}_{ag.short_name(b)}",
                   plots.heatmap(s, b, a, f"Success rate over {plots.axis_name(a)} × "
                                          f"{plots.axis_name(b)}"),
                   f"Success rate for each {a} × {b} combination, pooled over the other "
                   "parameters, layouts, waypoint sets and seeds.")
    if not pairs:
        doc.add("note", "Heat maps need two swept parameters; swept here: "
                        + (", ".join(swept) or "none")
                        + ". (e.g. sweep vfh.sectors and vfh.smoothing_window together.)")


def layouts_section(c: _Study) -> None:
    """Breakdown per obstacle layout and waypoint set."""
    doc, name, done, metrics, p = c.doc, c.name, c.done, c.metrics, c.p
    x = c.x
    doc.step(f"{name}: {SECTIONS[3]}")
    doc.add("h3", "Breakdown per obstacle layout and waypoint set")
    s = ag.summarize(done, ["scenario.layout", "scenario.path"], metrics)
    doc.table(f"{p}by_layout_path", s,
              _display_summary(s, ["scenario.layout", "scenario.path"], metrics),
              "Per layout and waypoint set (all configurations and seeds)")
    doc.figure(f"{p}heatmap_layout_path",
               plots.heatmap(s, "scenario.layout", "scenario.path",
                             "Success rate per layout × waypoint set"),
               "Success rate per obstacle layout and waypoint set, over all configurations.")
    if x is not None and done["scenario.layout"].nunique() > 1:
        s = ag.summarize(done, [x, "scenario.layout"], metrics)
        doc.figure(f"{p}success_vs_{ag.short_name(x)}_by_layout",
                   plots.effect_plot(s, x, "scenario.layout", "success_rate"),
                   "Success rate against lookahead, one line per layout (all speeds).")


def tradeoffs_and_best_section(c: _Study) -> None:
    """Configurations table, the trade-off front, best per layout and the worst runs."""
    doc, name, df, done = c.doc, c.name, c.df, c.done
    swept, metrics, p, hp, ids = c.swept, c.metrics, c.p, c.hp, c.ids
    min_success, main_metric = c.min_success, c.main_metric
    doc.step(f"{name}: {SECTIONS[4]}")
    doc.add("h2", f"{hp}Trade-offs and best configurations")
    tmet = list(dict.fromkeys([TRADEOFF_X, TRADEOFF_Y, *metrics]))
    if swept:
        cs = ag.with_config_ids(ag.summarize(df, swept, tmet), ids, swept)
        cd = _config_display(cs, swept)
        cd["runs"] = cs["n_runs"].to_numpy()
        cd["success % [95% CI]"] = [fmt_ci(r.success_rate, r.success_ci_lo, r.success_ci_hi,
                                           pct=True) for r in cs.itertuples()]
        for m in (TRADEOFF_Y, TRADEOFF_X):
            cd[ag.metric_label(m)] = [fmt_ci(r[f"{m}_mean"], r[f"{m}_ci_lo"], r[f"{m}_ci_hi"])
                                      for _, r in cs.iterrows()]
        doc.add("p", "Each configuration (combination of the swept parameters) has a short id, "
                     "used in the plots and tables below.")
        doc.table(f"{p}configurations", cs, cd,
                  "Configurations (all layouts, waypoint sets and seeds)")
    tradeoff_section(doc, done, swept, ids, p, min_success)
    best = ag.best_per_layout(done, swept, metrics, top=3)
    if not best.empty:
        best = ag.with_config_ids(best, ids, swept)
        best.insert(2, "config", [ag.config_label(r, swept) for _, r in best.iterrows()])
        bd = _display_summary(best, ["scenario.layout", "rank"], metrics[:3])
        bd = pd.concat([bd[["layout", "rank"]], _config_display(best, swept),
                        bd.drop(columns=["layout", "rank"])], axis=1)
        doc.table(f"{p}best_per_layout", best, bd,
                  "Best configurations per layout (highest success rate, then lowest "
                  f"{ag.metric_label(main_metric)})")
    worst = ag.worst_runs(df, name, swept, n=10, metric=main_metric)
    if swept:
        worst.insert(1, "config", ag.with_config_ids(worst, ids, swept)["config_id"])
    # the configuration's parameters are in the table of configurations (and in the CSV)
    drop = ["run_id", "label"] + (swept if "config" in worst else []) + (
        ["error"] if not worst["error"].any() else [])
    wd = worst.drop(columns=[c for c in drop if c in worst])
    wd = wd.rename(columns={c: ag.short_name(c) if c.startswith("scenario.") else
                            ag.metric_label(c) for c in wd.columns
                            if "." in c or c in ag.METRIC_INFO})
    doc.table(f"{p}worst_runs", worst, wd, "Worst runs (errors, collisions, stuck, timeouts, "
                                           f"then largest {main_metric}; parameters of each "
                                           "configuration in the table of configurations); "
                                           "replay each with the "
                                           "command shown")


def tradeoff_section(doc: _Doc, done: pd.DataFrame, swept: list[str], ids: pd.DataFrame, p: str,
                     min_success: float) -> None:
    """The tracking-error / smoothness trade-off per layout: the Pareto front among the
    configurations that reach the goal in at least ``min_success`` of their runs, both
    metrics over their successful runs (see :func:`aggregate.goal_reaching_front`)."""
    panels = {}
    for layout, g in done.groupby("scenario.layout", sort=True):
        cs = ag.with_config_ids(ag.goal_reaching_front(g, swept, TRADEOFF_X, TRADEOFF_Y,
                                                       min_success), ids, swept)
        cs["config"] = [ag.config_label(r, swept) for _, r in cs.iterrows()]
        cs.insert(0, "scenario.layout", layout)
        panels[layout] = cs
    if not panels:
        return
    pct = f"{100 * min_success:.0f} %"
    doc.figure(f"{p}tradeoff_pareto",
               plots.tradeoff_plot(panels, TRADEOFF_X, TRADEOFF_Y, min_success=min_success),
               f"Each point is a configuration: the means of {ag.metric_label(TRADEOFF_Y)} and "
               f"{ag.metric_label(TRADEOFF_X)} over its runs that reached the goal (a run that "
               "stops early has a small tracking error and little angular acceleration, so "
               "failed runs would look best). The Pareto front, minimising both, is taken "
               f"among the configurations that reached the goal in at least {pct} of their "
               "runs in that layout; the others are grey crosses (or, with no successful run, "
               "not drawn). Labels are configuration ids: the table below gives their "
               "parameters.")
    allc = pd.concat(panels.values(), ignore_index=True)
    front = allc[allc["pareto"]].sort_values(["scenario.layout", f"{TRADEOFF_X}_mean"],
                                             kind="stable")
    d = _display_summary(front, ["scenario.layout"], [TRADEOFF_Y, TRADEOFF_X])
    d = d.rename(columns={ag.metric_label(m): f"{ag.metric_label(m)}, successful runs"
                          for m in (TRADEOFF_Y, TRADEOFF_X)})
    d = pd.concat([d[["layout"]].reset_index(drop=True), _config_display(front, swept),
                   d.drop(columns=["layout"]).reset_index(drop=True)], axis=1)
    doc.table(f"{p}pareto_front", allc, d,
              "Pareto-optimal configurations per layout among those reaching the goal in at "
              f"least {pct} of their runs (the labelled points of the trade-off plot)")
    none = [lay for lay, cs in panels.items() if not cs["eligible"].any()]
    if none:
        doc.add("note", f"No configuration reached the goal in at least {pct} of its runs in "
                        f"layout(s) {', '.join(map(str, none))}: no front there.")


def _resolved_runs(exp: Experiment, df: pd.DataFrame, run_ids: list[str]
                   ) -> tuple[dict[str, tuple[dict, list]], str]:
    """Each run's own concrete world (generated obstacles for its seed and generator
    parameters, occupancy grid) and waypoints, rebuilt exactly as the sweep resolved them:
    ``({run_id: (world, waypoints)}, "")``, or ``({}, reason)`` when the runs cannot be
    rebuilt (then the manifest's layouts are drawn as configured)."""
    from purevfh.study.rebuild import specs_from_metrics

    try:
        specs = specs_from_metrics(exp, df[df["run_id"].isin(run_ids)])
    except StoreError as e:
        return {}, str(e)
    return {s.run_id: (s.layout, s.waypoints) for s in specs}, ""


def _world_key(world: dict) -> str:
    return json.dumps(world, sort_keys=True, default=str)


def overlay_panels(runs: list[dict], resolved: dict[str, tuple[dict, list]],
                   raw_world: dict | None, paths: dict) -> list[dict] | None:
    """The panels of one layout's overlay: one per waypoint set and world, holding the runs
    drawn over that world, so no run is drawn over another run's obstacles. None when a run's
    world or waypoints are unknown."""
    panels: dict[tuple[str, str], dict] = {}
    for r in runs:
        world, wps = resolved.get(r["run_id"], (raw_world, paths.get(r["path"])))
        if world is None or not isinstance(wps, list):
            return None
        key = (r["path"], _world_key(world))
        panels.setdefault(key, {"path": r["path"], "world": world, "waypoints": wps,
                                "world_key": key[1], "runs": []})["runs"].append(r)
    worlds_per_path: dict[str, int] = {}
    for path, _ in panels:
        worlds_per_path[path] = worlds_per_path.get(path, 0) + 1
    for (path, _), pn in panels.items():
        pn["title"] = f"waypoint set {path}"
        if worlds_per_path[path] > 1:
            pn["title"] += ", world of " + "; ".join(
                f"{r['role']} {r['config_id']} seed {r['seed']}" for r in pn["runs"])
    return sorted(panels.values(), key=lambda pn: str(pn["path"]))


def trajectory_columns(trajs: pd.DataFrame) -> pd.DataFrame:
    """Stored trajectories with the column names of :data:`purevfh.engine.runner.TRAJ_COLUMNS`
    (experiments written before the names carried units have ``x``, ``y``, ...)."""
    from purevfh.engine.runner import TRAJ_COLUMN_OF

    old = {k: v for k, v in TRAJ_COLUMN_OF.items() if k != v and k in trajs and v not in trajs}
    return trajs.rename(columns=old) if old else trajs


def trajectory_section(doc: _Doc, name: str, df: pd.DataFrame, cfg: dict, swept: list[str],
                       metric: str, p: str, ids: pd.DataFrame | None = None) -> None:
    layouts, paths = cfg.get("layouts") or {}, cfg.get("paths") or {}
    if not layouts or not paths:
        doc.add("note", "The manifest has no layouts or paths: trajectory overlays skipped.")
        return
    done = df[df["status"] != "error"]
    if ids is None:
        ids = ag.config_ids(df, swept)
    chosen = []
    for layout, g in done.groupby("scenario.layout", sort=True):
        ranked = ag.rank_configurations(ag.summarize(g, swept, [metric]), metric)
        roles = [("best", ranked.iloc[0])]
        if len(ranked) > 1:
            roles.append(("worst", ranked.iloc[-1]))
        for role, cfgrow in roles:
            sel = np.ones(len(g), bool)
            for sp in swept:
                sel &= (g[sp] == cfgrow[sp]).to_numpy()
            runs = g[sel]
            cid = ag.with_config_ids(pd.DataFrame([cfgrow]), ids, swept)["config_id"].iloc[0] \
                if swept else "all runs"
            for path, rp in runs.groupby("scenario.path", sort=True):
                if role == "best":
                    r = rp.sort_values("scenario.seed").iloc[0]
                else:  # the worst run of the worst configuration on this path
                    r = ag.worst_runs(rp, name, swept, n=1, metric=metric).iloc[0]
                    r = rp[rp["run_id"] == r["run_id"]].iloc[0]
                chosen.append({"layout": layout, "path": path, "run_id": r["run_id"],
                               "role": role, "outcome": r["outcome"], "config_id": cid,
                               "seed": r["scenario.seed"], "metric": r.get(metric, math.nan),
                               **{sp: cfgrow[sp] for sp in swept},
                               "label": f"{role} configuration ({cid})"})
    trajs = trajectory_columns(Experiment(name, doc.root).read_trajectories(
        [c["run_id"] for c in chosen])) if chosen else pd.DataFrame()
    if trajs.empty:
        doc.add("note", "No trajectories stored for these runs (the experiment was run "
                        "without trajectories): overlays skipped.")
        return
    missing = {c["run_id"] for c in chosen} - set(trajs["run_id"])
    if missing:
        doc.add("note", f"{len(missing)} of the selected runs have no stored trajectory; their "
                        "legend entries say so.")
    doc.add("p", "Best configuration: highest success rate, then lowest "
                 f"{ag.metric_label(metric)} in that layout; its lowest-seed run is drawn. "
                 "Worst configuration: the last in that ranking; its worst run per waypoint "
                 "set is drawn.")
    resolved, why = _resolved_runs(Experiment(name, doc.root), df,
                                   [c["run_id"] for c in chosen])
    for layout in sorted({c["layout"] for c in chosen}):
        runs = [c for c in chosen if c["layout"] == layout]
        raw = layouts.get(layout)
        panels = overlay_panels(runs, resolved, raw, paths)
        if panels is None:
            doc.add("note", f"Layout '{layout}' cannot be rebuilt from the manifest: overlay "
                            "skipped.")
            continue
        if why and isinstance(raw, dict) and ("generate" in raw or "grid" in raw):
            doc.add("note", f"Layout '{layout}' is drawn as configured, without its generated "
                            f"obstacles or grid: the runs cannot be rebuilt ({why}).")
        fig = plots.trajectory_plot(layout, panels, trajs)
        split = len(panels) > len({pn["path"] for pn in panels})
        doc.figure(f"{p}trajectories_{layout}", fig,
                   f"Layout '{layout}': reference paths, obstacles and the trajectories of the "
                   "best (solid) and worst (dashed) configurations, each drawn over its own "
                   "world" + (" (their worlds differ, so they have separate panels)"
                              if split else "") + "; the table below gives their parameters.")
        t = pd.DataFrame(runs)
        td = pd.DataFrame({"waypoint set": t["path"], "role": t["role"]})
        td = pd.concat([td, _config_display(t, swept)], axis=1)
        td["seed"] = t["seed"]
        td["outcome"] = t["outcome"]
        td[ag.metric_label(metric)] = t["metric"]
        td["replay"] = [f"purevfh replay {name} {r}" for r in t["run_id"]]
        doc.table(f"{p}trajectories_{layout}", t.drop(columns=["label"]), td,
                  f"Runs drawn in the '{layout}' overlay")


def comparison_sections(doc: _Doc, dfs: dict[str, pd.DataFrame], mans: dict[str, dict],
                        by: list[str] | None, metrics: list[str]) -> None:
    names = list(dfs)
    doc.add("h2", "Comparison of experiments")
    base = names[0]
    doc.add("p", f"Baseline: {base}. Differences are other − baseline with 95 % intervals. "
                 "Runs of the two experiments that are the same evaluation (same waypoint set, "
                 "layout and seed, and the same values of the parameters both experiments "
                 "share) are compared in pairs: the success rates over the pairs with "
                 "Newcombe's paired score interval, metric means as the mean per-pair "
                 "difference (pairs where both runs have a value) with a bootstrap interval of "
                 "those differences, so what a shared seed does to both runs is not counted as "
                 "noise ('paired' column: yes and the number of pairs). Without such pairs the "
                 "samples are independent: Newcombe's interval for success rates, a bootstrap "
                 "of the difference of means for metrics. A difference 'exceeds the seed "
                 "noise' when its interval excludes 0.")
    # configuration differences: parameters constant within each experiment but not across
    params = sorted(set.intersection(*(set(ag.parameter_columns(d)) for d in dfs.values())))
    diff_rows = []
    for c in params:
        vals = [sorted(map(fmt, dfs[n][c].unique())) for n in names]
        if len({tuple(v) for v in vals}) > 1:
            diff_rows.append({"parameter": c, **{n: ", ".join(v) for n, v in zip(names, vals,
                                                                                    strict=True)}})
    dd = pd.DataFrame(diff_rows) if diff_rows else pd.DataFrame({"parameter": ["(none)"]})
    doc.table("compare_config", dd, dd, "Parameter values that differ between the experiments")
    swept = by if by is not None else sorted(
        set.intersection(*(set(ag.swept_parameters(dfs[n], mans[n].get("axes")))
                           for n in names)), key=lambda s: (s != LOOKAHEAD, s != SPEED, s))
    cm = metrics[:4]
    for title, keys, stem in (("overall", [], "compare_overall"),
                              ("per layout", ["scenario.layout"], "compare_by_layout"),
                              ("per configuration", swept, "compare_by_config")):
        if title == "per configuration" and not swept:
            doc.add("note", "No parameter is swept in all experiments: no per-configuration "
                            "comparison.")
            continue
        c = ag.compare(dfs, keys, cm)
        if c.empty:
            continue
        d = pd.DataFrame({"other": c["other"]})
        for k in keys:
            d[ag.short_name(k) if "." in k else k] = c[k]
        cells = paired_cells(c)
        d["metric"], d[base], d["value"] = cells["measure"], cells["baseline"], cells["other"]
        for k in ("difference [95% CI]", "exceeds seed noise", "paired"):
            d[k] = cells[k]
        doc.table(stem, c, d, f"Comparison {title}")
    # side-by-side plots
    allr = pd.concat([d.assign(experiment=n) for n, d in dfs.items()], ignore_index=True)
    allr = allr[allr["status"] != "error"]
    xs = LOOKAHEAD if LOOKAHEAD in swept else (swept[0] if swept else None)
    if xs is not None:
        s = ag.summarize(allr, [xs, "experiment"], cm[:1])
        doc.figure("compare_success", plots.effect_plot(s, xs, "experiment", "success_rate"),
                   f"Success rate against {xs}, one line per experiment.")
        if cm:
            doc.figure("compare_metric", plots.effect_plot(s, xs, "experiment", cm[0]),
                       f"Mean {ag.metric_label(cm[0])} against {xs}, one line per experiment.")
    else:
        s = ag.summarize(allr, ["scenario.layout", "experiment"], cm[:1])
        doc.figure("compare_success",
                   plots.effect_plot(s, "scenario.layout", "experiment", "success_rate"),
                   "Success rate per layout, one line per experiment.")


def build_report(names: list[str], root: Path | str = "experiments", out: Path | None = None,
                 by: list[str] | None = None, metrics: list[str] | None = None,
                 progress: Progress | None = None,
                 min_success: float = ag.MIN_SUCCESS_RATE) -> dict:
    """Write the report for experiments ``names`` into ``out`` (default
    ``reports/<names>``); return paths and a short summary. ``progress(step, done, total)``
    is told as each part starts (the CLI draws it as a bar). ``min_success``: the share of
    goals a configuration needs to enter the trade-off front."""
    root = Path(root)
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:  # an experiment compared with itself: every difference 0, every pair "paired"
        raise ReportError(f"{', '.join(twice)}: given twice; give each experiment once (two or "
                          "more different ones are compared)")
    if not 0.0 <= min_success <= 1.0:
        raise ReportError(f"min_success: {min_success} is not a share between 0 and 1")
    multi = len(names) > 1
    total_steps = 1 + multi + len(SECTIONS) * len(names) + 1
    if progress is not None:
        progress("loading the experiments", 0, total_steps)
    dfs, mans = load(names, root)
    metrics = list(metrics) if metrics else [m for m in ag.DEFAULT_METRICS
                                             if all(m in d for d in dfs.values())]
    for m in metrics:
        for n, d in dfs.items():
            if m not in d or not pd.api.types.is_numeric_dtype(d[m]):
                raise ReportError(f"--metric {m}: not a numeric metric of experiment '{n}' "
                                  f"(known: {', '.join(ag.DEFAULT_METRICS)}, ...)")
    if by:
        for b in by:
            for n, d in dfs.items():
                if b not in d:
                    raise ReportError(f"--by {b}: no such parameter in experiment '{n}' "
                                      "(use the dotted name, e.g. pure_pursuit.lookahead_m)")
    by = list(by) if by else None
    out = Path(out) if out else Path("reports") / "_vs_".join(names)
    check_out_dir(out)
    doc = _Doc(root=root, progress=progress, total=total_steps, done=1)
    if multi:
        doc.step("comparison of the experiments")
        comparison_sections(doc, dfs, mans, by, metrics)
    for i, n in enumerate(names):
        doc.done = 1 + multi + len(SECTIONS) * i
        own_by = by if by is not None else tune_by(n, root, dfs[n], mans[n])
        experiment_sections(doc, n, dfs[n], mans[n], own_by, metrics, multi, min_success)
        barn_section(doc, n, dfs[n], mans[n], multi)
        tune_section(doc, n, root, multi)
        sensitivity_section(doc, n, dfs[n], mans[n], multi)
    doc.done = total_steps - 1
    doc.step("writing the files")
    doc.add("h2", "Definitions")
    doc.add("p", "Success rate: runs that reached the goal over completed runs (runs that "
                 "failed with an error are excluded and counted separately); 95 % Wilson score "
                 "interval. Metric means: over completed runs with a value (time to goal: "
                 "successful runs only), 95 % percentile bootstrap interval of the mean "
                 f"({ag.BOOTSTRAP_SAMPLES} resamples, fixed seed). Metric definitions: "
                 "purevfh/metrics.py.")
    title = "purevfh report: " + " vs ".join(names)
    paths = write_report(out, title, doc.blocks, doc.tables)
    if progress is not None:
        progress("done", total_steps, total_steps)
    total = sum(len(d) for d in dfs.values())
    ok = sum(int(d["success"].sum()) for d in dfs.values())
    return {**paths, "dir": out, "runs": total, "successes": ok,
            "figures": sum(1 for b in doc.blocks if b[0] == "figure"), "tables": len(doc.tables)}
