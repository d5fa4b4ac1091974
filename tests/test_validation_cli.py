"""Bad values through the command line (issue 12): exit code 2, one output line naming the key
and the limit, nothing simulated and nothing written."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app

from .conftest import assert_one_line_error as _one_line_exit_2
from .conftest import config_toml

runner = CliRunner()

BASE = config_toml(sim=None).text  # no [sim]: the cases below add their own
HUGE_AXIS = ('[sweep]\n"pure_pursuit.lookahead_m" = { start = 0.5, stop = 1e9, '
             'step = 0.001 }\n')


@pytest.fixture(autouse=True)
def no_simulation(monkeypatch):
    """Any simulation fails the test: every refusal here comes before it."""
    from purevfh.engine import runner as engine_runner
    from purevfh.study import tasks

    def boom(*a, **k):
        raise AssertionError("a batch ran")

    monkeypatch.setattr(engine_runner, "run_batch", boom)
    monkeypatch.setattr(tasks, "run_batch", boom)


@pytest.mark.parametrize("extra,needles", [
    ("[sensor]\nbeams = 10000000\n", ["sensor.beams", "<= 3600"]),
    ("[sim]\ndt_s = 1e-9\n", ["sim.dt_s", ">= 0.0001"]),
    ("[sim]\nmax_time_s = 1e9\n", ["sim.max_time_s", "<= 86400"]),
    ("[[scenarios]]\nseed = 18446744073709551616\n", ["scenarios[0]: scenario.seed",
                                                    "<= 9223372036854775807"]),
    ("[pure_pursuit]\nspeed_mps = 1e308\n", ["pure_pursuit.speed_mps", "<= 50"]),
    ("[layouts.box.generate]\ncount = 100000000\nregion = [2, -2, 8, 2]\n",
     ["layouts.box.generate.count", "10000"]),
    ("[[layouts.box.movers]]\nradius = 0.3\nposition = [3]\nvelocity = [0, 0]\n",
     ["layouts.box.movers[0].position", "two finite numbers", "got [3]"]),
])
def test_run_refuses_bad_values(tmp_path, extra, needles):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE + extra)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp")])
    _one_line_exit_2(r, str(cfg), *needles)
    assert not (tmp_path / "exp").exists()


def test_run_refuses_nan_geometry_degenerate_path_and_start_in_collision(tmp_path):
    box = {"bounds": [-6, -4, 16, 8]}
    cases = [
        ({"layouts": {"box": {**box, "circles": [[math.nan, 1.5, 0.3]]}}},
         ["layouts.box.circles[0]", "finite"]),
        ({"paths": {"p": [[1, 1], [1, 1]]}}, ["paths.p", "zero length"]),
        ({"layouts": {"box": {**box, "circles": [[1, 2, 0.5]]}}},
         ["paths.p[0]", "collision at t = 0"]),
    ]
    for i, (sections, needles) in enumerate(cases):
        cfg = config_toml(tmp_path, file=f"c{i}.toml", sim=None, **sections).path
        r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp")])
        _one_line_exit_2(r, *needles)
    assert not (tmp_path / "exp").exists()


def test_set_unknown_key_lists_sections_instead_of_a_meaningless_guess(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp"),
                            "--set", "foo.bar=1"])
    _one_line_exit_2(r, "--set: unknown key foo.bar (sections: layout, localization, "
                     "navigator")
    assert "vfh.a" not in r.output


def test_sweep_dry_run_counts_the_huge_axis_instead_of_building_it(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE + HUGE_AXIS)
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(tmp_path / "exp"), "--dry-run"])
    # (1e9 - 0.5) / 0.001 + 1 = 999,999,999,501 values against MAX_GRID_RUNS = 500,000
    _one_line_exit_2(r, "sweep.pure_pursuit.lookahead_m", "999999999501 values", "500000")
    assert not (tmp_path / "exp").exists()


def test_sweep_dry_run_refuses_a_grid_product_over_the_limit(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE + '[sweep]\nseeds = 1000\n"vfh.a" = { start = 1, stop = 9, num = 1000 }\n')
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(tmp_path / "exp"), "--dry-run"])
    _one_line_exit_2(r, "the grid has 1000000 runs", "vfh.a 1000 x seeds 1000", "500000")


def test_sweep_dry_run_huge_axis_in_a_real_process(tmp_path):
    """The installed entry point, as a user runs it: the count error, exit 2, one stderr line."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(BASE + HUGE_AXIS)
    p = subprocess.run([sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root",
                        str(tmp_path / "exp"), "--dry-run"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stdout == "" and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "999999999501 values" in p.stderr and "Traceback" not in p.stderr
