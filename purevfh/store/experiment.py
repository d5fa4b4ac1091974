"""The experiment store: ``experiments/<name>/`` with manifest, metrics, trajectories, recordings.

Layout::

    experiments/<name>/
      manifest.json            config as given (and its hash), axes, invocations, versions, times
      metrics/part-*.parquet   one row per finished run (run_id, every parameter, metrics, ...)
      trajectories/part-*.parquet   per step per run (optional)
      errors/part-*.parquet    runs that raised (a log: a later successful retry supersedes them)
      recordings/<run_id>.rrd  Rerun recordings (optional; see :mod:`purevfh.store.recordings`)
      recordings/batches/<part>.rrd + .json   a sweep batch's recordings and their index
      quarantine/              parts and files set aside by ``purevfh check --repair``
      replaced/<time>/         data moved aside by a replacing sweep, until it completes
      .lock                    exists while a command holds the lock to write (a killed one's
                               stays, unlocked)

The promises, and how they are kept:

* **One row per run id** in ``metrics/``: a run is written once; a forced re-run writes the new
  row first and then drops the old one from its part, so ``pandas.read_parquet(metrics)`` and
  DuckDB see exactly what ``purevfh ls`` and the report count. Error rows never sit beside the
  data: they go to ``errors/``; :meth:`Experiment.read_metrics` adds the unresolved ones.
* **Atomic files**: every file is written to a temporary file in the same directory, fsync'ed,
  given the umask's permissions and renamed into place, so readers only ever see whole parts
  (:mod:`purevfh.store.atomic`: the one temporary-file convention).
* **One writer**: every write happens with the experiment's :class:`ExperimentLock` held
  (``flock``: released by the OS when the process dies, so a status ``running`` without a lock
  holder is recognised as stale).
* **Damage is contained**: an unreadable part is named in one line (:class:`DamagedPart`) and
  set aside by ``purevfh check EXP --repair``; nothing else of the store is touched.

Parameter columns keep their dotted names (``pure_pursuit.lookahead_m``); the schema version is in
each file's metadata, and a sweep's parts carry its model version and config hash there too
(:func:`part_stamps`), so a lost manifest can be rebuilt from them (:mod:`purevfh.store.salvage`).
"""

from __future__ import annotations

import difflib
import fcntl
import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from purevfh.model.errors import StoreError

from .atomic import atomic_write_bytes, atomic_write_parquet, os_error

if TYPE_CHECKING:
    import pandas as pd

DEFAULT_ROOT = Path("experiments")
#: Part datasets of an experiment, in the order a batch writes them.
KINDS = ("trajectories", "errors", "metrics")
#: The folder of batch recordings under ``recordings/``.
BATCH_RECORDINGS = "batches"
#: Columns every part of a kind must have.
REQUIRED_COLUMNS = {"metrics": ("run_id", "status"), "errors": ("run_id", "error"),
                    "trajectories": ("run_id", "step")}

#: The one valid form of an experiment name: a single path component, no separators, not
#: ``.``/``..``, not hidden (hidden names are the store's own: ``.lock``, temporaries).
NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")


def check_name(name: object, source: str = "--name") -> str:
    """``name`` if it is a valid experiment name, else a StoreError naming ``source`` (the
    option or config key it came from) and the rule. Every command and every name read from a
    TOML goes through here, so no name can reach outside the store root."""
    if not isinstance(name, str) or not NAME_RE.fullmatch(name):
        raise StoreError(f"{source}: invalid experiment name {name!r}: use letters, digits, "
                         f"'.', '_' and '-', starting with a letter or digit (no '/', not "
                         f"'.' or '..', at most 128 characters)")
    return name


# ---------------------------------------------------------------------------------------------
# Config identity


def config_identity(raw: dict[str, Any]) -> dict[str, Any]:
    """The part of a config (as given) that defines what its runs mean beyond their parameter
    columns: everything but the ``[sweep]`` axes (extending a grid is fine) and the
    experiment's description."""
    out = {k: v for k, v in raw.items() if k != "sweep"}
    if isinstance(out.get("experiment"), dict):
        out["experiment"] = {k: v for k, v in out["experiment"].items() if k != "description"}
    return out


def config_hash(raw: dict[str, Any]) -> str:
    """sha256 (16 hex digits) of :func:`config_identity`, stable across key order."""
    text = json.dumps(config_identity(raw), sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _flat(d: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


def config_diff(old: dict[str, Any], new: dict[str, Any], most: int = 3) -> str:
    """Human summary of how two configs' identities differ, e.g. ``sim.max_time_s: 60 -> 30``."""
    a, b = _flat(config_identity(old)), _flat(config_identity(new))
    parts = []
    for k in sorted(set(a) | set(b)):
        if k not in b:
            parts.append(f"{k} removed")
        elif k not in a:
            parts.append(f"{k} added")
        elif a[k] != b[k]:
            va, vb = json.dumps(a[k], default=str), json.dumps(b[k], default=str)
            parts.append(f"{k}: {va} -> {vb}" if len(va) + len(vb) < 60 else f"{k} changed")
    more = f" (+{len(parts) - most} more)" if len(parts) > most else ""
    return ", ".join(parts[:most]) + more


# ---------------------------------------------------------------------------------------------
# The lock


class ExperimentLock:
    """Exclusive, non-blocking ``flock`` on ``<experiment>/.lock``, re-entrant in one process
    (a command that plans under the lock can hand it to the sweep it starts).

    The lock file exists only while the lock is held: the holder removes it (and the
    experiment directory, and those it created for it, when nothing else was written into them)
    before it unlocks, so a command leaves no ``.lock`` and one that wrote nothing leaves no
    directory. A killed holder leaves its ``.lock``, harmless: the OS released its flock. A
    taker checks that the file it locked is still the one at the path (not one a releasing
    holder just unlinked), else it tries again."""

    _held: dict[str, list] = {}  # resolved lock path -> [fd, depth, directories created]

    def __init__(self, exp: Experiment, what: str = "another command"):
        self.path = exp.lock_path
        self.what = what
        self.key = str(self.path.resolve())

    @classmethod
    def held(cls, exp: Experiment) -> bool:
        return str(exp.lock_path.resolve()) in cls._held

    @classmethod
    def hold_of(cls, exp: Experiment) -> object:
        """This process's current hold of ``exp``'s lock (an opaque token), or None: a plan made
        under one hold is re-made when the sweep runs under another."""
        return cls._held.get(str(exp.lock_path.resolve()))

    def __enter__(self):
        if self.key in self._held:
            self._held[self.key][1] += 1
            return self
        created: list[Path] = []  # deepest first
        for _ in range(_LOCK_ATTEMPTS):
            try:
                created[:0] = _make_dirs(self.path.parent)
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except FileNotFoundError:  # a releasing holder removed the directory: again
                continue
            except OSError as e:
                _remove_empty(created)
                raise os_error(e, "lock", self.path) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "?"
                os.close(fd)
                _remove_empty(created)
                raise StoreError(f"experiment {self.path.parent} is being written by another "
                                 f"command (pid {holder}); wait for it or use another --name"
                                 ) from None
            if _same_file(fd, self.path):
                break
            os.close(fd)  # locked a file its holder unlinked on release: take the new one
        else:
            _remove_empty(created)
            raise StoreError(f"cannot lock {self.path}: it keeps being replaced")
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        self._held[self.key] = [fd, 1, created]
        return self

    def __exit__(self, *exc):
        entry = self._held.get(self.key)
        if entry is None:
            return
        entry[1] -= 1
        if entry[1] == 0:
            del self._held[self.key]
            try:  # still holding the lock: no taker can have locked the file at the path
                if _same_file(entry[0], self.path):
                    self.path.unlink()
            except OSError:
                pass  # a read-only store: the file stays, unlocked, as a killed holder's
            # an experiment directory left empty holds nothing (whoever made it: a taker that
            # made it while another held the lock does not know it), then what this hold made
            _remove_empty([self.path.parent, *(d for d in entry[2] if d != self.path.parent)])
            fcntl.flock(entry[0], fcntl.LOCK_UN)
            os.close(entry[0])


#: Tries to take a lock whose file a releasing holder keeps unlinking (each is microseconds).
_LOCK_ATTEMPTS = 100


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` names the file open as ``fd``."""
    try:
        st = os.stat(path)
    except OSError:
        return False
    own = os.fstat(fd)
    return (st.st_dev, st.st_ino) == (own.st_dev, own.st_ino)


def _make_dirs(d: Path) -> list[Path]:
    """``mkdir -p d``; the directories this call created, deepest first (one another process
    created meanwhile is not among them)."""
    missing = []
    while not d.exists() and d != d.parent:
        missing.append(d)
        d = d.parent
    made = []
    for m in reversed(missing):
        try:
            m.mkdir()
            made.append(m)
        except FileExistsError:
            pass
    return made[::-1]


def _remove_empty(dirs: list[Path]) -> None:
    """Remove the directories ``dirs`` (deepest first) that are empty; stop at the first that
    is not (a command wrote into it)."""
    for d in dirs:
        try:
            d.rmdir()
        except OSError:
            return


def lock_holder(exp: Experiment) -> int | None:
    """PID of the live process holding the experiment's lock, or None (no writer: a status
    ``running`` in the manifest is then stale). Works on a read-only store."""
    path = exp.lock_path
    if ExperimentLock.held(exp):
        return os.getpid()
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        text = os.pread(fd, 64, 0).decode(errors="replace").strip()
        return int(text) if text.isdigit() else -1
    finally:
        os.close(fd)
    return None


# ---------------------------------------------------------------------------------------------
# Reading parts


@dataclass(frozen=True)
class DamagedPart:
    """A part that cannot be used: unreadable, or without the columns of its kind."""

    path: Path
    kind: str
    reason: str

    def line(self, exp_name: str) -> str:
        return (f"{self.path}: {self.reason}; run 'purevfh check {exp_name} --repair' to set it "
                f"aside (its runs are re-run by the next sweep)")


def _reason(e: Exception) -> str:
    """A reader's exception as a short reason (the path is said once, by the caller)."""
    text = re.sub(r"Could not open Parquet input source '[^']*': ", "", str(e)).splitlines()
    text = (text[0] if text else "").split(". Either the file")[0]
    return f"{type(e).__name__}: {text}"[:200]


def read_part(path: Path, kind: str, columns: list[str] | None = None,
              filters=None) -> pd.DataFrame | DamagedPart:
    """One part as a DataFrame, or a :class:`DamagedPart` saying why it cannot be used."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path, columns=columns, filters=filters)
    except Exception as e:  # noqa: BLE001 - any reader failure is damage to report, not raise
        return DamagedPart(path, kind, f"unreadable ({_reason(e)})")
    missing = [c for c in REQUIRED_COLUMNS[kind] if c not in table.column_names
               and (columns is None or c in columns)]
    if missing:
        return DamagedPart(path, kind, f"not a {kind} part (no column {missing[0]!r})")
    return table.to_pandas()


def part_stamps(path: Path) -> dict[str, str]:
    """What a part says of its rows beyond their columns: the ``purevfh.*`` keys of its schema
    metadata without the prefix, except the schema version (a rewrite writes the current one)
    -- ``experiment``, ``kind`` and, since issue 26, ``model_version`` and ``config_hash`` of
    the sweep that wrote it. ``{}`` when the footer cannot be read."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception:  # noqa: BLE001 - a damaged part: check names it
        return {}
    out = {k.decode()[len("purevfh."):]: v.decode(errors="replace") for k, v in meta.items()
           if k.startswith(b"purevfh.")}
    out.pop("schema_version", None)
    return out


class Experiment:
    """One experiment directory, ``<root>/<name>`` with a validated name."""

    def __init__(self, name: str, root: Path | str = DEFAULT_ROOT, source: str = "--name"):
        self.name = check_name(name, source)
        self.root = Path(root)
        self.dir = self.root / self.name
        # Defence in depth: the resolved directory is a direct child of the resolved root.
        if self.dir.resolve().parent != self.root.resolve():
            raise StoreError(f"{source}: experiment {name!r} resolves outside the store "
                             f"{self.root}")

    # -- paths: every file and folder of the experiment is named here --------------------
    def dataset_dir(self, kind: str) -> Path:
        """The folder of the parts of dataset ``kind`` (one of :data:`KINDS`)."""
        if kind not in KINDS:
            raise ValueError(f"unknown dataset {kind!r}; expected one of {', '.join(KINDS)}")
        return self.dir / kind

    def part_path(self, kind: str, part: str) -> Path:
        return self.dataset_dir(kind) / f"part-{part}.parquet"

    @property
    def metrics_dir(self) -> Path:
        return self.dataset_dir("metrics")

    @property
    def trajectories_dir(self) -> Path:
        return self.dataset_dir("trajectories")

    @property
    def errors_dir(self) -> Path:
        return self.dataset_dir("errors")

    @property
    def recordings_dir(self) -> Path:
        return self.dir / "recordings"

    @property
    def batch_recordings_dir(self) -> Path:
        """Where a sweep's workers write batch recordings (:mod:`purevfh.recording.batch`)."""
        return self.recordings_dir / BATCH_RECORDINGS

    @property
    def quarantine_dir(self) -> Path:
        return self.dir / "quarantine"

    @property
    def replaced_dir(self) -> Path:
        """Data moved aside by a replacing sweep (``--force``), until it completes."""
        return self.dir / "replaced"

    @property
    def lock_path(self) -> Path:
        return self.dir / ".lock"

    @property
    def manifest_path(self) -> Path:
        return self.dir / "manifest.json"

    def exists(self) -> bool:
        return self.manifest_path.exists() or self.metrics_dir.exists()

    def lock(self, what: str = "another command") -> ExperimentLock:
        return ExperimentLock(self, what)

    # -- manifest --------------------------------------------------------------------------
    def write_manifest(self, manifest: dict[str, Any]) -> None:
        atomic_write_bytes(self.manifest_path,
                           json.dumps(manifest, indent=2, sort_keys=True, default=str).encode())

    def read_manifest(self) -> dict[str, Any]:
        """The manifest, ``{}`` when there is none; StoreError when it is not valid JSON."""
        try:
            text = self.manifest_path.read_text()
        except FileNotFoundError:
            return {}
        except OSError as e:
            raise os_error(e, "read", self.manifest_path) from None
        try:
            man = json.loads(text)
        except ValueError as e:
            raise StoreError(f"{self.manifest_path}: not valid JSON ({e}); run 'purevfh check "
                             f"{self.name} --repair'") from None
        if not isinstance(man, dict):
            raise StoreError(f"{self.manifest_path}: not a JSON object")
        return man

    def status(self, manifest: dict[str, Any] | None = None) -> str:
        """The manifest's status, with a ``running`` whose writer is gone shown as
        ``interrupted`` (the lock is free, so no process is writing)."""
        man = self.read_manifest() if manifest is None else manifest
        status = man.get("status", "?")
        if status == "running" and lock_holder(self) is None:
            return "interrupted"
        return status

    # -- parts -----------------------------------------------------------------------------
    def write_part(self, kind: str, part: str, df: pd.DataFrame,
                   stamp: dict[str, str] | None = None) -> Path:
        """Write part ``part`` of ``kind`` atomically; ``stamp``: what the writer knows of the
        rows (a sweep's model version and config hash, see :func:`part_stamps`)."""
        path = self.part_path(kind, part)
        atomic_write_parquet(path, df, {**(stamp or {}), "experiment": self.name, "kind": kind})
        return path

    def parts(self, kind: str) -> list[Path]:
        d = self.dataset_dir(kind)
        return sorted(d.glob("part-*.parquet")) if d.exists() else []

    def run_labels(self) -> list[tuple[str, str]]:
        """(run id, label) of the stored runs, from the metric parts' ``run_id`` and ``label``
        columns only, with pyarrow and no pandas (shell completion stays fast); damaged parts
        are skipped."""
        import pyarrow.parquet as pq

        out: dict[str, str] = {}
        for part in self.parts("metrics"):
            try:
                t = pq.read_table(part, columns=["run_id", "label"])
            except Exception:  # noqa: BLE001 - a damaged part is check's to report
                continue
            out.update(zip(t.column("run_id").to_pylist(), t.column("label").to_pylist(),
                           strict=True))
        return sorted(out.items())

    def scan(self, kind: str, columns: list[str] | None = None, filters=None
             ) -> tuple[list[tuple[Path, pd.DataFrame]], list[DamagedPart]]:
        """Every part of ``kind`` read on its own: (path, frame) pairs and the damaged parts."""
        good, bad = [], []
        for p in self.parts(kind):
            got = read_part(p, kind, columns, filters)
            (bad.append(got) if isinstance(got, DamagedPart) else good.append((p, got)))
        return good, bad

    def damaged(self, kinds=KINDS) -> list[DamagedPart]:
        """Parts that cannot be used (a quick check: each part's footer and schema)."""
        import pyarrow.parquet as pq

        out = []
        for kind in kinds:
            for p in self.parts(kind):
                try:
                    names = pq.read_schema(p).names
                except Exception as e:  # noqa: BLE001
                    out.append(DamagedPart(p, kind, f"unreadable ({_reason(e)})"))
                    continue
                missing = [c for c in REQUIRED_COLUMNS[kind] if c not in names]
                if missing:
                    out.append(DamagedPart(p, kind, f"not a {kind} part (no column "
                                                    f"{missing[0]!r})"))
        return out

    def frames(self, kind: str, strict: bool, columns=None, filters=None) -> list:
        good, bad = self.scan(kind, columns, filters)
        if bad and strict:
            raise StoreError(bad[0].line(self.name) + (f" (+{len(bad) - 1} more damaged parts)"
                                                       if len(bad) > 1 else ""))
        return [df for _, df in good]

    def read_metrics(self, strict: bool = True, include_errors: bool = True) -> pd.DataFrame:
        """One row per run id: every finished run (``status`` ok) plus, unless
        ``include_errors`` is False, the latest error of each run that has not succeeded since
        (``status`` error). ``strict``: a damaged part raises a one-line StoreError naming it;
        otherwise damaged parts are skipped (see :meth:`damaged`)."""
        import pandas as pd

        frames = self.frames("metrics", strict)
        rows = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
        legacy = pd.DataFrame()
        if len(rows) and "status" in rows:  # error rows of an older purevfh count as errors
            legacy, rows = rows[rows["status"] != "ok"], rows[rows["status"] == "ok"]
        ok = _newest_per_run(rows) if len(rows) else rows
        if not include_errors:
            return ok.reset_index(drop=True)
        logged = self.read_errors(strict)
        errs = pd.concat([x for x in (legacy, logged) if len(x)], ignore_index=True) \
            if len(legacy) or len(logged) else pd.DataFrame()
        if len(errs):
            if len(ok):
                errs = errs[~errs["run_id"].isin(set(ok["run_id"]))]
            errs = _newest_per_run(errs).drop(columns=["attempt"], errors="ignore")
        if not len(errs):
            return ok.reset_index(drop=True)
        if not len(ok):
            return errs.reset_index(drop=True)
        return pd.concat([ok, errs], ignore_index=True)

    def read_errors(self, strict: bool = True) -> pd.DataFrame:
        """The error log: one row per failed attempt (runs that raised, workers that died)."""
        import pandas as pd

        frames = self.frames("errors", strict)
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()

    def read_trajectories(self, run_ids: list[str] | None = None,
                          strict: bool = True) -> pd.DataFrame:
        import pandas as pd

        filt = [("run_id", "in", list(run_ids))] if run_ids else None
        frames = self.frames("trajectories", strict, filters=filt)
        if not frames:
            return pd.DataFrame()
        df = pd.concat(frames, ignore_index=True)
        return df.drop_duplicates(["run_id", "step"], keep="last").reset_index(drop=True)


def _newest_per_run(df: pd.DataFrame) -> pd.DataFrame:
    """Keep the newest row of each run id (``written_ns``; later parts win ties)."""
    if "written_ns" in df:
        df = df.sort_values("written_ns", kind="stable")
    return df.drop_duplicates("run_id", keep="last")


def list_experiments(root: Path | str = DEFAULT_ROOT) -> list[Experiment]:
    root = Path(root)
    if not root.exists():
        return []
    return [Experiment(p.name, root) for p in sorted(root.iterdir())
            if p.is_dir() and NAME_RE.fullmatch(p.name)
            and ((p / "manifest.json").exists() or (p / "metrics").exists())]


def open_experiment(name: str, root: Path | str = DEFAULT_ROOT) -> Experiment:
    """The existing experiment ``name`` under ``root``, or a StoreError naming close matches
    (or the known experiments) so a typo is one line away from the fix."""
    exp = Experiment(name, root, source="experiment")
    if exp.exists():
        return exp
    known = [e.name for e in list_experiments(root)]
    near = difflib.get_close_matches(name, known, n=3, cutoff=0.4)
    hint = (f"; did you mean {', '.join(near)}?" if near
            else f"; known: {', '.join(known)}" if known else "; no experiments yet")
    raise StoreError(f"no experiment {name!r} in {root}{hint}")
