"""The report's robustness sections (purevfh.report.robustness): the success table with Wilson
intervals by level, the grouping of zipped keys and the narrowest passed width (issue 27)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from purevfh.report import robustness
from purevfh.report.aggregate import wilson_interval


def _runs(widths, goals_by_width, variant="vfh_plus"):
    rows = []
    for w in widths:
        for seed in range(3):
            rows.append({"layout.width_m": w, "vfh.variant": variant, "scenario.seed": seed,
                         "success": seed < goals_by_width[w], "status": "ok",
                         "sensor.noise_std_m": 0.02, "sensor.dropout_prob": 0.0})
    return pd.DataFrame(rows)


def test_the_narrowest_width_passed_by_hand():
    # goals of 3 seeds: 0.5 m none, 0.6 m one, 0.7 m all, 0.8 m two, 0.9 and 1.0 m all: some
    # run passes from 0.6 m; every seed passes at every width from 0.9 m (0.7 m does, but 0.8 m
    # does not, so 0.7 is not "from here on")
    goals = {0.5: 0, 0.6: 1, 0.7: 3, 0.8: 2, 0.9: 3, 1.0: 3}
    df = pd.concat([_runs(goals, goals), _runs(goals, dict.fromkeys(goals, 3), "report")])
    t = robustness.success_table(df, ["vfh.variant", "layout.width_m"], ())
    n = robustness.narrowest(t, ["vfh.variant"]).set_index("vfh.variant")
    assert n.loc["vfh_plus", "narrowest_any_m"] == 0.6
    assert n.loc["vfh_plus", "narrowest_always_m"] == 0.9
    assert n.loc["report", "narrowest_any_m"] == n.loc["report", "narrowest_always_m"] == 0.5
    # the interval of one goal in three samples is Wilson's
    row = t[(t["vfh.variant"] == "vfh_plus") & (t["layout.width_m"] == 0.6)].iloc[0]
    assert (row["samples"], row["goals"]) == (3, 1)
    assert (row["success_lo"], row["success_hi"]) == pytest.approx(wilson_interval(1, 3))


def test_zipped_keys_are_one_level_axis():
    df = pd.DataFrame({"localization.pose_noise_xy_m": [0.0, 0.1, 0.0, 0.1],
                       "localization.pose_noise_heading_rad": [0.0, 0.05, 0.0, 0.05],
                       "localization.odom_scale_v": [1.0, 1.0, 1.1, 1.1]})
    groups = robustness._level_groups(df, list(df.columns))
    assert groups == [["localization.pose_noise_xy_m", "localization.pose_noise_heading_rad"],
                      ["localization.odom_scale_v"]]


def test_the_section_is_empty_without_its_axes():
    class Doc:
        blocks: list = []

        def add(self, *b):
            self.blocks.append(b)

    doc = Doc()
    df = _runs([0.5], {0.5: 1}).drop(columns="layout.width_m")
    robustness.section(doc, "x", df, {})
    assert doc.blocks == []
    assert np.isnan(robustness.narrowest(
        robustness.success_table(_runs([0.5], {0.5: 0}), ["layout.width_m"], ()),
        [])["narrowest_any_m"].iloc[0])
