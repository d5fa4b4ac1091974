"""Experiment management: remove, rename, and the tags and note of an experiment
(``purevfh rm``, ``mv``, ``tag``; ``ls`` shows the tags).

Each change is made with the experiment's lock held (:class:`~.experiment.ExperimentLock`),
so it is refused while a sweep, run, record or repair writes the experiment, and each is
atomic:

* **remove**: the directory is renamed to a hidden temporary name beside it
  (:func:`~.atomic.temporary_for`, ``.<name>.<pid>.<token>.tmp``) and then deleted, so the
  experiment vanishes from ``ls`` at once and a remove that is killed half-way leaves only a
  hidden directory, never half an experiment;
* **rename**: the new name is claimed with ``mkdir`` (which fails if anything holds it) and the
  directory renamed over that empty claim (which fails if anything was written into it
  meanwhile); the manifest then records the new name and the old one (``renamed_from``). Run
  ids, parts and recordings do not name the experiment, so nothing else changes;
* **tags and note**: ``tags.json`` beside the manifest, written atomically
  (:func:`~.atomic.atomic_write_bytes`); a replacing sweep (``--force``) keeps it.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any

from purevfh.model.errors import StoreError

from .atomic import atomic_write_bytes, os_error, temporary_for
from .experiment import Experiment, check_name
from .provenance import now_iso

#: The file of an experiment's tags and note, beside its manifest.
TAGS_FILE = "tags.json"
#: A tag: a word of letters, digits and ``. _ - + :`` (no spaces or commas: ``ls`` joins tags
#: with ", ").
TAG_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+:-]{0,63}")
#: Longest note [characters]; one line (``ls`` shows it in a column).
MAX_NOTE_CHARS = 500


def remove(exp: Experiment) -> None:
    """Delete experiment ``exp`` (module docstring); StoreError when another command holds its
    lock."""
    with exp.lock("rm"):
        trash = temporary_for(exp.dir)
        try:
            os.rename(exp.dir, trash)
        except OSError as e:
            raise os_error(e, "remove", exp.dir) from None
    try:
        shutil.rmtree(trash)
    except OSError as e:
        raise StoreError(f"removed {exp.name} from the store, but {trash} could not be deleted "
                         f"({e.strerror or e}); delete it by hand") from None


def rename(exp: Experiment, new_name: str, source: str = "NEW") -> Experiment:
    """Rename ``exp`` to ``new_name`` under the same root (module docstring) and return it.
    Refused in one line when the name is invalid (:func:`~.experiment.check_name`), taken
    (by an experiment or any other file), or ``exp`` is locked by another command."""
    check_name(new_name, source)
    target = Experiment(new_name, exp.root, source=source)
    if new_name == exp.name:
        raise StoreError(f"{source}: {new_name!r} is the experiment's name already")
    taken = f"{source}: {target.dir} already exists; choose another name (or purevfh rm it)"
    if target.dir.exists() or target.dir.is_symlink():
        raise StoreError(taken)
    with exp.lock("mv"):
        try:
            os.mkdir(target.dir)
        except FileExistsError:
            raise StoreError(taken) from None
        except OSError as e:
            raise os_error(e, "rename to", target.dir) from None
        try:
            os.rename(exp.dir, target.dir)
        except OSError as e:
            try:
                target.dir.rmdir()
            except OSError:
                pass
            if e.errno in (errno.ENOTEMPTY, errno.EEXIST):  # written into the claimed name
                raise StoreError(taken) from None
            raise os_error(e, "rename", exp.dir) from None
        man = target.read_manifest()
        if man:
            man["experiment"] = new_name
            man["renamed_from"] = [*man.get("renamed_from", []),
                                   {"name": exp.name, "at": now_iso()}]
            target.write_manifest(man)
    return target


def tags_path(exp: Experiment) -> Path:
    return exp.dir / TAGS_FILE


def read_tags(exp: Experiment) -> dict[str, Any]:
    """``{"tags": [...], "note": "..."}`` of ``exp`` (empty when it has none); a damaged file
    is a one-line StoreError naming it."""
    path = tags_path(exp)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {"tags": [], "note": ""}
    except OSError as e:
        raise os_error(e, "read", path) from None
    except ValueError as e:
        raise StoreError(f"{path}: not valid JSON ({e}); write new tags with purevfh tag "
                         f"{exp.name} ... or delete the file") from None
    if (not isinstance(data, dict) or not isinstance(data.get("tags", []), list)
            or not isinstance(data.get("note", ""), str)):
        raise StoreError(f"{path}: expected {{\"tags\": [...], \"note\": \"...\"}}")
    return {"tags": [str(t) for t in data.get("tags", [])], "note": data.get("note", "")}


def check_tag(tag: object, source: str = "TAG") -> str:
    if not isinstance(tag, str) or not TAG_RE.fullmatch(tag):
        raise StoreError(f"{source}: invalid tag {tag!r}: use letters, digits and . _ - + : "
                         "(starting with a letter or digit, at most 64 characters)")
    return tag


def check_note(note: object) -> str:
    if not isinstance(note, str) or "\n" in note or "\r" in note or len(note) > MAX_NOTE_CHARS:
        raise StoreError(f"--note: expected one line of at most {MAX_NOTE_CHARS} characters")
    return note


def tag(exp: Experiment, add: list[str] = (), remove_tags: list[str] = (),
        note: str | None = None) -> dict[str, Any]:
    """Add tags ``add`` (kept in order, once each), remove ``remove_tags`` (each must be a tag
    of ``exp``), set the note (``None`` keeps it, ``""`` clears it), and return the result.
    Everything is checked before the file is written, under the experiment's lock."""
    for t in add:
        check_tag(t)
    for t in remove_tags:
        check_tag(t, "--remove")
    if note is not None:
        check_note(note)
    with exp.lock("tag"):
        cur = read_tags(exp)
        for t in remove_tags:
            if t not in cur["tags"]:
                have = ", ".join(cur["tags"]) or "none"
                raise StoreError(f"--remove: {exp.name} has no tag {t!r} (tags: {have})")
        tags = [t for t in cur["tags"] if t not in remove_tags]
        tags += [t for t in dict.fromkeys(add) if t not in tags]
        out = {"tags": tags, "note": cur["note"] if note is None else note}
        if out != cur:
            atomic_write_bytes(tags_path(exp), json.dumps(out, indent=2).encode())
    return out
