"""Config composition: ``include`` reuses tables of other config files instead of copying them.

A config may start with an ``include`` list; each entry is a file name, or a table naming the
file and the top-level tables to take from it::

    include = ["common.toml"]                                            # every table
    include = [{ file = "seed.toml", tables = ["paths", "layouts", "scenarios"] }]

The rules (:func:`compose`):

* File names are relative to the including file's directory. A missing or unreadable file, a
  file that is not TOML, and a file that includes itself through any chain (a cycle) are
  refused in one line naming the including file, the entry and the file.
* Included files are read in order and may include others (resolved the same way). Tables
  merge key by key: a later include wins over an earlier one and the including file wins over
  all, recursively in nested tables (``[layouts.static] circles = [...]`` replaces only that
  layout's circles); any other value (a number, a list, an array of tables such as
  ``[[scenarios]]``) is replaced whole.
* ``[experiment]`` is never taken from an included file: the experiment is the including
  file's (by its own ``[experiment] name``, else its file name).
* File references inside included tables (``paths.<name>.file``, ``layouts.<name>.grid.file``)
  are rewritten relative to the including file, so they name the same files, exactly as a
  correct copy of the tables would.

The result is one self-contained document without ``include``: it is what
:class:`purevfh.study.config.Config` holds as ``raw``, what the manifest stores as the config
(the included files are listed beside it, ``config_includes``, for provenance) and what the
config hash is taken of. So a config written with ``include`` and the same config with the
tables copied in load to the same document: same runs, same run ids, same experiment (a sweep
of one resumes the other's). Editing an included file changes every including config, and a
sweep into an existing experiment then stops naming the change, as for any edit.
"""

from __future__ import annotations

import copy
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from purevfh.model.errors import ConfigError
from purevfh.model.params import closest_or_known

#: The top-level key that lists included files.
INCLUDE = "include"
#: The table an included file never provides.
OWN_TABLES = ("experiment",)


@dataclass(frozen=True)
class Included:
    """One included file: its name as shown in messages, its resolved path, and the tables
    taken from it (already composed, file references relative to the top config)."""

    source: str
    path: Path
    doc: dict[str, Any]


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over`` key by key: tables merge recursively, ``over`` wins every
    other value (a fresh copy; neither argument changes)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _entries(value: Any, where: str) -> list[tuple[str, list[str] | None]]:
    """(file, tables or None for all) of each entry of an ``include`` value."""
    items = value if isinstance(value, list) else [value]
    out = []
    for i, item in enumerate(items):
        key = f"{where}{INCLUDE}[{i}]"
        if isinstance(item, str) and item:
            out.append((item, None))
            continue
        if not isinstance(item, dict):
            raise ConfigError(f"{key}: expected a file name or a table {{file = \"...\", "
                              f"tables = [...]}}, got {item!r}")
        for k in item:
            if k not in ("file", "tables"):
                raise ConfigError(f"{key}: unknown key {k} (known: file, tables)")
        file, tables = item.get("file"), item.get("tables")
        if not isinstance(file, str) or not file:
            raise ConfigError(f"{key}.file: missing (a config file relative to this one)")
        if tables is not None and (not isinstance(tables, list)
                                   or not all(isinstance(t, str) for t in tables)):
            raise ConfigError(f"{key}.tables: expected a list of table names, got {tables!r}")
        out.append((file, tables))
    return out


def _read(path: Path, shown: str, key: str) -> dict[str, Any]:
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{key}: cannot read {shown} ({e.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{key}: {shown} is not a text (TOML) file") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{key}: {shown} is not valid TOML: {e}") from None


def _rebase(doc: dict[str, Any], src_dir: Path, dst_dir: Path) -> dict[str, Any]:
    """``doc`` with the relative file references of its paths and grids made relative to
    ``dst_dir`` instead of ``src_dir`` (unchanged when they are the same directory)."""
    if src_dir.resolve() == dst_dir.resolve():
        return doc
    out = copy.deepcopy(doc)

    def fix(table: Any) -> None:
        if isinstance(table, dict) and isinstance(table.get("file"), str):
            f = Path(table["file"])
            if not f.is_absolute():
                table["file"] = Path(os.path.relpath(src_dir.resolve() / f,
                                                     dst_dir.resolve())).as_posix()

    for value in (out.get("paths") or {}).values() if isinstance(out.get("paths"), dict) else ():
        fix(value)
    layouts = out.get("layouts")
    for lay in layouts.values() if isinstance(layouts, dict) else ():
        if isinstance(lay, dict):
            fix(lay.get("grid"))
    return out


def compose(doc: dict[str, Any], source: str, base_dir: Path, tables: set[str],
            chain: tuple[Path, ...] = ()) -> tuple[dict[str, Any], list[Included]]:
    """The document ``doc`` (of file ``source``, whose relative names are relative to
    ``base_dir``) with its ``include`` list resolved (module docstring), and every file
    included, directly or not, in the order read. ``tables``: the top-level tables a config
    may have (an entry's ``tables`` must name some of them)."""
    if INCLUDE not in doc:
        return doc, []
    where = f"{source}: "
    me = Path(source).resolve() if not chain else chain[-1]
    chain = chain or (me,)
    merged: dict[str, Any] = {}
    included: list[Included] = []
    allowed = set(tables) - set(OWN_TABLES)
    for i, (file, wanted) in enumerate(_entries(doc[INCLUDE], where)):
        key = f"{where}{INCLUDE}[{i}]"
        for t in wanted or ():
            if t not in allowed:
                raise ConfigError(f"{key}.tables: {t!r} cannot be included"
                                  f"{closest_or_known(t, allowed)}")
        path = (base_dir / file).resolve()
        shown = os.path.normpath(Path(source).parent / file)
        if path in chain:
            loop = " -> ".join(os.path.relpath(p) for p in (*chain, path))
            raise ConfigError(f"{key}: including {shown} again makes a cycle ({loop})")
        sub, deeper = compose(_read(path, shown, key), shown, path.parent, tables,
                              (*chain, path))
        sub = {k: v for k, v in sub.items() if k not in OWN_TABLES
               and (wanted is None or k in wanted)}
        sub = _rebase(sub, path.parent, base_dir)
        included += [*(Included(d.source, d.path, _rebase(d.doc, path.parent, base_dir))
                       for d in deeper), Included(shown, path, sub)]
        merged = merge(merged, sub)
    own = {k: v for k, v in doc.items() if k != INCLUDE}
    return merge(merged, own), included
