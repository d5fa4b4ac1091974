"""Rerun recording streams: opened onto a temporary file, finished by an atomic rename.

Every recording file (a run's, a batch's, the overview) is written through :func:`open_stream`
onto a temporary of :func:`purevfh.store.atomic.replacing` (the overview: ``temporary_for``)
and finished by :func:`finish_stream`, so a killed writer leaves a temporary and never a
half-written ``.rrd`` under its final name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import rerun as rr

from purevfh.model.errors import StoreError  # noqa: F401 - re-exported
from purevfh.store.experiment import Experiment, open_experiment  # noqa: F401 - re-exported

from .viewer import rerun_binary  # noqa: E402,F401 - the viewer binary, re-exported

APP_ID = "purevfh"


@dataclass
class RecordStats:
    path: Path
    wall_s: float
    bytes: int


def reap_streams() -> None:
    """End the threads of finished recording streams. Rerun 0.41 keeps two threads per
    RecordingStream after ``disconnect`` and after the stream is garbage (a sweep worker that
    wrote 4,300 recordings held 8,600 threads and loaded the machine) until an orphan sweep;
    called before each new stream, so a process holds the threads of one stream at a time."""
    import rerun_bindings

    try:
        rerun_bindings.flush_and_cleanup_orphaned_recordings()
    except RuntimeError:  # a child forked from a process with streams ("Fork detected"): the
        pass  # SDK refuses to flush the inherited ones; the sweep's forkserver workers have none


def open_stream(path: Path, recording_id: str, app_id: str = APP_ID) -> rr.RecordingStream:
    path.parent.mkdir(parents=True, exist_ok=True)
    reap_streams()
    return rr.RecordingStream(app_id, recording_id=recording_id)


def finish_stream(rec: rr.RecordingStream) -> None:
    """Flush and disconnect, which writes the footer; the caller's
    :func:`purevfh.store.atomic.replacing` block then renames the file into place."""
    rec.flush()
    rec.disconnect()
