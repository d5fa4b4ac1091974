"""Sensitivity studies (issue 29): designs, the analysis wrapper on functions with known indices,
and a simulated study whose ignored parameter gets a total index of 0."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.engine.runner import run_batch
from purevfh.model.errors import ConfigError
from purevfh.study import config, space
from purevfh.study import design as sdesign
from purevfh.study import sensitivity as sens


def _design(method: str, n: int, bounds: list[tuple[float, float]], seed: int = 3):
    # any float parameter keys: the analytic functions below read design.x, not the values
    keys = ["pure_pursuit.lookahead_m", "pure_pursuit.speed_mps", "vfh.a"][:len(bounds)]
    factors = tuple(sdesign.Factor(k, lo, hi) for k, (lo, hi) in zip(keys, bounds, strict=True))
    return sdesign.draw(method, factors, n, seed)


def test_ishigami_indices_within_their_intervals():
    # Ishigami y = sin x1 + 7 sin^2 x2 + 0.1 x3^4 sin x1 on [-pi, pi]^3: analytic indices
    # (Ishigami & Homma 1990; Saltelli et al. 2008, "Global sensitivity analysis: the primer",
    # 4.9): S1 = 0.3139, 0.4424, 0; ST = 0.5576, 0.4424, 0.2437. With N = 1024 (5,120 points)
    # SALib's estimates fall within their 95 % bootstrap half-widths of the truth.
    d = _design("sobol", 1024, [(-math.pi, math.pi)] * 3)
    assert d.x.shape == (1024 * 5, 3)  # N (D + 2)
    x1, x2, x3 = d.x.T
    y = np.sin(x1) + 7 * np.sin(x2) ** 2 + 0.1 * x3**4 * np.sin(x1)
    t = sens.indices(d, y)
    true_s1, true_st = [0.3139, 0.4424, 0.0], [0.5576, 0.4424, 0.2437]
    assert (np.abs(t["S1"] - true_s1) <= t["S1_conf"]).all(), t
    assert (np.abs(t["ST"] - true_st) <= t["ST_conf"]).all(), t
    assert (t["ST_conf"] < 0.1).all()


def test_linear_model_and_an_ignored_input():
    # y = 2 x1 + x2 with x uniform on [0, 1]: Var = (4 + 1) / 12, so S1 = ST = 0.8, 0.2; x3
    # never enters y, so f(A) == f(AB_3) at every point: its indices and intervals are exactly 0
    d = _design("sobol", 512, [(0.0, 1.0)] * 3)
    x1, x2, _ = d.x.T
    t = sens.indices(d, 2 * x1 + x2)
    assert t["S1"].tolist()[2] == 0.0 and t["ST"].tolist()[2] == 0.0
    assert t["S1_conf"].tolist()[2] == 0.0 and t["ST_conf"].tolist()[2] == 0.0
    assert t["ST"][:2].to_numpy() == pytest.approx([0.8, 0.2], abs=0.03)
    assert t["S1"][:2].to_numpy() == pytest.approx([0.8, 0.2], abs=0.05)


def test_morris_of_a_linear_model():
    # Each elementary effect of y = 3 x1 - x2 on [0, 1]^2 (per unit of the factor's range) is
    # the coefficient itself: mu* = 3, 1; sigma = 0 (no interaction, no curvature)
    d = _design("morris", 20, [(0.0, 1.0), (0.0, 1.0)])
    assert d.x.shape == (20 * 3, 2)  # N (D + 1)
    t = sens.indices(d, 3 * d.x[:, 0] - d.x[:, 1])
    assert t["mu_star"].to_numpy() == pytest.approx([3.0, 1.0], rel=1e-9)
    assert t["mu"].to_numpy() == pytest.approx([3.0, -1.0], rel=1e-9)
    assert t["sigma"].to_numpy() == pytest.approx([0.0, 0.0], abs=1e-9)


def _doc(sweep: dict) -> dict:
    """A short L-shaped run in open space with the pure-pursuit-only law, rotate recovery."""
    return {"sim": {"dt_s": 0.1, "max_time_s": 25.0},
            "paths": {"L": [[0, 0], [4, 0], [4, 4]]},
            "layouts": {"open": {"bounds": [-3, -3, 8, 8]}},
            "scenario": {"path": "L", "layout": "open"},
            "navigator": {"law": "pure_pursuit_only", "recovery": "rotate"},
            "sweep": sweep}


SWEEP = {"mode": "sobol", "samples": 8, "random_seed": 1,
         "pure_pursuit.lookahead_m": {"low": 0.3, "high": 1.5},
         "pure_pursuit.speed_mps": {"low": 0.4, "high": 1.0},
         "navigator.follow_gain_radps": {"low": 0.0, "high": 8.0}}


def test_follow_gain_is_ignored_by_pure_pursuit_only_and_gets_total_index_zero():
    # navigator.follow_gain_radps is read by the vfh_pursuit law and by boundary-following
    # recovery only; with law pure_pursuit_only and recovery rotate no stage reads it.
    cfg = config.parse(_doc(SWEEP), "sobol.toml")
    specs, grid = space.expand(cfg)
    d = grid.design
    assert d is not None and len(d.points) == 8 * (3 + 2)
    runs = run_batch(specs).metrics  # one batch: equal runs give bit-equal metrics
    gain = d.keys.index("navigator.follow_gain_radps")
    # the model is exactly invariant to it: rows A_j and AB_j (A with the gain taken from B)
    # differ in the gain alone and have the same metrics, bit for bit
    y = sens.outputs(d, runs, list(sens.METRICS))
    a_rows = [j * 5 for j in range(8)]
    ab_rows = [j * 5 + 1 + gain for j in range(8)]
    gains = [p["navigator.follow_gain_radps"] for p in d.points]
    assert all(gains[i] != gains[k] for i, k in zip(a_rows, ab_rows, strict=True))
    np.testing.assert_array_equal(y.iloc[a_rows].to_numpy(), y.iloc[ab_rows].to_numpy())
    table, notes = sens.analyze(d, runs, ["cte_rms_m", "overshoot_max_m", "oscillation_per_m"])
    assert not notes
    g = table[table["parameter"] == "navigator.follow_gain_radps"]
    assert len(g) == 3
    # total (and first-order) index 0 within its interval: here exactly 0 with interval [0, 0]
    assert (g["ST"] == 0).all() and (g["ST_lo"] <= 0).all() and (g["ST_hi"] >= 0).all()
    assert (g["ST_conf"] == 0).all() and (g["S1"] == 0).all()
    # while the lookahead drives the tracking error (its total index clearly above 0)
    la = table[(table["parameter"] == "pure_pursuit.lookahead_m")
               & (table["metric"] == "cte_rms_m")]
    assert float(la["ST_lo"].iloc[0]) > 0.3


def test_design_is_deterministic_and_independent_of_key_order():
    a = space.build_space(config.parse(_doc(SWEEP), "a.toml"))[0].design
    flipped = dict(reversed(list(SWEEP.items())))
    b = space.build_space(config.parse(_doc(flipped), "b.toml"))[0].design
    assert a.points == b.points and a.keys == sorted(a.keys)


def test_levels_and_int_factors():
    sweep = {"mode": "sobol", "samples": 16, "vfh.sectors": [36, 90, 180, 360],
             "vfh.s_max": {"low": 2, "high": 9}}
    d = space.build_space(config.parse(_doc(sweep), "c.toml"))[0].design
    sectors = {p["vfh.sectors"] for p in d.points}
    smax = [p["vfh.s_max"] for p in d.points]
    assert sectors == {36, 90, 180, 360}  # each level drawn (64 points, 4 levels)
    assert all(isinstance(v, int) and 2 <= v <= 9 for v in smax)


@pytest.mark.parametrize("sweep, needle", [
    ({**SWEEP, "samples": 12}, "sweep.samples: mode = 'sobol' needs a power of 2"),
    ({k: v for k, v in SWEEP.items() if k != "samples"}, "sweep.samples"),
    ({**SWEEP, "vfh.a": 3.0}, "sweep.vfh.a"),
    ({**SWEEP, "vfh.a": {"low": 3.0, "high": 1.0}}, "need low < high"),
    ({**SWEEP, "vfh.a": {"start": 1.0, "stop": 3.0, "num": 3}}, "{ low = a, high = b }"),
    ({**SWEEP, "navigator.law": {"low": 0, "high": 1}}, "give its values as a list"),
    ({**SWEEP, "zip": [{"vfh.a": [1.0, 2.0]}]}, "sweep.zip"),
    ({**SWEEP, "mode": "fast"}, "sweep.mode"),
])
def test_refusals_name_the_key(sweep, needle):
    with pytest.raises(ConfigError) as e:
        space.expand(config.parse(_doc(sweep), "bad.toml"))
    assert needle in str(e.value) and "\n" not in str(e.value)


TINY_TOML = """
[experiment]
name = "tiny_sobol"
[sim]
dt_s = 0.1
max_time_s = 25.0
[paths]
L = [[0, 0], [4, 0], [4, 4]]
[layouts.open]
bounds = [-3, -3, 8, 8]
[scenario]
path = "L"
layout = "open"
[navigator]
law = "pure_pursuit_only"
recovery = "rotate"
[sweep]
mode = "sobol"
samples = 8
random_seed = 1
"pure_pursuit.lookahead_m" = { low = 0.3, high = 1.5 }
"pure_pursuit.speed_mps" = { low = 0.4, high = 1.0 }
"navigator.follow_gain_radps" = { low = 0.0, high = 8.0 }
"""


def test_sweep_sensitivity_command_and_report_section(tmp_path):
    from typer.testing import CliRunner

    from purevfh.cli.app import app

    from .conftest import assert_one_line_error

    runner = CliRunner()
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY_TOML)
    root = str(tmp_path / "exp")
    r = runner.invoke(app, ["sweep", str(cfg), "--root", root, "--record", "none",
                            "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert "40 done" in r.stdout  # N (D + 2) = 8 x 5 points, one scenario, no seeds
    r = runner.invoke(app, ["sensitivity", "tiny_sobol", "--root", root, "--format", "csv",
                            "--metric", "cte_rms_m"])
    assert r.exit_code == 0, r.output
    import io

    import pandas as pd

    t = pd.read_csv(io.StringIO(r.stdout)).set_index("parameter")
    # stored runs of several batches: the ignored gain's index is 0 up to the metrics'
    # batch-dependent rounding (tests/test_metrics.py, METRIC_BATCH_RTOL), within its interval
    g = t.loc["navigator.follow_gain_radps"]
    assert abs(g["ST"]) < 1e-12 and g["ST_lo"] <= 0.0 <= g["ST_hi"] + 1e-12
    assert t.loc["pure_pursuit.lookahead_m", "ST_lo"] > 0.3
    out = tmp_path / "rep"
    r = runner.invoke(app, ["report", "tiny_sobol", "--root", root, "-o", str(out)])
    assert r.exit_code == 0, r.output
    table = pd.read_csv(out / "tables" / "sensitivity.csv")
    assert set(table["parameter"]) == {"navigator.follow_gain_radps",
                                       "pure_pursuit.lookahead_m", "pure_pursuit.speed_mps"}
    assert (out / "figures" / "sensitivity.png").exists()
    assert "Sensitivity" in (out / "report.md").read_text()
    # a grid experiment is refused in one line
    (tmp_path / "grid.toml").write_text(TINY_TOML.split("[sweep]")[0].replace(
        "tiny_sobol", "grid"))
    assert runner.invoke(app, ["run", str(tmp_path / "grid.toml"), "--root", root]
                         ).exit_code == 0
    assert_one_line_error(runner.invoke(app, ["sensitivity", "grid", "--root", root]),
                          "grid: not a sensitivity study")
