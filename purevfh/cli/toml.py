"""A small TOML writer for the value types configs use (``purevfh config`` prints one run).

The standard library reads TOML (``tomllib``) but does not write it. Configs hold only tables,
strings, booleans, integers, finite floats and arrays of those (waypoints, obstacles, inline
tables of movers and generators), so a writer of that subset is a few lines and needs no
dependency. Floats are written with ``repr``, the shortest text that reads back to the same
double, so a written config hashes to the same run id as the one it came from.
"""

from __future__ import annotations

import math
import re
from typing import Any

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def key(k: str) -> str:
    """A key as written: bare when TOML allows it, else a quoted string."""
    return k if _BARE_KEY.fullmatch(k) else string(k)


def string(s: str) -> str:
    """A basic (double-quoted) TOML string with every character that needs it escaped."""
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def value(v: Any) -> str:
    """One value inline: scalars, arrays and (nested) inline tables."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{key(str(k))} = {value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML: {v!r}")


def dumps(doc: dict[str, Any]) -> str:
    """A TOML document: top-level scalars first, then one ``[table]`` per dict value (dicts of
    dicts become ``[a.b]`` headers; deeper tables and dicts inside arrays are inline)."""
    lines: list[str] = []
    scalars = {k: v for k, v in doc.items() if not isinstance(v, dict)}
    for k, v in scalars.items():
        lines.append(f"{key(k)} = {value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            _table(lines, [k], v)
    return "\n".join(lines) + "\n"


def _table(lines: list[str], path: list[str], table: dict[str, Any]) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, dict)}
    subs = {k: v for k, v in table.items() if isinstance(v, dict)}
    if plain or not subs:
        if lines:
            lines.append("")
        lines.append("[" + ".".join(key(p) for p in path) + "]")
        lines.extend(f"{key(k)} = {value(v)}" for k, v in plain.items())
    for k, v in subs.items():
        _table(lines, [*path, k], v)
