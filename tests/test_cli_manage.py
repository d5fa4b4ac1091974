"""Experiment management (issue 26, what users of run trackers expect): ``purevfh rm``, ``mv``,
``tag`` (tags and a note, shown by ``ls``), ``diff`` (configs, axes, versions, metrics of shared
runs) and ``show`` across several experiments. Through CliRunner, against a real lock held by
another process, and once each in a real process."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import StoreError
from purevfh.store import manage
from purevfh.store.diff import MISSING, diff
from purevfh.store.experiment import Experiment

from .conftest import assert_one_line_error, sweep_toml
from .test_report import make_experiment

runner = CliRunner()
#: make_experiment's grid here: 2 lookaheads x 1 speed x 2 layouts x 2 paths x 2 seeds.
GRID = {"lookaheads": (0.5, 1.0), "speeds": (0.5,), "seeds": 2, "trajectories": False}
N_RUNS = 16


def _store(tmp_path, *names):
    root = tmp_path / "exp"
    for n in names:
        make_experiment(root, n, **GRID)
    return root


def _copy(root, src: str, dst: str, edit=None) -> pd.DataFrame:
    """Experiment ``dst`` as a copy of ``src`` (the same run ids), its metrics edited by
    ``edit(df) -> df``."""
    shutil.copytree(root / src, root / dst)
    exp = Experiment(dst, root)
    df = exp.read_metrics()
    if edit is not None:
        df = edit(df.copy())
        for p in exp.parts("metrics"):
            p.unlink()
        exp.write_part("metrics", "run", df)
    return df


def _args(root, *args):
    return [*map(str, args), "--root", str(root)]


@pytest.fixture
def other_process_lock():
    """Hold experiment locks from another process: ``hold(exp)`` returns its pid."""
    procs = []

    def hold(exp: Experiment) -> int:
        code = ("import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT);"
                " fcntl.flock(fd, fcntl.LOCK_EX); os.pwrite(fd, str(os.getpid()).encode(), 0);"
                " print('held', flush=True); time.sleep(120)")
        p = subprocess.Popen([sys.executable, "-c", code, str(exp.lock_path)],
                             stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().strip() == "held"
        procs.append(p)
        return p.pid

    yield hold
    for p in procs:
        p.kill()
        p.wait()


# ------------------------------------------------------------------------------------ rm


def test_rm_with_yes_removes_the_experiment_and_nothing_else(tmp_path):
    root = _store(tmp_path, "a", "b")
    r = runner.invoke(app, ["rm", *_args(root, "a"), "--yes"])
    assert r.exit_code == 0 and f"removed a ({root / 'a'})" in r.output, r.output
    assert sorted(p.name for p in root.iterdir()) == ["b"]  # no hidden leftover either
    ls = json.loads(runner.invoke(app, ["ls", "--root", str(root), "--json"]).output)
    assert [x["name"] for x in ls] == ["b"]


@pytest.mark.parametrize("answer,removed", [("y\n", True), ("n\n", False), ("", False)])
def test_rm_asks_first(tmp_path, answer, removed):
    root = _store(tmp_path, "a")
    r = runner.invoke(app, ["rm", *_args(root, "a")], input=answer)
    assert f"remove experiment a ({N_RUNS} runs, {root / 'a'})? [y/N]" in r.output
    assert (r.exit_code, (root / "a").exists()) == ((0, False) if removed else (1, True))
    if not removed:
        assert "a not removed (answer y, or add --yes)" in r.output


def test_rm_mv_tag_are_refused_while_another_process_writes(tmp_path, other_process_lock):
    root = _store(tmp_path, "a")
    pid = other_process_lock(Experiment("a", root))
    for args in (["rm", "a", "--yes"], ["mv", "a", "b"], ["tag", "a", "x"]):
        r = runner.invoke(app, [*args, "--root", str(root)])
        assert_one_line_error(r, "being written by another command", f"pid {pid}")
    assert (root / "a" / "manifest.json").exists() and not (root / "b").exists()
    assert not (root / "a" / manage.TAGS_FILE).exists()


def test_rm_vanishes_at_once_even_when_the_delete_fails(tmp_path, monkeypatch):
    # The directory is renamed aside first: a failed (or killed) delete leaves a hidden
    # directory, never a half-deleted experiment in the list.
    root = _store(tmp_path, "a")

    def fail(path):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(manage.shutil, "rmtree", fail)
    with pytest.raises(StoreError, match="removed a from the store, but .*could not be deleted"):
        manage.remove(Experiment("a", root))
    assert [p.name.startswith(".a.") and p.name.endswith(".tmp") for p in root.iterdir()] == [True]
    assert runner.invoke(app, ["ls", "--root", str(root), "--json"]).output.strip() == "[]"


def test_rm_of_an_unknown_experiment_is_one_line(tmp_path):
    root = _store(tmp_path, "alpha")
    assert_one_line_error(runner.invoke(app, ["rm", *_args(root, "alpah"), "--yes"]),
                          "no experiment 'alpah'", "did you mean alpha?")


# ------------------------------------------------------------------------------------ mv


def test_mv_renames_and_records_the_old_name(tmp_path):
    root = _store(tmp_path, "a")
    before = Experiment("a", root).read_metrics()
    r = runner.invoke(app, ["mv", *_args(root, "a", "b")])
    assert r.exit_code == 0 and f"renamed a to b ({root / 'b'})" in r.output, r.output
    assert not (root / "a").exists()
    exp = Experiment("b", root)
    pd.testing.assert_frame_equal(exp.read_metrics(), before)
    man = exp.read_manifest()
    assert man["experiment"] == "b" and [x["name"] for x in man["renamed_from"]] == ["a"]
    assert runner.invoke(app, ["check", "b", "--root", str(root)]).output.strip() == "b: ok"


@pytest.mark.parametrize("target", ["experiment", "file", "invalid", "same"])
def test_mv_refuses_a_taken_or_invalid_name(tmp_path, target):
    root = _store(tmp_path, "a", "b")
    new = {"experiment": "b", "file": "notes.txt", "invalid": "../x", "same": "a"}[target]
    if target == "file":
        (root / "notes.txt").write_text("mine")
    want = {"experiment": f"NEW: {root / 'b'} already exists",
            "file": f"NEW: {root / 'notes.txt'} already exists",
            "invalid": "NEW: invalid experiment name '../x'",
            "same": "NEW: 'a' is the experiment's name already"}[target]
    assert_one_line_error(runner.invoke(app, ["mv", *_args(root, "a", new)]), want)
    assert (root / "a" / "manifest.json").exists()
    if target == "file":
        assert (root / "notes.txt").read_text() == "mine"


# ----------------------------------------------------------------------------------- tag


def test_tags_and_note_are_stored_beside_the_manifest_and_shown_by_ls(tmp_path):
    root = _store(tmp_path, "a", "b")
    r = runner.invoke(app, ["tag", *_args(root, "a", "baseline", "v3", "baseline"),
                            "--note", "model 3, lab grid"])
    assert r.exit_code == 0 and "a: tags baseline, v3; note: model 3, lab grid" in r.output
    assert json.loads((root / "a" / "tags.json").read_text()) == {
        "tags": ["baseline", "v3"], "note": "model 3, lab grid"}
    ls = {x["name"]: x for x in json.loads(runner.invoke(
        app, ["ls", "--root", str(root), "--json"]).output)}
    assert (ls["a"]["tags"], ls["a"]["note"]) == (["baseline", "v3"], "model 3, lab grid")
    assert (ls["b"]["tags"], ls["b"]["note"]) == ([], "")
    table = runner.invoke(app, ["ls", "--root", str(root)], env={"COLUMNS": "200"}).output
    assert "tags" in table and "baseline, v3" in table and "model 3, lab grid" in table
    r = runner.invoke(app, ["tag", *_args(root, "a"), "--remove", "v3", "--note", ""])
    assert r.exit_code == 0 and "a: tags baseline" in r.output and "note" not in r.output
    assert runner.invoke(app, ["tag", *_args(root, "a")]).output.strip() == "a: tags baseline"


def test_ls_has_no_tag_columns_until_something_is_tagged(tmp_path):
    root = _store(tmp_path, "a")
    table = runner.invoke(app, ["ls", "--root", str(root)], env={"COLUMNS": "200"}).output
    assert "tags" not in table and "note" not in table


@pytest.mark.parametrize("args,want", [
    (["a", "has space"], "TAG: invalid tag 'has space'"),
    (["a", "ok", "--remove", "nope"], "--remove: a has no tag 'nope' (tags: none)"),
    (["a", "--note", "two\nlines"], "--note: expected one line of at most 500 characters"),
])
def test_bad_tags_are_one_line_and_change_nothing(tmp_path, args, want):
    root = _store(tmp_path, "a")
    assert_one_line_error(runner.invoke(app, ["tag", *_args(root, *args)]), want)
    assert not (root / "a" / manage.TAGS_FILE).exists()


def test_a_damaged_tags_file_does_not_hide_the_experiment(tmp_path):
    root = _store(tmp_path, "a")
    (root / "a" / manage.TAGS_FILE).write_text("{not json")
    ls = json.loads(runner.invoke(app, ["ls", "--root", str(root), "--json"]).output)
    assert ls[0]["name"] == "a" and ls[0]["note"] == "(tags.json unreadable)"
    assert_one_line_error(runner.invoke(app, ["tag", *_args(root, "a", "x")]),
                          "tags.json: not valid JSON")


# ---------------------------------------------------------------------------------- diff


def _edited(df):
    """Run 0: CTE + 0.5 m; run 1: CTE + 0.25 m and outcome "stuck" (make_experiment draws
    goal, collision or timeout); the last run dropped, and one new run (only in this
    experiment)."""
    df = df.sort_values("run_id").reset_index(drop=True)
    df.loc[0, "cte_rms_m"] += 0.5
    df.loc[1, "cte_rms_m"] += 0.25
    df.loc[1, "outcome"] = "stuck"
    extra = df.iloc[[2]].assign(run_id="new-run")
    return pd.concat([df.iloc[:-1], extra], ignore_index=True)


def test_diff_counts_identical_and_differing_shared_runs_and_the_largest_differences(tmp_path):
    root = _store(tmp_path, "a")
    a = Experiment("a", root).read_metrics().sort_values("run_id").reset_index(drop=True)
    _copy(root, "a", "b", _edited)
    r = runner.invoke(app, ["diff", *_args(root, "a", "b"), "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    # 16 runs each; b lost the last and gained one: 15 shared, of which runs 0 and 1 differ.
    assert (d["runs_a"], d["runs_b"], d["shared"], d["identical"], d["differing"]) == (
        16, 16, 15, 13, 2)
    by = {m["column"]: m for m in d["metrics"]}
    assert list(by) == ["cte_rms_m", "outcome"]  # most differing runs first
    cte = by["cte_rms_m"]
    assert cte["runs_differing"] == 2 and cte["run_id"] == a.loc[0, "run_id"]
    assert cte["max_abs_diff"] == pytest.approx(0.5, abs=1e-12)  # the edit of run 0
    assert (cte["a"], cte["b"]) == (a.loc[0, "cte_rms_m"], a.loc[0, "cte_rms_m"] + 0.5)
    assert by["outcome"]["runs_differing"] == 1 and by["outcome"]["max_abs_diff"] is None
    assert d["config"] == [] and d["axes"] == []
    text = runner.invoke(app, ["diff", *_args(root, "a", "b")], env={"COLUMNS": "200"}).output
    assert ("runs: 16 in a, 16 in b, 15 shared (same run id): 13 identical, 2 differ; 1 only in "
            "a, 1 only in b") in text
    assert "config: same" in text and "cte_rms_m" in text


def test_diff_of_copies_is_identical_and_names_config_axes_and_version_changes(tmp_path):
    root = _store(tmp_path, "a")
    _copy(root, "a", "b")
    d = diff(Experiment("a", root), Experiment("b", root))
    assert (d.shared, d.identical, d.differing, d.metrics) == (N_RUNS, N_RUNS, 0, [])
    exp = Experiment("b", root)
    man = exp.read_manifest()
    man["config"]["sim"]["max_time_s"] = 30.0
    man["config"]["experiment"]["description"] = "not part of the identity"
    man["axes"] = {"vfh.sectors": [90, 180]}
    man["model_version"] = "4"
    exp.write_manifest(man)
    d = diff(Experiment("a", root), exp)
    assert [(c.key, c.a, c.b) for c in d.config] == [("sim.max_time_s", 90.0, 30.0)]
    assert [(c.key, c.a, c.b) for c in d.axes] == [("vfh.sectors", MISSING, [90, 180])]
    model = next(v for v in d.versions if v.key == "model_version")
    assert (model.a, model.b) == (MISSING, "4")


def test_diff_of_an_experiment_with_itself_is_refused(tmp_path):
    root = _store(tmp_path, "a")
    assert_one_line_error(runner.invoke(app, ["diff", *_args(root, "a", "a")]),
                          "diff: a and a are the same experiment; give two")


# -------------------------------------------------------------------- show across experiments


def test_show_reads_several_experiments_with_an_experiment_column(tmp_path):
    root = _store(tmp_path, "a", "b")
    r = runner.invoke(app, ["show", *_args(root, "a", "b"), "--format", "json", "--top", "100"])
    rows = json.loads(r.output)
    assert len(rows) == 2 * N_RUNS and {x["experiment"] for x in rows} == {"a", "b"}
    assert list(rows[0])[0] == "experiment"
    r = runner.invoke(app, ["show", *_args(root, "a", "b"), "--where",
                            'experiment == "b" and success', "--format", "csv", "--columns",
                            "success", "--top", "100"])
    lines = r.output.splitlines()
    b = Experiment("b", root).read_metrics()
    assert lines[0] == "experiment,run_id,label,success"
    assert len(lines) - 1 == int(b["success"].sum()) and all(x.startswith("b,") for x in lines[1:])
    r = runner.invoke(app, ["show", *_args(root, "a", "b"), "--group-by", "experiment",
                            "--format", "json"])
    groups = json.loads(r.output)
    assert [(g["experiment"], g["runs"]) for g in groups] == [("a", N_RUNS), ("b", N_RUNS)]
    table = runner.invoke(app, ["show", *_args(root, "a", "b")], env={"COLUMNS": "200"}).output
    assert "a, b: 20 runs" in table and "experiment" in table
    single = runner.invoke(app, ["show", *_args(root, "a"), "--format", "json"]).output
    assert "experiment" not in json.loads(single)[0]  # one experiment: as before


def test_show_of_several_names_an_unknown_one(tmp_path):
    root = _store(tmp_path, "alpha", "b")
    assert_one_line_error(runner.invoke(app, ["show", *_args(root, "b", "alpah")]),
                          "no experiment 'alpah'")


# ----------------------------------------------------------------------- real processes


def _cli(*args, code=0, stdin=None):
    p = subprocess.run([sys.executable, "-m", "purevfh.cli", *map(str, args)],
                       capture_output=True, text=True, timeout=300, input=stdin,
                       env={**os.environ, "COLUMNS": "150"})
    assert p.returncode == code, p.stdout + p.stderr
    assert "Traceback" not in p.stderr
    return p


def test_rm_in_a_real_process(tmp_path):
    root = _store(tmp_path, "a")
    p = _cli("rm", "a", "--root", root, code=1, stdin="n\n")
    assert "a not removed" in p.stderr and (root / "a").exists()
    _cli("rm", "a", "--root", root, "--yes")
    assert not (root / "a").exists()


def test_mv_in_a_real_process_keeps_the_sweep_resumable(tmp_path):
    # A real sweep (4 runs), renamed: sweeping the same config into the new name skips them all.
    cfg = tmp_path / "s.toml"
    cfg.write_text(sweep_toml("s", 1))
    root = tmp_path / "exp"
    opts = ["--root", root, "--workers", "1", "--record", "none"]
    assert "4 done" in _cli("sweep", cfg, *opts).stdout
    assert "renamed s to t" in _cli("mv", "s", "t", "--root", root).stdout
    assert "0 errors, 4 skipped" in _cli("sweep", cfg, "--name", "t", *opts).stdout


def test_tag_in_a_real_process(tmp_path):
    root = _store(tmp_path, "a")
    assert "a: tags x; note: n" in _cli("tag", "a", "x", "--note", "n", "--root", root).stdout
    assert json.loads(_cli("ls", "--root", root, "--json").stdout)[0]["tags"] == ["x"]


def test_diff_in_a_real_process(tmp_path):
    root = _store(tmp_path, "a")
    _copy(root, "a", "b", _edited)
    d = json.loads(_cli("diff", "a", "b", "--root", root, "--json").stdout)
    assert (d["shared"], d["identical"], d["differing"]) == (15, 13, 2)
    assert "Example: purevfh diff" in _cli("diff", "--help").stdout


def test_show_of_several_experiments_in_a_real_process(tmp_path):
    root = _store(tmp_path, "a", "b")
    p = _cli("show", "a", "b", "--root", root, "--format", "csv", "--columns", "cte_rms_m",
             "--top", "100", "--where", "experiment == 'a'")
    assert p.stdout.splitlines()[0] == "experiment,run_id,label,cte_rms_m"
    assert len(p.stdout.splitlines()) == 1 + N_RUNS


def test_readme_command_table_lists_every_command():
    # README's "Commands" table is kept true: a row for every command Typer registers
    # (``version`` is the table's ``purevfh --version``).
    from .conftest import REPO

    readme = (REPO / "README.md").read_text()
    table = readme[readme.index("## Commands"):readme.index("Words used in output")]
    names = [c.name or c.callback.__name__ for c in app.registered_commands]
    assert {"rm", "mv", "tag", "diff"} <= set(names)
    for name in names:
        row = "`purevfh --version`" if name == "version" else f"`purevfh {name}"
        assert row in table, name
