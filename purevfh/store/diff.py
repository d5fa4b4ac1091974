"""How two experiments differ (``purevfh diff EXP1 EXP2``): their configs, sweep axes and
versions, and the metrics of the runs they share.

Runs are matched by run id. A run id hashes the fully resolved run and the model version
(:mod:`purevfh.model.spec`), so a shared run is the same simulation asked of both experiments,
and any difference in its metrics comes from the code or the engine that ran it (another
purevfh commit, numba against NumPy), never from its config: the comparison a regression check
needs. Values are compared exactly (NaN equals NaN: a metric a run does not have); for each
metric the count of shared runs where it differs and the largest absolute difference, with its
run, are reported.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from purevfh.model.errors import StoreError

from .experiment import Experiment, config_identity

#: Columns compared besides the metrics: whether the run finished (``ok``) or raised.
STATUS_COLUMNS = ("status",)
#: Manifest fields shown as versions (``packages`` adds one row per package).
VERSION_FIELDS = ("model_version", "purevfh_version", "git", "python")
#: Marks a key one side does not have.
MISSING = "(absent)"


@dataclass(frozen=True)
class Change:
    """A key whose value differs: ``a`` and ``b`` (:data:`MISSING` when a side lacks it)."""

    key: str
    a: Any
    b: Any


@dataclass(frozen=True)
class MetricDiff:
    """One compared column over the shared runs: how many differ, the largest absolute
    difference (None for a non-numeric column) and the run where it is largest."""

    column: str
    runs_differing: int
    max_abs_diff: float | None
    run_id: str
    label: str
    a: Any
    b: Any


@dataclass
class ExperimentDiff:
    a: str
    b: str
    config: list[Change] = field(default_factory=list)
    axes: list[Change] = field(default_factory=list)
    versions: list[Change] = field(default_factory=list)  # every version field, same or not
    runs_a: int = 0
    runs_b: int = 0
    shared: int = 0
    identical: int = 0
    metrics: list[MetricDiff] = field(default_factory=list)

    @property
    def differing(self) -> int:
        return self.shared - self.identical

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["differing"] = self.differing
        return json.loads(json.dumps(out, default=str))


def changes(a: dict[str, Any], b: dict[str, Any], prefix: str = "") -> list[Change]:
    """The keys whose values differ, dotted (``sim.max_time_s``), sorted: tables both sides
    have are compared key by key, a table only one side has is one change."""
    out = []
    for k in sorted(set(a) | set(b), key=str):
        key = f"{prefix}.{k}" if prefix else str(k)
        va, vb = a.get(k, MISSING), b.get(k, MISSING)
        if isinstance(va, dict) and isinstance(vb, dict):
            out += changes(va, vb, key)
        elif va != vb:
            out.append(Change(key, va, vb))
    return out


def _versions(ma: dict[str, Any], mb: dict[str, Any]) -> list[Change]:
    def fields(m):
        out = {k: m.get(k, MISSING) for k in VERSION_FIELDS}
        git = out.pop("git")
        out["git.commit"] = git.get("commit") if isinstance(git, dict) else git
        out["git.dirty"] = git.get("dirty") if isinstance(git, dict) else git
        for p, v in sorted((m.get("packages") or {}).items()):
            out[f"packages.{p}"] = v
        return out

    fa, fb = fields(ma), fields(mb)
    return [Change(k, fa.get(k, MISSING), fb.get(k, MISSING)) for k in dict.fromkeys([*fa, *fb])]


def _compared_columns(da, db) -> list[str]:
    from purevfh.engine import barn_score, metrics

    wanted = (*STATUS_COLUMNS, *metrics.METRIC_COLUMNS, *barn_score.COLUMNS)
    return [c for c in wanted if c in da.columns or c in db.columns]


def _metric_diffs(da, db) -> tuple[int, list[MetricDiff]]:
    """(identical runs, per-column differences) of the runs in both frames (indexed by run
    id, same order)."""
    import numpy as np
    import pandas as pd

    differs_any = pd.Series(False, index=da.index)
    out = []
    for c in _compared_columns(da, db):
        x = da[c] if c in da.columns else pd.Series(pd.NA, index=da.index, dtype=object)
        y = db[c] if c in db.columns else pd.Series(pd.NA, index=db.index, dtype=object)
        both_missing = x.isna() & y.isna()
        numeric = pd.api.types.is_numeric_dtype(x) and pd.api.types.is_numeric_dtype(y) and not (
            pd.api.types.is_bool_dtype(x) or pd.api.types.is_bool_dtype(y))
        if numeric:
            xf, yf = x.astype("float64"), y.astype("float64")
            delta = (xf - yf).abs()
            diff = ~both_missing & ~(xf == yf)
            delta = delta.where(diff & delta.notna(), np.nan)
        else:
            diff = ~both_missing & (x.astype(object) != y.astype(object))
            delta = None
        diff = diff.fillna(True).astype(bool)
        differs_any |= diff
        n = int(diff.sum())
        if not n:
            continue
        if delta is not None and delta.notna().any():
            at, largest = delta.idxmax(), float(delta.max())
        else:
            at, largest = diff.idxmax(), None
        label = da.at[at, "label"] if "label" in da.columns else ""
        out.append(MetricDiff(c, n, largest, str(at), str(label), _py(x[at]), _py(y[at])))
    return int((~differs_any).sum()), out


def _py(v: Any) -> Any:
    """A pandas or NumPy scalar as plain Python (None for a missing value)."""
    try:
        import pandas as pd

        if pd.isna(v):
            return None
    except (TypeError, ValueError):
        pass
    return v.item() if hasattr(v, "item") else v


def diff(a: Experiment, b: Experiment) -> ExperimentDiff:
    """How experiments ``a`` and ``b`` differ (module docstring); StoreError when they are the
    same experiment or one cannot be read."""
    if a.dir.resolve() == b.dir.resolve():
        raise StoreError(f"diff: {a.name} and {b.name} are the same experiment; give two")
    ma, mb = a.read_manifest(), b.read_manifest()
    out = ExperimentDiff(a.name, b.name)
    out.config = changes(config_identity(ma.get("config", {})),
                         config_identity(mb.get("config", {})))
    out.axes = changes(ma.get("axes", {}), mb.get("axes", {}))  # "vfh.sectors": [...]
    out.versions = _versions(ma, mb)
    da, db = a.read_metrics(), b.read_metrics()
    out.runs_a, out.runs_b = len(da), len(db)
    if not len(da) or not len(db):
        return out
    shared = sorted(set(da["run_id"]) & set(db["run_id"]))
    out.shared = len(shared)
    if shared:
        xa = da.set_index("run_id").loc[shared]
        xb = db.set_index("run_id").loc[shared]
        out.identical, out.metrics = _metric_diffs(xa, xb)
    order = {c: i for i, c in enumerate(m.column for m in out.metrics)}
    out.metrics.sort(key=lambda m: (-m.runs_differing, order[m.column]))
    return out
