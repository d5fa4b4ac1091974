"""Occupancy-grid worlds through the whole tool: sweep -> recording -> report."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.recording.run import read_recording
from purevfh.store.experiment import Experiment
from purevfh.worlds.occupancy import load_barn_grid

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]


def test_barn_world_sweep_record_and_report(tmp_path):
    rr.set_strict_mode(True)
    maps = REPO / "configs" / "maps" / "barn"
    cfg = tmp_path / "b.toml"
    cfg.write_text(f"""
[experiment]
name = "b"
[sim]
max_time_s = 4.0
[pure_pursuit]
goal_radius_m = 1.0
[paths]
p = {{ file = "{maps / 'path_20.npy'}", format = "barn" }}
[layouts.w]
bounds = [-1.0, 0.0, 5.5, 4.5]
grid = {{ file = "{maps / 'grid_20.npy'}", format = "barn" }}
[scenario]
path = "p"
layout = "w"
""")
    r = runner.invoke(app, ["sweep", str(cfg), "--root", str(tmp_path / "e"), "--workers", "1",
                            "--record", "all", "--trajectories", "all"])
    assert r.exit_code == 0, r.output
    exp = Experiment("b", tmp_path / "e")
    from purevfh.recording.batch import covered, extract_run

    ((run_id, batch),) = covered(exp.recordings_dir).items()  # the sweep's batch recording
    data = read_recording(extract_run(batch, run_id, tmp_path / "run.rrd"))  # replay's file
    # The recording draws one box per occupied cell of the grid.
    grid = load_barn_grid(maps / "grid_20.npy")
    boxes = data["static"]["/world/obstacles/grid"]
    n_boxes = len(next(v for k, v in boxes.items() if "centers" in k.lower()))
    assert n_boxes == int(np.count_nonzero(grid.occupied))
    r = runner.invoke(app, ["report", "b", "--root", str(tmp_path / "e"), "-o",
                            str(tmp_path / "rep")])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "rep" / "figures" / "trajectories_w.png").exists()
    assert "cannot be rebuilt" not in (tmp_path / "rep" / "report.md").read_text()
