"""Starting the Rerun viewer for ``purevfh replay`` and telling the truth about it.

The viewer is the native binary shipped in the rerun-sdk wheel (not its Python wrapper, which
would leave the real server running when signalled). Before claiming a viewer:

* the ports are checked: in 1..65535, distinct, and free on 127.0.0.1 (a stale viewer on the
  web port would otherwise serve another run's recording under the printed URL);
* the child is started in its own session with stderr captured to a file, and the web viewer
  counts as started only once its HTTP port accepts connections on 127.0.0.1 (the data port is
  bound before the child starts); a child that exits first is reported with the error line it
  printed;
* :func:`stop` ends the child's whole process group (terminate, then kill) and closes the data
  server, which the CLI does on exit, Ctrl-C, SIGTERM and SIGHUP, so nothing keeps holding the
  ports.

The web viewer gets its files over plain HTTP from this process (:class:`FileServer`, the data
port), not from the Rerun server: given files, ``rerun --serve-web FILE`` (0.41) keeps one core
busy for as long as it runs once it has read them (its gRPC proxy polls the finished file
source in a loop: 8.0 CPU s in 8 s with no browser connected, 0.0 without files), which on a
2-core machine halves what the browser has for the viewer's start. Given ``http://`` URLs
instead, the Rerun server only hosts the viewer's page and wasm (no gRPC server, idle) and
the viewer fetches the files itself.

Everything binds 127.0.0.1 only.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import quote

from purevfh.model.errors import PurevfhError

HOST = "127.0.0.1"
#: How long the web viewer may take to answer on both ports [s].
START_TIMEOUT_S = 30.0
#: How long a native viewer is watched for an early failure (no display, bad file) [s].
NATIVE_GRACE_S = 3.0
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


class ViewerError(PurevfhError):
    """The viewer cannot be started (port busy or invalid, binary missing, child failed)."""


class FileServer:
    """The given files, and nothing else, over HTTP on 127.0.0.1 from a daemon thread of this
    process: file ``i`` at ``/<i>/<its name>`` (GET and HEAD; anything else is 404).

    Responses carry ``Access-Control-Allow-Origin`` for ``origin`` only (the web viewer's page
    is on another port, so it may read them) and ``Cache-Control: no-store`` (a file may be
    rewritten between two replays under the same URL). Each request opens the file afresh.
    Binding raises OSError when the port is taken."""

    def __init__(self, paths: list[Path], port: int, origin: str):
        self.paths = [Path(p) for p in paths]
        files = {f"/{i}/{quote(p.name)}": p for i, p in enumerate(self.paths)}

        class Handler(BaseHTTPRequestHandler):
            def _send(self, body: bool) -> None:
                path = files.get(self.path.split("?", 1)[0])
                try:
                    f = open(path, "rb") if path is not None else None
                except OSError:
                    f = None
                if f is None:
                    self.send_error(404)
                    return
                with f:
                    self.send_response(200)
                    self.send_header("Content-Type", "application/octet-stream")
                    self.send_header("Content-Length", str(os.fstat(f.fileno()).st_size))
                    self.send_header("Access-Control-Allow-Origin", origin)
                    self.send_header("Cache-Control", "no-store")
                    self.end_headers()
                    if body:
                        try:
                            shutil.copyfileobj(f, self.wfile, 1 << 20)
                        except (BrokenPipeError, ConnectionResetError):
                            pass  # the page was closed mid-file

            def do_GET(self):  # noqa: N802 - http.server's name
                self._send(body=True)

            def do_HEAD(self):  # noqa: N802
                self._send(body=False)

            def log_message(self, *args):  # no request lines on the terminal
                pass

        self.server = ThreadingHTTPServer((HOST, port), Handler)
        self.server.daemon_threads = True
        self.port = port
        self.thread = threading.Thread(target=self.server.serve_forever, name="purevfh-files",
                                       daemon=True)
        self.thread.start()

    def urls(self) -> list[str]:
        return [f"http://{HOST}:{self.port}/{i}/{quote(p.name)}"
                for i, p in enumerate(self.paths)]

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(timeout=5)


@dataclass
class Viewer:
    """A started viewer child: its process, the URL to open (web), its stderr file and (web)
    the server of its files."""

    proc: subprocess.Popen
    url: str
    log: Path
    files: FileServer | None = None


def rerun_binary() -> str:
    """The native viewer binary shipped in the rerun-sdk wheel (``$PUREVFH_RERUN_BIN``
    overrides it, e.g. for a viewer installed elsewhere)."""
    override = os.environ.get("PUREVFH_RERUN_BIN")
    if override:
        return override
    try:
        import rerun_cli
    except ImportError:
        raise ViewerError("the Rerun viewer is not installed (pip install rerun-sdk==0.41.0)"
                          ) from None
    return os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")


def web_url(web_port: int, file_urls: list[str]) -> str:
    """The viewer page that opens ``file_urls`` (each its own ``url`` parameter)."""
    return f"http://{HOST}:{web_port}/?" + "&".join("url=" + quote(u, safe="")
                                                    for u in file_urls)


def port_free(port: int) -> bool:
    """Whether nothing listens on 127.0.0.1:``port`` (a bind succeeds; connections of a
    stopped server lingering in TIME_WAIT do not count, as for the viewer's own bind)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((HOST, port))
        except OSError:
            return False
    return True


def check_ports(ports: dict[str, int]) -> None:
    """ViewerError naming the option when a port is out of range, repeated or in use."""
    seen: dict[int, str] = {}
    for option, port in ports.items():
        if not 1 <= port <= 65535:
            raise ViewerError(f"{option}: must be a port in 1..65535, got {port}")
        if port in seen:
            raise ViewerError(f"{option}: port {port} is also {seen[port]}; the web viewer and "
                              f"the data server need two different ports")
        seen[port] = option
        if not port_free(port):
            raise ViewerError(f"{option}: port {port} on {HOST} is in use (another viewer "
                              f"still running?); stop it or choose another port")


def _answers(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex((HOST, port)) == 0


def error_line(log: Path, fallback: str) -> str:
    """The viewer's own error line from its stderr (ANSI colours removed)."""
    try:
        lines = [_ANSI.sub("", ln).strip() for ln in log.read_text(errors="replace").splitlines()]
    except OSError:
        lines = []
    lines = [ln for ln in lines if ln]
    for ln in reversed(lines):
        if ln.startswith("Error") or " ERROR " in ln or "error:" in ln.lower():
            return ln[:300]
    return (lines[-1][:300] if lines else fallback)


def _spawn(cmd: list[str]) -> tuple[subprocess.Popen, Path]:
    fd, log = tempfile.mkstemp(prefix="purevfh-viewer-", suffix=".log")
    try:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=fd, stderr=fd,
                                start_new_session=True)
    except OSError as e:
        os.close(fd)
        Path(log).unlink(missing_ok=True)
        raise ViewerError(f"cannot start the Rerun viewer {cmd[0]}: {e.strerror or e}") from None
    os.close(fd)
    return proc, Path(log)


def stop(viewer: Viewer | None, timeout_s: float = 10.0) -> None:
    """End the viewer's process group (terminate, then kill), close its file server and
    remove its log."""
    if viewer is None:
        return
    if viewer.files is not None:
        viewer.files.close()
        viewer.files = None  # a second stop finds nothing to close
    proc = viewer.proc
    for sig in (signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            continue
    viewer.log.unlink(missing_ok=True)


def serve_web(paths: list[Path], web_port: int = 9090, data_port: int = 9876,
              timeout_s: float = START_TIMEOUT_S) -> Viewer:
    """Start the web viewer on 127.0.0.1 for ``paths`` and return once it answers;
    ViewerError (with the viewer's own error line) when it cannot.

    The files are served over HTTP on ``data_port`` by :class:`FileServer` and the Rerun
    server on ``web_port`` only hosts the viewer, which fetches them (see the module's
    docstring for why not ``rerun --serve-web FILE``)."""
    check_ports({"--web-port": web_port, "--data-port": data_port})
    binary = rerun_binary()
    try:
        files = FileServer(paths, data_port, origin=f"http://{HOST}:{web_port}")
    except OSError as e:
        raise ViewerError(f"--data-port: cannot serve the files on {HOST}:{data_port}: "
                          f"{e.strerror or e}") from None
    try:
        proc, log = _spawn([binary, "--serve-web", "--bind", HOST, "--web-viewer-port",
                            str(web_port), *files.urls()])
    except ViewerError:
        files.close()
        raise
    viewer = Viewer(proc, web_url(web_port, files.urls()), log, files)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            why = error_line(log, f"exit code {proc.returncode}")
            stop(viewer)
            raise ViewerError(f"the Rerun web viewer exited at start: {why}")
        if _answers(web_port):
            return viewer
        time.sleep(0.1)
    stop(viewer)
    raise ViewerError(f"the Rerun web viewer did not answer on {HOST}:{web_port} within "
                      f"{timeout_s:.0f} s")


def open_native(paths: list[Path], grace_s: float = NATIVE_GRACE_S) -> Viewer:
    """Start the native viewer (its data server bound to 127.0.0.1) and watch it for
    ``grace_s``: a viewer that exits with an error in that time (no display, unreadable file)
    raises ViewerError with its error line. One that exits 0 handed the files to a viewer that
    was already running."""
    proc, log = _spawn([rerun_binary(), "--bind", HOST, *map(str, paths)])
    viewer = Viewer(proc, "", log)
    deadline = time.monotonic() + grace_s
    while time.monotonic() < deadline:
        code = proc.poll()
        if code is not None:
            if code != 0:
                why = error_line(log, f"exit code {code}")
                stop(viewer)
                raise ViewerError(f"the Rerun viewer failed: {why} (try --web)")
            break
        time.sleep(0.05)
    return viewer
