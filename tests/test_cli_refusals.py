"""Issue 26, cases 4, 10, 11 and 12: what the command line refuses, never a traceback, where its
output goes and what it leaves behind.

* 4: ``report -o ""`` (it wrote into the current directory), ``report EXP EXP`` (an experiment
  compared with itself) and ``ls --root`` of a directory that does not exist (an empty table,
  exit 0) are refused in one line;
* 10: ``bench`` options, a config that is not text, and Dask scheduler addresses that fail
  inside Dask's Client (a 20 s wait and a traceback at exit) are one line each, fast;
* 11: progress goes to stderr, and where stderr is not a terminal it is log lines;
  ``--record-detail`` is one line; at 80 columns ``show`` and ``ls`` break no word and cut no
  date; a file read as a MovingAI map is not echoed; ``params scenario`` has no unit
  ``paths``; docs/metrics.md's ``recovery_time_s`` is model version 3's;
* 12: a sweep killed with SIGKILL leaves no ``pymp-*`` directory; purevfh's own LocalCluster
  listens on the loopback only.

Each test fails on the code before the fix (named in its docstring).
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.cli.format import DEFAULT_COLUMNS, HEADERS

from .conftest import LINE, SWEEP, assert_one_line_error, config_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]

#: Labels "straight/corridor": the words the 80-column tables once cut ("straight/corri dor").
#: 8 m at 0.5 m/s needs ~16 s, so the 3 s runs time out: fast, and outcome does not matter here.
NARROW = dict(base=LINE, paths={"straight": [[1, 2], [9, 2]]},
              layouts={"corridor": {"bounds": [-6, -4, 16, 8]}},
              scenario={"path": "straight", "layout": "corridor"}, sim={"max_time_s": 3.0},
              sweep={"pure_pursuit.lookahead_m": [0.5, 1.0]})
LONG_NAME = "corridor_study_long_name"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Two experiments of the same two runs: ``narrow`` and one with a long name."""
    tmp = tmp_path_factory.mktemp("refusals")
    cfg = config_toml(tmp, "narrow", **NARROW).path
    root = tmp / "exp"
    for extra in ([], ["--name", LONG_NAME]):
        r = runner.invoke(app, ["sweep", str(cfg), "--root", str(root), "--workers", "1",
                                "--record", "none", *extra])
        assert r.exit_code == 0, r.output
    return {"cfg": cfg, "root": root, "tmp": tmp}


def _cli(*args, env=None, cwd=None, code=0, timeout=300):
    """One real ``purevfh`` process (stdout and stderr are pipes: not a terminal)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), **(env or {})}
    p = subprocess.run([sys.executable, "-m", "purevfh.cli", *map(str, args)], cwd=cwd,
                       capture_output=True, text=True, timeout=timeout, env=env)
    assert p.returncode == code, p.stdout + p.stderr
    assert "Traceback" not in p.stderr, p.stderr
    return p


def _one_line(stderr: str, *needles) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for n in needles:
        assert n in lines[0], stderr
    return lines[0]


# --- case 4: refusals ---------------------------------------------------------------------
def test_report_out_empty_is_refused_and_writes_nothing_in_the_cwd(store, tmp_path,
                                                                   monkeypatch):
    """Old: ``-o ""`` became Path("") == ".", and the report's four entries landed in the
    current directory."""
    monkeypatch.chdir(tmp_path)
    r = runner.invoke(app, ["report", "narrow", "-o", "", "--root", str(store["root"])])
    assert_one_line_error(r, "-o/--out: empty directory name", "-o reports/narrow")
    assert list(tmp_path.iterdir()) == []


def test_report_of_one_experiment_twice_is_refused(store, tmp_path):
    """Old: ``report narrow narrow`` compared the experiment with itself (every difference 0)."""
    out = tmp_path / "r"
    r = runner.invoke(app, ["report", "narrow", "narrow", "-o", str(out),
                            "--root", str(store["root"])])
    assert_one_line_error(r, "narrow: given twice")
    assert not out.exists()


def test_ls_of_a_root_that_is_not_a_directory_is_refused(tmp_path):
    """Old: an empty table and exit code 0 for a mistyped --root."""
    missing = tmp_path / "nonexistent"
    for args in (["ls", "--root", str(missing)], ["ls", "--root", str(missing), "--json"]):
        assert_one_line_error(runner.invoke(app, args), f"--root {missing}: does not exist")
    (tmp_path / "f").write_text("x")
    assert_one_line_error(runner.invoke(app, ["ls", "--root", str(tmp_path / "f")]),
                          "is not a directory")


# --- case 10: one line, never a traceback ---------------------------------------------------
@pytest.mark.parametrize(("args", "needle"), [
    (["--lanes", "abc"], "--lanes: expected a comma list of integers >= 1, got 'abc'"),
    (["--lanes", "0"], "--lanes: a lane count must be >= 1, got 0"),
    (["--lanes", "10,,x"], "--lanes: expected a comma list of integers >= 1, got 'x'"),
    (["--lanes", ","], "--lanes: expected a comma list of integers >= 1, got ','"),
    (["--steps", "-5"], "--steps: must be >= 1 and <= 200000"),
    (["--steps", "0"], "--steps: must be >= 1"),
    (["--workers", "0"], "--workers: must be >= 1, got 0"),
    (["--world", "moon"], "--world: expected circles | grid, got 'moon'"),
    # 100,000 lanes x 100,001 steps x 256 B = 2.56e12 B = 2.3 TiB > the 1 GiB batch budget
    (["--lanes", "100000", "--steps", "100000"], "need 2.3 TiB (limit 1.0 GiB per batch"),
])
def test_bench_bad_options_are_one_line(args, needle):
    """Old: ValueError tracebacks (``int('abc')``, "empty batch", "negative dimensions")."""
    assert_one_line_error(runner.invoke(app, ["bench", "--no-e2e", *args]), needle)


def test_a_config_that_is_not_text_is_one_line(tmp_path):
    """Old: UnicodeDecodeError traceback for ``sweep some.jpg``."""
    jpg = tmp_path / "some.jpg"
    jpg.write_bytes(b"\xff\xd8\xff\xe0\x00\x10JFIF\x00")  # a JPEG's first bytes
    for cmd in ("sweep", "run"):
        r = runner.invoke(app, [cmd, str(jpg), "--root", str(tmp_path / "e")])
        assert_one_line_error(r, f"{jpg}: not a TOML config (byte 0 is not UTF-8 text)")
    assert not (tmp_path / "e").exists()


def test_bad_scheduler_addresses_fail_fast_in_one_line(store):
    """Old: ``--scheduler garbage://:::`` printed its line, then the half-built Dask Client
    waited 20 s at exit and printed "Exception ignored in Client.__del__ ... TimeoutError"; a
    ``tls://`` address without the client's TLS files raised a TypeError traceback. Each is
    refused before a Client exists: well under the 20 s (an interpreter start and the Dask
    import take ~3 s here)."""
    pytest.importorskip("distributed")
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    cases = [("garbage://:::", "unknown address scheme 'garbage'"),
             ("127.0.0.1", "missing port number"),
             ("tls://127.0.0.1:1", "a tls:// scheduler needs the client's TLS files")]
    for address, needle in cases:
        t0 = time.monotonic()
        p = subprocess.run([sys.executable, "-m", "purevfh.cli", "sweep", str(store["cfg"]),
                            "--root", str(store["tmp"] / "dask"), "--record", "none",
                            "--executor", "dask", "--scheduler", address],
                           capture_output=True, text=True, timeout=120,
                           env={**env, "PYTHONPATH": str(REPO)})
        elapsed = time.monotonic() - t0
        assert p.returncode == 2, p.stdout + p.stderr
        _one_line(p.stderr, f"--scheduler {address}: ", needle)
        assert elapsed < 15, f"{address}: {elapsed:.1f} s"
    r = runner.invoke(app, ["sweep", str(store["cfg"]), "--executor", "dask"],
                      env={"PUREVFH_SCHEDULER": "host-without-port"})
    assert_one_line_error(r, "$PUREVFH_SCHEDULER=host-without-port: not a Dask scheduler "
                             "address")


# --- case 11: output ----------------------------------------------------------------------
def test_sweep_progress_is_on_stderr_as_log_lines(store):
    """Old: ``sweep > out 2> err`` put the bar's last frame on stdout (and stderr got nothing).
    Now stdout holds only the summary, and stderr (a pipe) a log line per tenth of the runs
    and the final state: 2 runs in batches of one, one line at 1/2 (50 %) and one at 2/2."""
    p = _cli("sweep", store["cfg"], "--root", store["tmp"] / "progress", "--workers", "1",
             "--batch-lanes", "1", "--record", "none", env={"COLUMNS": "400"})  # long tmp path
    assert "runs/s" not in p.stdout and "━" not in p.stdout
    last = p.stdout.splitlines()[-1]
    assert last.startswith("2 done (0 reached the goal, 2 missed it)"), p.stdout
    lines = p.stderr.strip().splitlines()
    assert "━" not in p.stderr and len(lines) == 2, p.stderr
    assert re.fullmatch(r"narrow: 1/2 \(50%\) done 1, errors 0, skipped 0, [\d.]+ runs/s, "
                        r"\d:\d\d:\d\d elapsed, ~\d:\d\d:\d\d left", lines[0]), lines
    assert re.fullmatch(r"narrow: 2/2 \(100%\) done 2, errors 0, skipped 0, [\d.]+ runs/s, "
                        r"\d:\d\d:\d\d elapsed", lines[1]), lines


def test_progress_log_lines_each_tenth_and_at_the_end():
    """20 steps of 1 s on a fake clock: a line at 2, 4, ..., 18 (each tenth; none at 1/20 =
    5 %) and the final 20/20 once; the estimate left is elapsed x (20 - k) / k."""
    from rich.console import Console

    from purevfh.cli.progress import ProgressLog

    out = io.StringIO()
    now = [0.0]
    with ProgressLog(Console(file=out, width=200), lambda f: f"n {f['n']}", every_s=1e9,
                     clock=lambda: now[0]) as log:
        task = log.add_task("x", total=20, n=0)
        for k in range(1, 21):
            now[0] = float(k)
            log.update(task, advance=1, n=k)
    lines = out.getvalue().splitlines()
    want = [f"x: {k}/20 ({5 * k}%) n {k}, 0:00:{k:02d} elapsed, ~0:00:{20 - k:02d} left"
            for k in range(2, 20, 2)]
    assert lines == [*want, "x: 20/20 (100%) n 20, 0:00:20 elapsed"]


def test_progress_log_writes_while_nothing_finishes():
    """A silence of ``every_s`` gets a line: 0.7 s at every_s = 0.2 s gives 2 or 3 lines (the
    ticker wakes every 0.2 s), the state unchanged, then the final line at exit."""
    from rich.console import Console

    from purevfh.cli.progress import ProgressLog

    out = io.StringIO()
    with ProgressLog(Console(file=out, width=200), every_s=0.2) as log:
        log.add_task("slow", total=10)
        time.sleep(0.7)
    lines = out.getvalue().splitlines()
    assert 2 <= len(lines) <= 4 and all(ln.startswith("slow: 0/10 (0%), 0:00:0") for ln in lines)


def test_run_and_record_progress_in_a_log(store, tmp_path):
    """``run`` (goal / missed counts) and ``record`` (recordings) as log lines on a stderr
    that is not a terminal; old: nothing (a transient bar off a terminal draws nothing)."""
    r = runner.invoke(app, ["run", str(store["cfg"]), "--root", str(tmp_path / "e"),
                            "--record", "none"])
    assert r.exit_code == 0, r.output
    assert re.search(r"^run: 2/2 \(100%\) goal 0, missed 2, \d:\d\d:\d\d elapsed$", r.stderr,
                     re.M), r.stderr
    ids = [row.split(",")[0] for row in runner.invoke(app, [
        "show", "narrow", "--root", str(tmp_path / "e"), "--format", "csv", "--columns",
        "label"]).stdout.splitlines()[1:]]
    r = runner.invoke(app, ["record", "narrow", *ids, "--root", str(tmp_path / "e"),
                            "--record-detail", "summary"])
    assert r.exit_code == 0, r.output
    assert re.search(r"^record: 2/2 \(100%\), \d:\d\d:\d\d elapsed$", r.stderr, re.M), r.stderr


def test_record_detail_is_one_line(store):
    """Old: click's three-line usage message (Usage:, Try ..., Error: ...)."""
    r = runner.invoke(app, ["sweep", str(store["cfg"]), "--record-detail", "max"])
    assert_one_line_error(r, "--record-detail: expected full or summary, got 'max'")


def _breaks(text: str) -> set[int]:
    """Where a line of a table cell may start or end in ``text``: at its ends, around spaces
    and after / _ . - (outside [...], a unit stays whole)."""
    pos, depth = {0, len(text)}, 0
    for i, ch in enumerate(text):
        depth += (ch == "[") - (ch == "]")
        if depth == 0 and ch == " ":
            pos |= {i, i + 1}
        elif depth == 0 and ch in "/_.-":
            pos.add(i + 1)
    return pos


def _whole(cell: str, texts) -> bool:
    """Whether ``cell`` is a run of whole pieces of one of ``texts``."""
    for text in texts:
        b, i = _breaks(text), text.find(cell)
        while i >= 0:
            if i in b and i + len(cell) in b:
                return True
            i = text.find(cell, i + 1)
    return False


def _table(out: str, first: str):
    """(header cells, body cells) of the table whose header starts with ``first``: one list
    of column cells per line."""
    lines = out.splitlines()
    start = next(i for i, ln in enumerate(lines)
                 if ln.startswith("┃") and ln.split("┃")[1].strip() in (first, ""))
    head, body = [], []
    for ln in lines[start:]:
        if ln.startswith("┃"):
            head.append([c.strip() for c in ln.split("┃")[1:-1]])
        elif ln.startswith("│"):
            body.append([c.strip() for c in ln.split("│")[1:-1]])
        elif ln.startswith("└"):
            break
    return head, body


def test_show_and_ls_at_80_columns_break_no_word(store):
    """Old, at COLUMNS=80: ``show`` folded the label "straight/corridor" into "straight/corri"
    + "dor" and ``ls`` cut the name and the date with "…". Now every line of a header or a text
    cell is a run of whole pieces (words, or parts after / _ . -), every line fits 80 columns,
    and ls's date is whole (or its column left out and named)."""
    env = {"COLUMNS": "80"}
    runs = _cli("show", "narrow", "--root", store["root"], "--format", "csv", "--columns",
                "label").stdout.splitlines()[1:]
    labels = [f"{row.split(',')[0][:10]} {row.split(',')[1]}" for row in runs]
    out = _cli("show", "narrow", "--root", store["root"], env=env).stdout
    assert all(len(ln) <= 80 for ln in out.splitlines()), out
    head, body = _table(out, "")
    names = [HEADERS[c] for c in ("label", "outcome", *DEFAULT_COLUMNS)]
    for j in range(len(head[0])):
        for cells in head:
            assert not cells[j] or _whole(cells[j], [names[j]]), (cells[j], names[j], out)
    firsts = [cells[0] for cells in body if cells[0]]
    assert firsts and all(_whole(c, labels) for c in firsts), out
    assert "straight/" in firsts and "corridor" in firsts  # broken after the slash

    out = _cli("ls", "--root", store["root"], env=env).stdout
    assert "…" not in out and all(len(ln) <= 80 for ln in out.splitlines()), out
    head, body = _table(out, "name")
    assert [c for c in head[0]] == ["name", "runs", "errors", "success", "status",
                                    "date (UTC)"], out
    names = [cells[0] for cells in body if cells[0]]
    assert all(_whole(c, [LONG_NAME, "narrow"]) for c in names), out
    assert "".join(names) == LONG_NAME + "narrow"
    dates = [cells[5] for cells in body if cells[5]]
    assert len(dates) == 2 and all(re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d", d)
                                   for d in dates), out


def test_a_file_read_as_a_movingai_map_is_not_echoed(tmp_path):
    """Old: "line 1: malformed header line 'root:x:0:0:...'" (any file's first line)."""
    secret = tmp_path / "passwd"
    secret.write_text("root:x:0:0:SECRET-VALUE:/root:/bin/bash\n")
    cfg = config_toml(tmp_path, "m", layouts={"m": {
        "bounds": [-6, -4, 16, 8],
        "grid": {"file": str(secret), "format": "movingai", "resolution_m": 0.5}}},
        scenario={"path": "p", "layout": "m"})
    r = runner.invoke(app, ["run", str(cfg.path), "--root", str(tmp_path / "e")])
    assert_one_line_error(r, f"{secret}: line 1: not a MovingAI header line")
    assert "SECRET" not in r.output
    scen = tmp_path / "x.scen"
    scen.write_text("version 1\nSECRET-VALUE\n")
    cfg = config_toml(tmp_path, "s", paths={"p": {"file": str(scen), "row": 0,
                                                  "cell_size_m": 1.0}})
    r = runner.invoke(app, ["run", str(cfg.path), "--root", str(tmp_path / "e")])
    assert_one_line_error(r, f"{scen}: row 0: not a MovingAI scenario line")
    assert "SECRET" not in r.output


def test_params_scenario_path_and_layout_have_no_unit():
    """Old: the trailing "[paths]" / "[layouts]" of the meaning was read as the unit: unit
    "paths", meaning "name of a path in"."""
    r = runner.invoke(app, ["params", "scenario", "--format", "json"])
    rows = {p["name"]: p for p in json.loads(r.stdout)}
    for key, table in (("scenario.path", "[paths]"), ("scenario.layout", "[layouts]")):
        assert rows[key]["unit"] == "", rows[key]
        assert rows[key]["meaning"].endswith(f"a name of the config's {table} table")


def test_recovery_time_is_version_3s_as_docs_metrics_defines_it(tmp_path):
    """docs/metrics.md: recovery_time_s = dt x the steps spent following a boundary or with no
    valley. The oracle is the stored per-step ``recovering`` flag. A wall across the path makes
    the default (boundary) run follow it for 5.6 s while VFH always finds a valley: the old
    definition ("VFH found no valley") would give 0, which is what ``rotate`` (all of model
    version 2's recovery) records for the same world."""
    import numpy as np

    from purevfh.store.experiment import Experiment

    cfg = config_toml(tmp_path, "wall", layouts={"wall": {"bounds": [-6, -4, 16, 8],
                                                          "walls": [[5, 0.5, 5, 3.5]]}},
                      scenario={"path": "p", "layout": "wall"}, sim={"max_time_s": 40.0},
                      sweep={"navigator.recovery": ["boundary", "rotate"]})
    r = runner.invoke(app, ["run", str(cfg.path), "--root", str(tmp_path / "e"), "--record",
                            "none"])
    assert r.exit_code == 0, r.output
    exp = Experiment("wall", tmp_path / "e")
    traj = exp.read_trajectories()
    seen = {}
    for _, row in exp.read_metrics().iterrows():
        t = traj[traj["run_id"] == row["run_id"]]
        dt = float(row["sim.dt_s"])
        assert row["recovery_time_s"] == pytest.approx(dt * t["recovering"].sum(), abs=1e-9)
        seen[row["navigator.recovery"]] = (row["recovery_time_s"],
                                           int(np.isnan(t["steer_rad"]).sum()))
    assert seen["boundary"][0] == pytest.approx(5.6, abs=1e-9) and seen["boundary"][1] == 0
    assert seen["rotate"] == (0.0, 0)
    doc = (REPO / "docs" / "metrics.md").read_text()
    row = next(ln for ln in doc.splitlines() if ln.startswith("| `recovery_time_s`"))
    assert "model version 3" in row and "follows a boundary" in row
    assert "`navigator.recovery = \"rotate\"`" in row


# --- case 12: a killed sweep leaves no temporary directory --------------------------------
def _processes_with(tag: str) -> list[int]:
    """PIDs of live processes whose environment holds PUREVFH_TEST_TAG=tag."""
    needle, found = f"PUREVFH_TEST_TAG={tag}".encode(), []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and needle in (d / "environ").read_bytes().split(b"\0"):
                found.append(int(d.name))
        except OSError:
            continue
    return found


def _wait(cond, timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.05)
    return cond()


def _start_sweep(cfg: Path, root: Path, tmpdir: Path, tag: str, **popen):
    env = {**os.environ, "PYTHONPATH": str(REPO), "TMPDIR": str(tmpdir),
           "PUREVFH_TEST_TAG": tag}
    return subprocess.Popen([sys.executable, "-m", "purevfh.cli", "sweep", str(cfg), "--root",
                             str(root), "--record", "none", "--workers", "2",
                             "--batch-lanes", "1"], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, **popen)


@pytest.fixture
def long_sweep(tmp_path):
    """100 runs in batches of one on 2 workers (~10 s): still running when killed. Its
    $TMPDIR is short (an AF_UNIX socket path has at most 107 bytes; pytest's tmp_path under
    xdist is longer)."""
    import shutil
    import tempfile

    tmpdir = Path(tempfile.mkdtemp(prefix="pvfh-", dir="/tmp"))
    cfg = config_toml(tmp_path, "killed", base=SWEEP, sweep={"seeds": 25}).path
    yield cfg, tmp_path / "e", tmpdir
    shutil.rmtree(tmpdir, ignore_errors=True)


def _running(root: Path, tmpdir: Path):
    """True once the pool has finished a batch (a metrics part exists) and its forkserver's
    socket is in the sweep's pymp-* directory."""
    return lambda: (list((root / "killed" / "metrics").glob("*.parquet"))
                    and list(tmpdir.glob("pymp-*/listener-*")))


def test_a_sigkilled_sweep_leaves_no_pymp_directory(long_sweep):
    """Old: each ``kill -9`` of a sweep left its multiprocessing temporary directory (the
    forkserver's socket) in $TMPDIR. Now the forkserver, told by the kernel that the sweep
    died, removes it, and no process of the sweep is left."""
    cfg, root, tmpdir = long_sweep
    tag = uuid.uuid4().hex
    p = _start_sweep(cfg, root, tmpdir, tag)
    assert _wait(_running(root, tmpdir), 120), "the sweep's pool did not start"
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert _wait(lambda: not _processes_with(tag)), _processes_with(tag)
    assert _wait(lambda: not list(tmpdir.iterdir()), 5), list(tmpdir.rglob("*"))


def test_the_next_sweep_removes_the_directory_of_a_sweep_killed_with_its_forkserver(
        long_sweep):
    """SIGKILL to the sweep's whole process group kills the forkserver too, so the directory
    stays (with its owner mark); the next sweep with the same $TMPDIR removes it, and leaves
    a directory without a mark (another program's) alone."""
    cfg, root, tmpdir = long_sweep
    foreign = tmpdir / "pymp-foreign"
    foreign.mkdir()
    tag = uuid.uuid4().hex
    p = _start_sweep(cfg, root, tmpdir, tag, start_new_session=True)
    assert _wait(_running(root, tmpdir), 120), "the sweep's pool did not start"
    os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=30)
    assert _wait(lambda: not _processes_with(tag)), _processes_with(tag)
    left = [d for d in tmpdir.glob("pymp-*") if d != foreign]
    assert len(left) == 1 and list(left[0].glob("purevfh-sweep-*")), list(tmpdir.rglob("*"))
    small = config_toml(root.parent, "next", base=SWEEP, sweep={"seeds": 1}).path
    q = _start_sweep(small, root, tmpdir, uuid.uuid4().hex)
    assert q.wait(timeout=300) == 0
    assert sorted(tmpdir.iterdir()) == [foreign]


def test_remove_dead_tempdirs_keeps_live_and_foreign_ones(tmp_path):
    """Only a directory whose owner mark names a process that is gone is removed."""
    from purevfh.study.lifeline import remove_dead_tempdirs

    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()  # its PID is free now
    for name, mark in (("pymp-dead", f"purevfh-sweep-{gone.pid}"),
                       ("pymp-live", f"purevfh-sweep-{os.getppid()}"),
                       ("pymp-foreign", "listener-x"), ("other-dir", f"purevfh-sweep-{gone.pid}")):
        (tmp_path / name).mkdir()
        (tmp_path / name / mark).touch()
    assert remove_dead_tempdirs(tmp_path) == [tmp_path / "pymp-dead"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other-dir", "pymp-foreign",
                                                          "pymp-live"]


def _listening(pids: set[int]) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp{,6} writes them) of the TCP sockets the
    processes ``pids`` listen on."""
    inodes = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                link = os.readlink(fd)
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            continue
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == "0A" and f[9] in inodes:  # state LISTEN
                found.append(f[1])
    return found


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit():
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
                children.setdefault(ppid, []).append(int(d.name))
        except OSError:
            continue
    out, todo = set(), [pid]
    while todo:
        p = todo.pop()
        out.add(p)
        todo.extend(children.get(p, []))
    return out


def test_the_sweeps_own_local_cluster_listens_on_the_loopback_only():
    """README: ``--executor dask`` without an address binds scheduler, workers and dashboards
    to 127.0.0.1 (hex 0100007F in /proc/net/tcp): nothing of it listens on another address."""
    pytest.importorskip("distributed")
    from purevfh.study.executors import DaskPool

    pool = DaskPool(None, 1)
    try:
        addresses = _listening(_descendants(os.getpid()))
    finally:
        pool.close()
    assert len(addresses) >= 3  # scheduler, its dashboard, a worker (and its nanny, HTTP)
    loopback = ("0100007F:", "0000000000000000FFFF00000100007F:",
                "00000000000000000000000001000000:")
    assert all(a.startswith(loopback) for a in addresses), addresses
