"""``purevfh ls``, ``check`` and ``show``: what they print, the one success rate (issue 23.6),
``ls`` reading only the columns it shows (issue 23.5) and the ``--where`` filter, which live in
the library (:mod:`purevfh.store.queries`), not in the command line."""

from __future__ import annotations

import json
import math

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import ConfigError
from purevfh.store import experiment as store
from purevfh.store.experiment import Experiment

from .conftest import assert_one_line_error
from .test_report import make_experiment

runner = CliRunner()


def _four_runs(root, name: str, error_in: str) -> None:
    """4 runs of one configuration (vfh.sectors 180): 2 reached the goal, 1 collided, 1 raised.
    ``error_in``: where the error lives, the error log (``errors/``, what sweeps write) or a
    metrics row with status error (what older purevfh wrote)."""

    def outcomes(df):
        df = df.copy()
        df["outcome"] = ["goal", "goal", "collision", "error"]
        df["success"] = [True, True, False, False]
        df.loc[3, ["status", "error"]] = ["error", "RuntimeError: lane diverged"]
        df.loc[3, ["cte_rms_m", "time_to_goal_s"]] = math.nan
        df.loc[2, "time_to_goal_s"] = math.nan
        return df

    df = make_experiment(root, name, lookaheads=(1.0,), speeds=(0.5,), seeds=1,
                         layouts=("open", "static"), paths=("wp1", "wp3"), tweak=outcomes,
                         trajectories=False)
    if error_in == "errors":  # rewrite: three ok rows in metrics/, the error in errors/
        exp = Experiment(name, root)
        for p in exp.parts("metrics"):
            p.unlink()
        exp.write_part("metrics", "run", df.iloc[:3])
        exp.write_part("errors", "run", df.iloc[3:].assign(attempt=1))


@pytest.mark.parametrize("error_in", ["errors", "metrics"])
def test_one_success_rate_in_show_ls_and_report(tmp_path, error_in):
    # Issue 23.6: on these 4 runs show --group-by said 0.5 (errors counted as not reaching the
    # goal), ls and report 0.667. The one definition (README "Words used in output",
    # docs/metrics.md): runs that reached the goal / runs done (simulated without error); the
    # error is counted apart. 2 goals of 3 runs done = 2/3.
    root = tmp_path / "exp"
    _four_runs(root, "four", error_in)
    want = 2 / 3
    r = runner.invoke(app, ["show", "four", "--root", str(root), "--group-by", "vfh.sectors",
                            "--format", "json"])
    assert r.exit_code == 0, r.output
    (group,) = json.loads(r.stdout)
    assert group["runs"] == 4 and group["errors"] == 1
    # show's JSON writes 10 decimals (pandas to_json's default); 0.5 is far outside
    assert group["success_rate"] == pytest.approx(want, abs=1e-10)
    r = runner.invoke(app, ["ls", "--root", str(root), "--json"])
    assert r.exit_code == 0, r.output
    (row,) = json.loads(r.stdout)
    assert (row["runs"], row["errors"]) == (4, 1)
    assert row["success_rate"] == pytest.approx(want, abs=1e-15)
    r = runner.invoke(app, ["report", "four", "--root", str(root), "-o", str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    table = pd.read_csv(tmp_path / "rep" / "tables" / "overview.csv")
    assert (table["n_runs"].iloc[0], table["n_error"].iloc[0]) == (4, 1)
    assert table["success_rate"].iloc[0] == pytest.approx(want, abs=1e-15)


def test_success_rate_definition():
    from purevfh.model.outcomes import success_rate

    assert success_rate(2, 3) == 2 / 3
    assert math.isnan(success_rate(0, 0))  # no run done: no rate (not 0)


def test_ls_reads_only_the_columns_it_shows(tmp_path, monkeypatch):
    # Issue 23.5: ls read all ~120 columns of every part to show four numbers. It needs the
    # run ids (runs), the status (errors) and success (the rate), nothing else.
    root = tmp_path / "exp"
    _four_runs(root, "four", "errors")
    asked = []
    real = store.read_part

    def spy(path, kind, columns=None, filters=None):
        asked.append((kind, None if columns is None else tuple(columns)))
        return real(path, kind, columns, filters)

    monkeypatch.setattr(store, "read_part", spy)
    r = runner.invoke(app, ["ls", "--root", str(root), "--json"])
    assert r.exit_code == 0, r.output
    assert asked and all(cols is not None for _, cols in asked), asked
    assert {c for _, cols in asked for c in cols} <= {"run_id", "status", "success"}, asked
    assert {kind for kind, _ in asked} == {"metrics", "errors"}


def test_ls_table_and_a_damaged_experiment(tmp_path):
    root = tmp_path / "exp"
    _four_runs(root, "four", "errors")
    _four_runs(root, "broken", "errors")
    (root / "broken" / "metrics" / "part-zz.parquet").write_bytes(b"not parquet")
    r = runner.invoke(app, ["ls", "--root", str(root)], env={"COLUMNS": "120"})
    assert r.exit_code == 0, r.output
    line = next(ln for ln in r.stdout.splitlines() if "four" in ln)
    assert "66.7%" in line  # 2 goals of 3 runs done
    assert "damaged (1 parts)" in r.stdout
    rows = {x["name"]: x for x in json.loads(
        runner.invoke(app, ["ls", "--root", str(root), "--json"]).stdout)}
    assert rows["broken"]["damaged"] == 1 and rows["broken"]["runs"] == 4  # the good parts


def test_ls_of_an_empty_store(tmp_path):
    # an existing directory without experiments is an empty store; a missing --root is a
    # mistyped one (issue 26.4, tests/test_cli_refusals.py)
    (tmp_path / "none").mkdir()
    r = runner.invoke(app, ["ls", "--root", str(tmp_path / "none"), "--json"])
    assert r.exit_code == 0 and json.loads(r.stdout) == []


def test_where_filter_lives_in_the_library():
    from purevfh.store.queries import where

    df = pd.DataFrame({"run_id": ["a", "b", "c"], "vfh.sectors": [90, 180, 180],
                       "success": [True, False, True]})
    # dotted column names are usable as written
    assert list(where(df, "vfh.sectors == 180 and success")["run_id"]) == ["c"]
    with pytest.raises(ConfigError, match=r"^--where 'vfh.sectors >'"):
        where(df, "vfh.sectors >")


def test_show_where_bad_expression_is_one_line(tmp_path):
    root = tmp_path / "exp"
    _four_runs(root, "four", "errors")
    r = runner.invoke(app, ["show", "four", "--root", str(root), "--where", "cte_rms_m >"])
    assert_one_line_error(r, "--where 'cte_rms_m >'")
    r = runner.invoke(app, ["show", "four", "--root", str(root), "--where", "success",
                            "--format", "json"])
    assert r.exit_code == 0 and len(json.loads(r.stdout)) == 2  # the two goals


def test_check_clean_and_damaged(tmp_path):
    root = tmp_path / "exp"
    _four_runs(root, "four", "errors")
    r = runner.invoke(app, ["check", "four", "--root", str(root)])
    assert r.exit_code == 0 and r.stdout.strip() == "four: ok", r.output
    (root / "four" / "metrics" / "part-zz.parquet").write_bytes(b"not parquet")
    r = runner.invoke(app, ["check", "four", "--root", str(root)])
    assert r.exit_code == 1 and "part-zz.parquet" in r.stdout
    r = runner.invoke(app, ["check", "four", "--root", str(root), "--repair"])
    assert r.exit_code == 0 and "four: ok after repair" in r.stdout, r.output
