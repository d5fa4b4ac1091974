"""The store's recordings and temporaries (issue 23, points 3 and 4).

Reproduced on the code before the fix (each case below failed there): a temporary left under
``recordings/batches/`` (a ``kill -9`` of ``sweep --record all``) or under a report's
``figures/`` was never found nor removed, ``check`` said ok; a truncated batch recording passed
``check`` and ``check --repair``, then ``replay`` of a run in it died with a RuntimeError
traceback ("Message payload ... exceeds file size"); a truncated ``recordings/<run_id>.rrd``
was served to the viewer. Now: ``check`` reads every recording to its footer and finds
temporaries anywhere under the experiment, ``--repair`` sets damaged recordings aside and
deletes dead writers' temporaries (a live writer's stay), and
:func:`purevfh.study.replay.replay_files` never serves a damaged file.

The store is a real 4-run sweep recorded with ``--record all`` (summary detail: one batch
recording, its index, the overview and the shared blueprint)."""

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
from purevfh.recording import run as recording
from purevfh.recording.batch import covered
from purevfh.recording.overview import read_overview
from purevfh.report import output
from purevfh.store import atomic, check, parts
from purevfh.store.experiment import Experiment
from purevfh.store.recordings import damage
from purevfh.study import replay
from purevfh.study.rebuild import experiment_specs
from tests.conftest import sweep_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]
NAME = "st"
N_RUNS = 4  # sweep_toml: lookahead {0.5, 1.0} x layout {box, pillar} x 1 seed


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("swept")
    (d / "st.toml").write_text(sweep_toml(NAME, seeds=1))
    r = runner.invoke(app, ["sweep", str(d / "st.toml"), "--root", str(d / "e"), "--workers",
                            "1", "--record", "all", "--record-detail", "summary"])
    assert r.exit_code == 0, r.output
    return d


@pytest.fixture
def store(swept, tmp_path):
    """A private copy of the swept store (each test damages its own), and its config."""
    shutil.copytree(swept / "e", tmp_path / "e")
    shutil.copy(swept / "st.toml", tmp_path / "st.toml")
    exp = Experiment(NAME, tmp_path / "e")
    assert _check(exp).exit_code == 0
    return exp


def _check(exp: Experiment, *args):
    return runner.invoke(app, ["check", NAME, "--root", str(exp.root), *args])


def _batch(exp: Experiment) -> Path:
    (rrd,) = sorted(exp.batch_recordings_dir.glob("*.rrd"))  # 4 runs: one batch
    return rrd


def _dead_pid() -> int:
    """The pid of a process that has finished and been reaped (so it is no writer)."""
    p = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                       capture_output=True, text=True, check=True)
    pid = int(p.stdout)
    assert not atomic.pid_alive(pid)
    return pid


def _sleeper() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])


def _findings(exp: Experiment) -> dict[str, list]:
    out: dict[str, list] = {}
    for f in check.check_experiment(exp):
        out.setdefault(f.code, []).append(f)
    return out


# --- the temporary-file convention -----------------------------------------------------------
def test_one_temporary_name_for_every_writer(tmp_path):
    final = tmp_path / "part-1.parquet"
    tmp = atomic.temporary_for(final)
    # hidden (no dataset reader or glob of parts sees it), beside the file, naming it and us
    assert tmp.parent == tmp_path and atomic.is_temporary(tmp)
    assert atomic.final_name(tmp) == "part-1.parquet" and atomic.writer_pid(tmp) == os.getpid()
    assert tmp != atomic.temporary_for(final)  # two writes in one process never collide
    # the names older purevfh wrote: recordings with the pid, tempfile.mkstemp without one
    assert atomic.writer_pid(Path(".a.rrd.1234.tmp")) == 1234
    assert atomic.final_name(Path(".a.rrd.1234.tmp")) == "a.rrd"
    assert atomic.writer_pid(Path(".a.png.k3j_x9q2.tmp")) is None
    assert atomic.final_name(Path(".a.png.k3j_x9q2.tmp")) == "a.png"
    assert atomic.final_name(Path(".notes.tmp")) is None  # not one of ours
    # stale: the writer is gone, or it is this process (which cleans between its own writes)
    live = _sleeper()
    try:
        assert not atomic.is_stale(Path(f".a.rrd.{live.pid}.0123abcd.tmp"))
    finally:
        live.kill()
        live.wait()
    assert atomic.is_stale(Path(f".a.rrd.{live.pid}.0123abcd.tmp"))
    assert atomic.is_stale(tmp) and atomic.is_stale(Path(".a.png.k3j_x9q2.tmp"))


def test_every_store_writer_uses_the_convention(store):
    """No temporary is named by hand: the only ``.tmp`` names in the package are built by
    store/atomic.py (the oracle: a grep of the sources, as the issue counted 7 places)."""
    hits = []
    for p in sorted((REPO / "purevfh").rglob("*.py")):
        if p.name == "atomic.py" and p.parent.name == "store":
            continue
        for i, line in enumerate(p.read_text().splitlines(), 1):
            if ('.tmp"' in line or "getpid()}." in line or "mkstemp(" in line) and \
                    "viewer-" not in line:
                hits.append(f"{p.relative_to(REPO)}:{i}: {line.strip()}")
    assert hits == []


# --- point 3: temporaries anywhere under an experiment or a report ----------------------------
def test_a_killed_writers_temporaries_under_batches_are_found_and_removed(store):
    exp = store
    rrd = _batch(exp)
    dead = exp.batch_recordings_dir / f".{rrd.name}.{_dead_pid()}.0123abcd.tmp"
    dead.write_bytes(b"\0" * 1000)  # what kill -9 of a worker mid-batch leaves
    old_style = exp.batch_recordings_dir / f".{rrd.with_suffix('.json').name}.{_dead_pid()}.tmp"
    old_style.write_bytes(b"{")
    kept = exp.quarantine_dir / "x" / ".y.rrd.1.tmp"  # files set aside are kept as they are
    kept.parent.mkdir(parents=True)
    kept.write_bytes(b"x")
    r = _check(exp)
    assert r.exit_code == 1
    (line,) = r.output.splitlines()
    assert line.startswith("temporaries: ") and "2 temporary files" in line
    assert "recordings/batches/" in line
    r = _check(exp, "--repair")
    assert r.exit_code == 0 and "repaired: deleted 2 temporary files" in r.output, r.output
    assert not dead.exists() and not old_style.exists() and kept.exists()
    assert check.check_experiment(exp) == []


LOCK_AND_WRITE = """
import sys, time
from purevfh.store.atomic import temporary_for
from purevfh.store.experiment import Experiment
exp = Experiment(sys.argv[1], sys.argv[2])
with exp.lock("test writer"):
    tmp = temporary_for(exp.batch_recordings_dir / "abc.rrd")
    tmp.write_bytes(b"half a recording")
    print(tmp, flush=True)
    time.sleep(60)
"""


def test_a_live_writers_temporaries_are_left_alone(store):
    """A writer holding the lock (a running sweep's worker): its temporary is no finding and
    is kept by the cleaner, and ``--repair`` is refused while it writes; once it is killed,
    its temporary is found and removed. A recorded run is still replayable meanwhile (no lock
    is needed to open a readable file). While the lock is held no temporary is a finding,
    not even a dead pid's (issue 26.9: only the holder may remove it, and a writer in another
    pid namespace looks dead here): check names the writer instead; the cleaner, run by a
    writer, still removes the dead one."""
    exp = store
    w = subprocess.Popen([sys.executable, "-c", LOCK_AND_WRITE, NAME, str(exp.root)],
                         stdout=subprocess.PIPE, text=True,
                         env=dict(os.environ, PYTHONPATH=str(REPO)))
    try:
        tmp = Path(w.stdout.readline().strip())
        assert tmp.exists() and atomic.writer_pid(tmp) == w.pid
        dead = exp.batch_recordings_dir / f".x.rrd.{_dead_pid()}.0123abcd.tmp"
        dead.write_bytes(b"x")
        (f,) = check.check_experiment(exp)
        assert f.code == "being-written" and f"pid {w.pid}" in f.message
        r = _check(exp, "--repair")
        assert r.exit_code == 2 and "being written by another command" in r.output, r.output
        assert parts.clean_temporaries(exp) == 1 and tmp.exists() and not dead.exists()
        assert _check(exp).exit_code == 0
        run_id = sorted(covered(exp.recordings_dir))[0]
        recording.record_specs(experiment_specs(exp, [run_id]), exp.recordings_dir, "summary")
        got = replay.replay_files(exp, [run_id])
        assert got.files == {run_id: exp.recordings_dir / f"{run_id}.rrd"}
    finally:
        w.kill()
        w.wait()
    assert tmp.exists()  # kill -9: the writer never removed it
    assert [f.code for f in check.check_experiment(exp)] == ["temporaries"]
    r = _check(exp, "--repair")
    assert r.exit_code == 0 and not tmp.exists(), r.output


def test_a_report_directory_is_cleaned_of_dead_writers_temporaries(tmp_path):
    out = tmp_path / "rep"
    files = {"figures/a.png": b"png", "tables/t.csv": b"a\n1\n", "report.md": b"# purevfh report",
             "index.html": b"<title>purevfh report</title>"}
    output.write_files(out, files)
    live = _sleeper()
    try:
        dead = out / "figures" / f".a.png.{_dead_pid()}.0123abcd.tmp"
        legacy = out / "figures" / ".b.png.k3j_x9q2.tmp"  # tempfile.mkstemp, older purevfh
        top = out / f".index.html.{_dead_pid()}.0123abcd.tmp"
        mine = out / "figures" / f".c.png.{live.pid}.0123abcd.tmp"  # a report being written
        users = [out / f".notes.csv.{_dead_pid()}.0123abcd.tmp", out / ".notes.tmp",
                 out / "sub" / f".a.png.{_dead_pid()}.0123abcd.tmp"]  # not the report's files
        for p in [dead, legacy, top, mine, *users]:
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(b"x")
        assert set(output.report_temporaries(out)) == {dead, legacy, top, mine}
        output.write_files(out, files)
        assert not dead.exists() and not legacy.exists() and not top.exists()
        assert mine.exists() and all(p.exists() for p in users)
    finally:
        live.kill()
        live.wait()
    output.write_files(out, files)
    assert not mine.exists()


# --- point 4: check reads recordings ---------------------------------------------------------
def test_recordings_are_read_to_their_footer(store):
    """Every kind of recording file of a swept store reads whole; truncations anywhere are
    damage, including a cut inside the footer that ``rerun rrd verify`` passes (measured)."""
    exp = store
    files = sorted(p.name for p in exp.recordings_dir.rglob("*") if p.suffix in (".rrd",
                                                                                 ".rbl"))
    assert files == sorted(["overview.rrd", "purevfh.rbl", _batch(exp).name])
    for p in exp.recordings_dir.rglob("*.r[rb][dl]"):
        assert damage(p) is None, p
    data = _batch(exp).read_bytes()
    cut = exp.dir / "cut.rrd"
    for size in (0, 100, len(data) // 2, len(data) - 11):
        cut.write_bytes(data[:size])
        assert damage(cut) is not None, size
        assert damage(cut, deep=False) is not None, size
    cut.write_bytes(data[:len(data) // 2])
    assert "exceeds file size" in damage(cut) or "truncated" in damage(cut)


def test_a_truncated_batch_recording_is_found_set_aside_and_re_simulated(store):
    exp = store
    rrd = _batch(exp)
    ix = rrd.with_suffix(".json")
    runs = sorted(json.loads(ix.read_text())["runs"])
    assert len(runs) == N_RUNS and sorted(covered(exp.recordings_dir)) == runs
    os.truncate(rrd, rrd.stat().st_size // 2)
    assert covered(exp.recordings_dir) == {}  # its runs are not offered for replay
    r = _check(exp)
    assert r.exit_code == 1
    (line,) = r.output.splitlines()  # one line naming the file
    assert line.startswith(f"recording-damaged: {rrd}: ") and "Traceback" not in r.output
    r = _check(exp, "--repair")
    assert r.exit_code == 0, r.output
    assert not rrd.exists() and not ix.exists()
    assert sorted(p.name for p in exp.quarantine_dir.rglob("*.*")) == sorted([rrd.name,
                                                                               ix.name])
    assert check.check_experiment(exp) == []
    got = replay.replay_files(exp, [runs[0][:8]], detail="summary")
    path = got.files[runs[0]]
    assert path == exp.recordings_dir / f"{runs[0]}.rrd" and damage(path) is None
    assert recording.run_property(recording.read_recording(path))["run_id"] == runs[0]
    assert got.notes == [f"re-simulated 1 run(s) without a usable recording: {runs[0]}"]
    assert got.blueprint == exp.recordings_dir / recording.BLUEPRINT_FILE


def test_replay_sets_a_damaged_batch_aside_itself(store):
    """Without ``check --repair`` first: replay never reads the truncated batch (no
    RuntimeError), sets it aside and re-simulates, with a note naming the file."""
    exp = store
    rrd = _batch(exp)
    run_id = sorted(json.loads(rrd.with_suffix(".json").read_text())["runs"])[1]
    os.truncate(rrd, rrd.stat().st_size - 11)  # inside the footer
    got = replay.replay_files(exp, [run_id], detail="summary")
    assert damage(got.files[run_id]) is None
    assert got.notes[0].startswith(f"{rrd}: truncated") and "set aside" in got.notes[0]
    assert got.notes[1].startswith("re-simulated 1 run(s)")
    assert not rrd.exists() and check.check_experiment(exp) == []


def test_a_truncated_run_recording_is_never_served(store, monkeypatch):
    exp = store
    run_id = sorted(covered(exp.recordings_dir))[2]
    own = exp.recordings_dir / f"{run_id}.rrd"

    def no_resimulation(*a, **k):
        raise AssertionError("re-simulated a run its batch recording holds")

    monkeypatch.setattr(replay, "record_specs", no_resimulation)
    assert replay.replay_files(exp, [run_id]).files == {run_id: own}  # cut out of the batch
    size = own.stat().st_size
    os.truncate(own, size // 3)
    r = _check(exp)
    assert r.exit_code == 1 and r.output.startswith(f"recording-damaged: {own}: "), r.output
    got = replay.replay_files(exp, [run_id])  # set aside, cut out of the batch again
    assert got.files == {run_id: own} and damage(own) is None  # a fresh, whole file
    (aside,) = exp.quarantine_dir.rglob(own.name)
    assert aside.stat().st_size == size // 3
    assert got.notes == [f"{own}: {damage(aside)}; set aside in {exp.quarantine_dir}"]
    # run file and batch both damaged: re-simulated
    monkeypatch.undo()
    os.truncate(own, 100)
    os.truncate(_batch(exp), 100)
    got = replay.replay_files(exp, [run_id], detail="summary")
    assert damage(got.files[run_id]) is None and got.notes[-1].startswith("re-simulated 1")
    assert check.check_experiment(exp) == []


def test_a_batch_index_and_its_recording_go_together(store):
    exp = store
    rrd = _batch(exp)
    ix = rrd.with_suffix(".json")
    ix.write_text("{not json")
    f = _findings(exp)["recording-damaged"]
    assert [x.path for x in f] == [ix] and "index unreadable" in f[0].message
    assert covered(exp.recordings_dir) == {}
    ix.unlink()  # a writer killed between the .rrd and its index
    assert [x.path for x in _findings(exp)["recording-damaged"]] == [rrd]
    assert _check(exp, "--repair").exit_code == 0 and not rrd.exists()
    orphan_ix = exp.batch_recordings_dir / "0123456789abcdef.json"
    orphan_ix.write_text(json.dumps({"runs": {}}))
    assert "missing batch recording" in _findings(exp)["recording-damaged"][0].message
    assert _check(exp, "--repair").exit_code == 0 and not orphan_ix.exists()


def test_a_resumed_sweep_records_again_what_a_damaged_batch_held(store):
    """The sweep is complete, so no batch runs again; the runs whose only recording is the
    truncated batch count as not recorded and get their own files, and a truncated overview
    carries nothing over (its runs are simulated for it again): it ends whole, with every
    run."""
    exp = store
    rrd = _batch(exp)
    os.truncate(rrd, rrd.stat().st_size // 2)
    overview = exp.recordings_dir / "overview.rrd"
    os.truncate(overview, overview.stat().st_size - 11)
    r = runner.invoke(app, ["sweep", str(exp.root.parent / "st.toml"), "--root",
                            str(exp.root), "--workers", "1", "--record", "all",
                            "--record-detail", "summary"])
    assert r.exit_code == 0, r.output
    own = sorted(p for p in exp.recordings_dir.glob("*.rrd") if p.stem != "overview")
    assert len(own) == N_RUNS and all(damage(p) is None for p in own)
    assert damage(overview) is None
    shown = set(read_overview(overview)["run_id"])
    assert shown == {p.stem for p in own}
