"""What the command line prints: units and brackets survive (no rich markup anywhere), flags
render as flags, every command has an example, and the words `errors` / `missed` are distinct.

Everything goes through Typer's CliRunner, so tables, help and errors are rendered by the real
consoles of ``purevfh.cli.app``.
"""

from __future__ import annotations

import re

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.recording import select

from .conftest import assert_one_line_error as _one_line_error
from .conftest import config_toml

runner = CliRunner()

# 8 m straight path at 0.5 m/s: the goal needs ~16 s of simulated time, so max_time_s = 3
# always times out (missed) and 25 always arrives (see tests/test_cli_run.py).
BASE = config_toml(name="words").text


def _cfg(tmp_path, text=BASE, name="c.toml"):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_run_table_headers_keep_their_units(tmp_path):
    # Wide enough that no header wraps (at 80 columns they wrap at spaces, still whole).
    r = runner.invoke(app, ["run", str(_cfg(tmp_path)), "--root", str(tmp_path / "e"),
                            "--record", "none"], env={"COLUMNS": "200"})
    assert r.exit_code == 0, r.output
    for h in ("time [s]", "CTE rms [m]", "CTE max [m]", "min clear. [m]",
              "ang.acc rms [rad/s²]", "recovery [s]"):
        assert h in r.output, h
    assert "1/1 reached the goal (0 missed)" in r.output


@pytest.mark.parametrize("paths,needle", [
    ("p = [[1, 2]]", "expected a list of at least two [x, y] points"),
    ("p = [[1, 2], [3]]", "paths.p[1]: expected [x, y], two finite numbers"),
])
def test_config_errors_keep_their_brackets(tmp_path, paths, needle):
    cfg = _cfg(tmp_path, BASE.replace("p = [[1, 2], [9, 2]]", paths))
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "e")])
    _one_line_error(r, needle)


def test_file_names_with_brackets_are_printed_as_given(tmp_path):
    (tmp_path / "bad").mkdir()
    missing = tmp_path / "bad" / "[red]x.toml"
    r = runner.invoke(app, ["run", str(missing), "--root", str(tmp_path / "e")])
    _one_line_error(r, "bad/[red]x.toml", "cannot read config")


def _help(*cmd):
    r = runner.invoke(app, [*cmd, "--help"])
    assert r.exit_code == 0, r.output
    return r.output


def test_help_keeps_brackets():
    assert "TOML config with an optional [sweep] table." in _help("sweep")
    assert "[default: experiments]" in _help("sweep")


def _commands():
    return sorted(c.name or c.callback.__name__ for c in app.registered_commands)


@pytest.mark.parametrize("flag,cmd", [("--dry-run", "sweep"), ("--force", "sweep"),
                                      ("--yes", "sweep"), ("--yes", "run"), ("--desc", "show"),
                                      ("--json", "show"), ("--web", "replay"),
                                      ("--json", "ls")])
def test_boolean_flags_render_as_flags(flag, cmd):
    # The option's line is the flag and its help: no value placeholder such as <bool>.
    line = next(ln for ln in _help(cmd).splitlines() if ln.strip().startswith(flag + " "))
    assert line.split()[1] != "<bool>" and "<bool>" not in line, line


def test_no_help_shows_a_bool_placeholder_and_every_command_has_an_example():
    top = _help()
    assert "Examples:" in top and "purevfh run configs/seed.toml" in top
    assert "--version" in top and "--install-completion" in top
    for cmd in _commands():
        text = _help(cmd)
        assert "<bool>" not in text, cmd
        assert re.search(r"^\s*Example: purevfh " + cmd.rstrip("_"), text, re.M), cmd


def test_errors_and_missed_are_distinct_words(tmp_path):
    cfg = _cfg(tmp_path)
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(tmp_path / "e"), "--workers", "1",
                            "--record", "none", "--set", "sim.max_time_s=3,25"])
    assert r.exit_code == 0, r.output
    # max_time_s = 3 times out, 25 reaches the goal (see BASE): one of each, nothing raised.
    assert "2 done (1 reached the goal, 1 missed it), 0 errors, 0 skipped" in r.output
    assert "failed" not in r.output
    for cmd in ("run", "sweep"):
        text = _help(cmd)
        assert "missed[:N] (did not reach the goal, errors included; alias failed)" in \
            " ".join(text.split())


def test_record_failed_is_an_alias_of_missed():
    df = pd.DataFrame({"run_id": list("abcd"), "success": [True, False, True, False],
                       "status": ["ok", "ok", "ok", "error"], "time_to_goal_s": [1.0] * 4,
                       "cte_rms_m": [0.0] * 4, "label": list("wxyz")})
    # b missed the goal, d raised (no goal either): both are "missed".
    assert select.select_runs(df, "missed") == ["b", "d"]
    assert select.select_runs(df, "failed") == select.select_runs(df, "missed")
    assert select.select_runs(df, "failed:1", seed=3) == \
        select.select_runs(df, "missed:1", seed=3)
