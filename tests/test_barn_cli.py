"""The BARN benchmark through the CLI: a small sweep, its report section, config round trip,
recording, bad values, and experiments written before the BARN parameters existed."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.report import barn as rb
from purevfh.store.experiment import Experiment

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]
BARN_TOML = REPO / "configs" / "barn.toml"
#: Four worlds (the easiest and hardest of the three bundled before, two more) x 2 modes x 2
#: VFH variants = 16 runs of the benchmark config (rules v2024, 1 m/s).
WORLDS = "20,29,171,204"


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("barn")
    r = runner.invoke(app, ["sweep", str(BARN_TOML), "--root", str(root), "--name", "b",
                            "--workers", "1", "--record", "none", "--trajectories", "failed",
                            "--set", f"scenario.barn_world={WORLDS}",
                            "--set", "pure_pursuit.speed_mps=1.0",
                            "--set", "scenario.barn_rules=v2024"])
    assert r.exit_code == 0, r.output
    rep = root / "rep"
    r = runner.invoke(app, ["report", "b", "--root", str(root), "-o", str(rep)])
    assert r.exit_code == 0, r.output
    return root, rep


def test_sweep_stores_the_world_index_score_and_measures(swept):
    root, _ = swept
    df = Experiment("b", root).read_metrics()
    assert len(df) == 16 and sorted(df["scenario.barn_world"].unique()) == [20, 29, 171, 204]
    for c in ("barn_score", "barn_t_opt_s", "barn_dispersion", "barn_tortuosity"):
        assert df[c].notna().all(), c  # undotted: outcomes of the world, not parameters
    # the score is 0 for every failure and in [0.125, 0.5] for every success
    assert (df.loc[~df["success"], "barn_score"] == 0).all()
    assert df.loc[df["success"], "barn_score"].between(0.125, 0.5).all()


def test_report_has_the_barn_section(swept):
    root, rep = swept
    md = (rep / "report.md").read_text()
    assert "## BARN benchmark" in md and "figures/barn_by_decile.png" in md
    cs = pd.read_csv(rep / "tables" / "barn_configurations.csv")
    # 2 modes x 2 VFH variants; the config file's (report, the schema default) is the default
    # of each mode and exactly one configuration per mode is the best
    assert len(cs) == 4 and set(cs["scenario.barn_mode"]) == {"path", "goal"}
    assert cs.groupby("scenario.barn_mode")["best"].sum().tolist() == [1, 1]
    assert cs.loc[cs["default"], "vfh.variant"].tolist() == ["report", "report"]
    assert (cs["n_completed"] == 4).all()
    # the published DWA baseline beside them: the-barn-challenge README's "Avg Metric: 0.1693,
    # Avg Success: 0.8800" (50 worlds x 10 runs)
    base = pd.read_csv(rep / "tables" / "barn_baselines.csv")
    dwa = base[base["planner"] == "DWA (move_base)"].iloc[0]
    assert (dwa["success"], dwa["metric"], dwa["worlds x runs"]) == (0.88, 0.1693, "50 x 10")
    # the world index is where a run was evaluated, not a swept parameter of the generic report
    assert "per scenario.barn_world" not in md.lower()
    dec = pd.read_csv(rep / "tables" / "barn_by_decile.csv")
    assert dec["worlds"].sum() == 8  # 4 worlds per mode, one per decile (4 bins)
    hard = pd.read_csv(rep / "tables" / "barn_hardest_failures.csv")
    df = Experiment("b", root).read_metrics().set_index("run_id")
    assert len(hard) >= 1 and not df.loc[hard["run_id"], "success"].any()
    assert hard["difficulty"].is_monotonic_decreasing
    for _, r in hard.iterrows():
        assert r["replay"] == f"purevfh replay b {r['run_id']}"


def test_barn_run_round_trips_through_config_and_record(swept, tmp_path):
    root, _ = swept
    df = Experiment("b", root).read_metrics()
    rid = df.loc[df["scenario.barn_mode"] == "goal", "run_id"].iloc[0]
    r = runner.invoke(app, ["config", "b", rid, "--root", str(root)])
    assert r.exit_code == 0, r.output
    assert "barn_world = " in r.output and 'barn_mode = "goal"' in r.output
    f = tmp_path / "one.toml"
    f.write_text(r.output)
    r = runner.invoke(app, ["run", str(f), "--root", str(tmp_path / "e"), "--record", "none"])
    assert r.exit_code == 0, r.output
    (again,) = Experiment(f"b-{rid[:8]}", tmp_path / "e").read_metrics()["run_id"]
    assert again == rid  # same world, mode and parameters -> the same run
    r = runner.invoke(app, ["record", "b", rid, "--root", str(root)])
    assert r.exit_code == 0, r.output
    assert (root / "b" / "recordings" / f"{rid}.rrd").exists()


def test_bad_barn_value_on_the_command_line():
    r = runner.invoke(app, ["sweep", str(BARN_TOML), "--dry-run", "--set",
                            "scenario.barn_world=300"])
    assert r.exit_code == 2
    assert r.output.strip().splitlines()[-1].endswith(
        "scenario.barn_world: must be >= -1 and <= 299 (the benchmark's 300 worlds) (got 300)")


def test_experiment_without_the_barn_columns_still_rebuilds(tmp_path):
    # an experiment written before scenario.barn_world/barn_mode existed: no such columns
    cfg = REPO / "configs" / "seed.toml"
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path), "--record", "none",
                            "--set", "scenario.name=one"])
    assert r.exit_code == 0, r.output
    exp = Experiment("seed", tmp_path)
    for part in exp.metrics_dir.glob("*.parquet"):
        d = pd.read_parquet(part)
        d.drop(columns=["scenario.barn_world", "scenario.barn_mode"]).to_parquet(part)
    rid = exp.read_metrics()["run_id"].iloc[0]
    r = runner.invoke(app, ["config", "seed", rid, "--root", str(tmp_path)])
    assert r.exit_code == 0, r.output  # rebuilt with the defaults: the same run id
    # the report reads them with their defaults: not swept, not a BARN experiment
    from purevfh.report import aggregate as ag

    df = exp.read_metrics()
    assert "scenario.barn_mode" not in ag.swept_parameters(ag.normalise(df))
    assert ag.normalise(df)["scenario.barn_world"].eq(-1).all() and not rb.has_barn(df)


def test_deciles_and_best_on_hand_made_runs():
    # three worlds whose five measures all order them the same way: difficulty = 1/3, 2/3, 1
    m = {"closest_obstacle_m": [0.9, 0.6, 0.3], "visibility_m": [2.0, 1.5, 1.0],
         "dispersion": [0.1, 0.5, 1.0], "characteristic_dimension_m": [2.0, 1.5, 1.0],
         "tortuosity": [1.0, 1.2, 1.5]}
    runs = pd.DataFrame({rb.WORLD: [5, 7, 9], **{f"barn_{k}": v for k, v in m.items()}})
    w = rb.difficulty_score(runs)
    assert w["difficulty"].tolist() == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert w["decile"].tolist() == [1, 2, 3]  # fewer worlds than deciles: one bin each
    # best = highest mean score in its mode; default = the config's own value
    done = pd.DataFrame({rb.MODE: ["path"] * 4, "k.x": [1.0, 1.0, 2.0, 2.0],
                         "success": [True, False, True, True],
                         "barn_score": [0.5, 0.0, 0.125, 0.375],
                         "outcome": ["goal", "collision", "goal", "goal"], "status": "ok"})
    cs = rb.configurations(done, ["k.x"], {"k.x": 1.0})
    assert cs["k.x"].tolist() == [1.0, 2.0] and cs["default"].tolist() == [True, False]
    assert cs["best"].tolist() == [False, True]  # both mean 0.25: the higher success rate wins
    assert cs["n_collision"].tolist() == [1, 0]
