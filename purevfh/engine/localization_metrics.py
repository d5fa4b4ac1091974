"""Per-run localization-error metrics (purevfh.sim.localization): how far the pose the
controller saw was from the true pose, over the recorded steps ``0..end_step``.

* ``loc_err_mean_m`` [m] - mean distance from the estimated to the true position;
* ``loc_err_max_m`` [m] - its maximum;
* ``loc_err_heading_max_rad`` [rad] - the largest absolute heading error (wrapped).

All 0 in a run without localization error (every ``localization.*`` key at its default).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from purevfh.model.interface import SimResult

#: The metric columns this module adds to every metrics row.
LOC_COLUMNS = ("loc_err_mean_m", "loc_err_max_m", "loc_err_heading_max_rad")


def localization_metrics(res: SimResult) -> pd.DataFrame:
    """One row per lane with :data:`LOC_COLUMNS` (module docstring), from the recorded
    ``est_err_xy`` and ``est_err_heading`` fields."""
    err = res.traj["est_err_xy"]
    head = np.abs(res.traj["est_err_heading"])
    valid = np.arange(err.shape[1])[None, :] <= res.end_step[:, None]
    cnt = valid.sum(axis=1)
    return pd.DataFrame({
        "loc_err_mean_m": np.where(valid, err, 0.0).sum(axis=1) / np.maximum(cnt, 1),
        "loc_err_max_m": np.where(valid, err, 0.0).max(axis=1, initial=0.0),
        "loc_err_heading_max_rad": np.where(valid, head, 0.0).max(axis=1, initial=0.0),
    })
