"""Each lane's variant of a stage: the one dispatch every stage of the loop uses.

A stage with an algorithm choice (``vfh.variant``, ``pure_pursuit.variant``, ``navigator.law``,
``navigator.recovery``; :mod:`purevfh.model.algorithms`) holds one :class:`StageTable`: variant
name -> that variant's implementation, a function over lanes or, for a stage the loop consults
at more than one point, a NamedTuple of them (one per *hook*, e.g. the path follower's
``pursue`` and ``override``). :meth:`StageTable.run` evaluates every lane's variant on the lanes
that use it: it groups the lanes by the function their code selects, calls each function on its
lanes only (inputs and parameters taken down to those lanes) and scatters the outputs back into
arrays over all lanes. So a lane's numbers never depend on which variants its batch mixes, and
when every lane selects the same function it is called on the arrays as given (no copies).

The calling convention: ``fn(q, p, *shared)`` with ``q`` the stage's per-lane inputs (a
NamedTuple whose fields are (N, ...) arrays, path or world batches, NamedTuples of those, or
None), ``p`` the lanes' parameters by dotted name and ``shared`` what every lane shares (the
beam angles, the sector count, the occupancy grids), passed unchanged; it returns an (N, ...)
array or a tuple / NamedTuple of them.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

import numpy as np

from purevfh.model import algorithms

T = TypeVar("T")


def take(x: Any, idx: np.ndarray) -> Any:
    """The lanes ``idx`` of a per-lane value: an array's rows, a batch's ``take``, a tuple's
    fields each; None and scalars unchanged."""
    if x is None or np.isscalar(x):
        return x
    if isinstance(x, np.ndarray):
        return x[idx] if x.ndim else x
    if isinstance(x, tuple):
        parts = [take(a, idx) for a in x]
        return type(x)(*parts) if hasattr(x, "_fields") else tuple(parts)
    return x.take(idx)


def take_params(p: Mapping[str, Any], idx: np.ndarray) -> dict[str, Any]:
    """The parameters of the lanes ``idx`` (a scalar parameter stays a scalar)."""
    return {k: np.asarray(a)[idx] if np.ndim(a) else a for k, a in p.items()}


def scatter(parts: list[tuple[np.ndarray, Any]], n: int) -> Any:
    """One output over n lanes from the outputs of lane groups ``(idx, out)`` (arrays, or
    tuples / NamedTuples of arrays, alike in every group)."""
    first = parts[0][1]
    if isinstance(first, tuple):
        fields = [scatter([(idx, out[j]) for idx, out in parts], n) for j in range(len(first))]
        return type(first)(*fields) if hasattr(first, "_fields") else tuple(fields)
    arrays = [(idx, np.asarray(out)) for idx, out in parts]
    shape = next((a.shape[1:] for _, a in arrays if a.ndim), ())
    dtype = np.result_type(*(a.dtype for _, a in arrays))
    full = np.empty((n, *shape), dtype=dtype)
    for idx, a in arrays:
        full[idx] = a
    return full


class StageTable(Generic[T]):
    """A stage's variants: the name of every variant of choice parameter ``key`` -> its
    implementation (module docstring). Refuses a table that misses or adds a registered name."""

    def __init__(self, key: str, variants: Mapping[str, T]):
        names = algorithms.names(key)
        missing = [v for v in names if v not in variants]
        extra = [v for v in variants if v not in names]
        if missing or extra:
            raise ValueError(f"{key}: the stage table must hold exactly the registered variants "
                             f"(missing {missing}, not registered {extra})")
        self.key = key
        self.variants = dict(variants)
        self._hooks: dict[str | None, dict[int, Callable]] = {}

    def functions(self, hook: str | None = None) -> dict[int, Callable]:
        """Variant code -> the function of ``hook`` (None: the variant itself is the function)."""
        if hook not in self._hooks:
            self._hooks[hook] = {algorithms.code(self.key, name): (
                v if hook is None else getattr(v, hook)) for name, v in self.variants.items()}
        return self._hooks[hook]

    def run(self, p: Mapping[str, Any], q: Any, *shared: Any, hook: str | None = None) -> Any:
        """Every lane's variant (codes ``p[key]``) on the lanes that use it (module docstring)."""
        fns = self.functions(hook)
        codes = np.asarray(p[self.key])
        groups: dict[Callable, list[int]] = {}
        for c in np.unique(codes).tolist():
            if c not in fns:
                raise ValueError(f"{self.key}: no variant has code {c}")
            groups.setdefault(fns[c], []).append(c)
        if len(groups) <= 1:  # one function for every lane (or no lanes): the arrays as given
            fn = next(iter(groups)) if groups else next(iter(fns.values()))
            return fn(q, p, *shared)
        parts = []
        for fn, cs in groups.items():
            idx = np.flatnonzero(np.isin(codes, cs))
            parts.append((idx, fn(take(q, idx), take_params(p, idx), *shared)))
        return scatter(parts, codes.shape[0])
