"""The report's "Tune" section, for experiments written by ``purevfh tune`` (they hold an Optuna
study in ``tune/journal.log``, :mod:`purevfh.study.tune`).

What it shows:

* the study: sampler, trials, batch, seed, objectives, constraints and the search space, and how
  to open it in optuna-dashboard;
* the optimisation history: each objective against the trial number (feasible trials filled,
  trials that break a constraint hollow, failed ones as crosses at the bottom) with the best
  feasible value so far as a step line; table ``tune_trials`` (every trial, its parameters,
  values, runs and goals);
* the best trials (the best feasible one, or the feasible Pareto front for several objectives,
  drawn over the trials in the objectives' plane) with each one's ``purevfh replay`` command;
  table ``tune_best``;
* parameter importances per objective (Optuna's fANOVA and PED-ANOVA evaluators); table
  ``tune_importances``.

The report's other sections break a tune's runs down by the config's own sweep axes only
(:func:`default_by`), not by the tuned parameters (the trials are this section's).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib import pyplot as plt

from purevfh.model.errors import PurevfhError
from purevfh.store.experiment import Experiment
from purevfh.study import tune as tn

from . import aggregate as ag
from . import plots
from .render import fmt

FAILED_MARK = "#999999"


def _legend(fig, ax) -> None:
    """The legend below the axes, as the report's other plots have it."""
    h, labels = ax.get_legend_handles_labels()
    fig.legend(h, labels, loc="outside lower center", ncol=max(1, min(len(labels), 4)),
               frameon=False)


def history_plot(table: pd.DataFrame, names: list[str], directions: list[str]):
    """One panel per objective: the value of every trial against its number and the best
    feasible value so far."""
    n = len(names)
    fig, axes = plt.subplots(1, n, figsize=(plots.SINGLE[0] * min(n, 2), plots.SINGLE[1]),
                             squeeze=False, layout="constrained")
    for i, ax in enumerate(axes[0]):
        col = f"value_{i}"
        done = table[table["state"] == "complete"]
        feas, infeas = done[done["feasible"]], done[~done["feasible"]]
        st = plots.style(0)
        ax.plot(feas["trial"], feas[col], "o", color=st["color"], markersize=4,
                label="feasible trial")
        ax.plot(infeas["trial"], infeas[col], "o", mfc="white", color=st["color"],
                markersize=4, label="breaks a constraint")
        failed = table[table["state"] == "fail"]
        if len(failed):
            lo = np.nanmin(done[col]) if len(done) else 0.0
            ax.plot(failed["trial"], [lo] * len(failed), "x", color=FAILED_MARK,
                    label="failed trial")
        if len(feas):
            s = feas.sort_values("trial")
            run = (s[col].cummax() if directions[i] == "maximize" else s[col].cummin())
            ax.step(s["trial"], run, where="post", color=plots.style(1)["color"],
                    label="best feasible so far")
        ax.set_xlabel("trial")
        ax.set_ylabel(f"{names[i]} ({directions[i]})")
    _legend(fig, axes[0, 0])
    return fig


def front_plot(table: pd.DataFrame, best: pd.DataFrame, names: list[str]):
    """The first two objectives of every complete trial, the feasible Pareto front marked."""
    fig, ax = plt.subplots(figsize=plots.SINGLE, layout="constrained")
    done = table[table["state"] == "complete"]
    feas = done[done["feasible"]]
    c0, c1 = plots.style(0)["color"], plots.style(1)["color"]
    ax.plot(done["value_0"], done["value_1"], "o", mfc="white", color=c0, markersize=4,
            label="trial")
    ax.plot(feas["value_0"], feas["value_1"], "o", color=c0, markersize=4,
            label="feasible trial")
    b = best.sort_values("value_0")
    ax.plot(b["value_0"], b["value_1"], "D-", color=c1, markersize=5, label="Pareto front")
    for _, r in b.iterrows():
        ax.annotate(str(r["trial"]), (r["value_0"], r["value_1"]), textcoords="offset points",
                    xytext=(4, 4), fontsize=7)
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    _legend(fig, ax)
    return fig


def _param_cols(table: pd.DataFrame) -> list[str]:
    return [c for c in table.columns if c.startswith("param.")]


def _display(rows: pd.DataFrame, names: list[str], exp_name: str, replay: bool
             ) -> pd.DataFrame:
    d = pd.DataFrame({"trial": rows["trial"].to_numpy(), "state": rows["state"].to_numpy()})
    for i, n in enumerate(names):
        d[n] = [fmt(v) for v in rows[f"value_{i}"]]
    for c in _param_cols(rows):
        d[c.removeprefix("param.")] = [fmt(v) if isinstance(v, float) else v for v in rows[c]]
    d["goals"] = [f"{a}/{b}" for a, b in zip(rows["reached"], rows["runs"], strict=True)]
    d["feasible"] = rows["feasible"].to_numpy()
    if replay:
        d["replay (first 3 runs)"] = [tn.replay_command(exp_name, r, 3) for r in rows["run_ids"]]
    return d


def default_by(name: str, root, df: pd.DataFrame, man: dict) -> list[str] | None:
    """For a tune, the parameters the report's other sections break the runs down by: the
    config's own sweep axes, not the tuned keys (each trial has its own values, often all
    different floats: a per-value breakdown of them would be a table and a plot per trial).
    None for an experiment without a study (the report's default)."""
    exp = Experiment(name, root)
    if not tn.has_tune(exp):
        return None
    spec = tn.load_spec(exp)
    tuned = set(spec.keys) if spec else {k for k in man.get("axes", {})}
    return [k for k in ag.swept_parameters(df, man.get("axes")) if k not in tuned]


def section(doc, name: str, root, multi: bool = False) -> None:
    """Add the Tune section of experiment ``name`` to the report ``doc`` (a ``build._Doc``);
    nothing when the experiment holds no study."""
    exp = Experiment(name, root)
    if not tn.has_tune(exp):
        return
    p, hp = (f"{name}_", f"{name}: ") if multi else ("", "")
    try:
        table = tn.trials_table(exp)
    except (PurevfhError, ValueError, KeyError) as e:
        doc.add("h2", f"{hp}Tune")
        doc.add("p", f"The study in {tn.journal_path(exp)} cannot be read: {e}")
        return
    spec = tn.load_spec(exp)
    n_obj = len([c for c in table.columns if c.startswith("value_")])
    names = [o.name for o in spec.objectives] if spec else [f"objective {i}"
                                                             for i in range(n_obj)]
    dirs = spec.directions if spec else ["minimize"] * n_obj
    doc.add("h2", f"{hp}Tune")
    runs = len({r for ids in table["run_ids"] for r in ids.split(";") if r}) if len(table) else 0
    text = (f"{len(table)} trials ({int((table['state'] == 'complete').sum())} complete, "
            f"{int((table['state'] == 'fail').sum())} failed) over {runs} distinct runs. ")
    if spec:
        text += (f"Sampler {spec.sampler}, seed {spec.seed} (trial i sampled with seed + i), "
                 f"{spec.batch} trials per batch. Objectives: "
                 + "; ".join(f"{o.name} ({o.direction})" for o in spec.objectives) + ". ")
        if spec.constraints:
            text += "Constraints: " + "; ".join(
                f"{c.name}" + (f" >= {c.min:g}" if c.min is not None else "")
                + (f" <= {c.max:g}" if c.max is not None else "") for c in spec.constraints) + ". "
        text += "Space: " + "; ".join(f"{d.key} {d.describe()}" for d in spec.dims) + ". "
    text += f"Open the study with: optuna-dashboard {tn.journal_path(exp)}"
    doc.add("p", text)
    if not len(table):
        return
    doc.figure(f"{p}tune_history", history_plot(table, names, dirs),
               "Optimisation history: each objective per trial, and the best feasible value "
               "so far")
    doc.table(f"{p}tune_trials", table, _display(table, names, name, False),
              "Every trial of the tune")
    best = tn.best_trials(table, dirs)
    if len(best):
        if n_obj >= 2:
            doc.figure(f"{p}tune_front", front_plot(table, best, names),
                       "The trials in the plane of the first two objectives and the feasible "
                       "Pareto front (numbers: trials)")
        doc.table(f"{p}tune_best", best, _display(best, names, name, True),
                  "Best trials (" + ("the feasible Pareto front" if n_obj >= 2 else
                                     "the best feasible trial") + ") and how to replay them")
    else:
        doc.add("p", "No complete trial satisfies the constraints.")
    imp = tn.importances(exp)
    if len(imp):
        wide = imp.assign(objective=[names[i] for i in imp["objective"]]).pivot_table(
            index="parameter", columns=["objective", "evaluator"], values="importance")
        wide.columns = [f"{o} {e}" for o, e in wide.columns]
        d = wide.reset_index().map(lambda v: fmt(v) if isinstance(v, float) else v)
        doc.table(f"{p}tune_importances", imp, d,
                  "Parameter importances per objective (Optuna's fANOVA and PED-ANOVA "
                  "evaluators; each column sums to 1)")
