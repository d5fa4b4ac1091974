"""The experiment's Rerun files as the store sees them: which there are, and whether each reads.

Under ``recordings/``: ``<run_id>.rrd`` (a run's own file), ``compare-<ids>.rrd``,
``overview.rrd``, ``purevfh.rbl`` (the shared blueprint) and ``batches/<part>.rrd`` with its
index ``batches/<part>.json`` (the runs it holds; :mod:`purevfh.recording.batch`). The
recording layer writes them; the store checks them (``purevfh check``) and sets damaged ones
aside.

A complete Rerun file ends with a footer (its manifest, written by ``disconnect``). Reading one
to its end (:func:`damage`) decodes every message of every store in it and needs the footer:
a truncated file lacks it (Rerun 0.41 then warns "no footer/manifest" and falls back to a
scan, which often fails later with "Message payload ... exceeds file size" but not when the
cut falls between two messages); a corrupted message fails to decode. ``rerun rrd verify``
passes a file cut inside its footer and starts a process, so it is not used. Measured on the
1.2 MB batch recording of ``configs/seed.toml`` (Rerun 0.41, this 2-core machine, median of
10): the footer alone (``deep=False``) 3.4 ms, the whole file 10 ms (15 and 40 ms with the
machine loaded), ``rerun rrd verify`` 32 ms; importing Rerun once costs ~0.5 s.
"""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

from .atomic import is_temporary
from .experiment import Experiment

#: Suffixes of the Rerun files of the store (recordings and blueprints).
SUFFIXES = (".rrd", ".rbl")
#: What Rerun 0.41's reader says of a file without its footer, and how a finding says it.
NO_FOOTER = "no footer"
TRUNCATED = "truncated (no footer: the file ends before its writer finished)"


def _reason(e: Exception) -> str:
    """A Rerun reader's error as a short reason (the path is said once, by the caller)."""
    text = re.sub(r"^Failed to read RRD file at .*?: ", "", str(e).splitlines()[0] if str(e)
                  else type(e).__name__)
    return text[:200]


def damage(path: Path, deep: bool = True) -> str | None:
    """Why the Rerun file ``path`` cannot be used (a short reason), or None when it is whole:
    it has its footer and, with ``deep``, every message of every store in it decodes."""
    import rerun as rr

    try:
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            reader = rr.chunk.RrdReader(path)
            if any(NO_FOOTER in str(w.message) for w in seen):
                return TRUNCATED
            if deep:
                for entry in (*reader.recordings(), *reader.blueprints()):
                    for _ in reader.stream(store=entry):
                        pass
    except Exception as e:  # noqa: BLE001 - any reader failure is damage to report, not raise
        return TRUNCATED if NO_FOOTER in str(e) else _reason(e)  # (a warning made an error)
    return None


def batch_index(rrd: Path) -> Path:
    """The index (``<part>.json``) of batch recording ``<part>.rrd``."""
    return rrd.with_suffix(".json")


def index_runs(ix: Path) -> dict | None:
    """The runs a batch index lists (run id -> scene, outcome, label), None when unreadable."""
    try:
        runs = json.loads(ix.read_text())["runs"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return runs if isinstance(runs, dict) else None


def _files(d: Path, suffixes) -> list[Path]:
    return sorted(p for p in d.iterdir() if p.is_file() and p.suffix in suffixes
                  and not is_temporary(p)) if d.is_dir() else []


def recording_problems(exp: Experiment, skip: set[Path] = frozenset()) -> list[tuple[Path, str]]:
    """(file, reason) of every recording file of ``exp`` that cannot be used, except those in
    ``skip``: a Rerun file that does not read to its end, a batch recording without its index,
    an index that is unreadable or names a missing batch recording."""
    out = []
    for p in _files(exp.recordings_dir, SUFFIXES):
        if p not in skip and (why := damage(p)):
            out.append((p, why))
    batches = exp.batch_recordings_dir
    for p in _files(batches, SUFFIXES):
        why = damage(p)
        if why is None and not batch_index(p).exists():
            why = f"batch recording without its index {batch_index(p).name} (not replayable)"
        if why:
            out.append((p, why))
    for ix in _files(batches, (".json",)):
        rrd = ix.with_suffix(".rrd")
        if index_runs(ix) is None:
            out.append((ix, "batch index unreadable (not JSON with a 'runs' object)"))
        elif not rrd.exists():
            out.append((ix, f"index of a missing batch recording {rrd.name}"))
    return out


def set_aside(exp: Experiment, path: Path) -> list[str]:
    """Move damaged recording file ``path`` to ``quarantine/``, with its partner when it is
    part of a batch recording (the ``.rrd`` and its ``.json`` index go together); lines saying
    what was moved."""
    from .parts import quarantine

    paths = [path]
    if path.parent == exp.batch_recordings_dir:
        paths = [path.with_suffix(".rrd"), path.with_suffix(".json")]
    return [f"moved {p} to {quarantine(exp, p)}" for p in paths if p.exists()]
