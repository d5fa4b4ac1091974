"""``purevfh params``: every parameter of :data:`purevfh.model.params.PARAMS` with its default,
unit, valid range and meaning, as a table, JSON or Markdown; ``purevfh params layouts``: the
same for the keys of a ``[layouts.<name>]`` table (:mod:`purevfh.worlds.schema`).

The schema is the one source: the unit comes from a ``unit`` field when the schema has one,
else from the ``[...]`` at the end of the doc string, else from the unit suffix of the name
(``_m``, ``_mps``, ``_radps2``, ...); the range from a ``range`` field, else the schema's rule
text (``must be > 0`` -> ``> 0``). Fields are read with ``getattr`` so that schema additions
(units, upper bounds) show up without a change here.
"""

from __future__ import annotations

import json
import re
from typing import Any

from purevfh.model.errors import ConfigError

FORMATS = ("table", "json", "markdown")
#: The section of ``purevfh params`` that lists the layout schema rather than parameters.
LAYOUTS = "layouts"

#: Unit suffixes of parameter names (longest first) -> unit.
SUFFIX_UNITS = (("_radps2", "rad/s^2"), ("_mps2", "m/s^2"), ("_mps3", "m/s^3"),
                ("_radps", "rad/s"), ("_radpm", "rad/m"), ("_mps", "m/s"), ("_deg", "deg"),
                ("_rad", "rad"), ("_m", "m"), ("_s", "s"))

_DOC_UNIT = re.compile(r"\s*\[([^\]]+)\]\s*$")


def unit_of(name: str, param: Any) -> str:
    """The unit of a parameter ('' when it has none)."""
    unit = getattr(param, "unit", None)
    if unit:
        return str(unit)
    m = _DOC_UNIT.search(str(getattr(param, "doc", "")))
    if m:
        return m.group(1)
    for suffix, u in SUFFIX_UNITS:
        if name.endswith(suffix):
            return u
    return ""


def meaning_of(param: Any) -> str:
    """The doc string without its trailing ``[unit]``."""
    return _DOC_UNIT.sub("", str(getattr(param, "doc", ""))).strip()


def range_of(param: Any) -> str:
    """The valid range as text, e.g. ``> 0`` or ``in (0, 360]`` ('' = any value of the type)."""
    explicit = getattr(param, "range", None)
    if explicit and not callable(explicit):
        return str(explicit)
    rule = str(getattr(param, "rule", "") or "")
    return rule.removeprefix("must be ").strip()


def rows(section: str | None = None) -> list[dict[str, Any]]:
    """One dict per parameter (name, type, default, unit, range, meaning), in schema order;
    ``section`` keeps one section (``vfh``) and names the closest one when it is unknown."""
    from purevfh.model.params import PARAMS, SECTIONS, closest

    if section == LAYOUTS:
        return layout_rows()
    if section is not None and section not in SECTIONS:
        known = [*SECTIONS, LAYOUTS]
        raise ConfigError(f"params: unknown section {section!r}{closest(section, known)} "
                          f"(sections: {', '.join(known)})")
    out = []
    for name, p in PARAMS.items():
        if section is not None and name.split(".", 1)[0] != section:
            continue
        kind = getattr(p, "kind", None)
        out.append({"name": name, "type": getattr(kind, "__name__", str(kind)),
                    "default": getattr(p, "default", None), "unit": unit_of(name, p),
                    "range": range_of(p), "meaning": meaning_of(p)})
    return out


def layout_rows() -> list[dict[str, Any]]:
    """One dict per key of the layout schema (:func:`purevfh.worlds.schema.entries`): name
    (qualified: ``movers[kind=patrol].a``), type, default (None when there is none: ``required``
    says whether the key must be given), unit, range, meaning."""
    from purevfh.worlds.schema import entries

    return [{"name": name, "type": k.type, "default": None if k.required else k.default,
             "required": k.required, "unit": k.unit, "range": k.range, "meaning": k.meaning}
            for name, k in entries()]


def _default(row: dict[str, Any]) -> str:
    """The default column: the value, ``required``, or ``-`` (an optional table left out)."""
    if row.get("required"):
        return "required"
    return "-" if row["default"] is None else _text(row["default"])


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return str(v)


def as_json(items: list[dict[str, Any]]) -> str:
    return json.dumps(items, indent=2)


def as_markdown(items: list[dict[str, Any]], first: str = "parameter") -> str:
    """A GitHub Markdown table (pipes in cells escaped); ``first`` heads the name column."""
    head = [first, "type", "default", "unit", "range", "meaning"]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] * len(head)) + "|"]
    for r in items:
        d = _default(r)
        cells = [f"`{r['name']}`", r["type"], d if d in ("required", "-") else f"`{d}`",
                 r["unit"], r["range"], r["meaning"]]
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def as_table(items: list[dict[str, Any]], title: str, first: str = "parameter"):
    """A rich Table; every cell is plain text (units such as ``[m/s]`` are never markup);
    ``first`` heads the name column."""
    from rich.table import Table
    from rich.text import Text

    table = Table(title=Text(title))
    for h in (first, "default", "unit", "range", "meaning"):
        table.add_column(Text(h), overflow="fold")
    for r in items:
        table.add_row(Text(r["name"]), Text(_default(r)), Text(r["unit"]),
                      Text(r["range"]), Text(r["meaning"]))
    return table
