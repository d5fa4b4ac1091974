"""``purevfh record`` (re-simulate stored runs into recordings) and ``replay``'s refusals that
need no viewer; the viewer itself is tested in tests/test_replay.py and the recordings' contents
in tests/test_recording.py."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.recording import run as recording
from purevfh.store.experiment import Experiment

from .conftest import assert_one_line_error
from .test_cli_output import BASE

runner = CliRunner()


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """Experiment 'words': two runs (3 s times out, 25 s reaches the goal), nothing recorded."""
    tmp = tmp_path_factory.mktemp("rec")
    (tmp / "c.toml").write_text(BASE)
    root = tmp / "exp"
    r = runner.invoke(app, ["run", str(tmp / "c.toml"), "--root", str(root), "--record", "none",
                            "--set", "sim.max_time_s=3,25"])
    assert r.exit_code == 0, r.output
    assert not (root / "words" / "recordings").exists()
    return root


def test_record_writes_a_run_file_that_is_the_stored_run(stored):
    exp = Experiment("words", stored)
    m = exp.read_metrics()
    rid = m.loc[m["sim.max_time_s"] == 3.0, "run_id"].iloc[0]
    r = runner.invoke(app, ["record", "words", rid[:8], "--root", str(stored),
                            "--record-detail", "summary"], env={"COLUMNS": "400"})
    assert r.exit_code == 0, r.output
    path = exp.recordings_dir / f"{rid}.rrd"
    assert r.stdout.strip() == str(path)
    rec = recording.read_recording(path)
    assert json.loads(rec["properties"]["config"]["run"][0])["run_id"] == rid
    # re-simulated deterministically: the trail is the stored trajectory (run keeps every step)
    t = exp.read_trajectories([rid]).sort_values("step")
    xy = recording.trail_positions(rec)
    assert t["step"].tolist() == list(range(len(xy)))
    assert np.array_equal(xy[:, 0], t["x_m"].to_numpy())


def test_record_overview(stored):
    r = runner.invoke(app, ["record", "words", "--overview", "--root", str(stored)])
    assert r.exit_code == 0, r.output
    assert "overview of 2 runs" in r.stdout
    assert (stored / "words" / "recordings" / "overview.rrd").stat().st_size > 1000


def test_record_needs_run_ids_or_overview(stored):
    assert_one_line_error(runner.invoke(app, ["record", "words", "--root", str(stored)]),
                          "give RUN_ID... or --overview")


def test_record_unknown_run_is_one_line(stored):
    r = runner.invoke(app, ["record", "words", "ffffffff", "--root", str(stored)])
    assert r.exit_code == 2 and "ffffffff" in r.output and "Traceback" not in r.output


def test_replay_refuses_a_bad_port_before_any_work(stored):
    r = runner.invoke(app, ["replay", "words", "p/box", "--root", str(stored), "--web",
                            "--web-port", "0"])
    assert_one_line_error(r, "--web-port: must be >= 1, got 0")
