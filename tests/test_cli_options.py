"""Bad option values are refused up front: one line naming the option and its limit, exit code
2, nothing simulated or written. Unknown experiments get close-match hints in every command,
and a label shared by several runs is reported as ambiguous."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.study import plan as planmod

from .conftest import assert_one_line_error as _one_line_error
from .test_cli_output import BASE

runner = CliRunner()


@pytest.fixture(scope="module")
def words(tmp_path_factory):
    """Experiment 'words': 4 runs of one path/layout (label p/box for all of them)."""
    tmp = tmp_path_factory.mktemp("words")
    cfg = tmp / "c.toml"
    cfg.write_text(BASE)
    root = tmp / "exp"
    r = runner.invoke(app, ["run", str(cfg), "--root", str(root), "--record", "none",
                            "--set", "sim.max_time_s=3,25", "--set",
                            "pure_pursuit.lookahead_m=0.5,1.0"])
    assert r.exit_code == 0, r.output
    return {"root": root, "cfg": cfg}


@pytest.mark.parametrize("args,needles", [
    # the library's checks (purevfh.model.budget), the one check of each option
    (["--batch-lanes", "-5"], ["--batch-lanes: must be an integer >= 0", "got -5"]),
    (["--workers", "-1"], ["--workers: must be an integer >= 0 and <= 64", "got -1"]),
    (["--record", "bogus"], ["--record bogus", "missed"]),
    (["--record", "sample:x"], ["--record sample:x", "sample:N needs an integer"]),
])
def test_sweep_refuses_bad_values_before_any_work(tmp_path, args, needles):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE)
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(tmp_path / "e"), *args])
    _one_line_error(r, *needles)
    assert not (tmp_path / "e").exists()  # nothing planned, nothing written


def test_run_checks_the_record_rule_before_simulating(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "e"), "--record", "bogus"])
    _one_line_error(r, "--record bogus")
    assert not (tmp_path / "e").exists()  # refused before the batch ran and was stored


def test_run_needs_yes_above_the_run_limit(tmp_path, monkeypatch):
    # The guard reads plan.MAX_RUNS_WITHOUT_CONFIRM when called; 1 makes a 2-run grid "large".
    monkeypatch.setattr(planmod, "MAX_RUNS_WITHOUT_CONFIRM", 1)
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE)
    args = ["run", str(cfg), "--root", str(tmp_path / "e"), "--record", "none",
            "--set", "pure_pursuit.lookahead_m=0.5,1.0"]
    r = runner.invoke(app, args)
    _one_line_error(r, "--yes", "2 runs", "limit 1")
    assert not (tmp_path / "e").exists()
    r = runner.invoke(app, [*args, "--yes"])
    assert r.exit_code == 0, r.output
    assert "2/2 reached the goal" in r.output


def test_run_needs_a_config_or_from(tmp_path, words):
    _one_line_error(runner.invoke(app, ["run", "--root", str(tmp_path)]), "--from")
    r = runner.invoke(app, ["run", str(words["cfg"]), "--from", "words", "x", "--root",
                            str(words["root"])])
    _one_line_error(r, "one of the two")


@pytest.mark.parametrize("top", ["-2", "0"])
def test_show_top_must_be_positive(words, top):
    r = runner.invoke(app, ["show", "words", "--root", str(words["root"]), "--top", top])
    _one_line_error(r, f"--top: must be >= 1, got {top}")


@pytest.mark.parametrize("args,needles", [
    (["--format", "xml"], ["--format: expected table | csv | json, got 'xml'"]),
    (["--columns", "cte_rms"], ["--columns: unknown column cte_rms", "cte_rms_m"]),
    (["--group-by", "vfh.sector"], ["--group-by: unknown column vfh.sector", "vfh.sectors"]),
])
def test_show_bad_format_and_columns(words, args, needles):
    r = runner.invoke(app, ["show", "words", "--root", str(words["root"]), *args])
    _one_line_error(r, *needles)


def test_show_without_metrics_is_one_line(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "manifest.json").write_text(json.dumps({"status": "running"}))
    r = runner.invoke(app, ["show", "empty", "--root", str(tmp_path)])
    _one_line_error(r, "'empty' has no metrics yet")


@pytest.mark.parametrize("cmd", [["show", "wods"], ["report", "wods"], ["record", "wods", "x"],
                                 ["replay", "wods", "x"], ["config", "wods", "x"],
                                 ["run", "--from", "wods", "x"]])
def test_unknown_experiment_suggests_the_close_name(words, cmd):
    r = runner.invoke(app, [*cmd, "--root", str(words["root"])])
    _one_line_error(r, "no experiment 'wods'", "did you mean words?")


@pytest.mark.parametrize("cmd", ["record", "replay", "config"])
def test_a_shared_label_is_ambiguous(words, cmd):
    # All 4 runs of 'words' are labelled p/box (one path, one layout).
    r = runner.invoke(app, [cmd, "words", "p/box", "--root", str(words["root"])])
    _one_line_error(r, "label 'p/box' is ambiguous in words: 4 runs have it", "give a run id")
