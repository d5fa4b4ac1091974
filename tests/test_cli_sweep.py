"""``purevfh sweep``'s options and the library pieces behind them (issue 23.5): each option is
checked once, by the library's own check (``--workers``, ``--batch-lanes``, ``--trajectories``
next to its parser), and the executor choice ($PUREVFH_SCHEDULER) lives in
:mod:`purevfh.study.executors`."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import ConfigError
from purevfh.study import plan as planmod

from .conftest import assert_one_line_error
from .test_cli_output import BASE

runner = CliRunner()


def _sweep(tmp_path, *args):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE)
    return runner.invoke(app, ["sweep", str(cfg), "--root", str(tmp_path / "e"), *args])


@pytest.mark.parametrize("args,needles", [
    # the library's limits (purevfh.model.budget), named once, both ends
    (["--workers", "-1"], ["--workers: must be an integer >= 0 and <= 64", "got -1"]),
    (["--workers", "65"], ["--workers: must be an integer >= 0 and <= 64", "got 65"]),
    (["--batch-lanes", "-5"], ["--batch-lanes: must be an integer >= 0", "got -5"]),
    (["--trajectories", "every:0"], ["--trajectories: expected all, failed, none or every:K "
                                     "(K >= 1), got 'every:0'"]),
    (["--trajectories", "sometimes"], ["--trajectories", "got 'sometimes'"]),
    (["--executor", "spark"], ["--executor: expected local | dask, got 'spark'"]),
    (["--scheduler", "tcp://h:8786"], ["--scheduler: only with --executor dask"]),
])
def test_bad_options_are_refused_before_any_work(tmp_path, args, needles):
    assert_one_line_error(_sweep(tmp_path, *args), *needles)
    assert not (tmp_path / "e").exists()


def test_trajectories_check_is_next_to_its_parser():
    from purevfh.engine.runner import check_trajectories, trajectory_mode

    for value, mode in [("all", ("all", 1)), ("failed", ("failed", 1)), ("none", ("none", 1)),
                        ("every:5", ("all", 5))]:
        assert check_trajectories(value) == value
        assert trajectory_mode(value) == mode
    for bad in ("every:0", "every:x", "every:", "some", "ALL"):
        with pytest.raises(ConfigError, match="--trajectories: expected"):
            check_trajectories(bad)


def test_scheduler_choice(monkeypatch):
    from purevfh.study.executors import SCHEDULER_ENV, scheduler_address

    monkeypatch.setenv(SCHEDULER_ENV, "tcp://env:8786")
    assert scheduler_address("local", None) is None  # the local pool ignores the variable
    with pytest.raises(ConfigError, match="--scheduler: only with --executor dask"):
        scheduler_address("local", "tcp://h:1")
    pytest.importorskip("distributed")
    assert scheduler_address("dask", "tcp://h:1") == "tcp://h:1"  # the option wins
    assert scheduler_address("dask", None) == "tcp://env:8786"
    monkeypatch.delenv(SCHEDULER_ENV)
    assert scheduler_address("dask", None) is None  # a LocalCluster


def test_size_limit_is_checked_before_anything_is_written(tmp_path, monkeypatch):
    monkeypatch.setattr(planmod, "MAX_RUNS_WITHOUT_CONFIRM", 1)
    r = _sweep(tmp_path, "--set", "sim.max_time_s=3,25", "--record", "none")
    assert_one_line_error(r, "--yes", "2 runs", "limit 1")
    assert not (tmp_path / "e").exists()
    r = _sweep(tmp_path, "--set", "sim.max_time_s=3,25", "--record", "none", "--yes",
               "--workers", "1")
    assert r.exit_code == 0, r.output
    assert "2 done (1 reached the goal, 1 missed it), 0 errors, 0 skipped" in r.output


def test_dry_run_shows_the_grid_and_writes_nothing(tmp_path):
    r = _sweep(tmp_path, "--dry-run", "--set", "sim.max_time_s=3,25")
    assert r.exit_code == 0, r.output
    assert "words: 2 runs (0 already done, 2 to run in" in r.output
    assert "sim.max_time_s" in r.output
    assert not (tmp_path / "e").exists()


def test_sweep_resumes_and_skips_what_is_stored(tmp_path):
    args = ["--set", "sim.max_time_s=3,25", "--record", "none", "--workers", "1"]
    assert _sweep(tmp_path, *args).exit_code == 0
    r = _sweep(tmp_path, *args)
    assert r.exit_code == 0, r.output
    assert "skipping 2 of 2 runs already in" in r.output
    assert "0 done (0 reached the goal, 0 missed it), 0 errors, 2 skipped" in r.output
