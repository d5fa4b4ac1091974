"""``purevfh replay`` tells the truth (issue 17): a busy, invalid or doubled port, a missing
viewer binary and a viewer that fails at start are one-line errors with a non-zero exit code;
the web viewer is claimed only once it answers, and no viewer process outlives the command
(Ctrl-C, SIGTERM, SIGHUP). Everything binds 127.0.0.1."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path
from urllib.parse import parse_qs, urlparse

import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.recording import viewer

from .conftest import config_toml

runner = CliRunner()
REPO = Path(__file__).resolve().parents[1]
ONE_RUN = config_toml(name="rp", paths={"p": [[1, 2], [4, 2]]}, sim={"max_time_s": 4.0}).text


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    (d / "rp.toml").write_text(ONE_RUN)
    r = runner.invoke(app, ["run", str(d / "rp.toml"), "--root", str(d / "e"), "--record",
                            "all"])
    assert r.exit_code == 0, r.output
    return d / "e"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _replay(store, *args, env=None):
    return runner.invoke(app, ["replay", "rp", "p/box", "--root", str(store), *args], env=env)


def _one_line(r, needle, code=2):
    assert r.exit_code == code, r.output
    errs = [ln for ln in r.output.splitlines() if ln.startswith("error:")]
    assert len(errs) == 1 and needle in errs[0] and "Traceback" not in r.output, r.output


def test_busy_port_is_refused(store):
    with socket.socket() as s:  # a stale "viewer" holding the web port
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        r = _replay(store, "--web", "--web-port", str(busy), "--grpc-port", str(_free_port()))
    _one_line(r, f"--web-port: port {busy} on 127.0.0.1 is in use")


def test_busy_data_port_is_refused(store):
    with socket.socket() as s:  # something else holding the port the files are served on
        s.bind(("127.0.0.1", 0))
        s.listen()
        busy = s.getsockname()[1]
        r = _replay(store, "--web", "--web-port", str(_free_port()), "--data-port", str(busy))
    _one_line(r, f"--data-port: port {busy} on 127.0.0.1 is in use")


@pytest.mark.parametrize("args,needle", [
    (["--web-port", "99999"], "--web-port: must be a port in 1..65535"),
    (["--web-port", "47000", "--grpc-port", "47000"], "the web viewer and the data server "
                                                       "need two different ports"),
])
def test_bad_ports_are_refused(store, args, needle):
    _one_line(_replay(store, "--web", *args), needle)


def test_missing_viewer_binary(store, tmp_path):
    missing = str(tmp_path / "no-such-rerun")
    r = _replay(store, "--web", "--web-port", str(_free_port()), "--grpc-port",
                str(_free_port()), env={"PUREVFH_RERUN_BIN": missing})
    _one_line(r, "cannot start the Rerun viewer")


def test_native_viewer_without_display_fails_in_one_line(store, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    r = _replay(store)
    # the viewer's own reason (winit finds no display), not a claimed success
    _one_line(r, "the Rerun viewer failed")
    assert "DISPLAY" in r.output


def test_a_viewer_that_exits_at_start_is_reported(store, tmp_path):
    fake = tmp_path / "fake-rerun"
    fake.write_text("#!/bin/sh\necho 'Error: cannot bind, address in use' >&2\nexit 3\n")
    fake.chmod(0o755)
    data = _free_port()
    r = _replay(store, "--web", "--web-port", str(_free_port()), "--data-port", str(data),
                env={"PUREVFH_RERUN_BIN": str(fake)})
    _one_line(r, "exited at start: Error: cannot bind, address in use")
    assert viewer.port_free(data)  # the file server was closed with the failed viewer


def _tagged(tag: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if f"PUREVFH_TEST_TAG={tag}".encode() in (d / "environ").read_bytes().split(b"\0"):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGTERM, signal.SIGINT])
def test_web_replay_serves_then_stops_its_viewer(store, sig):
    """A real process: the printed URL serves the viewer page; on the signal the command
    exits and neither the viewer nor its ports are left behind."""
    web, grpc = _free_port(), _free_port()
    tag = uuid.uuid4().hex
    env = dict(os.environ, PYTHONPATH=str(REPO), PUREVFH_TEST_TAG=tag)
    p = subprocess.Popen([sys.executable, "-m", "purevfh.cli", "replay", "rp", "p/box",
                          "--root", str(store), "--web", "--web-port", str(web), "--grpc-port",
                          str(grpc)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        url = None
        deadline = time.monotonic() + 60
        while url is None and time.monotonic() < deadline:
            line = p.stdout.readline()
            if not line:
                break
            if "http://127.0.0.1:" in line:
                url = line[line.index("http://"):].strip()
        assert url is not None, p.stderr.read()
        html = urllib.request.urlopen(url, timeout=5).read().decode().lower()
        assert "<html" in html and "rerun" in html
        # the page's first url parameter is the run's recording, served on the data port
        file_url = parse_qs(urlparse(url).query)["url"][0]
        assert file_url.startswith(f"http://127.0.0.1:{grpc}/0/")
        got = urllib.request.urlopen(file_url, timeout=5).read()
        assert any(got == f.read_bytes() for f in (store / "rp" / "recordings").glob("*.rrd"))
        p.send_signal(sig)
        p.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _tagged(tag) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _tagged(tag), "a viewer process outlived replay"
        assert viewer.port_free(web) and viewer.port_free(grpc)
    finally:
        if p.poll() is None:
            p.kill()
        for pid in _tagged(tag):
            os.kill(pid, signal.SIGKILL)


def _one_run(tmp_path, record: str):
    """The store root of experiment ``rp``: ONE_RUN run with ``--record record``."""
    (tmp_path / "rp.toml").write_text(ONE_RUN)
    root = tmp_path / "e"
    r = runner.invoke(app, ["run", str(tmp_path / "rp.toml"), "--root", str(root),
                            "--record", record])
    assert r.exit_code == 0, r.output
    return root


def _fake_native_viewer(monkeypatch) -> list:
    """viewer.open_native replaced by a viewer that exits at once; returns the list the files
    of each open are appended to."""
    import types

    opened = []
    monkeypatch.setattr(viewer, "open_native", lambda files: opened.append(list(files)) or
                        types.SimpleNamespace(proc=types.SimpleNamespace(poll=lambda: 0)))
    return opened


def test_replay_never_opens_a_truncated_run_recording(tmp_path, monkeypatch):
    """Issue 23.4 through the CLI: ``recordings/<run_id>.rrd`` cut to half its size (as a
    killed copy or a full disk leaves it) was handed to the viewer as it was. Now replay names
    the damage in one note, sets the file aside and opens a file that reads to its footer (the
    run cut again out of its batch recording)."""
    from purevfh.store.experiment import Experiment
    from purevfh.store.recordings import damage

    root = _one_run(tmp_path, "all")
    opened = _fake_native_viewer(monkeypatch)
    assert _replay(root).exit_code == 0  # the first replay cuts the run's own file out
    exp = Experiment("rp", root)
    (run_file,) = [p for p in exp.recordings_dir.glob("*.rrd") if p.name != "overview.rrd"]
    data = run_file.read_bytes()
    run_file.write_bytes(data[: len(data) // 2])
    assert damage(run_file) is not None  # the oracle: the cut file does not read to its end
    r = _replay(root)
    assert r.exit_code == 0, r.output
    assert run_file.name in r.output and "Traceback" not in r.output
    served = opened[-1][0]
    assert served == run_file and damage(served) is None  # cut again, reads to its footer
    assert any(p.name.startswith(run_file.stem) for p in (exp.dir / "quarantine").rglob("*"))


def test_replay_overview_opens_the_experiments_overview(tmp_path, monkeypatch):
    """``replay EXP --overview`` hands recordings/overview.rrd (and nothing else: its
    blueprint is in the file) to the viewer; before ``record EXP --overview`` wrote it, or
    when it is cut short, it is a one-line error naming the command that writes it; run ids
    and --overview together, or neither, are refused."""
    root = _one_run(tmp_path, "none")
    opened = _fake_native_viewer(monkeypatch)

    def replay(*args):
        return runner.invoke(app, ["replay", "rp", *args, "--root", str(root)])

    _one_line(replay("--overview"), "no overview yet; write it with `purevfh record rp "
                                    "--overview`")
    _one_line(replay(), "give RUN_ID... or --overview")
    _one_line(replay("p/box", "--overview"), "give RUN_ID... or --overview, not both")
    assert not opened
    r = runner.invoke(app, ["record", "rp", "--overview", "--root", str(root)])
    assert r.exit_code == 0, r.output
    path = root / "rp" / "recordings" / "overview.rrd"
    r = replay("--overview")
    assert r.exit_code == 0, r.output
    assert opened == [[path]]
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])  # as a killed copy leaves it
    _one_line(replay("--overview"), "write it again with `purevfh record rp --overview`")
    assert len(opened) == 1
