"""``purevfh tune`` (issue 29): the [tune] table's refusals, the aggregation of a trial's runs,
the best trials, and small tunes end to end (store, determinism, resume after SIGKILL, Dask,
report)."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import ConfigError
from purevfh.store.experiment import Experiment
from purevfh.study import config
from purevfh.study import tune as tn
from purevfh.study.tune_space import Aggregate, parse_tune
from tests.conftest import SWEEP, config_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]

#: A small tune: lookahead in [0.5, 1.5] and the layout's two worlds x 2 seeds per trial
#: (4 runs, SWEEP of conftest without its lookahead axis, 15 s: the 5 m path takes ~10 s at
#: 0.5 m/s), 2 trials per batch.
TUNE = {
    "sampler": "tpe", "trials": 6, "batch": 2, "seed": 3, "startup": 2,
    "objectives": [{"metric": "success"},
                   {"metric": "cte_mean_m", "aggregate": "mean_success",
                    "direction": "minimize"}],
    "constraints": [{"metric": "success", "min": 0.5}],
    "space": {"pure_pursuit.lookahead_m": {"low": 0.5, "high": 1.5},
              "vfh.sectors": {"choices": [90, 180]}},
}
RUNS_PER_TRIAL = 4  # 2 layouts x 2 seeds


def _cfg(tmp_path: Path, name: str = "tn", **tune) -> Path:
    sweep = {"scenario.layout": ["box", "pillar"], "seeds": 2}
    base = {**{k: v for k, v in SWEEP.items() if k != "sweep"}, "sim": {"max_time_s": 15.0}}
    return config_toml(tmp_path, name, base=base, sweep=sweep,
                       tune={**TUNE, **tune}).path


def _tune(cfg: Path, root: Path, *args):
    return runner.invoke(app, ["tune", str(cfg), "--root", str(root), "--trajectories", "none",
                               *args])


def _one_line_error(r, needle: str) -> str:
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert needle in lines[0], r.output
    return lines[0]


def _trials(root: Path, name: str = "tn") -> pd.DataFrame:
    t = tn.trials_table(Experiment(name, root))
    return t.drop(columns=["error"]).sort_values("trial").reset_index(drop=True)


# --- the [tune] table ------------------------------------------------------------------------


@pytest.mark.parametrize("tune, needle", [
    ({"sampel": "tpe"}, "unknown key tune.sampel (did you mean sampler?)"),
    ({"sampler": "tpee"}, "tune.sampler: unknown sampler 'tpee' (did you mean tpe?)"),
    ({"space": {"pure_pursuit.lookahed_m": {"low": 0.5, "high": 1.0}}},
     "unknown parameter pure_pursuit.lookahed_m (did you mean pure_pursuit.lookahead_m?)"),
    ({"space": {"pure_pursuit.lookahead_m": {"low": -1.0, "high": 1.0}}},
     "tune.space.pure_pursuit.lookahead_m"),
    ({"space": {"pure_pursuit.lookahead_m": {"low": 1.0, "high": 0.5}}}, "need low < high"),
    ({"space": {"vfh.variant": {"choices": ["report", "vfh_pluss"]}}},
     "tune.space.vfh.variant.choices"),
    ({"space": {"vfh.sectors": {"low": 90.5, "high": 180}}}, "integer parameter"),
    ({"space": {"scenario.layout": {"choices": ["box"]}}}, "is a [sweep] axis"),
    ({"objectives": []}, "tune.objectives: give at least one objective"),
    ({"objectives": [{"metric": "success", "direction": "up"}]},
     "tune.objectives[0].direction: expected maximize or minimize"),
    ({"objectives": [{"metric": "success", "aggregate": "avg"}]}, "unknown aggregate 'avg'"),
    ({"objectives": [{"metric": "sucess"}]},
     "tune.objectives[0].metric: unknown metric sucess (did you mean success?)"),
    ({"constraints": [{"metric": "success"}]}, "a constraint needs min or max"),
    ({"sampler": "cmaes"}, "cmaes optimises one objective"),
    ({"population": 4}, "tune.population: only for sampler = \"nsga2\""),
    ({"batch": 0}, "tune.batch: expected an integer in [1, 100000]"),
])
def test_bad_tune_tables_are_refused_in_one_line_naming_the_key(tmp_path, tune, needle):
    r = _tune(_cfg(tmp_path, **tune), tmp_path / "e")
    _one_line_error(r, needle)
    assert not (tmp_path / "e").exists()  # refused before anything is written


def test_a_config_without_tune_is_refused(tmp_path):
    cfg = config_toml(tmp_path, "plain", base=SWEEP).path
    _one_line_error(_tune(cfg, tmp_path / "e"), "the config has no [tune] table")


def test_the_space_becomes_optuna_distributions():
    from optuna.distributions import (
        CategoricalDistribution,
        FloatDistribution,
        IntDistribution,
    )

    spec = parse_tune({**TUNE, "space": {
        "pure_pursuit.lookahead_m": {"low": 0.5, "high": 2.0, "log": True},
        "vfh.s_max": {"low": 4, "high": 12, "step": 2},
        "vfh.variant": {"choices": ["report", "vfh_plus"]}}}, set())
    d = spec.distributions()
    assert d["pure_pursuit.lookahead_m"] == FloatDistribution(0.5, 2.0, log=True)
    assert d["vfh.s_max"] == IntDistribution(4, 12, step=2)  # an int key gives integers
    assert d["vfh.variant"] == CategoricalDistribution(["report", "vfh_plus"])
    assert spec.directions == ["maximize", "minimize"]


# --- a trial's values --------------------------------------------------------------------------


def test_objectives_aggregate_a_trials_runs():
    rows = pd.DataFrame({"status": ["ok"] * 4, "success": [True, True, False, True],
                         "cte_mean_m": [0.1, 0.2, 5.0, 0.3]})
    # hand-computed: 3 of 4 reached the goal; mean over them (0.1 + 0.2 + 0.3) / 3 = 0.2
    assert tn.aggregate(rows, "success", "mean") == 0.75
    assert tn.aggregate(rows, "cte_mean_m", "mean_success") == pytest.approx(0.2)
    assert tn.aggregate(rows, "cte_mean_m", "mean") == pytest.approx(5.6 / 4)
    assert tn.aggregate(rows, "cte_mean_m", "max") == 5.0
    assert tn.aggregate(rows, "cte_mean_m", "median") == pytest.approx(0.25)
    spec = parse_tune(TUNE, set())
    ev = tn.evaluate(spec, rows)
    assert ev.values == [0.75, pytest.approx(0.2)] and ev.reached == 3
    assert ev.constraints == [pytest.approx(-0.25)]  # 0.5 - 0.75: satisfied by 0.25
    none = rows.assign(success=False)
    assert tn.evaluate(spec, none).values is None  # no successful run: the trial fails
    assert math.isnan(tn.aggregate(none, "cte_mean_m", "mean_success"))
    err = rows.assign(status=["ok", "error", "ok", "ok"])
    assert "1 runs raised" in tn.evaluate(spec, err).error


def test_constraint_violation_follows_optunas_sign():
    c = Aggregate("success", min=0.9)
    assert c.violation(1.0) == pytest.approx(-0.1) and c.violation(0.8) == pytest.approx(0.1)
    assert Aggregate("cte_mean_m", max=0.2).violation(0.5) == pytest.approx(0.3)
    assert c.violation(math.nan) == 1.0


def test_best_trials_are_the_feasible_pareto_front():
    t = pd.DataFrame({"trial": [0, 1, 2, 3, 4], "state": ["complete"] * 4 + ["fail"],
                      "feasible": [True, True, True, False, True],
                      "value_0": [1.0, 0.9, 1.0, 1.0, math.nan],
                      "value_1": [0.3, 0.1, 0.5, 0.01, math.nan]})
    # maximise value_0, minimise value_1: 2 is dominated by 0; 3 is infeasible; 4 failed
    front = tn.best_trials(t, ["maximize", "minimize"])
    assert front["trial"].tolist() == [0, 1]  # best first in the first objective
    one = tn.best_trials(t[["trial", "state", "feasible", "value_1"]].rename(
        columns={"value_1": "value_0"}), ["minimize"])
    assert one["trial"].tolist() == [1]


# --- end to end ------------------------------------------------------------------------------


def test_a_tune_stores_its_runs_and_a_second_call_adds_nothing(tmp_path):
    cfg = _cfg(tmp_path)
    r = _tune(cfg, tmp_path / "e", "--workers", "1")
    assert r.exit_code == 0, r.output
    assert "tn: 6 trials (6 told now, 0 resumed, 0 failed)" in r.output
    assert "purevfh replay tn " in r.output
    t = _trials(tmp_path / "e")
    assert t["trial"].tolist() == list(range(6)) and set(t["state"]) == {"complete"}
    assert (t["runs"] == RUNS_PER_TRIAL).all()
    exp = Experiment("tn", tmp_path / "e")
    stored = set(exp.read_metrics()["run_id"])
    trial_runs = {r for ids in t["run_ids"] for r in ids.split(";")}
    assert stored == trial_runs  # every trial's runs, each once, under its content-hash id
    man = exp.read_manifest()
    assert "tune" not in man["config"]  # the runs' config: run ids of the runs alone
    assert {i["kind"] for i in man["invocations"]} == {"tune"}
    # a trial's values are the aggregates of its stored runs
    m = exp.read_metrics().set_index("run_id")
    row = t.iloc[0]
    runs = m.loc[row["run_ids"].split(";")]
    assert row["value_0"] == pytest.approx(runs["success"].mean())
    r = _tune(cfg, tmp_path / "e")
    assert r.exit_code == 0 and "6 trials (0 told now" in r.output and "0 runs done" in r.output
    r = runner.invoke(app, ["show", "tn", "--root", str(tmp_path / "e"), "--top", "2",
                            "--by", "cte_mean_m"])
    assert r.exit_code == 0, r.output


def test_trials_are_the_same_however_the_tune_is_split_and_on_dask(tmp_path):
    # trial i is sampled with seed + i on the history of the batches before its own: stopping
    # after 1 batch and going on gives the trials of one straight tune, and so does Dask
    cfg = _cfg(tmp_path, trials=4)
    assert _tune(cfg, tmp_path / "a", "--workers", "1").exit_code == 0
    assert _tune(cfg, tmp_path / "b", "--workers", "1", "--trials", "2").exit_code == 0
    assert len(_trials(tmp_path / "b")) == 2
    r = _tune(cfg, tmp_path / "b", "--workers", "1")
    assert r.exit_code == 0 and "4 trials (2 told now" in r.output
    pd.testing.assert_frame_equal(_trials(tmp_path / "a"), _trials(tmp_path / "b"))
    r = _tune(cfg, tmp_path / "d", "--workers", "2", "--executor", "dask")
    assert r.exit_code == 0, r.output
    pd.testing.assert_frame_equal(_trials(tmp_path / "a"), _trials(tmp_path / "d"))


def test_resuming_with_another_space_is_refused(tmp_path):
    assert _tune(_cfg(tmp_path), tmp_path / "e", "--trials", "2", "--workers", "1"
                 ).exit_code == 0
    cfg = _cfg(tmp_path, space={"pure_pursuit.lookahead_m": {"low": 0.5, "high": 2.0}})
    _one_line_error(_tune(cfg, tmp_path / "e"), "holds a tune with another tune.space")


def test_a_killed_tune_resumes_with_no_trial_lost_or_run_twice(tmp_path):
    cfg = _cfg(tmp_path, trials=8)
    root = tmp_path / "k"
    exp = Experiment("tn", root)
    cmd = [sys.executable, "-m", "purevfh.cli", "tune", str(cfg), "--root", str(root),
           "--workers", "1", "--engine", "numpy", "--trajectories", "none"]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(cmd, env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    running = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            # kill once a batch after the first is asked (its trials running) with runs stored
            if tn.has_tune(exp) and exp.parts("metrics"):
                trials = tn.trials_table(exp)
                running = trials[trials["state"] == "running"]
                if len(running) and (trials["state"] == "complete").any():
                    os.kill(proc.pid, signal.SIGKILL)
                    break
            time.sleep(0.01)
    finally:
        proc.wait(timeout=30)
    assert len(running), "the tune ended before it could be killed mid-batch"
    # the journal as the killed process left it (the batch may have been told, or more trials
    # asked, between the poll above and the kill): what the resume must pick up, no more, no
    # less; the states a kill inside an ask leaves are made on purpose in the test below
    trials = tn.trials_table(exp)
    running = trials[trials["state"] == "running"]
    before = exp.read_metrics().set_index("run_id")["written_ns"]
    r = _tune(cfg, root, "--workers", "1")
    assert r.exit_code == 0, r.output
    # (the summary is one console line, which Rich wraps at the terminal's width: any spaces)
    summary = " ".join(r.output.split())
    assert f"{len(running)} resumed," in summary, (len(running), summary)
    t = _trials(root)
    assert t["trial"].tolist() == list(range(8)) and set(t["state"]) == {"complete"}
    after = exp.read_metrics().set_index("run_id")["written_ns"]
    assert after.index.is_unique
    assert (after.loc[before.index] == before).all()  # no stored run was simulated again
    assert _tune(_cfg(tmp_path, trials=8), tmp_path / "straight", "--workers", "1"
                 ).exit_code == 0
    pd.testing.assert_frame_equal(t, _trials(tmp_path / "straight"))  # the same trials


def test_the_report_of_a_tune_has_history_front_and_importances(tmp_path):
    cfg = _cfg(tmp_path)
    assert _tune(cfg, tmp_path / "e", "--workers", "1").exit_code == 0
    out = tmp_path / "rep"
    r = runner.invoke(app, ["report", "tn", "--root", str(tmp_path / "e"), "-o", str(out)])
    assert r.exit_code == 0, r.output
    md = (out / "report.md").read_text()
    assert "## Tune" in md and "optuna-dashboard" in md and "purevfh replay tn " in md
    for name in ("tune_trials", "tune_best", "tune_importances"):
        assert (out / "tables" / f"{name}.csv").exists(), name
    assert (out / "figures" / "tune_history.png").exists()
    assert (out / "figures" / "tune_front.png").exists()
    trials = pd.read_csv(out / "tables" / "tune_trials.csv")
    assert len(trials) == 6
    imp = pd.read_csv(out / "tables" / "tune_importances.csv")
    # each evaluator's importances of one objective sum to 1 (Optuna normalises them)
    sums = imp.groupby(["objective", "evaluator"])["importance"].sum()
    assert sums.to_numpy() == pytest.approx(1.0)


def test_config_loads_with_a_tune_table_and_sweep_ignores_it(tmp_path):
    cfg = config.load(_cfg(tmp_path))
    run_cfg, spec = tn.load_tune(cfg)
    assert "tune" in cfg.raw and "tune" not in run_cfg.raw
    assert spec.keys == ["pure_pursuit.lookahead_m", "vfh.sectors"]
    with pytest.raises(ConfigError, match="tune.trials"):
        tn.load_tune(cfg, {"trials": 0})


@pytest.mark.parametrize("left", ["waiting", "running without values"])
def test_a_tune_killed_in_the_middle_of_an_ask_resumes_with_the_same_trials(tmp_path, left):
    # the two states a SIGKILL inside _ask_batch can leave, made on purpose: the trial's values
    # are written (enqueue_trial, one journal record) but the trial was not asked, or was asked
    # and killed before its values were set on it. The resume must give trial 6 the values the
    # uninterrupted tune gives it, lose no trial and run it once.
    cfg = _cfg(tmp_path, trials=8)
    assert _tune(cfg, tmp_path / "straight", "--workers", "1").exit_code == 0
    root = tmp_path / "k"
    assert _tune(cfg, root, "--workers", "1", "--trials", "6").exit_code == 0
    exp = Experiment("tn", root)
    spec = tn.load_tune(config.load(cfg))[1]
    study = tn.open_study(exp, spec)
    feasible = (lambda trial: [0.0]) if spec.constraints else None  # TPE only asks it is there
    study.enqueue_trial(tn._sample(study, spec, spec.distributions(), 6, feasible))
    if left == "running without values":
        study.ask()  # a RUNNING trial 6 with no values set
    r = _tune(cfg, root, "--workers", "1", "--trials", "8")
    assert r.exit_code == 0, r.output
    pd.testing.assert_frame_equal(_trials(root), _trials(tmp_path / "straight"))
