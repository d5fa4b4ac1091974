"""The wheel: built from the sources, installed (not editable) in a fresh venv, it runs a BARN
world from a directory outside the checkout, reading the worlds from its own package data
(issue 24: the worlds were not in the wheel, so `pip install .` on a cluster worker failed)."""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from purevfh.worlds import barn, barn_course, barn_difficulty

REPO = Path(__file__).resolve().parents[1]

#: configs/barn.toml's robot and controller (its default configuration) on world 0, path mode,
#: 15 s of simulated time (the reference path is 7.4 m long).
CONFIG = """
[experiment]
name = "wheel_barn"

[sim]
max_time_s = 15.0

[robot]
radius_m = 0.267
track_width_m = 0.376
wheel_radius_m = 0.098
max_wheel_speed_radps = 20.41
max_omega_radps = 4.0

[sensor]
range_max_m = 4.0

[pure_pursuit]
goal_radius_m = 1.0
speed_mps = 1.0
lookahead_m = 1.0

[vfh]
d_max_m = 2.0

[scenario]
barn_world = 0
barn_mode = "path"
"""


def _run(args, cwd, env):
    out = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, f"{args[:3]}...: {out.stdout[-2000:]}\n{out.stderr[-2000:]}"
    return out.stdout


def _build_wheel(tmp: Path, env) -> Path:
    """The wheel of a copy of the sources pip packs (as from a fresh clone: no build/ or
    egg-info leftovers, nothing written into the checkout); pip's own isolated build."""
    src = tmp / "src"
    src.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / f, src / f)
    shutil.copytree(REPO / "purevfh", src / "purevfh",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp / "dist"),
          str(src)], tmp, env)
    (wheel,) = (tmp / "dist").glob("purevfh-*.whl")
    return wheel


def _fresh_venv(tmp: Path, env) -> Path:
    """A venv with nothing of purevfh; the dependencies (numpy, numba, ...) from this test's
    environment through a .pth line, i.e. after the venv's own site-packages and without that
    environment's .pth files (so its editable purevfh, if any, is not importable)."""
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp, env)
    py = venv / "bin" / "python"
    own = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                    tmp, env).strip())
    (own / "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    return venv


def test_wheel_installs_and_runs_a_barn_world_outside_the_checkout(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    wheel = _build_wheel(tmp_path, env)
    venv = _fresh_venv(tmp_path, env)
    py = venv / "bin" / "python"
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
          "--no-index", "-q", str(wheel)], tmp_path, env)
    work = tmp_path / "elsewhere"
    work.mkdir()
    # purevfh, its world files and difficulty table come from the installed wheel, not from
    # this checkout
    where = _run([str(py), "-c", "import purevfh.worlds.barn as b; print(b.__file__); "
                  "print(*b.world_files(299)); print(b.DIFFICULTY_TABLE)"], work, env).split()
    assert len(where) == 4
    for f in where:
        assert Path(f).resolve().is_relative_to(venv.resolve()), f
        assert Path(f).is_file()
    (work / "tiny.toml").write_text(CONFIG)
    _run([str(venv / "bin" / "purevfh"), "run", "tiny.toml", "--engine", "numpy",
          "--record", "none", "--root", "exp"], work, env)
    (part,) = (work / "exp" / "wheel_barn" / "metrics").glob("*.parquet")
    m = pd.read_parquet(part)
    assert len(m) == 1 and int(m["scenario.barn_world"].iloc[0]) == 0
    # the world's measures and reference length come from the wheel's difficulty table: the
    # same row as this checkout's table (world 0)
    lines = barn_difficulty.DIFFICULTY_TABLE.read_text().splitlines()
    row = dict(zip(lines[0].split("\t"), lines[1].split("\t"), strict=True))
    assert row["world"] == "0"
    for c in barn_difficulty.MEASURES:
        assert m[f"barn_{c}"].iloc[0] == float(row[c]), c
    # the challenge course's reference length is run.py's (start -> converted A* path -> goal),
    # from the wheel's path file: the same as this checkout computes
    want = barn_course.reference_length_m(barn.load_world(0).path_points, "v2024")
    assert m["barn_path_length_m"].iloc[0] == pytest.approx(want, rel=1e-12)


def test_a_world_resolved_by_another_install_is_read_from_this_ones_package_data():
    # a cluster worker gets the client's resolved runs: the grid table holds the client's
    # absolute path, which the worker's install need not have; the relative name
    # maps/barn/grid_20.npy finds the worker's own copy, whose content hash must match
    from purevfh.model.errors import ConfigError
    from purevfh.worlds import barn
    from purevfh.worlds.occupancy import grid_from_table, load_barn_grid

    table = dict(barn.load_world(20).layout["grid"])
    assert table["file"] == "maps/barn/grid_20.npy"
    table["path"] = "/elsewhere/site-packages/purevfh/worlds/data/maps/barn/grid_20.npy"
    g = grid_from_table(table)
    assert g.sha256 == table["sha256"]
    np.testing.assert_array_equal(g.occupied, load_barn_grid(barn.world_files(20)[0]).occupied)
    # another world's file by that name is refused by its content
    wrong = dict(table, file="maps/barn/grid_21.npy",
                 path="/elsewhere/maps/barn/grid_21.npy")
    with pytest.raises(ConfigError, match="content changed"):
        grid_from_table(wrong)
    # a name outside the package data is not looked up there
    with pytest.raises(ConfigError, match="no such file"):
        grid_from_table(dict(table, file="../maps/barn/grid_20.npy", path="/elsewhere/x.npy"))
