"""Report tests: interval oracles, Pareto, numbers vs direct computation, edge cases, CLI and a
headless-Chromium render check. Experiments are synthetic (written straight to the store), so
the suite needs no simulation and stays fast."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.text import Text
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import StoreError
from purevfh.report import aggregate as ag
from purevfh.report import plots
from purevfh.report.build import build_report
from purevfh.report.errors import ReportError
from purevfh.store.experiment import Experiment

SEED_TOML = Path(__file__).resolve().parents[1] / "configs" / "seed.toml"
LA, SP = "pure_pursuit.lookahead_m", "pure_pursuit.speed_mps"


def make_experiment(root: Path, name: str, *, lookaheads=(0.5, 1.0, 1.5), speeds=(0.5, 1.0),
                    seeds=3, layouts=("open", "static"), paths=("wp1", "wp3"), p_goal=None,
                    cte_shift=0.0, errors=0, trajectories=True, seed=0, tweak=None
                    ) -> pd.DataFrame:
    """A synthetic experiment whose success probability and CTE depend on the parameters;
    ``tweak(df) -> df`` edits the metric rows before they are stored."""
    cfg = tomllib.loads(SEED_TOML.read_text())
    rng = np.random.default_rng(seed)
    rows, trajs = [], []
    for la in lookaheads:
        for sp in speeds:
            for lay in layouts:
                for path in paths:
                    for s in range(seeds):
                        rid = f"{name}-{la}-{sp}-{lay}-{path}-{s}"
                        pg = (0.9 - 0.3 * (la == lookaheads[0]) - 0.2 * (lay == "static")
                              if p_goal is None else p_goal)
                        goal = bool(rng.random() < pg)
                        cte = 0.05 + 0.1 * la + 0.02 * sp + cte_shift + 0.01 * rng.random()
                        out = "goal" if goal else ("collision" if rng.random() < 0.7
                                                   else "timeout")
                        rows.append({
                            "run_id": rid, "label": f"{path}/{lay}", LA: la, SP: sp,
                            "vfh.sectors": 180, "scenario.name": "", "scenario.path": path,
                            "scenario.layout": lay, "scenario.seed": s, "outcome": out,
                            "success": goal, "time_to_goal_s": 20.0 + rng.random() if goal
                            else math.nan, "sim_time_s": 20.0, "cte_rms_m": cte,
                            "cte_max_m": 3 * cte, "ang_accel_rms_radps2": 1.5 - 0.5 * la
                            + 0.1 * rng.random(), "jerk_rms_mps3": 2 * sp + rng.random(),
                            "heading_change_per_m_radpm": 0.3 + 0.05 * rng.random(),
                            "omega_sign_reversals": int(rng.integers(0, 5)),
                            "min_clearance_m": 0.5, "path_length_ratio": 1.0,
                            "recovery_time_s": 0.0, "status": "ok", "error": "",
                            "wall_time_s": 0.1})
                        if trajectories:
                            wp = np.asarray(cfg["paths"][path], float)
                            t = np.linspace(0, 1, 30)
                            seg = np.interp(t * (len(wp) - 1), np.arange(len(wp)), wp[:, 0])
                            segy = np.interp(t * (len(wp) - 1), np.arange(len(wp)), wp[:, 1])
                            trajs.append(pd.DataFrame({
                                "run_id": rid, "step": np.arange(30, dtype=np.int32),
                                "t_s": t * 20, "x_m": seg + 0.1 * la * np.sin(6 * t),
                                "y_m": segy, "theta_rad": 0.0, "v_mps": sp, "omega_radps": 0.0,
                                "cte_m": cte}))
    df = pd.DataFrame(rows)
    for i in range(errors):
        df.loc[i, ["status", "error", "outcome", "success"]] = [
            "error", "RuntimeError: lane diverged", "error", False]
        for c in ("cte_rms_m", "ang_accel_rms_radps2", "jerk_rms_mps3", "time_to_goal_s"):
            df.loc[i, c] = math.nan
    if tweak is not None:
        df = tweak(df)
    e = Experiment(name, root)
    e.write_part("metrics", "run", df)
    if trajectories and trajs:
        e.write_part("trajectories", "run", pd.concat(trajs, ignore_index=True))
    e.write_manifest({"experiment": name, "config": cfg, "command": ["purevfh", "run", "x"],
                      "git": {"commit": "abc", "dirty": False}, "written_at": "2024-01-01"})
    return df


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("store")
    df = make_experiment(root, "syn", errors=2)
    out = root / "report"
    res = build_report(["syn"], root, out)
    return root, df, out, res


# ----------------------------------------------------------------- oracles


def test_wilson_hand_values():
    lo, hi = ag.wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = ag.wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    assert ag.wilson_interval(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in ag.wilson_interval(0, 0))


def test_bootstrap_deterministic_and_degenerate():
    x = [0.1, 0.3, 0.2, 0.5, 0.4]
    a, b = ag.bootstrap_ci(x), ag.bootstrap_ci(x)
    assert a == b and a[0] < np.mean(x) < a[1]
    assert all(math.isnan(v) for v in ag.bootstrap_ci([1.0]))
    assert ag.bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert ag.bootstrap_ci([1.0, math.nan, 3.0])[0] >= 1.0  # NaN dropped


def test_newcombe_contains_difference():
    lo, hi = ag.newcombe_diff_interval(5, 10, 9, 10)
    assert lo < 0.4 < hi and lo > -1 and hi < 1
    lo, hi = ag.newcombe_diff_interval(5, 10, 5, 10)
    assert lo < 0 < hi


def test_newcombe_paired_published_example():
    # Fagerland, Lydersen & Laake, Statistical Analysis of Contingency Tables (2017), ch. 8:
    # the paired table (59, 6 / 16, 80) gives p1 - p2 = -0.0621 with the Newcombe
    # square-and-add interval [-0.1186, -0.0046]. Our function returns p2 - p1 (second minus
    # first, like newcombe_diff_interval), i.e. the negated, mirrored interval.
    lo, hi = ag.newcombe_paired_diff_interval(59, 6, 16, 80)
    assert lo == pytest.approx(0.0046, abs=1e-4) and hi == pytest.approx(0.1186, abs=1e-4)
    lo2, hi2 = ag.newcombe_paired_diff_interval(59, 16, 6, 80)
    assert (lo2, hi2) == pytest.approx((-hi, -lo))
    # Positively correlated pairs make the paired interval narrower than treating the same
    # 161 + 161 outcomes as independent samples.
    ilo, ihi = ag.newcombe_diff_interval(65, 161, 75, 161)
    assert ihi - ilo > hi - lo
    # phi = 0 when a margin is empty (every pair succeeded in the first): the paired
    # interval is the independent one.
    assert ag.newcombe_paired_diff_interval(7, 3, 0, 0) == pytest.approx(
        ag.newcombe_diff_interval(10, 10, 7, 10))
    assert all(math.isnan(v) for v in ag.newcombe_paired_diff_interval(0, 0, 0, 0))


def test_pareto_hand_example():
    # (x, y): A(1,5) B(2,3) C(3,4) dominated by B, D(4,1), E(2,3) duplicate of B, F(nan, 0)
    x = [1, 2, 3, 4, 2, math.nan]
    y = [5, 3, 4, 1, 3, 0]
    assert ag.pareto_front(x, y).tolist() == [True, True, False, True, True, False]


def test_swept_parameters_detection():
    df = pd.DataFrame({LA: [0.5, 1.0], SP: [1.0, 1.0], "vfh.sectors": [90, 90],
                       "scenario.seed": [0, 1], "outcome": ["goal", "goal"]})
    assert ag.swept_parameters(df) == [LA]
    assert ag.swept_parameters(df, axes={"vfh.sectors": [90]}) == [LA, "vfh.sectors"]


# ----------------------------------------------------------------- numbers in the report


def test_success_per_lookahead_matches_direct(study):
    root, df, out, _ = study
    tab = pd.read_csv(out / "tables" / "by_lookahead_m_speed_mps.csv")
    done = df[df["status"] != "error"]
    direct = done.groupby([LA, SP]).agg(k=("success", "sum"), n=("success", "size"),
                                        cte=("cte_rms_m", "mean")).reset_index()
    m = tab.merge(direct, on=[LA, SP])
    assert len(m) == 6
    for _, r in m.iterrows():
        assert r["n_success"] == r["k"] and r["n_completed"] == r["n"]
        assert r["success_rate"] == pytest.approx(r["k"] / r["n"])
        lo, hi = ag.wilson_interval(int(r["k"]), int(r["n"]))
        assert r["success_ci_lo"] == pytest.approx(lo) and r["success_ci_hi"] == pytest.approx(hi)
        assert r["cte_rms_m_mean"] == pytest.approx(r["cte"])
        assert r["cte_rms_m_ci_lo"] <= r["cte"] <= r["cte_rms_m_ci_hi"]
    pq = pd.read_parquet(out / "tables" / "by_lookahead_m_speed_mps.parquet")
    assert np.allclose(pq["success_rate"], tab["success_rate"])


def test_overview_numbers_in_markdown_and_html(study):
    root, df, out, _ = study
    done = df[df["status"] != "error"]
    k, n = int(done["success"].sum()), len(done)
    lo, hi = ag.wilson_interval(k, n)
    text = f"{100 * k / n:.0f} % [{100 * lo:.0f}, {100 * hi:.0f}]"
    md = (out / "report.md").read_text()
    html = (out / "index.html").read_text()
    assert f"{len(df)} runs (2 failed with an error, {n} completed); {k} reached" in md
    assert text in md and text in html
    assert "purevfh replay syn " in md and "RuntimeError: lane diverged" in md
    ov = pd.read_csv(out / "tables" / "overview.csv")
    assert int(ov["n_error"].iloc[0]) == 2
    assert ov["cte_rms_m_mean"].iloc[0] == pytest.approx(done["cte_rms_m"].mean())


def test_report_sections_and_figures(study):
    _, _, out, res = study
    md = (out / "report.md").read_text()
    for h in ("## Overview", "## Effect of the swept parameters", "### Provenance",
              "### Success over two parameters", "## Trade-offs and best configurations",
              "## Trajectory overlays"):
        assert h in md
    figs = {p.stem for p in (out / "figures").glob("*.png")}
    assert {"success_vs_lookahead_m", "cte_rms_m_vs_lookahead_m", "smoothness_vs_lookahead_m",
            "heatmap_lookahead_m_speed_mps", "tradeoff_pareto", "trajectories_open",
            "trajectories_static", "heatmap_layout_path"} <= figs
    best = pd.read_csv(out / "tables" / "best_per_layout.csv")
    assert set(best["scenario.layout"]) == {"open", "static"}
    html = (out / "index.html").read_text()
    assert html.count("<img ") == res["figures"] == len(figs)


def _md_table(md: str, caption_start: str) -> pd.DataFrame:
    """The Markdown table whose bold caption starts with ``caption_start``."""
    lines = md.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith(f"**{caption_start}"))
    rows = []
    for ln in lines[i + 2:]:
        if not ln.startswith("|"):
            break
        rows.append([c.strip() for c in ln.strip("|").split(" | ")])
    return pd.DataFrame(rows[2:], columns=rows[0])


def test_config_ids_stable_and_unique():
    df = pd.DataFrame({LA: [1.0, 0.5, 1.0, 0.5, 1.0], SP: [0.5, 0.5, 0.5, 1.0, 1.0]})
    ids = ag.config_ids(df, [LA, SP])
    assert list(ids["config_id"]) == ["C1", "C2", "C3", "C4"]
    assert list(zip(ids[LA], ids[SP], strict=True)) == [(0.5, 0.5), (0.5, 1.0), (1.0, 0.5),
                                                        (1.0, 1.0)]
    looked = ag.with_config_ids(df, ids, [LA, SP])["config_id"]
    assert list(looked) == ["C3", "C1", "C3", "C2", "C4"]
    assert list(ag.config_ids(df, [])["config_id"]) == ["C1"]


def _label_ids(ax) -> list[str]:
    """The configuration ids written in an axes' labels (a cluster's label lists several)."""
    return [t for txt in ax.texts for t in re.split(r"[,\s]+", txt.get_text()) if t]


def _direct_front(done: pd.DataFrame, id_of: dict) -> tuple[set, dict]:
    """The trade-off front computed straight from the runs, as the report defines it:
    per layout and configuration the success rate over completed runs and the metric means
    over the successful runs; the front (minimising both) among configurations with at
    least 50 % success."""
    expected, panels = set(), {}
    for layout, g in done.groupby("scenario.layout"):
        rows = []
        for (la, sp), c in g.groupby([LA, SP]):
            ok = c[c["success"]]
            rows.append({LA: la, SP: sp, "config_id": id_of[(la, sp)],
                         "rate": c["success"].mean(),
                         "x": ok["ang_accel_rms_radps2"].mean() if len(ok) else math.nan,
                         "y": ok["cte_rms_m"].mean() if len(ok) else math.nan})
        t = pd.DataFrame(rows)
        el = (t["rate"] >= 0.5) & t["x"].notna()
        on = np.zeros(len(t), bool)
        on[el.to_numpy()] = ag.pareto_front(t.loc[el, "x"], t.loc[el, "y"])
        expected |= {(layout, cid) for cid in t.loc[on, "config_id"]}
        panels[layout] = t.assign(on=on)
    return expected, panels


def test_pareto_table_matches_pareto_front(study):
    """The report's table of the front lists exactly the configurations of the front computed
    directly from the runs (successful runs' means, >= 50 % success), under the ids of the
    configurations table, and the trade-off plot labels exactly those ids."""
    _, df, out, _ = study
    done = df[df["status"] != "error"]
    md = (out / "report.md").read_text()
    configs = _md_table(md, "Configurations")
    id_of = {(float(r["lookahead [m]"]), float(r["speed [m/s]"])): r["config"]
             for _, r in configs.iterrows()}
    assert len(id_of) == len(configs) == 6
    expected, _ = _direct_front(done, id_of)
    assert expected
    front = _md_table(md, "Pareto-optimal configurations per layout")
    got = set(zip(front["layout"], front["config"], strict=True))
    assert got == expected and len(front) == len(expected)
    for _, r in front.iterrows():  # the row's parameters are those of its id
        assert id_of[(float(r["lookahead [m]"]), float(r["speed [m/s]"]))] == r["config"]
    raw = pd.read_csv(out / "tables" / "pareto_front.csv")
    assert set(zip(raw.loc[raw["pareto"], "scenario.layout"],
                   raw.loc[raw["pareto"], "config_id"], strict=True)) == expected
    panels = {lay: g for lay, g in raw.groupby("scenario.layout")}
    fig = plots.tradeoff_plot(panels, "ang_accel_rms_radps2", "cte_rms_m", min_success=0.5)
    plots.png_bytes(fig)
    labelled = {(layout, t) for ax, layout in zip(fig.axes, panels, strict=False)
                for t in _label_ids(ax)}
    assert labelled == expected


def _stuck_at_start(df: pd.DataFrame) -> pd.DataFrame:
    """Lookahead 0.5 never reaches the goal in 'static': its runs stop at the start, with a
    tiny tracking error (1e-4 m) and little angular acceleration, better than every
    configuration that drives (as in the seed study's static layout). Lookahead 1.0 at speed
    0.5 reaches the goal in 1 of 6 runs there, with the smallest metrics on that run."""
    df = df.copy()
    st = df["scenario.layout"].eq("static")
    stuck = st & df[LA].eq(0.5)
    df.loc[stuck, ["outcome", "success", "cte_rms_m", "ang_accel_rms_radps2"]] = [
        "stuck", False, 1e-4, 0.01]
    df.loc[stuck, "time_to_goal_s"] = math.nan
    rare = st & df[LA].eq(1.0) & df[SP].eq(0.5)
    first = rare & (df["scenario.seed"] == 0) & df["scenario.path"].eq("wp1")
    df.loc[rare, ["outcome", "success"]] = ["collision", False]
    df.loc[first, ["outcome", "success", "cte_rms_m", "ang_accel_rms_radps2"]] = [
        "goal", True, 1e-3, 0.02]
    drive = st & df[LA].isin([1.5]) | (st & df[LA].eq(1.0) & df[SP].eq(1.0))
    df.loc[drive, ["outcome", "success"]] = ["goal", True]
    return df


def test_front_ranks_only_configurations_that_reach_the_goal(tmp_path):
    df = make_experiment(tmp_path, "stuck", seeds=3, tweak=_stuck_at_start,
                         trajectories=False)
    out = tmp_path / "r"
    build_report(["stuck"], tmp_path, out)
    raw = pd.read_csv(out / "tables" / "pareto_front.csv")
    st = raw[raw["scenario.layout"] == "static"]
    front = st[st["pareto"]]
    # Every front entry reached the goal in >= 50 % of its runs; the stuck configurations
    # (0 of 6) and the rare one (1 of 6), whose metrics are the smallest, are not on it.
    assert len(front) >= 1 and (front["success_rate"] >= 0.5).all()
    assert (front["n_success"] > 0).all()
    assert not front[LA].eq(0.5).any()
    assert not (front[LA].eq(1.0) & front[SP].eq(0.5)).any()
    # The metrics of a configuration are over its successful runs: lookahead 1.5, speed 0.5
    # succeeds in all 6 static runs, so its mean is the plain mean of those 6 rows.
    done = df[(df["scenario.layout"] == "static") & df["success"]]
    sel = done[done[LA].eq(1.5) & done[SP].eq(0.5)]
    row = st[st[LA].eq(1.5) & st[SP].eq(0.5)].iloc[0]
    assert row["cte_rms_m_mean"] == pytest.approx(sel["cte_rms_m"].mean())
    assert row["cte_rms_m_n"] == len(sel) == 6
    md = (out / "report.md").read_text()
    assert "at least 50 % of their runs" in md
    # What the front would be over all runs (the old definition): the stuck configurations
    # dominate it, so this test would fail on it.
    s = ag.summarize(df[df["scenario.layout"] == "static"], [LA, SP],
                     ["cte_rms_m", "ang_accel_rms_radps2"])
    old = s[ag.pareto_front(s["ang_accel_rms_radps2_mean"], s["cte_rms_m_mean"])]
    assert old[LA].eq(0.5).all()


def test_tradeoff_labels_never_overlap():
    """20 configurations at nearly the same point (as in the open layout, where every
    configuration reaches the goal with the same small error) and others nearby: no two
    labels overlap on the rendered figure, and each front id is written exactly once."""
    rng = np.random.default_rng(3)
    n_cluster, n_spread = 20, 6
    x = np.concatenate([0.21 + 0.004 * rng.random(n_cluster), [0.15, 0.3, 0.32, 0.95, 1.1, 1.12]])
    y = np.concatenate([0.040 + 0.001 * rng.random(n_cluster),
                        [0.05, 0.038, 0.037, 0.11, 0.22, 0.2]])
    s = pd.DataFrame({"config_id": [f"C{i}" for i in range(1, n_cluster + n_spread + 1)],
                      "x_mean": x, "x_ci_lo": x - 0.01, "x_ci_hi": x + 0.01,
                      "y_mean": y, "y_ci_lo": y - 0.005, "y_ci_hi": y + 0.005,
                      "eligible": True, "pareto": True})
    fig = plots.tradeoff_plot({"open": s, "other": s.iloc[n_cluster:]}, "x", "y",
                              min_success=0.5)
    fig.canvas.draw()
    rend = fig.canvas.get_renderer()
    for ax, ids in zip(fig.axes, (s["config_id"], s["config_id"].iloc[n_cluster:]),
                       strict=False):
        boxes = [Text.get_window_extent(t, rend) for t in ax.texts]
        frame = ax.get_window_extent(rend)
        for i, a in enumerate(boxes):
            assert frame.contains(a.x0, a.y0) and frame.contains(a.x1, a.y1)
            for b in boxes[i + 1:]:
                assert not a.overlaps(b), (a, b)
        assert sorted(_label_ids(ax)) == sorted(ids)
    assert plots.png_bytes(fig)[:4] == b"\x89PNG"


def test_worst_runs_errors_first(study):
    _, df, out, _ = study
    w = pd.read_csv(out / "tables" / "worst_runs.csv")
    assert list(w["outcome"][:2]) == ["error", "error"]
    assert w["replay"].iloc[0] == f"purevfh replay syn {w['run_id'].iloc[0]}"


# ----------------------------------------------------------------- edge cases


def test_zero_successes(tmp_path):
    make_experiment(tmp_path, "none", p_goal=0.0, seeds=2, layouts=("static",))
    build_report(["none"], tmp_path, tmp_path / "r")
    md = (tmp_path / "r" / "report.md").read_text()
    assert "No run reached the goal" in md and "0 % [0, " in md
    assert (tmp_path / "r" / "index.html").exists()


def test_single_run_without_trajectories(tmp_path):
    make_experiment(tmp_path, "one", lookaheads=(1.0,), speeds=(0.5,), seeds=1,
                    layouts=("open",), paths=("wp1",), trajectories=False)
    res = build_report(["one"], tmp_path, tmp_path / "r")
    md = (tmp_path / "r" / "report.md").read_text()
    assert res["runs"] == 1
    assert "A single run" in md and "is not swept" in md and "No trajectories stored" in md


def test_all_errors(tmp_path):
    make_experiment(tmp_path, "err", lookaheads=(1.0,), speeds=(0.5,), seeds=2,
                    layouts=("open",), paths=("wp1",), errors=2)
    build_report(["err"], tmp_path, tmp_path / "r")
    md = (tmp_path / "r" / "report.md").read_text()
    assert "2 runs (2 failed with an error, 0 completed)" in md


def test_unswept_lookahead_other_param(tmp_path):
    df = make_experiment(tmp_path, "sp", lookaheads=(1.0,), seeds=2, trajectories=False)
    assert df[SP].nunique() == 2
    build_report(["sp"], tmp_path, tmp_path / "r")
    md = (tmp_path / "r" / "report.md").read_text()
    assert f"{LA} is not swept" in md
    assert (tmp_path / "r" / "figures" / "success_vs_speed_mps.png").exists()


def test_bad_options(tmp_path):
    make_experiment(tmp_path, "x", seeds=1, trajectories=False)
    with pytest.raises(ReportError):
        build_report(["x"], tmp_path, tmp_path / "r", metrics=["nope"])
    with pytest.raises(ReportError):
        build_report(["x"], tmp_path, tmp_path / "r", by=["vfh.nope"])
    with pytest.raises(StoreError):
        build_report(["missing"], tmp_path, tmp_path / "r")


# ----------------------------------------------------------------- comparison


def test_comparison_detects_shift_not_noise(tmp_path):
    make_experiment(tmp_path, "a", seeds=3, trajectories=False, seed=1, layouts=("open",))
    make_experiment(tmp_path, "b", seeds=3, trajectories=False, seed=1, layouts=("open",),
                    cte_shift=0.2)
    make_experiment(tmp_path, "c", seeds=3, trajectories=False, seed=1, layouts=("open",))
    build_report(["a", "b", "c"], tmp_path, tmp_path / "r", metrics=["cte_rms_m"])
    c = pd.read_csv(tmp_path / "r" / "tables" / "compare_overall.csv")
    cte = c[c["metric"] == "cte_rms_m"].set_index("other")
    assert cte.loc["b", "difference"] == pytest.approx(0.2)
    assert bool(cte.loc["b", "exceeds_seed_noise"]) and bool(cte.loc["b", "paired"])
    assert not bool(cte.loc["c", "exceeds_seed_noise"])
    assert "## Comparison of experiments" in (tmp_path / "r" / "report.md").read_text()


def _paired_pair(a: bool):
    """Two hand-made experiments on the same 20 evaluations (one configuration, waypoint sets
    wp1/wp3, seeds 0..9). CTE: the baseline's varies strongly from run to run (0.1 .. 0.6 m),
    the other adds d_i = 0.05 + 0.01 * ((i % 3) - 1) to each run. Goals: 12 pairs succeed in
    both, 1 only in the baseline, 5 only in the other, 2 in neither (correlated: phi > 0)."""
    def tweak(df: pd.DataFrame) -> pd.DataFrame:
        df = df.copy()
        i = np.arange(len(df))
        base = 0.1 + 0.5 * ((7 * i) % 20) / 19
        df["cte_rms_m"] = base if a else base + 0.05 + 0.01 * ((i % 3) - 1)
        both, first_only, second_only = i < 12, i == 12, (i >= 13) & (i < 18)
        goal = both | (first_only if a else second_only)
        df["success"] = goal
        df["outcome"] = np.where(goal, "goal", "collision")
        return df
    return tweak


def test_paired_comparison_of_experiments_sharing_seeds(tmp_path):
    kw = {"lookaheads": (1.0,), "speeds": (0.5,), "layouts": ("open",), "seeds": 10,
          "trajectories": False}
    make_experiment(tmp_path, "a", tweak=_paired_pair(True), **kw)
    make_experiment(tmp_path, "b", tweak=_paired_pair(False), **kw)
    build_report(["a", "b"], tmp_path, tmp_path / "r", metrics=["cte_rms_m"])
    c = pd.read_csv(tmp_path / "r" / "tables" / "compare_overall.csv").set_index("metric")
    assert bool(c.loc["success_rate", "paired"]) and c.loc["success_rate", "n_pairs"] == 20
    # success: 13/20 -> 17/20, +0.2, with the paired interval of the table (12, 1, 5, 2),
    # not the independent samples' one
    assert c.loc["success_rate", "difference"] == pytest.approx(0.2)
    lo, hi = ag.newcombe_paired_diff_interval(12, 1, 5, 2)
    assert (c.loc["success_rate", "diff_ci_lo"], c.loc["success_rate", "diff_ci_hi"]) == \
        pytest.approx((lo, hi))
    ilo, ihi = ag.newcombe_diff_interval(13, 20, 17, 20)
    assert hi - lo < ihi - ilo - 0.01
    # CTE: the mean of the per-pair differences d_i (i % 3 - 1 sums to -1 over i = 0..19:
    # 0.05 - 0.01/20 = 0.0495), its interval the bootstrap of those 20 differences, inside
    # [min d, max d] = [0.04, 0.06] and so excluding 0 ...
    i = np.arange(20)
    d = 0.05 + 0.01 * ((i % 3) - 1)
    assert c.loc["cte_rms_m", "difference"] == pytest.approx(0.0495)
    assert (c.loc["cte_rms_m", "diff_ci_lo"], c.loc["cte_rms_m", "diff_ci_hi"]) == \
        pytest.approx(ag.bootstrap_ci(d))
    assert 0.04 - 1e-12 <= c.loc["cte_rms_m", "diff_ci_lo"] < c.loc["cte_rms_m", "diff_ci_hi"] \
        <= 0.06 + 1e-12
    assert bool(c.loc["cte_rms_m", "exceeds_seed_noise"])
    # ... while as independent samples the run-to-run spread (0.1 .. 0.6 m) hides it.
    base = 0.1 + 0.5 * ((7 * i) % 20) / 19
    ilo, ihi = ag.bootstrap_diff_ci(base, base + d)
    assert ilo < 0 < ihi
    md = (tmp_path / "r" / "report.md").read_text()
    assert "yes (20)" in md


def test_compare_pairs_on_the_shared_evaluations_only():
    """A sweeps sectors {90, 180}, B runs sectors 180 only (and another lookahead): the pairs
    are B's runs with A's sectors-180 runs on the same waypoint set, layout and seed; the
    lookahead, different in every run, is what is compared, not a key."""
    rows = []
    for name, las, secs in (("a", 1.0, (90, 180)), ("b", 1.5, (180,))):
        for sec in secs:
            for seed in range(4):
                rows.append({"exp": name, LA: las, "vfh.sectors": sec, "scenario.path": "p",
                             "scenario.layout": "l", "scenario.seed": seed, "status": "ok",
                             "outcome": "goal", "success": True,
                             "cte_rms_m": seed + (0.5 if name == "b" else 0.0)
                             + (10.0 if sec == 90 else 0.0)})
    df = pd.DataFrame(rows)
    a, b = df[df["exp"] == "a"].drop(columns="exp"), df[df["exp"] == "b"].drop(columns="exp")
    assert ag.pair_keys(a, b) == ["scenario.path", "scenario.layout", "scenario.seed",
                                  "vfh.sectors"]
    c = ag.compare({"a": a, "b": b}, [], ["cte_rms_m"]).set_index("metric")
    assert c.loc["cte_rms_m", "n_pairs"] == 4
    assert c.loc["cte_rms_m", "difference"] == pytest.approx(0.5)  # not 0.5 - 10/2


@pytest.fixture(scope="module")
def lookahead_only(tmp_path_factory):
    """The report of an experiment that sweeps the lookahead only."""
    root = tmp_path_factory.mktemp("la")
    make_experiment(root, "la", speeds=(0.5,), seeds=1, trajectories=False)
    build_report(["la"], root, root / "r")
    return root / "r"


def test_heatmap_note_only_without_heatmaps(study, lookahead_only):
    _, _, out, _ = study
    md = (out / "report.md").read_text()
    assert "figures/heatmap_lookahead_m_speed_mps.png" in md  # two swept parameters
    assert "Heat maps need two swept parameters" not in md
    md1 = (lookahead_only / "report.md").read_text()
    assert "Heat maps need two swept parameters; swept here: " + LA in md1
    assert re.findall(r"figures/heatmap_\w+\.png", md1) == ["figures/heatmap_layout_path.png"]


def test_table_names_only_from_swept_parameters(study, lookahead_only):
    _, _, out, _ = study
    by = {p.stem for p in (out / "tables").glob("by_*.csv")}
    assert by == {"by_lookahead_m_speed_mps", "by_layout_path"}
    names = {p.stem for p in (lookahead_only / "tables").glob("*.csv")}
    figs = {p.stem for p in (lookahead_only / "figures").glob("*.png")}
    # only the lookahead is swept: no table or figure is named after the speed
    assert {p for p in names if p.startswith("by_")} == {"by_lookahead_m", "by_layout_path"}
    assert not any("speed" in n for n in names | figs)
    assert {"success_vs_lookahead_m", "cte_rms_m_vs_lookahead_m"} <= figs


def test_legacy_trajectory_columns_are_read():
    """Experiments stored before the trajectory columns carried units are drawn too."""
    from purevfh.engine.runner import TRAJ_COLUMNS
    from purevfh.report.build import trajectory_columns

    old = pd.DataFrame({"run_id": ["r"], "step": [0], "t": [0.0], "x": [1.0], "y": [2.0],
                        "heading_error": [0.1]})
    new = trajectory_columns(old)
    assert list(new.columns) == ["run_id", "step", "t_s", "x_m", "y_m", "heading_error_rad"]
    assert set(new.columns) - {"run_id", "step"} <= set(TRAJ_COLUMNS)
    cur = pd.DataFrame({"run_id": ["r"], "x_m": [1.0]})
    assert trajectory_columns(cur) is cur


# ----------------------------------------------------------------- CLI


def test_cli_report_and_errors(tmp_path):
    make_experiment(tmp_path, "cli", seeds=1, layouts=("open",), trajectories=False)
    runner = CliRunner()
    out = tmp_path / "out"
    r = runner.invoke(app, ["report", "cli", "--root", str(tmp_path), "-o", str(out),
                            "--metric", "cte_rms_m", "--by", LA])
    assert r.exit_code == 0, r.output
    assert (out / "index.html").exists() and (out / "tables" / "overview.parquet").exists()
    r = runner.invoke(app, ["report", "ghost", "--root", str(tmp_path)])
    assert r.exit_code == 2
    msg = (r.output + (r.stderr if hasattr(r, "stderr") else "")).strip()
    assert "ghost" in msg and len(set(msg.splitlines())) == 1 and "Traceback" not in msg
    r = runner.invoke(app, ["report", "cli", "--root", str(tmp_path), "--metric", "bogus"])
    assert r.exit_code == 2
    r = runner.invoke(app, ["report", "--help"])
    assert "Example: purevfh report" in r.output


# ----------------------------------------------------------------- headless browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium"
                                         if Path("/usr/bin/chromium").exists() else None)

CHECK_SCRIPT = """<script>
window.__errors = [];
window.addEventListener('error', e => window.__errors.push(String(e.message || e.type)), true);
const _ce = console.error;
console.error = function(...a) { window.__errors.push(a.join(' ')); _ce.apply(console, a); };
window.addEventListener('load', () => {
  const imgs = Array.from(document.images);
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const res = performance.getEntriesByType('resource').map(r => r.name);
  const pre = document.createElement('pre');
  pre.id = '__check';
  pre.textContent = JSON.stringify({images: imgs.length, bad: bad, resources: res,
                                    errors: window.__errors});
  document.body.appendChild(pre);
});
</script>"""


def _chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    base = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
            "--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000"]
    return subprocess.run(base + list(args), capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install chromium;"
                                              " .ci/run installs it)")
def test_html_in_headless_chromium(study, tmp_path):
    _, _, out, res = study
    html = (out / "index.html").read_text()
    assert not re.search(r"https?://", html), "the report must not reference any URL"
    assert "<script" not in html and "<link" not in html
    probe = tmp_path / "probe.html"
    probe.write_text(html.replace("<head>", "<head>" + CHECK_SCRIPT, 1))
    r = _chromium(tmp_path, "--dump-dom", probe.as_uri())
    m = re.search(r'<pre id="__check">(.*?)</pre>', r.stdout, re.S)
    assert m, f"probe did not run: {r.stderr[-2000:]}"
    check = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert check["images"] == res["figures"] and check["images"] > 5
    assert check["bad"] == []
    assert check["errors"] == []
    for url in check["resources"]:
        assert url.startswith(("file://", "data:", "http://127.0.0.1")), url
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln]
    assert console == [], console
    shot = out / "screenshot.png"
    r = _chromium(tmp_path, f"--screenshot={shot}", "--window-size=1280,4000",
                  (out / "index.html").as_uri())
    assert shot.exists() and shot.stat().st_size > 10_000, r.stderr[-2000:]
