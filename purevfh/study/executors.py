"""Where a sweep's batches run: the local process pool or a Dask cluster, behind one interface.

Both are ``concurrent.futures`` executors (Dask's ``Client.get_executor()`` is one), so
:func:`purevfh.study.pool.run_pool` drives them with the same loop: submit a batch, wait for the
first finished future, write its result. What differs is said here:

* **where results go**: metrics and trajectories go back to the client, which writes every part
  itself, atomically and under the experiment's lock, so a cluster needs no shared filesystem.
  The one exception is a local pool's recording batch (:class:`purevfh.study.tasks.RecordingBatch`):
  on this machine's filesystem a worker writes its batch recording itself (temporary + rename)
  into the experiment's ``recordings/batches/``; a Dask worker returns recording bytes instead
  (:func:`purevfh.study.tasks.record_bytes`);
* **what a failure means** (:meth:`LocalPool.classify`, :meth:`DaskPool.classify`): a dead local
  worker breaks the whole pool (rebuilt, in-flight batches resubmitted by the sweep); a Dask
  scheduler reschedules a lost worker's tasks itself and gives a task up (``KilledWorker``)
  after its ``allowed-failures``; a worker with another purevfh, model, NumPy or numba version
  refuses the task (:func:`run_checked`) and the sweep stops with one line;
* **batch size**: Dask's per-task overhead (about a millisecond, plus the round trip) is
  amortised by batches of at least :data:`TARGET_TASK_S` of simulation
  (:attr:`DaskPool.min_task_s`); the local pool keeps the batches it always had.

Dask is an optional extra (``pip install 'purevfh[dask]'``); this module imports it only when a
Dask executor is opened.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import signal
import sys
import threading
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from importlib import metadata
from multiprocessing import get_context
from typing import Any, NamedTuple

from purevfh.model.errors import ConfigError

from .lifeline import PARENT_ENV, mark_tempdir, remove_dead_tempdirs, worker_init

#: Environment variable naming the Dask scheduler when ``--scheduler`` is not given.
SCHEDULER_ENV = "PUREVFH_SCHEDULER"
INSTALL_HINT = "pip install 'purevfh[dask]'"
#: Seconds of simulation each Dask task should carry (its overhead is ~1 ms).
TARGET_TASK_S = 0.5
#: Seconds to wait for a Dask scheduler to answer before giving up.
CONNECT_TIMEOUT_S = 10
#: Set in the workers of a sweep's own LocalCluster (see :func:`dask_setup`).
LOCAL_WORKER_ENV = "PUREVFH_LOCAL_DASK_WORKER"
#: Signals a terminal sends the whole foreground group; the sweep handles them.
STOP_SIGNALS = (signal.SIGINT, signal.SIGHUP)

# What a failed future means for the sweep (first item of ``classify``'s answer).
LOST = "lost"  # the executor lost a worker: rebuild it, resubmit the batches in flight
GAVE_UP = "gave_up"  # the cluster gave the task up after its workers died: mark it error
FATAL = "fatal"  # the sweep cannot go on (version mismatch, scheduler gone): stop, one line
FAILED = "failed"  # this task failed: mark its runs error, go on


class Failure(NamedTuple):
    """What a failed future means: one of the kinds above, a one-line reason and, for
    ``GAVE_UP``, how many workers died running the task."""

    kind: str
    message: str = ""
    attempts: int = 1


class WorkerMismatch(RuntimeError):
    """A worker whose software differs from the client's refuses a task (results would not be
    the client's bit for bit, and run ids would name other numbers)."""


def software_identity() -> dict[str, str]:
    """What must be equal on client and workers for equal results: purevfh's version, the model
    version (part of every run id) and the NumPy and numba versions (the kernel's bits)."""
    from purevfh import __version__
    from purevfh.model.spec import MODEL_VERSION

    def version(pkg: str) -> str:
        try:
            return metadata.version(pkg)
        except metadata.PackageNotFoundError:
            return "none"

    return {"purevfh": __version__, "model_version": MODEL_VERSION,
            "numpy": version("numpy"), "numba": version("numba")}


def mismatch_line(where: str, got: dict[str, str], want: dict[str, str]) -> str:
    """One line naming what differs between a worker's identity and the client's."""
    diff = ", ".join(f"{k} {got.get(k, '?')} (client: {want[k]})" for k in want
                     if got.get(k) != want[k])
    return (f"Dask worker {where} has {diff}; install the client's purevfh "
            f"{want['purevfh']} (same NumPy and numba) on every worker and restart it")


class TaskFailed(RuntimeError):
    """A task raised on a worker (not a run: execute_batch turns those into error rows). Sent
    as one line without the worker's traceback: an exception that cannot be pickled (a deep
    RecursionError) would leave its Dask future unresolved for ever."""


class Call:
    """A function and its arguments as one opaque object: Dask ships it as it is instead of
    walking a batch's list of run specs for nested tasks."""

    __slots__ = ("fn", "args")

    def __init__(self, fn, args: tuple):
        self.fn = fn
        self.args = args


def run_checked(expected: dict[str, str], call: Call):
    """Worker side of a Dask task: refuse it when this worker's software identity differs from
    the client's (:class:`WorkerMismatch`), else run it."""
    got = software_identity()
    if got != expected:
        try:
            from distributed import get_worker

            where = get_worker().address
        except (ImportError, ValueError):
            where = f"pid {os.getpid()}"
        raise WorkerMismatch(mismatch_line(where, got, expected))
    try:
        return call.fn(*call.args)
    except Exception as e:  # noqa: BLE001 - sent back as one picklable line (see TaskFailed)
        raise TaskFailed(f"{type(e).__name__}: {e}".splitlines()[0][:300]) from None


def task_key(kind: str, specs, *extra: Any) -> str:
    """A deterministic task name: the same batch (run ids and options) gets the same key, so
    a cluster computes it once however often it is submitted."""
    text = "|".join([kind, *sorted(s.run_id for s in specs), *map(str, extra)])
    return f"purevfh-{kind}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"


class LocalPool:
    """A forkserver process pool on this machine whose workers (and forkserver) die with this
    process (:mod:`purevfh.study.lifeline`). Started on the first submit; :meth:`restart` replaces a
    broken pool. ``kernels``: the forkserver loads the compiled kernels before it forks any
    worker (:mod:`purevfh.study._forkserver_kernels`), so the workers share one load instead
    of paying ~1 CPU-s each on their first batch; for pools that simulate with numba."""

    kind = "local"
    min_task_s = 0.0  # the batches the local path always had (their bits are the reference)

    def __init__(self, workers: int, kernels: bool = False):
        self.workers = max(1, int(workers))
        self.kernels = bool(kernels)
        self._pool: ProcessPoolExecutor | None = None

    def _start(self) -> ProcessPoolExecutor:
        ctx = get_context("forkserver")
        ctx.set_forkserver_preload(["purevfh.study._forkserver_preload", "purevfh.study.tasks"]
                                   + ["purevfh.study._forkserver_kernels"] * self.kernels)
        remove_dead_tempdirs()  # of sweeps killed together with their forkserver
        mark_tempdir()  # the forkserver removes it if this process is killed
        os.environ[PARENT_ENV] = str(os.getpid())  # inherited by the forkserver when it starts
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                   initializer=worker_init, initargs=(os.getpid(),))

    def submit(self, fn, *args, key: str | None = None) -> Future:
        if self._pool is None:
            self._pool = self._start()
        return self._pool.submit(fn, *args)

    def classify(self, exc: BaseException) -> Failure:
        if isinstance(exc, BrokenProcessPool):
            return Failure(LOST)
        return Failure(FAILED, f"worker failed: {exc!r}")

    def restart(self) -> None:
        self.close()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "workers": self.workers}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise ConfigError(f"--executor dask: Dask is not installed; install it with: "
                          f"{INSTALL_HINT}") from None
    return distributed


def _quiet_dask_logs() -> dict[str, int]:
    """Raise every ``distributed`` logger to CRITICAL (each one: a child's own level decides
    before its record reaches the parent's handler); the previous levels, to restore."""
    import distributed  # noqa: F401 - creates and configures its loggers

    names = ["distributed"] + [n for n in logging.root.manager.loggerDict
                               if n.startswith("distributed.")]
    old = {n: logging.getLogger(n).level for n in names}
    for n in names:
        logging.getLogger(n).setLevel(logging.CRITICAL)
    return old


class DaskPool:
    """Batches on a Dask cluster through ``Client.get_executor()``: the scheduler at
    ``scheduler`` (``tcp://host:8786``), or a LocalCluster of ``workers`` single-threaded
    worker processes on 127.0.0.1 started (and stopped) here. Every task is checked against
    the client's :func:`software_identity` on the worker; workers present at connect time are
    checked up front."""

    kind = "dask"
    min_task_s = TARGET_TASK_S

    def __init__(self, scheduler: str | None = None, workers: int = 1):
        distributed = _import_distributed()
        _ignore_unborn_future_del()
        self.scheduler = scheduler
        self.cluster = None
        self.identity = software_identity()
        # The sweep reports failures in one line; Dask's client logs (reconnect tracebacks
        # when the scheduler is gone) would only repeat them. Restored by close().
        self._log_levels = _quiet_dask_logs()
        if scheduler:
            check_scheduler_address(scheduler)
            try:
                self.client = distributed.Client(scheduler, timeout=CONNECT_TIMEOUT_S,
                                                 set_as_default=False)
            except (OSError, TimeoutError, ValueError) as e:
                why = str(e).splitlines()[0] if str(e) else type(e).__name__
                raise ConfigError(f"--scheduler {scheduler}: cannot reach a Dask scheduler "
                                  f"({why[:160]}); start one with 'dask scheduler' or check "
                                  f"the address") from None
        else:
            # Ctrl-C and hang-ups reach the whole foreground process group: they are the
            # sweep's to handle (running batches finish), so the workers ignore them, from
            # their start (inherited) and after a restart (dask_setup).
            main = threading.current_thread() is threading.main_thread()
            old = {sig: signal.signal(sig, signal.SIG_IGN) for sig in STOP_SIGNALS} \
                if main else {}
            try:
                self.cluster = distributed.LocalCluster(
                    n_workers=max(1, int(workers)), threads_per_worker=1, processes=True,
                    host="127.0.0.1", dashboard_address="127.0.0.1:0",
                    worker_dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                    preload=["purevfh.study.executors"], env={LOCAL_WORKER_ENV: "1"})
            finally:
                for sig, handler in old.items():
                    signal.signal(sig, handler)
            self.client = distributed.Client(self.cluster, set_as_default=False)
        try:
            self.check_workers()
        except BaseException:
            self.close()
            raise
        self.workers = max(1, sum(self.client.nthreads().values()))
        self._executor = self.client.get_executor()

    @property
    def address(self) -> str:
        return self.client.scheduler.address

    def check_workers(self) -> None:
        """Refuse to start when a connected worker has other software (one line naming it)."""
        got = self.client.run(software_identity, on_error="return")
        for where, identity in sorted(got.items()):
            if isinstance(identity, BaseException):
                raise ConfigError(self._import_line(where, identity))
            if identity != self.identity:
                raise ConfigError(mismatch_line(where, identity, self.identity))

    def _import_line(self, where: str, exc: BaseException) -> str:
        why = (str(exc).splitlines() or [type(exc).__name__])[0][:160]
        return (f"Dask worker {where} cannot run purevfh tasks ({why}); install purevfh "
                f"{self.identity['purevfh']} on every worker ({INSTALL_HINT})")

    def submit(self, fn, *args, key: str | None = None) -> Future:
        kwargs = {"key": key} if key else {}
        return self._executor.submit(run_checked, self.identity, Call(fn, args), **kwargs)

    def classify(self, exc: BaseException) -> Failure:
        from distributed import KilledWorker

        if isinstance(exc, KilledWorker):
            attempts = int(exc.allowed_failures) + 1
            return Failure(GAVE_UP, f"worker process died (killed or out of memory) on "
                                    f"{attempts} attempts", attempts)
        if isinstance(exc, WorkerMismatch):
            return Failure(FATAL, str(exc))
        if isinstance(exc, ImportError) or "No module named 'purevfh" in str(exc):
            return Failure(FATAL, self._import_line("?", exc))  # the task cannot be loaded
        if isinstance(exc, CancelledError | OSError | TimeoutError):
            return Failure(FATAL, f"lost the Dask scheduler {self.address} "
                                  f"({type(exc).__name__}); finished batches are saved: run "
                                  f"the same command again to resume")
        return Failure(FAILED, f"worker failed: {exc!r}")

    def restart(self) -> None:  # the scheduler replaces lost workers itself
        pass

    def close(self) -> None:
        client, cluster = getattr(self, "client", None), self.cluster
        self.cluster = None
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        for name, level in getattr(self, "_log_levels", {}).items():
            logging.getLogger(name).setLevel(level)

    def describe(self) -> dict[str, Any]:
        where = self.scheduler or "LocalCluster"
        return {"kind": self.kind, "scheduler": where, "workers": getattr(self, "workers", 0)}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def check_scheduler_address(address: str, option: str = "--scheduler") -> str:
    """``address`` if Dask can parse it (``[scheme://]host:port`` of a known scheme), else a
    one-line ConfigError naming ``option``. Checked before a Client is made: a Client whose
    start fails on a bad address stays half-built, and its finaliser waits 20 s at exit and
    prints a traceback ("Exception ignored in Client.__del__")."""
    from distributed.comm import registry
    from distributed.comm.addressing import parse_address

    try:
        scheme, loc = parse_address(address)
        backend = registry.get_backend(scheme)
        if scheme != "inproc":
            backend.get_address_host_port(loc)
    except NotImplementedError:  # a backend that cannot split its addresses: Dask decides
        return address
    except (ValueError, TypeError) as e:
        raise ConfigError(f"{_named(option, address)}: not a Dask scheduler address "
                          f"({_first_line(e)}); expected e.g. tcp://host:8786 or "
                          "tls://host:8786") from None
    if scheme in TLS_SCHEMES:
        _check_tls(option, address, scheme)
    return address


#: Address schemes whose connections need the client's TLS files.
TLS_SCHEMES = ("tls", "wss")
TLS_ENV = ("DASK_DISTRIBUTED__COMM__TLS__CA_FILE, DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT "
           "and DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY")


def _named(option: str, address: str) -> str:
    return f"{option}{'' if option.endswith('=') else ' '}{address}"


def _first_line(e: BaseException) -> str:
    return (str(e).splitlines() or [type(e).__name__])[0][:160]


def _check_tls(option: str, address: str, scheme: str) -> None:
    """A ``tls://`` (``wss://``) scheduler needs the client's CA, certificate and key from Dask's
    configuration (``distributed.comm.tls``, e.g. the TLS_ENV variables); without them Dask
    fails inside its Client (a traceback and a 20 s wait), so they are checked here."""
    import ssl

    from distributed.security import Security

    try:
        context = Security().get_connection_args("client").get("ssl_context")
    except (OSError, ValueError, ssl.SSLError) as e:
        raise ConfigError(f"{_named(option, address)}: cannot load the client's TLS files "
                          f"({_first_line(e)}); check {TLS_ENV}") from None
    if context is None:
        raise ConfigError(f"{_named(option, address)}: a {scheme}:// scheduler needs the "
                          f"client's TLS files; set {TLS_ENV} (README: Running on a cluster)")


def scheduler_address(executor: str, scheduler: str | None) -> str | None:
    """The Dask scheduler a sweep connects to: ``scheduler`` (``--scheduler``), else
    $PUREVFH_SCHEDULER, else None (a LocalCluster is started); always None for the local
    pool. One-line ConfigErrors for a scheduler without ``dask`` and for ``dask`` without the
    extra installed (before anything starts)."""
    if executor != "dask":
        if scheduler:
            raise ConfigError("--scheduler: only with --executor dask (the default, local, "
                              "runs on this machine)")
        return None
    import importlib.util

    if importlib.util.find_spec("distributed") is None:
        raise ConfigError(f"--executor dask: Dask is not installed; install it with: "
                          f"{INSTALL_HINT}")
    if scheduler:
        return check_scheduler_address(scheduler)
    env = os.environ.get(SCHEDULER_ENV)
    return check_scheduler_address(env, f"${SCHEDULER_ENV}=") if env else None


def _ignore_unborn_future_del() -> None:
    """A Ctrl-C landing inside ``distributed.Future``'s constructor leaves a half-built Future
    whose ``__del__`` raises AttributeError ('_client') when it is collected; Python prints
    that as an ignored exception with a traceback after the sweep's one-line message. Drop
    exactly that one (every other unraisable exception goes to the previous hook)."""
    previous = sys.unraisablehook
    if getattr(previous, "purevfh_filter", False):
        return

    def hook(unraisable) -> None:
        obj = getattr(unraisable, "object", None)
        if (isinstance(unraisable.exc_value, AttributeError)
                and getattr(obj, "__qualname__", "") == "Future.__del__"
                and getattr(obj, "__module__", "").startswith("distributed")):
            return
        previous(unraisable)

    hook.purevfh_filter = True
    sys.unraisablehook = hook


def open_executor(executor: str, scheduler: str | None, workers: int):
    """A context giving where a sweep's batches run: a :class:`DaskPool` (connected to
    ``scheduler``, or a LocalCluster of ``workers`` processes started) for ``dask``, None for
    ``local`` (:func:`purevfh.study.sweep.run_sweep` then runs in this process or starts its
    own :class:`LocalPool`)."""
    if executor != "dask":
        return contextlib.nullcontext()
    return DaskPool(scheduler, workers)


def dask_setup(worker) -> None:
    """Dask worker preload (``dask worker ADDRESS --preload purevfh.study.executors``): import the
    model and load the compiled kernels when the worker starts (from numba's cache; compiled
    and cached there on first use, ~20 s), so its first batch does not pay for them. Workers of
    a sweep's own LocalCluster also leave Ctrl-C and hang-ups to the sweep."""
    if os.environ.get(LOCAL_WORKER_ENV):
        for sig in STOP_SIGNALS:
            with contextlib.suppress(ValueError):  # not the main thread: nothing to do
                signal.signal(sig, signal.SIG_IGN)
    from purevfh.engine.dispatch import resolve_engine

    from . import tasks  # noqa: F401 - the task functions and the model

    if resolve_engine("auto") == "numba":
        from purevfh.engine.warmup import warm_up

        warm_up()
