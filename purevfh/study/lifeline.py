"""Child processes that die with their parent: no worker or forkserver outlives a killed sweep.

A sweep's workers are forked by multiprocessing's forkserver, which the sweep process starts.
When the sweep is killed (even ``kill -9``), nothing would tell them: they finish their batch and
block writing results to a pipe nobody reads. Two guards, both cheap:

* Linux's parent-death signal (``prctl(PR_SET_PDEATHSIG, SIGKILL)``): the forkserver gets it
  relative to the sweep (:mod:`purevfh.study._forkserver_preload`), each worker relative to the
  forkserver, so the chain unwinds within milliseconds;
* a watchdog thread in each worker that polls the sweep's PID (every
  :data:`WATCHDOG_PERIOD_S`) and exits when it is gone, for systems without ``prctl``.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

from purevfh.store.atomic import pid_alive

PR_SET_PDEATHSIG = 1
WATCHDOG_PERIOD_S = 0.5


#: Environment variable naming the process a forkserver must die with (set by the pool).
PARENT_ENV = "PUREVFH_LIFELINE_PID"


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
    die_with_parent()
    if not pid_alive(parent_pid):
        os._exit(1)
    watch_parent(parent_pid)


def forkserver_init() -> None:
    """Run in multiprocessing's forkserver: die with the process named by PARENT_ENV."""
    pid = os.environ.get(PARENT_ENV, "")
    die_with_parent(int(pid) if pid.isdigit() else None)
