"""Generator keys that take a number or a ``[low, high]`` range drawn with ``scenario.seed``:
reading a range and checking a generator table against its keys in
:data:`purevfh.worlds.schema.GENERATORS` (the U trap's and the corridor's tables)."""

from __future__ import annotations

from typing import Any

import numpy as np

from purevfh.model.errors import ConfigError
from purevfh.model.params import is_number

from . import schema


def span(value: Any) -> tuple[float, float]:
    """``(low, high)`` of a number or a ``[low, high]`` list."""
    if isinstance(value, list):
        return float(value[0]), float(value[1])
    return float(value), float(value)


def check_table(gen: dict[str, Any], kind: str, where: str) -> None:
    """A ``kind`` generator table: its keys, and every value (a number, or a finite
    ``[low, high]`` with low <= high where the key takes a range) within its limits
    (ConfigError naming the key)."""
    defaults = schema.generator_defaults(kind)
    for k in gen:
        if k not in defaults:
            raise ConfigError(f"{where}: unknown key {k} (known: {', '.join(sorted(defaults))})")
    for key in schema.GENERATORS[kind]:
        v = gen.get(key.name, key.default)
        spans = key.type.startswith("number or")
        ok = is_number(v) or (spans and isinstance(v, list) and len(v) == 2
                              and all(is_number(x) for x in v))
        if ok:
            lo, hi = span(v)
            ok = (bool(np.isfinite([lo, hi]).all()) and lo <= hi and hi <= key.high
                  and (lo > key.low if key.low_open else lo >= key.low))
        if not ok:
            what = "a number or [low, high] (low <= high)" if spans else "a number"
            raise ConfigError(f"{where}.{key.name}: expected {what} {key.range.split('; ')[0]}"
                              f"{' ' + key.unit if key.unit else ''}, got {v!r}")
