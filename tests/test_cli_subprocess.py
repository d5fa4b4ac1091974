"""One real process per command family (run, sweep, show/ls, params/config, report,
record/replay help), and the light start-up: ``import purevfh.cli.app`` loads no NumPy, pandas,
numba or Rerun (help and shell completion must answer without them)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib

import pytest

from .test_cli_output import BASE


def _cli(*args, cwd=None, env=None, code=0):
    p = subprocess.run([sys.executable, "-m", "purevfh.cli", *map(str, args)], cwd=cwd,
                       capture_output=True, text=True, timeout=300,
                       env={**os.environ, "COLUMNS": "100", **(env or {})})
    assert p.returncode == code, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    return p


def test_import_is_light():
    code = ("import sys, purevfh.cli; print([m for m in ('numpy', 'pandas', 'numba', 'rerun', "
            "'pyarrow', 'matplotlib') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert out.strip() == "[]"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sub")
    cfg = tmp / "c.toml"
    cfg.write_text(BASE)
    return {"cfg": cfg, "root": tmp / "exp", "tmp": tmp}


def test_run_sweep_show_ls_config_report_record_in_real_processes(store):
    cfg, root = store["cfg"], store["root"]
    p = _cli("run", cfg, "--root", root, "--record", "none")
    assert "time [s]" in p.stdout and "1/1 reached the goal (0 missed)" in p.stdout
    p = _cli("sweep", cfg, "--root", root, "--name", "sw", "--workers", "1", "--record", "none",
             "--set", "sim.max_time_s=3,25")
    # 3 s times out, 25 s reaches the goal (tests/test_cli_output.py BASE).
    assert "2 done (1 reached the goal, 1 missed it), 0 errors, 0 skipped" in p.stdout
    p = _cli("ls", "--root", root, "--json")
    assert {r["name"]: r["runs"] for r in json.loads(p.stdout)} == {"sw": 2, "words": 1}
    p = _cli("show", "sw", "--root", root, "--format", "csv", "--columns", "success",
             "--by", "success")
    lines = p.stdout.splitlines()
    assert lines[0] == "run_id,label,success" and lines[1].endswith(",False")
    p = _cli("params", "--format", "json")
    assert len(json.loads(p.stdout)) > 30
    p = _cli("config", "sw", lines[1].split(",")[0], "--root", root)
    assert tomllib.loads(p.stdout)["sim"]["max_time_s"] == 3.0  # the run that timed out
    p = _cli("report", "wods", "--root", root, code=2)
    assert p.stderr.strip() == f"error: no experiment 'wods' in {root}; did you mean words?"
    for cmd in ("record", "replay", "report"):
        assert "Example: purevfh " + cmd in _cli(cmd, "--help").stdout


def test_help_and_version_in_a_real_process():
    p = _cli("--help")
    assert "Examples:" in p.stdout and "<bool>" not in p.stdout
    assert _cli("--version").stdout.strip() == "purevfh 0.1.0"
