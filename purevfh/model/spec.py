"""A resolved run (:class:`RunSpec`) and its id.

A run's id is a stable hash of its fully resolved parameters (those at an id-optional default
left out, :func:`purevfh.model.params.identity_params`), waypoints and layout plus
:data:`MODEL_VERSION`, so the same run always gets the same id and resumed sweeps skip it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from .params import identity_params

#: Keys of a resolved grid table that only locate the file; they are not part of the run id.
LOCATION_KEYS = ("path",)
#: Bump when a change to the model changes results; it is part of every run id.
#: 2: histogram cells summed in order of first return, cell index by the reciprocal of the cell
#: size, binary-order window sums and free sectors as W < threshold * (2w + 1), sqrt lengths.
#: 4: VFH+ (vfh.variant = "vfh_plus") with MATLAB controllerVFH's semantics and Regulated
#: Pure Pursuit with Nav2's defaults and formulas (issue 25).
#: 5: the scan's range noise is noise.paired_normal (both Box-Muller outputs of one pair of
#: uniforms for beams 2j and 2j + 1, logarithm and cosine by fixed polynomials), vectorised in
#: the kernel; pose noise and dropout draw the same numbers as in 4.
MODEL_VERSION = "5"


@dataclass(frozen=True)
class RunSpec:
    """One fully resolved run: every parameter, its waypoints and world, and its id."""

    run_id: str
    params: dict[str, Any]
    waypoints: list[list[float]]
    layout: dict[str, Any]
    axes: dict[str, Any] = field(default_factory=dict)
    #: circles the layout's generator was asked for and drew (None: no generator); not in the id
    requested_count: int | None = None
    obtained_count: int | None = None
    #: one-line warnings about this run as (group, text); see :func:`run_notes`
    notes: tuple[tuple[str, str], ...] = ()

    @property
    def label(self) -> str:
        p = self.params
        if not p["scenario.name"] and p.get("scenario.barn_world", -1) >= 0:
            return f"barn{p['scenario.barn_world']}/{p['scenario.barn_mode']}"
        return p["scenario.name"] or f"{p['scenario.path']}/{p['scenario.layout']}"


def _identity(layout: dict[str, Any]) -> dict[str, Any]:
    """The layout as it enters the run id: a grid counts by its content hash and geometry, not
    by where its file lies on this machine."""
    if "grid" not in layout:
        return layout
    return {**layout, "grid": {k: v for k, v in layout["grid"].items() if k not in LOCATION_KEYS}}


def run_id_of(params: dict[str, Any], waypoints, layout) -> str:
    blob = json.dumps({"model": MODEL_VERSION, "params": identity_params(params),
                       "waypoints": waypoints, "layout": _identity(layout)}, sort_keys=True,
                      separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
