"""``purevfh bench --scenario / --against / --recording / --irsim``: the side-by-side figures
measured in fresh subprocesses (purevfh.study.bench_compare, bench_child.py). Structure and
counts only, no timing: the figures' robot-steps are exact (steps of the runs simulated), the
rates are only checked positive."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.study import bench_compare as bc
from tests.conftest import assert_one_line_error

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]  # this checkout: holds purevfh/ and configs/


def _json(res) -> dict:
    assert res.exit_code == 0, res.output
    return json.loads(next(x for x in res.output.splitlines()[::-1] if x.startswith("{")))


@pytest.mark.parametrize(("args", "needle"), [
    (["--scenario", "moon"], "--scenario: expected a comma list of standard | seed | barn, got "
                             "'moon'"),
    (["--scenario", "standard,"], None),  # a trailing comma is fine: checked below
    (["--against", "/nonexistent-checkout"], "--against /nonexistent-checkout: no purevfh "
                                             "package there"),
    (["--irsim-python", "/nonexistent/python"], "--irsim-python /nonexistent/python: cannot "
                                                "import irsim"),
    (["--scenario", "seed", "--world", "grid"], "--world grid: not with --scenario"),
    (["--scenario", "seed", "--seed-set", "nokey"], "--seed-set: --set nokey: expected "
                                                    "key=value"),
    (["--scenario", "barn", "--barn-worlds", "0"], "--barn-worlds: must be >= 1, got 0"),
    (["--scenario", "seed", "--sweep-workers", "0"], "--sweep-workers: must be >= 1, got 0"),
])
def test_bad_options_are_one_line(args, needle):
    if needle is None:
        assert bc.parse_scenarios(args[1]) == ["standard"]
        return
    assert_one_line_error(runner.invoke(app, ["bench", *args]), needle)


def test_against_a_directory_without_configs_is_refused(tmp_path):
    (tmp_path / "purevfh").mkdir()
    (tmp_path / "purevfh" / "__init__.py").write_text("")
    assert_one_line_error(runner.invoke(app, ["bench", "--against", str(tmp_path)]),
                          "no configs/ directory beside purevfh/")


def test_each_scenario_kernel_figure_counts_its_steps():
    """2 lanes x 5 steps of each scenario: every lane runs steps 0..5 (6 robot-steps; none can
    end sooner: the standard start keeps 1.5 m from every circle, the seed study's and BARN's
    robots start at rest away from obstacles and need more than 0.25 s to reach one)."""
    doc = _json(runner.invoke(app, ["bench", "--scenario", "standard,seed,barn", "--lanes", "2",
                                    "--steps", "5", "--repeats", "1", "--no-e2e", "--json"]))
    rows = doc["figures"]
    assert [r["figure"] for r in rows] == [f"kernel {s} 2 lanes" for s in bc.SCENARIOS]
    assert list(doc["sides"]) == ["new"]
    for r in rows:
        new = r["new"]
        assert new["robot_steps"] == 2 * 6 and new["robot_steps_equal"]
        assert new["robot_steps_per_cpu_s"] > 0 and new["robot_steps_per_s"] > 0
        assert "ratio_robot_steps_per_cpu_s" not in r  # one side: no ratio


def test_against_this_checkout_gives_equal_steps_and_a_ratio(capsys):
    """--against the worktree itself: both sides run the same code, so the same robot-steps;
    the ratio is computed from the two runs (its value is timing, not asserted)."""
    doc = _json(runner.invoke(app, ["bench", "--scenario", "standard", "--lanes", "3",
                                    "--steps", "4", "--repeats", "2", "--against", str(ROOT),
                                    "--json"]))
    (r,) = doc["figures"]
    assert doc["sides"] == {"new": str(ROOT), "old": str(ROOT)}
    assert r["new"]["robot_steps"] == r["old"]["robot_steps"] == 3 * 5  # steps 0..4 per lane
    assert r["new"]["repeats"] == r["old"]["repeats"] == 2
    assert r["ratio_robot_steps_per_cpu_s"] > 0 and r["ratio_robot_steps_per_s"] > 0
    bc.print_table(doc["figures"], {}, ["new", "old"], 2)  # the human table of the same figures
    out = capsys.readouterr().out.splitlines()
    assert "ratio/cpu" in out[1] and out[2].startswith("kernel standard 3 lanes") and "x" in out[2]
    assert out[3].split()[:2] == ["old", "15"]
    assert r["new"]["passes"] >= 1  # simulated again until 0.3 CPU-s


#: The smallest seed study: one configuration (every axis fixed) x 12 scenarios x 2 seeds = 24
#: runs of at most 0.5 s (10 steps).
TINY_SEED = ["pure_pursuit.lookahead_m=1.0", "pure_pursuit.speed_mps=1.0", "vfh.sectors=180",
             "vfh.valley_threshold=2.0", "vfh.prev_direction_weight=0", "sim.max_time_s=0.5"]


def test_recording_figures():
    """The three recording sweeps of the same 24 runs of the seed study as fresh subprocesses:
    robot-steps from the stored metrics, equal for every --record mode (the same runs), .rrd
    bytes only when recording. One worker: the sweep runs its batches in the client (the
    pool's CPU is tested by test_wrap_counts_the_pool_workers_cpu_and_rss)."""
    seed = [a for s in TINY_SEED for a in ("--seed-set", s)]
    doc = _json(runner.invoke(app, ["bench", "--scenario", "seed", "--lanes", "1", "--steps",
                                    "2", "--repeats", "1", "--recording", "--no-e2e",
                                    "--sweep-workers",
                                    "1", "--json", *seed]))
    rows = {r["figure"]: r["new"] for r in doc["figures"]}
    assert list(rows) == ["kernel seed 1 lanes", "record none", "record summary", "record full"]
    sweep = rows["record none"]
    assert sweep["runs"] == 24 and 24 <= sweep["robot_steps"] <= 24 * 11
    for m in ("none", "summary", "full"):
        x = rows[f"record {m}"]
        assert x["robot_steps"] == sweep["robot_steps"] and x["runs"] == 24
        assert x["cpu_s"] >= x["client_cpu_s"] > 0
        assert (x["rrd_bytes"] > 0) == (m != "none")
    rec = doc["recording"]["new"]
    for m in ("summary", "full"):
        assert rec[m]["bytes_per_recorded_step"] > 0 and rec[m]["cpu_ratio_to_none"] > 0
    # full detail stores scans and histograms besides what summary stores
    assert rec["full"]["bytes_per_recorded_step"] > rec["summary"]["bytes_per_recorded_step"]


def test_end_to_end_figures_are_the_whole_seed_study_and_the_chosen_barn_worlds():
    """--e2e: the seed study with only --seed-set's narrowing (none: all 8,640 runs) and BARN on
    --barn-worlds evenly spaced worlds (1: world 0 only, x 16 runs: 2 modes x 2 variants x
    2 rules x 2 speeds)."""
    figs = bc.plan_figures(["seed"], [1], 5, e2e=True, recording=False, irsim_python=None,
                           seed_set={}, barn_worlds=1, sweep_workers=2)
    assert [f.label for f in figs] == ["kernel seed 1 lanes", "sweep seed_study"]
    assert figs[1].args == {"config": "seed_study.toml", "workers": 2, "set": {}}
    figs = bc.plan_figures(["barn"], [1], 5, e2e=True, recording=False, irsim_python=None,
                           seed_set={}, barn_worlds=1, sweep_workers=1)
    assert [f.label for f in figs] == ["kernel barn 1 lanes", "sweep barn (1 worlds)"]
    assert figs[1].args["set"] == {"scenario.barn_world": "0"}
    # 20 worlds: every 15th, 0..285; 300: the whole config (no --set)
    figs = bc.plan_figures(["barn"], [1], 5, e2e=True, recording=False, irsim_python=None,
                           seed_set={}, barn_worlds=20, sweep_workers=1)
    assert figs[1].args["set"]["scenario.barn_world"] == ",".join(str(15 * i) for i in range(20))
    figs = bc.plan_figures(["barn"], [1], 5, e2e=True, recording=False, irsim_python=None,
                           seed_set={}, barn_worlds=300, sweep_workers=1)
    assert figs[1].args["set"] == {}


#: A client whose forkserver pool worker burns >= 0.5 s of CPU and touches 64 MiB, then exits.
POOL_CLIENT = """
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

def work(_):
    buf = bytearray(64 << 20)
    for i in range(0, len(buf), 4096):
        buf[i] = 1
    c0 = time.process_time()
    while time.process_time() - c0 < 0.5:
        pass
    return len(buf)

if __name__ == "__main__":
    with ProcessPoolExecutor(1, mp_context=get_context("forkserver")) as pool:
        print(list(pool.map(work, [0])))
"""


def test_wrap_counts_the_pool_workers_cpu_and_rss(tmp_path):
    """bench_child's wrap: the forkserver worker's CPU (>= 0.5 s by construction) is counted
    although the forkserver outlives the client (a child subreaper reaps it), and the workers'
    peak RSS (VmHWM) sees the 64 MiB the worker touched."""
    script = tmp_path / "client.py"
    script.write_text(POOL_CLIENT)
    r = subprocess.run([sys.executable, str(bc.CHILD), "wrap", str(tmp_path / "log"), "--",
                        sys.executable, str(script)], capture_output=True, text=True, check=True)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["returncode"] == 0 and out["subreaper"]
    assert out["cpu_s"] - out["client_cpu_s"] >= 0.5
    assert out["workers_peak_rss_kb"] >= 64 * 1024


def test_the_child_refuses_an_unknown_mode():
    r = subprocess.run([sys.executable, str(bc.CHILD), "nope"], capture_output=True, text=True,
                       check=False)
    assert r.returncode == 2 and "usage: bench_child.py" in r.stderr


def _irsim_python() -> str | None:
    # this interpreter, then one named by PUREVFH_IRSIM_PYTHON (IR-SIM kept in its own venv)
    for py in (sys.executable, os.environ.get("PUREVFH_IRSIM_PYTHON"), shutil.which("python3")):
        if py and subprocess.run([py, "-c", "import irsim"], capture_output=True,
                                 check=False).returncode == 0:
            return py
    return None


@pytest.mark.skipif(_irsim_python() is None, reason="IR-SIM (ir-sim==2.12.0) not installed")
def test_irsim_figure_and_ratio():
    """IR-SIM's 1 robot for 400 steps with a 180-beam lidar, beside the standard scenario."""
    doc = _json(runner.invoke(app, ["bench", "--scenario", "standard", "--lanes", "1",
                                    "--steps", "5", "--repeats", "1", "--irsim-python",
                                    _irsim_python(), "--json"]))
    ir = next(r for r in doc["figures"] if r["kind"] == "irsim")
    assert list(ir) == ["figure", "kind", "args", "irsim"]  # one IR-SIM, not a side
    assert ir["irsim"]["robot_steps"] == 400 and ir["irsim"]["beams"] == 180
    assert doc["irsim"]["robot_steps_per_cpu_s"] > 0
    assert list(doc["irsim"]["purevfh_over_irsim_per_core"]) == ["kernel standard 1 lanes (new)"]


def test_in_process_bench_gives_cpu_rates_beside_wall():
    """The in-process bench (no --scenario): each rate also per CPU-second; 2 lanes x 5 steps
    of the standard scenario are 2 x 6 robot-steps (steps 0..5; no lane can collide that soon),
    the grid world's the same (its start is free)."""
    from purevfh.study.bench import run_bench, run_grid_bench

    (row,) = run_bench([2], 5, workers=1, repeats=1)
    assert row["robot_steps"] == 12
    for k in ("robot_steps_per_cpu_s", "numpy_robot_steps_per_cpu_s",
              "single_robot_steps_per_cpu_s", "numpy_single_robot_steps_per_cpu_s"):
        assert row[k] > 0, k
    (grow,) = run_grid_bench([2], 5)
    assert grow["robot_steps"] == 12
    assert grow["robot_steps_per_cpu_s"] > 0 and grow["numpy_robot_steps_per_cpu_s"] > 0


def test_a_sweep_imports_the_side_it_measures_whatever_the_working_directory(tmp_path,
                                                                             monkeypatch):
    """``python -m`` puts the working directory ahead of PYTHONPATH: started from this
    checkout, the old side's sweeps once ran this checkout's code (both sides then stored the
    same robot-steps). A fake checkout whose ``purevfh.cli`` only writes down where it was
    imported from must be the one imported, with the bench started from this checkout."""
    fake = tmp_path / "fake"
    (fake / "purevfh" / "cli").mkdir(parents=True)
    (fake / "configs").mkdir()
    (fake / "purevfh" / "__init__.py").write_text("")
    (fake / "purevfh" / "cli" / "__init__.py").write_text("")
    (fake / "purevfh" / "cli" / "__main__.py").write_text(
        "import pathlib, purevfh\n"
        "pathlib.Path(purevfh.__file__).parents[1].joinpath('imported').write_text("
        "purevfh.__file__)\n")
    monkeypatch.chdir(bc.this_root())
    out = bc.measure_sweep(bc.Side("old", str(fake)), {"config": "seed_study.toml",
                                                      "workers": 1})
    assert (fake / "imported").read_text() == str(fake / "purevfh" / "__init__.py")
    assert (out["runs"], out["robot_steps"]) == (0, 0)  # the fake stored nothing
