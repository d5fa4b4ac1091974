"""``purevfh report``, ``params`` and ``bench`` through the command line: what they print and
their one-line refusals (the report's numbers are tested in tests/test_report*.py, params in
tests/test_cli_commands.py)."""

from __future__ import annotations

from typer.testing import CliRunner

from purevfh.cli.app import app

from .conftest import assert_one_line_error
from .test_report import make_experiment

runner = CliRunner()


def test_report_writes_and_names_its_files(tmp_path):
    df = make_experiment(tmp_path, "syn", lookaheads=(0.5, 1.0), speeds=(0.5,), seeds=2,
                         trajectories=False)
    out = tmp_path / "rep"
    r = runner.invoke(app, ["report", "syn", "--root", str(tmp_path), "-o", str(out)],
                      env={"COLUMNS": "400"})  # paths unwrapped
    assert r.exit_code == 0, r.output
    goals = int(df["success"].sum())
    assert f"{len(df)} runs ({goals} reached the goal): wrote {out / 'index.html'}" in r.stdout
    assert (out / "report.md").exists() and (out / "tables" / "overview.csv").exists()


def test_report_bad_metric_and_parameter_are_one_line(tmp_path):
    make_experiment(tmp_path, "syn", lookaheads=(0.5, 1.0), speeds=(0.5,), seeds=2,
                    trajectories=False)
    r = runner.invoke(app, ["report", "syn", "--root", str(tmp_path), "-o",
                            str(tmp_path / "r"), "--metric", "nope"])
    assert_one_line_error(r, "--metric nope")
    r = runner.invoke(app, ["report", "syn", "--root", str(tmp_path), "-o",
                            str(tmp_path / "r"), "--by", "vfh.nope"])
    assert_one_line_error(r, "--by vfh.nope")


def test_params_bad_format_is_one_line():
    assert_one_line_error(runner.invoke(app, ["params", "--format", "xml"]),
                          "--format: expected table | json | markdown, got 'xml'")


def test_bench_help_has_an_example():
    r = runner.invoke(app, ["bench", "--help"])
    assert r.exit_code == 0 and "Example: purevfh bench" in r.output
