"""Issue 11, case 1: experiment names cannot escape the store (one validated form everywhere)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import StoreError
from purevfh.store.experiment import Experiment, check_name

runner = CliRunner()

BAD = ["../escape", "/abs/dir", "..", ".", "", "a/b", ".hidden", "a\\b", "x" * 129, "-dash",
       "sp ace", "tab\tx", "nul\0x"]


@pytest.mark.parametrize("name", BAD)
def test_bad_names_refused(name, tmp_path):
    with pytest.raises(StoreError, match="invalid experiment name"):
        Experiment(name, tmp_path)


@pytest.mark.parametrize("name", ["seed", "seed_study", "a.b-c_1", "0", "X" * 128])
def test_good_names_accepted(name, tmp_path):
    assert check_name(name) == name
    assert Experiment(name, tmp_path).dir == tmp_path / name


def _listing(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


@pytest.mark.parametrize("cmd", ["run", "sweep"])
@pytest.mark.parametrize("name", ["../escape", "..", ".", "", "a/b"])
def test_cli_name_refused_nothing_written(cmd, name, tmp_path):
    from tests.conftest import SEED_CONFIG

    root = tmp_path / "store" / "experiments"
    root.mkdir(parents=True)
    r = runner.invoke(app, [cmd, str(SEED_CONFIG), "--name", name, "--root", str(root),
                            "--record", "none"])
    assert r.exit_code == 2, r.output
    assert "invalid experiment name" in r.output
    assert len(r.output.strip().splitlines()) == 1  # one line, no traceback
    assert _listing(tmp_path) == ["store", "store/experiments"]  # nothing written anywhere


def test_toml_experiment_name_refused(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[experiment]\nname = "../../x"\n[paths]\np = [[0, 0], [1, 0]]\n'
                   '[layouts.b]\nbounds = [-5, -5, 5, 5]\n[scenario]\npath = "p"\nlayout = "b"\n')
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "e")])
    assert r.exit_code == 2 and "experiment.name" in r.output, r.output
    assert not (tmp_path / "e").exists() and not (tmp_path.parent / "x").exists()


@pytest.mark.parametrize("cmd", [["show"], ["report"], ["record", "--", "x"],
                                 ["replay", "--", "x"]])
def test_readers_refuse_escaping_names(cmd, tmp_path):
    outside = tmp_path / "escape"
    (outside / "metrics").mkdir(parents=True)  # an experiment-looking dir beside the store
    root = tmp_path / "experiments"
    root.mkdir()
    args = [cmd[0], "../escape", *cmd[1:], "--root", str(root)]
    if cmd[0] in ("record", "replay"):
        args = [cmd[0], "--root", str(root), "../escape", "x"]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert "invalid experiment name" in r.output
