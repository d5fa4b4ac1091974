"""Atomic files: purevfh's one temporary-file convention and the writes built on it.

No file of the store, of a recording or of a report is written under its final name. It is
written to a temporary beside it, :func:`temporary_for` -- ``.<name>.<pid>.<token>.tmp``: hidden
(no glob of parts, recordings or report files, and no Parquet dataset reader, ever sees it),
named for the file it becomes, and carrying the writer's pid -- and renamed over the final
name once complete (fsync'ed first, for the Parquet and byte writes here). A killed writer
leaves at most the temporary.

Temporaries are found recursively (:func:`temporaries`) and a temporary is garbage once its
writer is gone (:func:`is_stale`: its pid is not a live process, or it is this process's own,
or it names no pid: a file of an older purevfh). Removal is left to the one writer of a
directory: a sweep or ``check --repair`` holding the experiment's lock, or the report writer;
the live-pid rule keeps a temporary whose writer still runs (a worker of a running sweep).
"""

from __future__ import annotations

import errno
import os
import re
import secrets
import signal
import threading
from collections.abc import Iterable
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from purevfh.model.errors import StoreError

if TYPE_CHECKING:
    import pandas as pd

#: The schema version stamped into every Parquet file purevfh writes.
SCHEMA_VERSION = "1"

#: A temporary's name: ``.<final name>.<pid>.<token>.tmp``; older purevfh wrote
#: ``.<name>.<pid>.tmp`` (recordings) and ``.<name>.<random>.tmp`` (tempfile.mkstemp), which
#: are recognised too (the latter without a pid).
_TEMP_RE = re.compile(r"\.(?P<name>.+?)\.(?:(?P<pid>\d+)(?:\.[0-9a-f]{8})?|[A-Za-z0-9_]+)\.tmp")


def temporary_for(path: Path | str) -> Path:
    """A fresh temporary path beside ``path`` for this process (nothing is created)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")


def is_temporary(path: Path) -> bool:
    """Whether ``path`` is named like a temporary (hidden, ending ``.tmp``)."""
    return path.name.startswith(".") and path.name.endswith(".tmp")


def final_name(path: Path) -> str | None:
    """The name of the file a temporary becomes (``fig.png`` of ``.fig.png.12.ab12cd34.tmp``),
    None when ``path`` is not named by this convention."""
    m = _TEMP_RE.fullmatch(path.name)
    return m["name"] if m else None


def writer_pid(path: Path) -> int | None:
    """The pid of the process that wrote temporary ``path``, None when the name has none."""
    m = _TEMP_RE.fullmatch(path.name)
    return int(m["pid"]) if m and m["pid"] else None


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs: a zombie (dead, not yet reaped) counts as gone."""
    if pid <= 0:  # 0 and below name process groups, not a writer
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError):
        return False
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[1].split()[0] not in (b"Z", b"X")
    except (OSError, IndexError):
        return True  # no /proc: os.kill said it exists


def is_stale(path: Path) -> bool:
    """Whether temporary ``path`` is garbage: its writer is gone. A temporary of this process
    counts as garbage too: its callers clean between their own writes, never during one."""
    pid = writer_pid(path)
    return pid is None or pid == os.getpid() or not pid_alive(pid)


def temporaries(root: Path, skip: Iterable[Path] = (), recursive: bool = True) -> list[Path]:
    """Every temporary file under ``root`` (in ``root`` alone unless ``recursive``), except
    under the directories ``skip``; sorted."""
    root = Path(root)
    if not root.is_dir():
        return []
    skip = [Path(s) for s in skip]
    found = root.rglob(".*.tmp") if recursive else root.glob(".*.tmp")
    return sorted(p for p in found
                  if p.is_file() and not any(p.is_relative_to(s) for s in skip))


def remove_own(root: Path | str) -> list[Path]:
    """Delete this process's own temporaries under ``root`` (a writer leaving the store as it
    stops, interrupted or not: a temporary it still has then belongs to no write in progress);
    the paths deleted. Other processes' temporaries are left alone."""
    gone = []
    for p in temporaries(root):
        if writer_pid(p) == os.getpid():
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone


def remove_stale(paths: Iterable[Path]) -> list[Path]:
    """Delete the stale ones of the temporaries ``paths``; the paths deleted."""
    gone = []
    for p in paths:
        if is_stale(p):
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone


@contextmanager
def replacing(path: Path | str):
    """A temporary for ``path`` to write in the block; renamed over ``path`` when the block
    ends normally, removed when it raises."""
    path = Path(path)
    tmp = temporary_for(path)
    try:
        yield tmp
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)


# ---------------------------------------------------------------------------------------------
# Atomic writes


def os_error(e: OSError, action: str, path: Path | str) -> StoreError:
    """An OSError as a one-line StoreError (permission denied, disk full, read-only, ...)."""
    why = e.strerror or type(e).__name__
    if e.errno == errno.ENOSPC:
        why = "no space left on device"
    return StoreError(f"cannot {action} {path}: {why}; nothing was half-written")


_DEFERRED = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


@contextmanager
def signals_deferred():
    """Hold back Ctrl-C, SIGTERM and SIGHUP (they end a sweep by raising KeyboardInterrupt)
    until the block is done, so an interrupt never lands between creating a temporary file and
    renaming or removing it. Only in the main thread, where Python handles signals."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _DEFERRED)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _write_atomically(path: Path, write) -> None:
    """``write(tmp_path)`` then fsync and rename over ``path``; the temporary is created with
    mode 0666 less the umask, like ``open()``."""
    with signals_deferred():
        tmp = temporary_for(path)
        try:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            except OSError as e:
                raise os_error(e, "write", path) from None
            write(tmp)
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            raise os_error(e, "write", path) from None
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (readers see the old file or the new, never part)."""

    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(data)

    _write_atomically(Path(path), write)


def atomic_write_parquet(path: Path | str, df: pd.DataFrame,
                         metadata: dict[str, str] | None = None) -> None:
    """Write a DataFrame as one Parquet file atomically, with the schema version and
    ``metadata`` (keys prefixed ``purevfh.``) in its schema metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta.update({b"purevfh.schema_version": SCHEMA_VERSION.encode()})
    for k, v in (metadata or {}).items():
        meta[f"purevfh.{k}".encode()] = str(v).encode()
    table = table.replace_schema_metadata(meta)
    _write_atomically(Path(path), lambda tmp: pq.write_table(table, tmp, compression="zstd"))
