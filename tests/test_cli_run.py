"""`purevfh run` end to end and its error paths (Typer CliRunner)."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app

from .conftest import SEED_CONFIG, config_toml
from .conftest import assert_one_line_error as _one_line_error

runner = CliRunner()

BASE = config_toml().text  # 8 m at 0.5 m/s in 25 s: reaches the goal (conftest.LINE)


def _write(tmp_path, text):
    f = tmp_path / "c.toml"
    f.write_text(text)
    return f


def test_run_writes_metrics_and_trajectories(tmp_path):
    cfg = _write(tmp_path, BASE)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp"), "--name", "t",
                            "--set", "pure_pursuit.lookahead_m=0.5,1.0"])
    assert r.exit_code == 0, r.output
    m = pd.read_parquet(tmp_path / "exp" / "t" / "metrics")
    assert len(m) == 2 and set(m["pure_pursuit.lookahead_m"]) == {0.5, 1.0}
    assert m["success"].all()
    tr = pd.read_parquet(tmp_path / "exp" / "t" / "trajectories")
    assert set(tr["run_id"]) == set(m["run_id"])
    # Trajectory rows per run = steps + 1 (the initial state included).
    per_run = tr.groupby("run_id").size()
    assert all(per_run[rid] == steps + 1 for rid, steps in zip(m["run_id"], m["steps"],
                                                                strict=True))
    assert (tmp_path / "exp" / "t" / "manifest.json").exists()


@pytest.mark.parametrize("text,needles", [
    (BASE + "[pure_pursuit]\nlookahed_m = 1.0\n", ["pure_pursuit.lookahed_m",
                                                   "pure_pursuit.lookahead_m"]),
    (BASE + "[pure_pursuit]\nlookahead_m = \"far\"\n", ["pure_pursuit.lookahead_m", "float"]),
    (BASE + "[pure_pursuit]\nlookahead_m = -1.0\n", ["pure_pursuit.lookahead_m", "> 0"]),
    (BASE + "[vfh]\nsectors = 90.5\n", ["vfh.sectors", "int"]),
    (BASE.replace("[9, 2]", "[30, 2]"), ["paths.p[1]", "outside"]),
    (BASE.replace('layout = "box"', 'layout = "bx"'), ["scenario.layout", "box"]),
    (BASE + "[robt]\nradius_m = 1\n", ["robt", "robot"]),
    ("this is = not toml [", ["invalid TOML"]),
])
def test_bad_config_gives_one_line_error_exit_2(tmp_path, text, needles):
    cfg = _write(tmp_path, text)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp")])
    _one_line_error(r, str(cfg), *needles)
    assert not (tmp_path / "exp").exists()  # nothing written


def test_bad_override_and_missing_file(tmp_path):
    r = runner.invoke(app, ["run", str(SEED_CONFIG), "--root", str(tmp_path),
                            "--set", "vfh.s_max=0"])
    _one_line_error(r, "vfh.s_max")
    r = runner.invoke(app, ["run", str(tmp_path / "nope.toml"), "--root", str(tmp_path)])
    _one_line_error(r, "nope.toml")


# --- one recording path (issue 23.5) -----------------------------------------------------------
@pytest.mark.parametrize("detail", ["summary", "full"])
def test_run_records_from_the_batch_result_without_re_simulating(tmp_path, monkeypatch, detail):
    # purevfh run recorded its chosen runs by simulating them again (record_specs) while sweep
    # recorded them from the batch it had just run; both now take the sweep's path
    # (purevfh.study.tasks.RecordingBatch). Re-simulating would raise here.
    import json

    import numpy as np

    from purevfh.recording import run as recording
    from purevfh.recording.batch import covered
    from purevfh.store.experiment import Experiment

    def re_simulated(*a, **k):
        raise AssertionError("the recording re-simulated the run")

    monkeypatch.setattr(recording, "record_specs", re_simulated)
    monkeypatch.setattr(recording, "simulate_captured", re_simulated)
    cfg = _write(tmp_path, BASE)
    r = runner.invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp"), "--name", "t",
                            "--set", "sim.max_time_s=3,25", "--record", "missed",
                            "--record-detail", detail])
    assert r.exit_code == 0, r.output
    exp = Experiment("t", tmp_path / "exp")
    m = exp.read_metrics()
    # 3 s times out on the 8 m path at 0.5 m/s, 25 s reaches the goal: one missed run
    (missed,) = m.loc[~m["success"], "run_id"]
    batches = covered(exp.recordings_dir)
    assert list(batches) == [missed]
    assert "recorded 1 run(s) (missed)" in r.output
    rec = recording.read_recording(batches[missed])
    info = json.loads(rec["static"][f"/runs/{missed}/info/config"]["run"][0])
    assert info["run_id"] == missed and info["detail"] == detail
    # the recording is the stored run: run stores every step (trajectories all), float32 both
    t = exp.read_trajectories([missed]).sort_values("step")
    xy = recording.trail_positions(rec, f"/runs/{missed}/world/robot/trail")
    assert t["step"].tolist() == list(range(len(xy)))
    assert np.array_equal(xy[:, 0], t["x_m"].to_numpy())
    assert np.array_equal(-xy[:, 1], t["y_m"].to_numpy())  # y negated in the viewer


def test_run_records_the_same_numbers_as_without_recording(tmp_path):
    # recording from the batch (full detail runs the batch with capture) changes no number
    cfg = _write(tmp_path, BASE)
    args = ["run", str(cfg), "--root", str(tmp_path / "exp"), "--set", "sim.max_time_s=3,25"]
    assert runner.invoke(app, [*args, "--name", "a", "--record", "none"]).exit_code == 0
    assert runner.invoke(app, [*args, "--name", "b", "--record", "all"]).exit_code == 0
    a = pd.read_parquet(tmp_path / "exp" / "a" / "metrics").sort_values("run_id")
    b = pd.read_parquet(tmp_path / "exp" / "b" / "metrics").sort_values("run_id")
    cols = [c for c in a.columns if c not in ("wall_time_s", "written_ns")]
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True), b[cols].reset_index(drop=True))


@pytest.mark.parametrize("cmd", [["run"], ["sweep", "--dry-run"]])
def test_the_record_rule_is_checked_once(tmp_path, monkeypatch, cmd):
    # --record was checked by its option callback and again in the command's body
    from purevfh.recording import select

    calls = []
    real = select.check_rule
    monkeypatch.setattr(select, "check_rule", lambda rule: (calls.append(rule), real(rule))[1])
    cfg = _write(tmp_path, BASE)
    r = runner.invoke(app, [cmd[0], str(cfg), "--root", str(tmp_path / "exp"), *cmd[1:],
                            "--record", "missed:2"])
    assert r.exit_code == 0, r.output
    assert calls == ["missed:2"]
