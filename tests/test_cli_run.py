"""`purevfh run` end to end and its error paths (Typer CliRunner)."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app

from .conftest import SEED_CONFIG, config_toml
from .conftest import assert_one_line_error as _one_line_error

runner = CliRunner()

BASE = config_toml().text  # 8 m at 0.5 m/s in 25 s: reaches the goal (conftest.LINE)


def _write(tmp_path, text):
    f = tmp_path / "c.toml"
    f.write_text(text)
    return f


def test_run_writes_metrics_and_trajectories(tmp_path):
    cfg = _write(tmp_path, BASE)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp"), "--name", "t",
                            "--set", "pure_pursuit.lookahead_m=0.5,1.0"])
    assert r.exit_code == 0, r.output
    m = pd.read_parquet(tmp_path / "exp" / "t" / "metrics")
    assert len(m) == 2 and set(m["pure_pursuit.lookahead_m"]) == {0.5, 1.0}
    assert m["success"].all()
    tr = pd.read_parquet(tmp_path / "exp" / "t" / "trajectories")
    assert set(tr["run_id"]) == set(m["run_id"])
    # Trajectory rows per run = steps + 1 (the initial state included).
    per_run = tr.groupby("run_id").size()
    assert all(per_run[rid] == steps + 1 for rid, steps in zip(m["run_id"], m["steps"],
                                                                strict=True))
    assert (tmp_path / "exp" / "t" / "manifest.json").exists()


@pytest.mark.parametrize("text,needles", [
    (BASE + "[pure_pursuit]\nlookahed_m = 1.0\n", ["pure_pursuit.lookahed_m",
                                                   "pure_pursuit.lookahead_m"]),
    (BASE + "[pure_pursuit]\nlookahead_m = \"far\"\n", ["pure_pursuit.lookahead_m", "float"]),
    (BASE + "[pure_pursuit]\nlookahead_m = -1.0\n", ["pure_pursuit.lookahead_m", "> 0"]),
    (BASE + "[vfh]\nsectors = 90.5\n", ["vfh.sectors", "int"]),
    (BASE.replace("[9, 2]", "[30, 2]"), ["paths.p[1]", "outside"]),
    (BASE.replace('layout = "box"', 'layout = "bx"'), ["scenario.layout", "box"]),
    (BASE + "[robt]\nradius_m = 1\n", ["robt", "robot"]),
    ("this is = not toml [", ["invalid TOML"]),
])
def test_bad_config_gives_one_line_error_exit_2(tmp_path, text, needles):
    cfg = _write(tmp_path, text)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp")])
    _one_line_error(r, str(cfg), *needles)
    assert not (tmp_path / "exp").exists()  # nothing written


def test_bad_override_and_missing_file(tmp_path):
    r = runner.invoke(app, ["run", str(SEED_CONFIG), "--root", str(tmp_path),
                            "--set", "vfh.s_max=0"])
    _one_line_error(r, "vfh.s_max")
    r = runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--root", str(tmp_path)])
    _one_line_error(r, "nope.toml")
