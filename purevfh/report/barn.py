"""The report's BARN benchmark section, for experiments whose runs carry ``barn_score``.

What it shows, per mode (``scenario.barn_mode``: path / goal):

* every configuration (combination of the other swept parameters) with its success rate
  (95 % Wilson interval), mean BARN score (95 % bootstrap interval) and failure causes
  (collision / stuck / timeout); the *default configuration* (the config file's own values of
  the swept parameters) and the configuration that scores best (highest mean score, then
  highest success rate) are marked;
* success rate and mean score by **difficulty decile** of the worlds for the default
  configuration (the best one when the default was not run). The difficulty of a world is
  :func:`difficulty_score`: the mean of the percentile ranks, among the experiment's worlds, of
  its five measures (:mod:`purevfh.worlds.barn`), each turned so that higher is harder (less
  distance to the closest obstacle, less visibility, more dispersion, smaller characteristic
  dimension, more tortuosity); decile 1 is the easiest tenth, 10 the hardest;
* how each measure ranks with success (Spearman rank correlation over the worlds);
* the :data:`HARDEST` hardest failures: the failed runs of that configuration on the hardest
  worlds (highest difficulty first), with the ``purevfh replay`` command of each.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from purevfh.model.params import PARAMS
from purevfh.worlds.barn import MEASURES

from . import aggregate as ag
from .render import fmt, fmt_ci

WORLD = "scenario.barn_world"
MODE = "scenario.barn_mode"
SCORE = "barn_score"
#: +1: a larger value is harder; -1: a smaller value is harder.
HARDER = {"closest_obstacle_m": -1, "visibility_m": -1, "dispersion": 1,
          "characteristic_dimension_m": -1, "tortuosity": 1}
DECILES = 10
HARDEST = 20
FAILURES = ("collision", "stuck", "timeout", "error")


def has_barn(df: pd.DataFrame) -> bool:
    """Whether any run of the experiment is a BARN run with a score."""
    return SCORE in df and WORLD in df and bool(df[SCORE].notna().any())


def difficulty_score(df: pd.DataFrame) -> pd.DataFrame:
    """One row per world of ``df``: its measures, ``difficulty`` in (0, 1] (mean oriented
    percentile rank, module docstring) and ``decile`` 1..10 (fewer with fewer than 10 worlds)."""
    cols = [f"barn_{m}" for m in MEASURES]
    w = df.dropna(subset=cols).groupby(WORLD, sort=True)[cols].first()
    if w.empty:
        return w.assign(difficulty=pd.Series(dtype=float), decile=pd.Series(dtype=int))
    ranks = [(HARDER[m] * w[f"barn_{m}"]).rank(pct=True) for m in MEASURES]
    w["difficulty"] = sum(ranks) / len(ranks)
    bins = min(DECILES, len(w))
    order = w["difficulty"].rank(method="first")
    w["decile"] = np.ceil(order * bins / len(w)).astype(int)
    return w


def default_point(man: dict, keys: list[str]) -> dict[str, Any]:
    """The config file's own value of each parameter in ``keys`` (its section's value, else the
    schema default): the default configuration of the sweep."""
    cfg = man.get("config") or {}
    out = {}
    for k in keys:
        section, name = k.split(".", 1)
        table = cfg.get(section) if isinstance(cfg.get(section), dict) else {}
        out[k] = table.get(name, PARAMS[k].default if k in PARAMS else None)
    return out


def _select(df: pd.DataFrame, point: dict[str, Any]) -> pd.Series:
    sel = pd.Series(True, index=df.index)
    for k, v in point.items():
        sel &= df[k] == v
    return sel


def configurations(done: pd.DataFrame, keys: list[str], default: dict[str, Any]
                   ) -> pd.DataFrame:
    """Per mode and configuration: counts, success rate with its interval, mean score with its
    interval, failure causes, ``default`` and ``best`` flags (best: highest mean score, then
    highest success rate, in its mode)."""
    s = ag.summarize(done, [MODE, *keys], [SCORE])
    s["default"] = _select(s, default) if keys else True
    s["best"] = False
    for _, g in s.groupby(MODE, sort=False):
        ranked = g.sort_values([f"{SCORE}_mean", "success_rate"], ascending=False,
                               kind="stable")
        s.loc[ranked.index[0], "best"] = True
    return s


def by_decile(runs: pd.DataFrame, worlds: pd.DataFrame) -> pd.DataFrame:
    """Per mode and difficulty decile: worlds, difficulty range, success rate and mean score
    with their intervals."""
    r = runs.merge(worlds[["difficulty", "decile"]], left_on=WORLD, right_index=True)
    s = ag.summarize(r, [MODE, "decile"], [SCORE])
    span = r.groupby([MODE, "decile"])["difficulty"].agg(["min", "max"]).reset_index()
    n = r.groupby([MODE, "decile"])[WORLD].nunique().rename("worlds").reset_index()
    return s.merge(span, on=[MODE, "decile"]).merge(n, on=[MODE, "decile"])


def rank_correlations(runs: pd.DataFrame, worlds: pd.DataFrame) -> pd.DataFrame:
    """Spearman rank correlation of success with each measure and the difficulty, per mode
    (ranks with ties averaged, then Pearson; NaN when a side is constant)."""
    r = runs.merge(worlds[["difficulty"]], left_on=WORLD, right_index=True)
    rows = []
    for mode, g in r.groupby(MODE, sort=True):
        ok = g["success"].astype(float).rank()
        row = {MODE: mode}
        for c in [*(f"barn_{m}" for m in MEASURES), "difficulty"]:
            v = g[c].rank()
            row[c] = (float(ok.corr(v)) if ok.nunique() > 1 and v.nunique() > 1
                      else math.nan)
        rows.append(row)
    return pd.DataFrame(rows)


def hardest_failures(runs: pd.DataFrame, worlds: pd.DataFrame, experiment: str,
                     n: int = HARDEST) -> pd.DataFrame:
    """The ``n`` failed runs on the hardest worlds (highest difficulty first), with replay
    commands."""
    r = runs[~runs["success"]].merge(worlds[["difficulty", "decile"]], left_on=WORLD,
                                     right_index=True)
    r = r.sort_values(["difficulty", MODE], ascending=[False, True], kind="stable").head(n)
    cols = ["run_id", WORLD, MODE, "difficulty", "decile", "outcome", "sim_time_s",
            "min_clearance_m", "waypoints_reached", "waypoints_total"]
    out = r[[c for c in cols if c in r]].reset_index(drop=True)
    out["replay"] = [f"purevfh replay {experiment} {rid}" for rid in out["run_id"]]
    return out


#: Published results of other navigation stacks on the challenge (mode goal's task), with
#: their source: (planner, worlds x runs, success, metric, source).
BASELINES = (
    ("DWA (move_base)", "50 x 10", 0.88, 0.1693,
     "the-barn-challenge README (commit 9920305, 2022-04-05; unchanged at bf5a226), "
     "report_test.py on worlds 0, 6, ..., 294; clip from 4 t_opt"),
    ("DWA (move_base), res/dwa_out.txt", "50 x 10", 0.85, 0.1580,
     "the-barn-challenge res/dwa_out.txt (3f77441) rescored here with run.py v2022 "
     "(0.1586 under v2024)"),
)


def baselines(doc, prefix: str = "") -> None:
    """The published baselines table (:data:`BASELINES`) and what differs from purevfh."""
    t = pd.DataFrame(BASELINES, columns=["planner", "worlds x runs", "success", "metric",
                                         "source"])
    doc.table(f"{prefix}barn_baselines", t, t,
              "Published BARN Challenge results (Gazebo, the challenge's Jackal)")
    doc.add("p", "These come from the challenge's Gazebo simulation: a dynamic Jackal with "
                 "wheel slip, move_base's costmaps and a simulated ust10 laser at 50 Hz. "
                 "purevfh's runs are kinematic (unicycle with speed and acceleration limits, "
                 "a circle of 0.267 m for the footprint, exact ray casts, 20 Hz), so the "
                 "numbers compare the task, not the simulators; the baselines use 50 worlds "
                 "(every 6th), these runs the worlds listed above.")


def _config_text(row, keys: list[str]) -> str:
    return ag.config_label(row, keys) if keys else "the only configuration"


def _decile_figure(dec: pd.DataFrame, what: str):
    from . import plots

    fig, axes = plots.plt.subplots(1, 2, figsize=(9.0, 3.4))
    for i, (mode, g) in enumerate(dec.groupby(MODE, sort=True)):
        colour = plots.OKABE_ITO[i % len(plots.OKABE_ITO)]
        x = g["decile"].to_numpy()
        for ax, (m, lo, hi, scale) in zip(axes, (
                ("success_rate", "success_ci_lo", "success_ci_hi", 100.0),
                (f"{SCORE}_mean", f"{SCORE}_ci_lo", f"{SCORE}_ci_hi", 1.0)), strict=True):
            y = g[m].to_numpy() * scale
            err = np.abs(np.vstack([y - g[lo].to_numpy() * scale,
                                    g[hi].to_numpy() * scale - y]))
            ax.errorbar(x, y, yerr=np.nan_to_num(err), marker="o", capsize=3, color=colour,
                        label=f"mode {mode}")
    axes[0].set_ylabel("success rate [%]")
    axes[1].set_ylabel("mean BARN score [-]")
    for ax in axes:
        ax.set_xlabel("difficulty decile (1 = easiest)")
        ax.set_xticks(range(1, int(dec["decile"].max()) + 1))
        ax.grid(alpha=0.3)
    axes[0].legend(frameon=False)
    fig.suptitle(f"BARN: success and score by world difficulty ({what})")
    return fig


def _intro(doc, done: pd.DataFrame, wall) -> None:
    """The section's first paragraph: runs, worlds, the challenge's rules, the wall time."""
    doc.add("p", f"{len(done)} BARN runs on {done[WORLD].nunique()} worlds. Success: within "
                 "pure_pursuit.goal_radius_m of the goal without collision before "
                 "sim.max_time_s (the challenge's 1 m and 100 s in configs/barn.toml). Score "
                 "= 1[success] · t_opt / clip(t, lo t_opt, 8 t_opt), t counted from the step "
                 "at which the robot is 0.1 m from its start, t_opt = run.py's reference "
                 "length (start -> A* path -> goal) / 2 m/s, lo = 2 (scenario.barn_rules "
                 "v2024) or 4 (v2022): 0.5 (0.25) at best, 0.125 for a slow success, 0 for a "
                 "failure (purevfh/worlds/barn_course.py; the 'field' geometry clocks from "
                 "t = 0 on the A* path's cells). Mode path follows the world's A* path; mode "
                 "goal follows the straight line to the goal and leaves the way around the "
                 "obstacles to VFH."
                 + (f" The sweep took {fmt(float(wall))} s of wall time." if wall else ""))


def section(doc, name: str, df: pd.DataFrame, man: dict, multi: bool = False) -> None:
    """Add the BARN section of experiment ``name`` to the report ``doc`` (a ``build._Doc``);
    nothing when it has no BARN runs."""
    if not has_barn(df):
        return
    p = f"{name}_" if multi else ""
    hp = f"{name}: " if multi else ""
    df = ag.normalise(df)
    done = df[(df["status"] != "error") & df[SCORE].notna()]
    swept = ag.swept_parameters(df, man.get("axes"))
    keys = [k for k in swept if k != MODE and k in done]
    if MODE not in done:
        done = done.assign(**{MODE: "path"})
    default = default_point(man, keys)
    doc.add("h2", f"{hp}BARN benchmark")
    _intro(doc, done, man.get("wall_time_s"))
    baselines(doc, p)
    # ------------------------------------------------------------ configurations
    cs = configurations(done, keys, default)
    d = pd.DataFrame({"mode": cs[MODE]})
    for k in keys:
        d[ag.short_name(k)] = cs[k]
    d["runs"] = cs["n_completed"]
    d["success % [95% CI]"] = [fmt_ci(r.success_rate, r.success_ci_lo, r.success_ci_hi,
                                      pct=True) for r in cs.itertuples()]
    d["mean score [95% CI]"] = [fmt_ci(r[f"{SCORE}_mean"], r[f"{SCORE}_ci_lo"],
                                       r[f"{SCORE}_ci_hi"]) for _, r in cs.iterrows()]
    for o in FAILURES:
        d[o] = cs[f"n_{o}"]
    d["config"] = [" ".join(w for w, f in (("default", r["default"]), ("best", r["best"]))
                            if f) for _, r in cs.iterrows()]
    doc.table(f"{p}barn_configurations", cs, d,
              "BARN: every configuration per mode, with failure causes (default = the "
              "config file's values, best = highest mean score in its mode)")
    kv = []
    for mode, g in cs.groupby(MODE, sort=True):
        for role in ("default", "best"):
            for _, r in g[g[role]].iterrows():
                fails = ", ".join(f"{int(r[f'n_{o}'])} {o}" for o in FAILURES if r[f"n_{o}"])
                score = fmt_ci(r[f"{SCORE}_mean"], r[f"{SCORE}_ci_lo"], r[f"{SCORE}_ci_hi"])
                rate = fmt_ci(r.success_rate, r.success_ci_lo, r.success_ci_hi, pct=True)
                kv.append((f"mode {mode}, {role} configuration",
                           f"{_config_text(r, keys)}: success {rate}, mean score {score}"
                           + (f"; failures: {fails}" if fails else "")))
    doc.add("kv", kv)
    if keys and not cs["default"].any():
        doc.add("note", "The default configuration (the config file's values: "
                        f"{ag.config_label(default, keys)}) was not run; the sections below "
                        "use the best configuration of each mode.")
    # ------------------------------------------------------------ difficulty
    worlds = difficulty_score(done)
    focus = cs[cs["default"]] if cs["default"].any() else cs[cs["best"]]
    what = "default configuration" if cs["default"].any() else "best configuration"
    runs = pd.concat([done[_select(done, {MODE: r[MODE], **{k: r[k] for k in keys}})]
                      for _, r in focus.iterrows()], ignore_index=True)
    dec = by_decile(runs, worlds)
    dd = pd.DataFrame({"mode": dec[MODE], "decile": dec["decile"], "worlds": dec["worlds"],
                       "difficulty": [f"{a:.2f}-{b:.2f}" for a, b in zip(dec["min"], dec["max"],
                                                                         strict=True)]})
    dd["success % [95% CI]"] = [fmt_ci(r.success_rate, r.success_ci_lo, r.success_ci_hi,
                                       pct=True) for r in dec.itertuples()]
    dd["mean score [95% CI]"] = [fmt_ci(r[f"{SCORE}_mean"], r[f"{SCORE}_ci_lo"],
                                        r[f"{SCORE}_ci_hi"]) for _, r in dec.iterrows()]
    for o in FAILURES[:3]:
        dd[o] = dec[f"n_{o}"]
    doc.add("p", "World difficulty: the mean of the percentile ranks, among this experiment's "
                 "worlds, of the five measures (columns barn_closest_obstacle_m, "
                 "barn_visibility_m, barn_dispersion, barn_characteristic_dimension_m, "
                 "barn_tortuosity), each turned so that higher is harder; deciles of that "
                 f"difficulty, 1 = easiest. Runs of the {what} of each mode.")
    doc.figure(f"{p}barn_by_decile", _decile_figure(dec, what),
               f"Success rate (95 % Wilson intervals) and mean BARN score (95 % bootstrap "
               f"intervals) per difficulty decile, {what} of each mode.")
    doc.table(f"{p}barn_by_decile", dec, dd, f"BARN by difficulty decile ({what})")
    rc = rank_correlations(runs, worlds)
    rd = pd.DataFrame({"mode": rc[MODE]})
    for c in [*(f"barn_{m}" for m in MEASURES), "difficulty"]:
        rd[c] = [fmt(v, 2) for v in rc[c]]
    doc.table(f"{p}barn_rank_correlation", rc, rd,
              f"Spearman rank correlation of success with each measure over the worlds "
              f"({what}; negative = the larger the value, the fewer successes)")
    hf = hardest_failures(runs, worlds, name)
    if hf.empty:
        doc.add("note", f"The {what} fails on no world.")
        return
    hd = hf.drop(columns=["run_id"]).rename(columns={WORLD: "world", MODE: "mode"})
    hd["difficulty"] = [f"{v:.3f}" for v in hd["difficulty"]]
    doc.table(f"{p}barn_hardest_failures", hf, hd,
              f"The {len(hf)} hardest failures ({what}): failed runs on the hardest worlds "
              "first; replay each with the command shown")
