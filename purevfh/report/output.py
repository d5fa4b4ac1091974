"""The report's output directory: checked before any work, every file written atomically, and
the files of an earlier report in the same directory that this one no longer generates removed.

A report directory holds ``index.html``, ``report.md``, ``figures/*.png``, ``tables/*.csv`` /
``*.parquet`` and :data:`MANIFEST`, the list of the files the report wrote. Only files listed
in an earlier manifest (and of the report's own kinds, inside the directory) are ever removed,
so unrelated files a user keeps there are left alone. Temporaries of a killed report writer
(:mod:`purevfh.store.atomic`: ``.<name>.<pid>.<token>.tmp`` beside a file the report writes)
are removed when a report is written, a live writer's kept.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from purevfh.store.atomic import (
    atomic_write_bytes,
    final_name,
    remove_stale,
    temporaries,
    temporary_for,
)

from .errors import ReportError

#: The list of generated files, relative to the report directory.
MANIFEST = "report-files.json"

#: The paths a report generates (relative, '/'-separated): nothing else is ever removed.
GENERATED = re.compile(r"(figures/[A-Za-z0-9_.+-]+\.png|tables/[A-Za-z0-9_.+-]+\.(csv|parquet)"
                       r"|index\.html|report\.md)")

_REPORT_MARKS = {"index.html": b"<title>purevfh report", "report.md": b"# purevfh report"}


def _is_our_report_file(path: Path) -> bool:
    """Whether an existing index.html / report.md was written by ``purevfh report``."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return _REPORT_MARKS[path.name] in head


_MD_LINKS = re.compile(r"\((figures/[^)\s]+\.png|tables/[^)\s]+\.csv)\)")


def previous_files(out: Path) -> set[str]:
    """The generated files an earlier report in ``out`` listed (only well-formed entries). A
    report written before the manifest existed is read from its report.md, which links every
    figure and table it wrote (each table also as .parquet)."""
    try:
        listed = json.loads((out / MANIFEST).read_text()).get("files", [])
    except FileNotFoundError:
        md = out / "report.md"
        if not (md.is_file() and _is_our_report_file(md)):
            return set()
        try:
            links = _MD_LINKS.findall(md.read_text(errors="replace"))
        except OSError:
            return set()
        listed = ["index.html", "report.md", *links,
                  *(f[:-4] + ".parquet" for f in links if f.endswith(".csv"))]
    except (OSError, ValueError, AttributeError):
        return set()
    if not isinstance(listed, list):
        return set()
    return {f for f in listed if isinstance(f, str) and GENERATED.fullmatch(f)}


def check_out_dir(out: Path) -> None:
    """One line (:class:`ReportError`) before any work when ``out`` cannot take a report: it
    is a file, lies under a file, is not writable, or holds an index.html / report.md that
    is not a purevfh report (it would be overwritten)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ReportError(f"-o {out}: exists and is not a directory (a report is a directory "
                          "of index.html, report.md, figures/ and tables/); choose a directory")
    known = previous_files(out) if out.is_dir() else set()
    for name in ("index.html", "report.md"):
        f = out / name
        if f.exists() and name not in known and not (f.is_file() and _is_our_report_file(f)):
            raise ReportError(f"-o {out}: {f} exists and is not a purevfh report; choose "
                              "another directory")
    for sub in ("figures", "tables"):
        if (out / sub).exists() and not (out / sub).is_dir():
            raise ReportError(f"-o {out}: {out / sub} is a file, not a directory")
    probe_dirs = [d for d in (out / "figures", out / "tables") if d.is_dir()]
    base = out
    while not base.exists():
        base = base.parent
    if not base.is_dir():
        raise ReportError(f"-o {out}: {base} is a file, not a directory")
    for d in [base, *probe_dirs]:
        try:
            tmp = temporary_for(d / "report-probe")
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
            os.unlink(tmp)
        except OSError as e:
            raise ReportError(f"-o {out}: cannot write in {d}: {e.strerror or e}") from None


def report_temporaries(out: Path) -> list[Path]:
    """Temporaries in ``out`` of the files a report writes (``out/figures/.x.png.<pid>...tmp``
    and the like, and of the write probe), never other hidden files a user keeps there."""
    out = Path(out)
    found = []
    for d in (out, out / "figures", out / "tables"):
        for tmp in temporaries(d, recursive=False):
            name = final_name(tmp)
            rel = name if d == out else f"{d.name}/{name}"
            if name and (GENERATED.fullmatch(rel) or name in (MANIFEST, "report-probe")):
                found.append(tmp)
    return found


def write_files(out: Path, files: dict[str, bytes]) -> list[Path]:
    """Write ``files`` (relative path -> content) under ``out``, each atomically: figures and
    tables first, then report.md and index.html, then the manifest, so a failure part-way
    leaves the earlier report's pages and manifest as they were and no partial file. Then
    remove what the earlier report listed and this one does not write. Returns the removed
    paths. Temporaries a killed report writer left are removed first. A write error becomes one
    ReportError line."""
    out = Path(out)
    remove_stale(report_temporaries(out))
    old = previous_files(out)
    last = ("report.md", "index.html")
    order = sorted(f for f in files if f not in last) + [f for f in last if f in files]
    manifest = json.dumps({"generator": "purevfh report", "files": sorted(files)},
                          indent=1).encode()
    for rel in [*order, MANIFEST]:
        try:
            atomic_write_bytes(out / rel, files[rel] if rel != MANIFEST else manifest)
        except OSError as e:
            raise ReportError(f"-o {out}: cannot write {out / rel}: {e.strerror or e}") from None
    removed = []
    for rel in sorted(old - set(files)):
        f = out / rel
        if f.is_file() and not f.is_symlink():
            try:
                f.unlink()
                removed.append(f)
            except OSError as e:
                raise ReportError(f"-o {out}: cannot remove the stale {f}: "
                                  f"{e.strerror or e}") from None
    return removed
