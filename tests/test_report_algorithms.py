"""The report's "Algorithms" section: a small sweep of two choice axes through `purevfh sweep` and
`purevfh report` (CliRunner); counts, rates and intervals checked against the stored metrics."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.report import aggregate as ag
from purevfh.report import algorithms as ra
from purevfh.store.experiment import Experiment

runner = CliRunner()

#: 2 x 2 variants on 3 scenarios in two groups (12 runs of a 4 m path): "plain" open ground,
#: "pillar" a post on the path jittered by seeds 0 and 1. At 11 s the report's follower (9.0 s on
#: open ground, 12.1 s around the post) misses the pillar runs and MATLAB's (7.75 s; 10.1-10.75 s)
#: reaches every goal, so the rates are 1/3 and 3/3, not only 0 and 1.
TOML = """
[experiment]
name = "alg"
[sim]
max_time_s = 11.0
[vfh]
prev_direction_weight = 0.0
[sensor]
beams = 180
range_max_m = 6.0
[paths]
p1 = [[0, 0], [4, 0]]
[layouts.open]
bounds = [-4, -4, 8, 4]
[layouts.pillar]
bounds = [-4, -4, 8, 4]
circles = [[2.0, 0.1, 0.4]]
[[scenarios]]
name = "plain"
path = "p1"
layout = "open"
[[scenarios]]
name = "pillar"
path = "p1"
layout = "pillar"
seed = 0
"layout.jitter_m" = 0.2
[[scenarios]]
name = "pillar"
path = "p1"
layout = "pillar"
seed = 1
"layout.jitter_m" = 0.2
[sweep]
"vfh.variant" = ["report", "vfh_plus"]
"pure_pursuit.variant" = ["report", "matlab"]
"""
AXES = ["vfh.variant", "pure_pursuit.variant"]


def _sweep_and_report(root: Path, toml: str, name: str) -> Path:
    cfg = root / f"{name}.toml"
    cfg.write_text(toml)
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--name", name,
                            "--workers", "1", "--record", "none", "--trajectories", "none"])
    assert r.exit_code == 0, r.output
    rep = root / f"rep_{name}"
    r = runner.invoke(app, ["report", name, "--root", str(root), "-o", str(rep)])
    assert r.exit_code == 0, r.output
    return rep


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("alg")
    rep = _sweep_and_report(root, TOML, "alg")
    return Experiment("alg", root).read_metrics(), rep


def test_section_lists_every_variant_with_counts_from_the_metrics(swept):
    df, rep = swept
    md = (rep / "report.md").read_text()
    assert "## Algorithms" in md and "figures/algorithms.png" in md
    t = pd.read_csv(rep / "tables" / "algorithms.csv")
    # one row per combination of the two swept choice axes: 2 x 2
    assert sorted(zip(t["vfh.variant"], t["pure_pursuit.variant"], strict=True)) == [
        ("report", "matlab"), ("report", "report"), ("vfh_plus", "matlab"),
        ("vfh_plus", "report")]
    # the config names no variant, so the schema defaults (report + report) are the default
    assert t.loc[t["default"], "variant"].tolist() == ["report + report"]
    for _, r in t.iterrows():
        runs = df[(df["vfh.variant"] == r["vfh.variant"])
                  & (df["pure_pursuit.variant"] == r["pure_pursuit.variant"])]
        k, n = int(runs["success"].sum()), len(runs)
        assert (r["n_runs"], r["n_success"]) == (n, k) == (3, k)  # 3 scenarios per variant
        assert r["success_rate"] == pytest.approx(k / n, abs=1e-12)
        lo, hi = ag.wilson_interval(k, n)
        assert (r["success_ci_lo"], r["success_ci_hi"]) == pytest.approx((lo, hi), abs=1e-12)
        # the means are over the variant's completed runs, the interval a seeded bootstrap
        assert r["cte_rms_m_mean"] == pytest.approx(runs["cte_rms_m"].mean(), rel=1e-12)
        assert (r["min_clearance_m_ci_lo"], r["min_clearance_m_ci_hi"]) == pytest.approx(
            ag.bootstrap_ci(runs["min_clearance_m"]), rel=1e-12)
    # the Wilson check above covers an interior rate, not only the clamped ends 0 and 1
    assert ((t["n_success"] > 0) & (t["n_success"] < t["n_runs"])).any()
    files = json.loads((rep / "report-files.json").read_text())
    listed = json.dumps(files)
    for f in ("tables/algorithms.csv", "tables/algorithms_by_group.csv",
              "tables/algorithms_vs_default.csv", "figures/algorithms.png"):
        assert f in listed and (rep / f).is_file(), f


def test_paired_difference_against_the_default_counts_the_pairs_by_hand(swept):
    df, rep = swept
    t = pd.read_csv(rep / "tables" / "algorithms.csv").set_index("variant")
    key = ["scenario.path", "scenario.layout", "scenario.seed", "layout.jitter_m"]
    base = df[(df["vfh.variant"] == "report") & (df["pure_pursuit.variant"] == "report")]
    assert pd.isna(t.loc["report + report", "success_diff"])  # the default has no difference
    # a variant's label is its values in the manifest's (sorted) axis order: pure pursuit + vfh
    for label in ("report + vfh_plus", "matlab + report", "matlab + vfh_plus"):
        pp, v = label.split(" + ")
        other = df[(df["vfh.variant"] == v) & (df["pure_pursuit.variant"] == pp)]
        m = base.merge(other, on=key, suffixes=("_a", "_b"))
        a, b = m["success_a"].astype(bool), m["success_b"].astype(bool)
        # each scenario (path, layout, seed, jitter) pairs the variant's run with the default's
        assert len(m) == 3 and t.loc[label, "n_pairs"] == 3
        lo, hi = ag.newcombe_paired_diff_interval(int((a & b).sum()), int((a & ~b).sum()),
                                                  int((~a & b).sum()), int((~a & ~b).sum()))
        assert t.loc[label, "success_diff"] == pytest.approx(b.mean() - a.mean(), abs=1e-12)
        assert (t.loc[label, "success_diff_ci_lo"], t.loc[label, "success_diff_ci_hi"]) == \
            pytest.approx((lo, hi), abs=1e-12)
    d = pd.read_csv(rep / "tables" / "algorithms_vs_default.csv")
    # 3 variants x 2 groups x (success + 4 metrics)
    assert len(d) == 3 * 2 * 5 and set(d["scenario.name"]) == {"plain", "pillar"}
    cte = d[(d["metric"] == "cte_rms_m") & (d["scenario.name"] == "pillar")
            & (d["vfh.variant"] == "vfh_plus") & (d["pure_pursuit.variant"] == "matlab")]
    other = df[(df["vfh.variant"] == "vfh_plus") & (df["pure_pursuit.variant"] == "matlab")]
    m = base.merge(other, on=key, suffixes=("_a", "_b"))
    m = m[m["scenario.name_a"] == "pillar"]
    # the mean per-pair difference over the group's two seeds
    assert cte["difference"].iloc[0] == pytest.approx(
        (m["cte_rms_m_b"] - m["cte_rms_m_a"]).mean(), rel=1e-12)


def test_groups_are_reported_separately(swept):
    df, rep = swept
    g = pd.read_csv(rep / "tables" / "algorithms_by_group.csv")
    # 2 groups x 4 variants; "plain" has one run per variant, "pillar" two (seeds 0 and 1)
    assert len(g) == 8
    assert g.groupby("scenario.name")["n_runs"].sum().to_dict() == {"pillar": 8, "plain": 4}
    for _, r in g.iterrows():
        runs = df[(df["scenario.name"] == r["scenario.name"])
                  & (df["vfh.variant"] == r["vfh.variant"])
                  & (df["pure_pursuit.variant"] == r["pure_pursuit.variant"])]
        assert r["n_success"] == int(runs["success"].sum())


def test_no_section_without_a_swept_choice_axis(tmp_path):
    # the same world, one variant, a swept lookahead: a parameter axis, no algorithm axis
    toml = TOML.split("[[scenarios]]")[0] + (
        '[scenario]\npath = "p1"\nlayout = "open"\n'
        '[sweep]\n"pure_pursuit.lookahead_m" = [0.8, 1.0]\n')
    rep = _sweep_and_report(tmp_path, toml, "noalg")
    md = (rep / "report.md").read_text()
    assert "## Effect of the swept parameters" in md and "## Algorithms" not in md
    assert not list((rep / "tables").glob("algorithms*"))
    assert not (rep / "figures" / "algorithms.png").exists()


def test_choice_axes_are_the_swept_parameters_that_name_an_algorithm():
    df = pd.DataFrame({"navigator.law": ["vfh_pursuit", "blend"], "vfh.variant": ["report"] * 2,
                       "pure_pursuit.lookahead_m": [0.5, 1.0]})
    # lookahead varies but chooses no algorithm; vfh.variant is constant and not an axis
    assert ra.choice_axes(df, {}) == ["navigator.law"]
    # a manifest axis counts even with a single value left in the data, and the manifest's
    # axes come first (in its order), then the other varying choice columns
    assert ra.choice_axes(df, {"axes": {"vfh.variant": ["report"]}}) == [
        "vfh.variant", "navigator.law"]


def test_without_the_default_variant_there_is_no_paired_difference():
    # only vfh_plus was run: the default (report, the schema's) has no runs to pair with
    df = pd.DataFrame({"vfh.variant": ["vfh_plus"] * 2, "pure_pursuit.variant": ["report",
                                                                                 "matlab"],
                       "scenario.path": ["p1"] * 2, "scenario.layout": ["open"] * 2,
                       "status": ["ok"] * 2, "outcome": ["goal", "collision"],
                       "success": [True, False], "cte_rms_m": [0.1, 0.3]})
    axes = ["vfh.variant", "pure_pursuit.variant"]
    default = {"vfh.variant": "report", "pure_pursuit.variant": "report"}
    assert ra.paired_vs_default(df, axes, default, ["cte_rms_m"], []).empty
    s = ra.variants_table(df, axes, default, ["cte_rms_m"], [])
    # registry order within vfh_plus: report before matlab; 1/1 and 0/1 goals
    assert s["variant"].tolist() == ["vfh_plus + report", "vfh_plus + matlab"]
    assert s["n_success"].tolist() == [1, 0] and not s["default"].any()
    assert s["success_diff"].isna().all()
