"""Rebuilding stored runs: RunSpecs from an experiment's metric rows and its manifest.

Every metrics row holds all parameters of its run as dotted columns, and the manifest holds the
config as given (paths, layouts, the directory that relative map files are resolved from). That
is enough to resolve the run again exactly as the sweep did
(:func:`purevfh.study.space.resolve_spec`); the rebuilt run id must equal the stored one, which
catches a changed model or config. Recordings (re-simulation with capture) and the report's world
drawings use this.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from purevfh.model.errors import ConfigError, StoreError
from purevfh.model.params import ID_OPTIONAL, PARAMS
from purevfh.model.spec import MODEL_VERSION, RunSpec
from purevfh.recording.select import resolve_run_ids
from purevfh.store.experiment import Experiment

from .config import parse as parse_config
from .space import resolve_spec


def _py(value: Any, kind) -> Any:
    """A stored parameter cell back to the Python type its run id was hashed with."""
    if kind is bool:
        return bool(value)
    if kind is int:
        return int(value)
    if kind is float:
        return float(value)
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else str(value)


def specs_from_metrics(exp: Experiment, rows: pd.DataFrame) -> list[RunSpec]:
    """Rebuild RunSpecs from stored parameter columns and the manifest's config; each rebuilt id
    must equal the stored one (otherwise the model or the stored config changed)."""
    manifest = exp.read_manifest()
    if "config" not in manifest:
        how = (" (check --repair rebuilt it from the parts, which do not hold the config)"
               if "manifest_rebuilt" in manifest else "")
        raise StoreError(f"{exp.manifest_path}: no config in the manifest{how}, so its runs "
                         f"cannot be re-simulated; sweep its config again to restore it")
    stored = str(manifest.get("model_version", "1"))
    if stored != MODEL_VERSION:
        raise StoreError(f"{exp.dir}: written by model version {stored}, this purevfh simulates "
                         f"model version {MODEL_VERSION}, so its runs cannot be rebuilt exactly; "
                         f"re-run its sweep with --force")
    try:
        cfg = parse_config(manifest["config"],
                           str(manifest.get("config_path", exp.manifest_path)),
                           base_dir=manifest.get("config_dir"))
    except ConfigError as e:
        raise StoreError(f"{exp.manifest_path}: the stored config no longer loads: {e}") from None
    specs = []
    for _, row in rows.iterrows():
        params = {**ID_OPTIONAL,  # keys newer than the run (absent or null): their default
                  **{k: _py(row[k], p.kind) for k, p in PARAMS.items()
                     if k in row.index and not (k in ID_OPTIONAL and pd.isna(row[k]))}}
        missing = sorted(set(PARAMS) - set(params))
        if missing:
            raise StoreError(f"{exp.dir}: metrics lack parameter columns {missing[:3]}")
        try:
            spec = resolve_spec(cfg, params)
        except KeyError as e:
            raise StoreError(f"{exp.dir}: run {row['run_id']} names {e} missing from the "
                             "manifest's config") from None
        if spec.run_id != row["run_id"]:
            raise StoreError(f"run {row['run_id']}: rebuilt id {spec.run_id} differs (model "
                             "version or config changed since the experiment was written)")
        specs.append(spec)
    return specs



def experiment_specs(exp: Experiment, wanted: list[str]) -> list[RunSpec]:
    metrics = exp.read_metrics()
    ids = resolve_run_ids(metrics, wanted, exp.name)
    rows = metrics.set_index("run_id", drop=False).loc[ids]
    return specs_from_metrics(exp, rows)
