"""The report's "Moving obstacles" section (purevfh.report.dynamics, issue 27): a small sweep of
vfh.prediction x vfh.predict_horizon_s among seeded movers (configs/dynamic_bench.toml's mover
mixes on a short path) through `purevfh sweep` and `purevfh report` (CliRunner); the CSV's
counts checked against the stored metrics, the intervals against Wilson's formula."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.report import aggregate as ag
from purevfh.report import dynamics
from purevfh.store.experiment import Experiment

from .conftest import LINE, config_toml

runner = CliRunner()

#: configs/dynamic_bench.toml's movers (0.2-0.8 m/s, radius 0.3 m, timed to meet a 0.5 m/s
#: robot) on LINE's 8 m path, met between 2 and 6 m along it: two crossers, and one crosser with
#: a head-on and an overtaking mover.
MOVERS = {"kind": "movers", "speed_mps": [0.2, 0.8], "radius_m": 0.3, "meet_at_m": [2, 6],
          "robot_speed_mps": 0.5, "time_offset_s": [-2, 2], "span_m": 3.0}
LAYOUTS = {"cross2": {"bounds": [-6, -4, 16, 8], "generate": {**MOVERS, "crossers": 2}},
           "along": {"bounds": [-6, -4, 16, 8],
                     "generate": {**MOVERS, "crossers": 1, "head_on": 1, "overtaking": 1}}}
#: 2 layouts x 2 modes x 2 horizons x 3 seeds = 24 runs of at most 30 s (the path alone takes
#: 16 s at 0.5 m/s).
SWEEP = {"scenario.layout": ["cross2", "along"], "seeds": 3,
         "vfh.prediction": ["none", "swept"], "vfh.predict_horizon_s": [2.0, 4.0]}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("dyn")
    cfg = config_toml(root, "dyn", layouts=LAYOUTS, scenario={"path": "p", "layout": "cross2"},
                      sim={**LINE["sim"], "max_time_s": 30.0}, sweep=SWEEP)
    r = runner.invoke(app, ["sweep", str(cfg.path), "--root", str(root), "--workers", "1",
                            "--record", "none", "--trajectories", "none"])
    assert r.exit_code == 0, r.output
    rep = root / "rep"
    r = runner.invoke(app, ["report", "dyn", "--root", str(root), "-o", str(rep)])
    assert r.exit_code == 0, r.output
    return Experiment("dyn", root).read_metrics(), rep


def test_section_counts_equal_the_metrics(swept):
    df, rep = swept
    md = (rep / "report.md").read_text()
    assert "## Moving obstacles" in md and "figures/dynamics_predict_horizon_s.png" in md
    assert (rep / "figures" / "dynamics_predict_horizon_s.png").stat().st_size > 0
    t = pd.read_csv(rep / "tables" / "dynamics_predict_horizon_s.csv")
    # per layout: none once (no horizon), swept at each horizon = 3 rows
    assert len(t) == 2 * 3
    assert t[t["vfh.prediction"] == "none"]["vfh.predict_horizon_s"].isna().all()
    done = df[df["status"] != "error"]
    for r in t.itertuples():
        g = done[(done["scenario.layout"] == r._1) & (done["vfh.prediction"] == r._2)]
        if r._2 != "none":
            g = g[g["vfh.predict_horizon_s"] == r._3]
        # every seed draws its own movers: each run is its own sample, so counts are run counts
        assert (r.runs, r.samples) == (len(g), len(g)) == (r.runs, 6 if r._2 == "none" else 3)
        assert r.collisions == int(g["mover_collision"].astype(bool).sum())
        assert r.goals == int(g["success"].astype(bool).sum())
        assert (r.collision_lo, r.collision_hi) == pytest.approx(
            ag.wilson_interval(r.collisions, r.samples))
        ttc = g["min_ttc_movers_s"].to_numpy(float)
        assert r.ttc_runs == int(np.isfinite(ttc).sum())
        if r.ttc_runs:
            assert r.ttc_mean_s == pytest.approx(np.nanmean(ttc))
    # the sweep is not vacuous: some run met a mover on a collision course
    assert t["ttc_runs"].sum() > 0


def test_wilson_interval_of_three_in_ten():
    # Wilson score interval, z = 1.96: (0.3 + 0.192 -+ 1.96 sqrt(0.021 + 0.0096)) / 1.384
    # = [0.108, 0.603] (Newcombe 1998, Stat. Med. 17:857, method 3)
    lo, hi = ag.wilson_interval(3, 10)
    assert (lo, hi) == pytest.approx((0.108, 0.603), abs=5e-4)
    # and the table's rate uses it: 3 mover collisions in 10 runs of one mode
    df = pd.DataFrame({"scenario.layout": "x", "vfh.prediction": "vo", "scenario.seed": range(10),
                       "vfh.predict_horizon_s": 3.0, "mover_collision": [True] * 3 + [False] * 7,
                       "success": [False] * 3 + [True] * 7, "status": "ok",
                       "min_ttc_movers_s": [0.0] * 3 + [np.nan] * 7})
    r = dynamics.dynamics_table(df, dynamics.HORIZON).iloc[0]
    assert (r["collisions"], r["samples"]) == (3, 10)
    assert (r["collision_lo"], r["collision_hi"]) == pytest.approx((0.108, 0.603), abs=5e-4)
    assert r["ttc_runs"] == 3 and r["ttc_mean_s"] == 0.0


def test_trigger_needs_movers_and_an_axis():
    no_movers = pd.DataFrame({"mover_collision": [False, False],
                              "min_ttc_movers_s": [np.nan, np.nan]})
    assert not dynamics.has_movers(no_movers)
    assert dynamics.has_movers(no_movers.assign(min_ttc_movers_s=[np.nan, 2.5]))
    done = pd.DataFrame({"vfh.predict_horizon_s": [2.0]})
    assert dynamics.axes(done, ["vfh.prediction"]) == [dynamics.HORIZON]
    assert dynamics.axes(done, ["pure_pursuit.lookahead_m"]) == []
    assert dynamics.axes(done, ["pure_pursuit.speed_mps", "localization.pose_noise_xy_m"]) == [
        dynamics.SPEED, "localization.pose_noise_xy_m"]


class _Doc:
    """The three methods of build._Doc that a section calls."""

    def __init__(self):
        self.blocks, self.tables = [], {}

    def add(self, *block):
        self.blocks.append(block)

    def table(self, name, raw, display, caption):
        self.tables[name] = raw

    def figure(self, name, fig, caption):
        self.blocks.append(("figure", name))


def test_speed_axis_has_every_mode_as_a_line():
    # speed swept with two modes, 5 seeds each: on the speed axis none is a line like any other
    # (it reads the speed), one row per layout, mode and speed; seed s collides when s < k
    rows = [{"scenario.layout": lay, "vfh.prediction": mode, "pure_pursuit.speed_mps": v,
             "vfh.predict_horizon_s": 4.0, "scenario.seed": s, "status": "ok",
             "mover_collision": s < k, "success": s >= k,
             "min_ttc_movers_s": 0.0 if s < k else 2.0 + s,
             "sensor.noise_std_m": 0.01, "sensor.dropout_prob": 0.0}
            for lay in ("a", "b") for mode, k in (("none", 4), ("vo", 1))
            for v in (0.3, 0.6) for s in range(5)]
    doc = _Doc()
    dynamics.section(doc, "e", pd.DataFrame(rows), {})
    assert ("h2", "Moving obstacles") in doc.blocks
    # the mode is swept: the horizon axis too (at its one horizon, pooled over speeds)
    assert list(doc.tables) == ["dynamics_predict_horizon_s", "dynamics_speed_mps"]
    h = doc.tables["dynamics_predict_horizon_s"]
    assert h["samples"].tolist() == [10] * 4 and h["collisions"].tolist() == [8, 2, 8, 2]
    t = doc.tables["dynamics_speed_mps"]
    assert len(t) == 2 * 2 * 2
    vo = t[t["vfh.prediction"] == "vo"]
    assert (vo["collisions"] == 1).all() and (vo["samples"] == 5).all()
    # mean least TTC of vo: seeds 0 (0 s, collided) and 1-4 (3, 4, 5, 6 s) -> 18 / 5 = 3.6 s
    assert vo["ttc_mean_s"].to_numpy() == pytest.approx([3.6] * 4)
