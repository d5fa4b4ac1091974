"""Store and failure semantics (issue 26, cases 5 to 9): what a command that fails leaves
behind, a lost manifest, a repaired experiment's status, a batch that cannot be written whole,
and ``check`` beside a live writer.

Each case was reproduced on the code before the fix (the test named for it failed there):

5. ``record EXP deadbeefdead`` wrote ``recordings/purevfh.rbl`` (and took ``.lock``) before
   finding that the run does not exist; every command left ``.lock`` behind; a sweep whose
   first write failed left the experiment directory with ``.lock``. (A grid over the size
   limit already wrote nothing here: ``launch.start`` checks the size before it locks since
   the CLI split; kept as a regression test.)
6. ``check --repair`` of a truncated manifest only set it aside; the next sweep then refused
   ("holds runs of model version 1": a manifest without the field was read as version 1), and
   ``show`` printed the table before failing on the manifest with exit code 2.
7. After ``check --repair`` set a truncated metrics part aside, ``check`` failed ("the manifest
   counts 8 ..., the data holds 6") and ``ls`` said ``complete``.
8. A metrics part that could not be written (full disk, read-only ``metrics/``) left its
   batch's trajectories part behind (check: orphan-trajectories) under an error line saying
   "nothing was half-written".
9. ``check`` beside a live writer called temporaries it cannot judge "a killed writer's" and a
   status ``running`` read before the writer finished "stale".

The store is the shared small sweep of tests/conftest.py (SWEEP: 8 runs, 6 s each)."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.spec import MODEL_VERSION
from purevfh.store import check
from purevfh.store.experiment import Experiment, lock_holder
from purevfh.study import plan as planmod
from tests.conftest import SWEEP, config_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]
NAME = "sem"
N_RUNS = 8  # SWEEP: lookahead {0.5, 1.0} x layout {box, pillar} x 2 seeds
VOLATILE = ["wall_time_s", "written_ns"]


@pytest.fixture
def cfg(tmp_path) -> Path:
    return config_toml(tmp_path, NAME, base=SWEEP).path


def _sweep(cfg, root, *args):
    return runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--record", "none",
                               "--workers", "1", *args])


def _cli(*args):
    return runner.invoke(app, [*map(str, args)])


def _error_line(r, needle: str = "") -> str:
    """The one ``error:`` line of a refusal (exit code 2, no traceback)."""
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.strip().splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in r.output, r.output
    assert needle in lines[0], r.output
    return lines[0]


def _files(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*")} if d.exists() else set()


def _metrics(root, name=NAME) -> pd.DataFrame:
    df = pd.read_parquet(Path(root) / name / "metrics")
    df = df.drop(columns=[c for c in VOLATILE if c in df]).sort_values("run_id")
    return df[sorted(df.columns)].reset_index(drop=True)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """One complete sweep in 4 batches of 2 runs (4 parts per dataset); tests copy it."""
    d = tmp_path_factory.mktemp("swept")
    c = config_toml(d, NAME, base=SWEEP).path
    r = _sweep(c, d / "e", "--batch-lanes", "2")
    assert r.exit_code == 0, r.output
    return d / "e"


@pytest.fixture
def store(swept, tmp_path, cfg):
    import shutil

    shutil.copytree(swept, tmp_path / "e")
    return Experiment(NAME, tmp_path / "e")


# --- case 5: a command that refuses writes nothing ------------------------------------------
def test_case5_record_of_an_unknown_run_writes_nothing(store):
    before = _files(store.dir)
    assert ".lock" not in before  # a finished command leaves no lock file
    r = _cli("record", NAME, "deadbeefdead", "--root", store.root)
    _error_line(r, "deadbeefdead")
    assert _files(store.dir) == before  # no blueprint, no recordings/, no .lock
    r = _cli("record", NAME, "deadbeefdead", "--overview", "--root", store.root)
    _error_line(r, "deadbeefdead")
    assert _files(store.dir) == before


def test_case5_a_refused_grid_writes_nothing(cfg, tmp_path, monkeypatch):
    """Over the size limit without --yes (the limit lowered to 4 for the 8-run grid): one
    line, and not even the store root is created."""
    monkeypatch.setattr(planmod, "MAX_RUNS_WITHOUT_CONFIRM", 4)
    root = tmp_path / "e"
    for command in ("sweep", "run"):
        r = _cli(command, cfg, "--root", root, "--record", "none")
        _error_line(r, "--yes")
        assert not root.exists()


@pytest.mark.parametrize("lock_ok", [False, True])
def test_case5_a_failed_first_write_leaves_no_directory(cfg, tmp_path, monkeypatch, lock_ok):
    """A new experiment whose first file cannot be created (a read-only or full store): the
    lock file, or (``lock_ok``) the manifest after it: the directories the command made for
    it are gone again."""
    root = tmp_path / "e"
    real_open = os.open

    def denied(path, flags, *a, **k):
        if lock_ok and Path(path).name == ".lock":
            return real_open(path, flags, *a, **k)
        if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and str(path).startswith(str(root)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", denied)
    _error_line(_sweep(cfg, root), "no space left on device")
    assert not root.exists()


def test_case5_the_lock_file_lives_while_the_lock_is_held(tmp_path):
    """``.lock`` exists while a command holds the lock and is removed when it ends; a
    directory the lock created for a new experiment goes with it when nothing was written."""
    exp = Experiment("new", tmp_path / "e")
    with exp.lock("test"):
        assert exp.lock_path.exists() and lock_holder(exp) == os.getpid()
        with exp.lock("nested"):  # re-entrant: the inner release keeps the outer hold
            pass
        assert exp.lock_path.exists()
    assert not (tmp_path / "e").exists()
    exp.dir.mkdir(parents=True)
    (exp.dir / "manifest.json").write_text("{}")
    with exp.lock("test"):
        pass
    assert _files(exp.dir) == {"manifest.json"}


CONTEND = """
import os, sys
from purevfh.model.errors import StoreError
from purevfh.store.experiment import Experiment
exp, inside, held = Experiment("c", sys.argv[1]), os.path.join(sys.argv[1], "inside"), 0
for _ in range(300):
    try:
        with exp.lock("test"):
            fd = os.open(inside, os.O_CREAT | os.O_EXCL | os.O_WRONLY)  # fails if two hold it
            os.close(fd)
            os.unlink(inside)
            held += 1
    except StoreError as e:
        assert "being written by another command" in str(e), e
print(held)
"""


def test_case5_the_removed_lock_file_still_excludes(tmp_path):
    """Four processes take and release one experiment's lock 300 times each, the holder
    removing the lock file and the directory on every release: never two holders at once (a
    second holder would fail to create the marker file), and every process got the lock."""
    ps = [subprocess.Popen([sys.executable, "-c", CONTEND, str(tmp_path)], text=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           env=dict(os.environ, PYTHONPATH=str(REPO))) for _ in range(4)]
    outs = [p.communicate(timeout=120) for p in ps]
    assert [p.returncode for p in ps] == [0] * 4, outs
    assert all(int(out) > 0 for out, _ in outs), outs
    assert _files(tmp_path) == set()  # no lock file, no experiment directory left


# --- case 6: a damaged manifest is rebuilt from the parts -----------------------------------
def test_case6_repair_rebuilds_a_truncated_manifest(store, cfg):
    before = _metrics(store.root)
    os.truncate(store.manifest_path, 200)
    # show refuses before printing anything, like any command that needs a damaged file
    r = _cli("show", NAME, "--root", store.root)
    _error_line(r, "manifest.json")
    assert len(r.output.strip().splitlines()) == 1
    r = _cli("check", NAME, "--root", store.root, "--repair")
    assert r.exit_code == 0, r.output
    assert "rebuilt" in r.output and "from 4 metrics parts" in r.output, r.output
    man = json.loads(store.manifest_path.read_text())
    # what the parts tell: the 8 runs, the model version and config hash stamped in every
    # part, and the parameters that vary across the runs (the SWEEP grid's axes; seeds 0, 1)
    assert man["runs"] == N_RUNS and man["model_version"] == MODEL_VERSION
    assert man["status"] == "rebuilt" and "config" not in man
    assert man["axes"] == {"pure_pursuit.lookahead_m": [0.5, 1.0],
                           "scenario.layout": ["box", "pillar"], "scenario.seed": [0, 1]}
    assert "config" in man["manifest_rebuilt"]["lost"]
    assert list(store.quarantine_dir.rglob("manifest.json"))  # the damaged one is kept
    assert _cli("check", NAME, "--root", store.root).exit_code == 0
    r = _cli("show", NAME, "--root", store.root)
    assert r.exit_code == 0 and "swept parameters" in r.output, r.output
    rows = json.loads(_cli("ls", "--root", store.root, "--json").output)
    assert rows[0]["status"] == "rebuilt" and rows[0]["runs"] == N_RUNS
    # resumable: the same config skips every stored run and restores the config
    r = _sweep(cfg, store.root)
    assert r.exit_code == 0 and f"skipping {N_RUNS} of {N_RUNS}" in r.output, r.output
    man = json.loads(store.manifest_path.read_text())
    assert man["status"] == "complete" and man["config"]["experiment"]["name"] == NAME
    assert man["manifest_rebuilt"]["lost"]  # the history says it was rebuilt
    pd.testing.assert_frame_equal(_metrics(store.root), before)


def _strip_stamps(exp: Experiment) -> None:
    """Parts as a purevfh before the model-version stamp wrote them."""
    for kind in ("metrics", "trajectories", "errors"):
        for p in exp.parts(kind):
            t = pq.read_table(p)
            meta = {k: v for k, v in t.schema.metadata.items()
                    if k not in (b"purevfh.model_version", b"purevfh.config_hash")}
            pq.write_table(t.replace_schema_metadata(meta), p)


def test_case6_a_lost_manifest_of_unstamped_parts_resumes_by_run_id(store, cfg, tmp_path):
    """Without the stamps (parts of an older purevfh) and without any manifest (deleted, not
    repaired), the stored run ids are the evidence: a run id hashes the model version and the
    resolved config, so the same config finds its runs and resumes; another config finds
    none of them and is refused, in one line, unless --force replaces them."""
    _strip_stamps(store)
    store.manifest_path.unlink()
    r = _cli("check", NAME, "--root", store.root)
    assert r.exit_code == 1 and "manifest-missing" in r.output and "rebuild" in r.output
    changed = config_toml(tmp_path, NAME, base=SWEEP, file="changed.toml",
                          sim={"max_time_s": 5.0}).path
    line = _error_line(_sweep(changed, store.root), "manifest")
    assert "none of its 8 stored runs" in line and "--force" in line, line
    r = _sweep(cfg, store.root)  # no repair needed first
    assert r.exit_code == 0 and f"skipping {N_RUNS} of {N_RUNS}" in r.output, r.output
    assert json.loads(store.manifest_path.read_text())["model_version"] == MODEL_VERSION
    r = _sweep(changed, store.root, "--force")
    assert r.exit_code == 0 and "replacing all runs" in r.output, r.output


def test_case6_a_rebuilt_manifest_refuses_another_config(store, tmp_path):
    """A manifest rebuilt from stamped parts keeps the config hash: another config is refused
    (its difference cannot be named: the config as given is lost)."""
    os.truncate(store.manifest_path, 200)
    assert _cli("check", NAME, "--root", store.root, "--repair").exit_code == 0
    changed = config_toml(tmp_path, NAME, base=SWEEP, file="changed.toml",
                          sim={"max_time_s": 5.0}).path
    line = _error_line(_sweep(changed, store.root), "another config")
    assert "rebuilt" in line, line
    r = _cli("record", NAME, _metrics(store.root)["run_id"][0], "--root", store.root)
    line = _error_line(r, "no config")
    assert "sweep its config again" in line, line


# --- case 7: a repaired experiment is incomplete until re-run -------------------------------
def test_case7_repair_of_a_truncated_part_marks_the_experiment_incomplete(store, cfg):
    os.truncate(store.parts("metrics")[1], 300)
    r = _cli("check", NAME, "--root", store.root, "--repair")
    assert r.exit_code == 0, r.output
    r = _cli("check", NAME, "--root", store.root)
    assert r.exit_code == 0, r.output  # the manifest counts what the data holds
    rows = json.loads(_cli("ls", "--root", store.root, "--json").output)
    assert rows[0]["status"] == "incomplete" and rows[0]["runs"] == N_RUNS - 2  # 1 batch of 2
    assert json.loads(store.manifest_path.read_text())["runs"] == N_RUNS - 2
    r = _sweep(cfg, store.root)
    assert r.exit_code == 0 and f"skipping {N_RUNS - 2} of {N_RUNS}" in r.output, r.output
    rows = json.loads(_cli("ls", "--root", store.root, "--json").output)
    assert rows[0]["status"] == "complete" and rows[0]["runs"] == N_RUNS


def test_case7_parts_removed_by_hand_show_incomplete(store):
    for kind in ("metrics", "trajectories"):
        store.parts(kind)[0].unlink()
    rows = json.loads(_cli("ls", "--root", store.root, "--json").output)
    assert rows[0]["status"] == "incomplete" and rows[0]["runs"] == N_RUNS - 2
    r = _cli("check", NAME, "--root", store.root)
    assert r.exit_code == 1 and "runs-missing" in r.output
    assert _cli("check", NAME, "--root", store.root, "--repair").exit_code == 0
    assert _cli("check", NAME, "--root", store.root).exit_code == 0
    assert json.loads(store.manifest_path.read_text())["status"] == "incomplete"


# --- case 8: a batch is written whole or not at all -----------------------------------------
def _fail_metrics_writes(monkeypatch, exp: Experiment, after: int = 0):
    """Every Parquet write into ``metrics/`` after the first ``after`` fails with ENOSPC (a
    full disk hits the largest write; here the one that matters)."""
    real = pq.write_table
    seen = {"n": 0}

    def failing(table, where, **k):
        if Path(where).parent == exp.metrics_dir:
            seen["n"] += 1
            if seen["n"] > after:
                Path(where).write_bytes(b"PAR1 torn")
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(where))
        return real(table, where, **k)

    monkeypatch.setattr(pq, "write_table", failing)
    return real


@pytest.mark.parametrize("after", [0, 2])
def test_case8_a_metrics_part_that_cannot_be_written_leaves_no_trajectories(
        cfg, tmp_path, monkeypatch, swept, after):
    """The metrics write of the first (or third) batch fails: one line, and the store holds
    whole batches only (no orphan trajectories: check is clean); the resumed sweep equals the
    undamaged one."""
    root = tmp_path / "e"
    exp = Experiment(NAME, root)
    real = _fail_metrics_writes(monkeypatch, exp, after)
    line = _error_line(_sweep(cfg, root, "--batch-lanes", "2"), "no space left on device")
    assert "nothing was half-written" in line
    monkeypatch.setattr(pq, "write_table", real)
    assert len(exp.parts("metrics")) == after and len(exp.parts("trajectories")) == after
    assert [f.code for f in check.check_experiment(exp)] == []
    assert json.loads(exp.manifest_path.read_text())["status"] == "failed"
    assert _sweep(cfg, root).exit_code == 0
    pd.testing.assert_frame_equal(_metrics(root), _metrics(swept))


def test_case8_read_only_metrics_directory(cfg, tmp_path, monkeypatch):
    """``metrics/`` read-only (creating a file in it fails with EACCES, as chmod 555 does for
    a user other than root): one line, nothing of the batch stays."""
    root = tmp_path / "e"
    exp = Experiment(NAME, root)
    real_open = os.open

    def denied(path, flags, *a, **k):
        if flags & os.O_CREAT and Path(path).parent == exp.metrics_dir:
            raise OSError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real_open(path, flags, *a, **k)

    monkeypatch.setattr(os, "open", denied)
    line = _error_line(_sweep(cfg, root), "Permission denied")
    assert "nothing was half-written" in line
    monkeypatch.setattr(os, "open", real_open)
    assert exp.parts("trajectories") == [] and exp.parts("errors") == []
    assert check.check_experiment(exp) == []


def test_case8_a_forced_rerun_that_cannot_write_metrics_keeps_every_run(store, cfg,
                                                                         monkeypatch):
    """--force rewrites the old parts in place: a failed metrics write leaves each run with
    its old metrics row and one trajectory (the new one is the same: runs are
    deterministic), never an orphan nor a duplicate."""
    before = _metrics(store.root)
    real = _fail_metrics_writes(monkeypatch, store, 1)
    _error_line(_sweep(cfg, store.root, "--force"), "no space left on device")
    monkeypatch.setattr(pq, "write_table", real)
    assert [f.code for f in check.check_experiment(store)] == []
    got = _metrics(store.root)
    assert got["run_id"].is_unique and list(got["run_id"]) == list(before["run_id"])
    traj = store.read_trajectories()
    assert set(traj["run_id"]) == set(before["run_id"])


# --- case 9: check beside a live writer -----------------------------------------------------
HOLD = """
import json, sys, time
from purevfh.store.experiment import Experiment
exp = Experiment(sys.argv[1], sys.argv[2])
with exp.lock("sweep"):
    man = json.loads(exp.manifest_path.read_text()); man["status"] = "running"
    exp.write_manifest(man)
    tmp = exp.metrics_dir / f".part-x.parquet.{sys.argv[3]}.0123abcd.tmp"
    tmp.write_bytes(b"half a part")
    print("held", flush=True)
    time.sleep(60)
"""


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_case9_check_recognises_a_live_writer(store):
    """Another process holds the lock, says ``running`` and has a temporary whose pid this
    process cannot see alive (a writer in another pid namespace, a worker that just ended):
    check says who is writing and calls nothing of it stale; exit code 0. --repair is
    refused while it writes; once it is killed, check finds both."""
    w = subprocess.Popen([sys.executable, "-c", HOLD, NAME, str(store.root), str(_dead_pid())],
                         stdout=subprocess.PIPE, text=True,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    try:
        assert w.stdout.readline().strip() == "held"
        r = _cli("check", NAME, "--root", store.root)
        assert r.exit_code == 0, r.output
        assert f"being written by pid {w.pid}" in r.output, r.output
        for word in ("killed writer", "stale-status", "temporaries:"):
            assert word not in r.output, r.output
        _error_line(_cli("check", NAME, "--root", store.root, "--repair"),
                    "being written by another command")
    finally:
        w.kill()
        w.wait()
    codes = {f.code for f in check.check_experiment(store)}
    assert codes == {"temporaries", "stale-status"}


def test_case9_a_writer_that_ends_during_check_is_not_stale(store, monkeypatch):
    """The writer holds the lock when check reads the manifest (``running``) and is gone when
    check asks at the end (it finished meanwhile): no stale-status (the race seen with a real
    sweep, made deterministic here)."""
    man = json.loads(store.manifest_path.read_text())
    man["status"] = "running"
    store.write_manifest(man)
    answers = iter([4242])  # first call: pid 4242 holds the lock; later calls: nobody
    monkeypatch.setattr(check, "lock_holder", lambda exp: next(answers, None))
    found = check.check_experiment(store)
    assert [f.code for f in found] == ["being-written"], found


def test_case9_check_during_a_real_sweep(tmp_path):
    """A real sweep in a subprocess, checked while it writes: every check made while the sweep
    held the lock throughout (its pid before and after the check: it takes the lock once) says
    it is being written by the sweep's pid, exit code 0, nothing called stale. 12 seeds (48
    one-run batches) keep it writing long enough to be checked on a loaded machine."""
    cfg = config_toml(tmp_path, NAME, base=SWEEP, sweep={"seeds": 12}).path
    root = tmp_path / "e"
    exp = Experiment(NAME, root)
    p = subprocess.Popen([sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root",
                          str(root), "--record", "none", "--workers", "1", "--batch-lanes",
                          "1"], env=dict(os.environ, PYTHONPATH=str(REPO)),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not exp.parts("metrics") and time.time() < deadline and p.poll() is None:
            time.sleep(0.02)
        checked = 0
        while p.poll() is None and checked < 5:
            before = lock_holder(exp)
            r = _cli("check", NAME, "--root", root)
            if before == p.pid == lock_holder(exp):  # it was writing all through the check
                assert r.exit_code == 0, r.output
                assert f"being written by pid {p.pid}" in r.output, r.output
                assert "stale" not in r.output and "killed writer" not in r.output, r.output
                checked += 1
        assert checked, "the sweep ended before it could be checked"
    finally:
        out, err = p.communicate(timeout=240)
    assert p.returncode == 0, out + err
    assert _cli("check", NAME, "--root", root).exit_code == 0
