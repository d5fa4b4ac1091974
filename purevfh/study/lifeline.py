"""Child processes that die with their parent: no worker or forkserver outlives a killed sweep,
and no temporary directory of theirs stays behind.

A sweep's workers are forked by multiprocessing's forkserver, which the sweep process starts.
When the sweep is killed (even ``kill -9``), nothing would tell them: they finish their batch and
block writing results to a pipe nobody reads. Two guards, both cheap:

* Linux's parent-death signal (``prctl(PR_SET_PDEATHSIG, ...)``): the forkserver gets SIGTERM
  relative to the sweep (:mod:`purevfh.study._forkserver_preload`), each worker SIGKILL
  relative to the forkserver, so the chain unwinds within milliseconds;
* a watchdog thread in each worker that polls the sweep's PID (every
  :data:`WATCHDOG_PERIOD_S`) and exits when it is gone, for systems without ``prctl``.

The forkserver listens on a socket in multiprocessing's temporary directory of the sweep
process (``$TMPDIR/pymp-*``), which that process removes when it exits normally; a killed sweep
cannot. So the forkserver removes it when the sweep dies (its SIGTERM handler,
:func:`forkserver_init`), and the next sweep removes any such directory whose sweep and
forkserver were both killed (:func:`remove_dead_tempdirs`, by the owner mark
:func:`mark_tempdir` leaves in it).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

from purevfh.store.atomic import pid_alive

PR_SET_PDEATHSIG = 1
WATCHDOG_PERIOD_S = 0.5


#: Environment variable naming the process a forkserver must die with (set by the pool).
PARENT_ENV = "PUREVFH_LIFELINE_PID"
#: Environment variable naming the sweep's multiprocessing temporary directory (set by the pool).
TEMPDIR_ENV = "PUREVFH_LIFELINE_TMPDIR"
#: Prefix of multiprocessing's temporary directories (``tempfile.mkdtemp(prefix="pymp-")``).
TEMPDIR_PREFIX = "pymp-"
#: Name of the owner mark in a sweep's temporary directory, followed by the sweep's PID.
OWNER_MARK = "purevfh-sweep-"


def die_with_parent(parent: int | None = None, sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux only).
    ``parent``: the PID the parent must have; if it is gone already (it died before the
    request could be made), exit at once. Returns whether the request took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        ok = libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if parent is not None and os.getppid() != parent:  # too late: the parent is gone
        os._exit(1)
    return ok


def watch_parent(pid: int, period_s: float = WATCHDOG_PERIOD_S) -> threading.Thread:
    """Start a daemon thread that ends this process (exit code 1) once ``pid`` is gone."""

    def loop():
        while pid_alive(pid):
            time.sleep(period_s)
        os._exit(1)

    t = threading.Thread(target=loop, name="purevfh-lifeline", daemon=True)
    t.start()
    return t


def worker_init(parent_pid: int) -> None:
    """Initializer of every pool worker: Ctrl-C and hang-ups are the parent's to handle (it
    lets running batches finish); die when the forkserver or the sweep process dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the forkserver's cleanup is not a worker's
    die_with_parent()
    if not pid_alive(parent_pid):
        os._exit(1)
    watch_parent(parent_pid)


def forkserver_init() -> None:
    """Run in multiprocessing's forkserver: die with the process named by PARENT_ENV, and
    remove that process's temporary directory (TEMPDIR_ENV) when it dies (SIGTERM from the
    kernel). A worker forked from here inherits the handler: there it is plain SIGTERM."""
    pid = os.environ.get(PARENT_ENV, "")
    tmp = os.environ.get(TEMPDIR_ENV, "")
    owner = os.getpid()

    def on_term(signum, frame):
        if os.getpid() != owner:  # a worker forked before worker_init reset it
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        if Path(tmp).name.startswith(TEMPDIR_PREFIX):
            shutil.rmtree(tmp, ignore_errors=True)
        os._exit(1)

    signal.signal(signal.SIGTERM, on_term)
    die_with_parent(int(pid) if pid.isdigit() else None, signal.SIGTERM)


def mark_tempdir() -> Path:
    """Multiprocessing's temporary directory of this process (created now if need be; the
    forkserver's socket goes there), with an owner mark naming this PID, and named in
    TEMPDIR_ENV for the forkserver about to start."""
    from multiprocessing.util import get_temp_dir

    tmp = Path(get_temp_dir())
    mark = tmp / f"{OWNER_MARK}{os.getpid()}"
    if not mark.exists():
        mark.touch()
    os.environ[TEMPDIR_ENV] = str(tmp)
    return tmp


def remove_dead_tempdirs(base: Path | None = None) -> list[Path]:
    """Remove the sweeps' temporary directories in ``base`` (default: the system's temporary
    directory) whose owner mark names a process that is gone (the sweep and its forkserver
    were both killed); the removed paths. Directories without a mark (another program's) and
    those of live sweeps are left alone."""
    base = Path(base or tempfile.gettempdir())
    removed = []
    for mark in base.glob(f"{TEMPDIR_PREFIX}*/{OWNER_MARK}*"):
        pid = mark.name[len(OWNER_MARK):]
        if not pid.isdigit() or int(pid) == os.getpid() or pid_alive(int(pid)):
            continue
        with contextlib.suppress(OSError):
            shutil.rmtree(mark.parent)
            removed.append(mark.parent)
    return removed
