"""Layout generators and seeded jitter."""

from __future__ import annotations

import numpy as np
import pytest

from purevfh import config, grid
from purevfh.worlds.generators import resolve_layout

FOREST = {"bounds": [-5, -5, 25, 15],
          "generate": {"kind": "circles", "count": 15, "radius_m": [0.2, 0.5],
                       "region": [2, 0, 18, 10], "clearance_m": 1.0}}
WPS = [[1.0, 5.0], [19.0, 5.0]]


def test_generated_circles_respect_region_radius_and_clearance():
    lay = resolve_layout(FOREST, WPS, seed=3)
    c = np.asarray(lay["circles"])
    assert c.shape == (15, 3) and "generate" not in lay
    assert np.all((c[:, 0] >= 2) & (c[:, 0] <= 18) & (c[:, 1] >= 0) & (c[:, 1] <= 10))
    assert np.all((c[:, 2] >= 0.2) & (c[:, 2] <= 0.5))
    for wx, wy in WPS:  # no circle within radius + 1 m of a waypoint
        assert np.all(np.hypot(c[:, 0] - wx, c[:, 1] - wy) >= c[:, 2] + 1.0)


def test_same_seed_same_world_other_seed_other_world():
    a = resolve_layout(FOREST, WPS, seed=1)
    assert a == resolve_layout(FOREST, WPS, seed=1)
    assert a != resolve_layout(FOREST, WPS, seed=2)
    assert len(resolve_layout(FOREST, WPS, seed=1, count=4)["circles"]) == 4


def test_jitter_moves_obstacles_within_bounds_of_jitter():
    base = {"bounds": [0, 0, 10, 10], "circles": [[5.0, 5.0, 0.5]],
            "rectangles": [[2.0, 2.0, 1.0, 1.0, 0.0]]}
    lay = resolve_layout(base, WPS, seed=0, jitter_m=0.3)
    (x, y, r), = lay["circles"]
    assert abs(x - 5) <= 0.3 and abs(y - 5) <= 0.3 and r == 0.5 and (x, y) != (5.0, 5.0)
    assert resolve_layout(base, WPS, seed=0) is base  # nothing to resolve


def test_count_is_a_sweep_axis_and_changes_the_run_id():
    doc = {"paths": {"p": WPS}, "layouts": {"f": FOREST},
           "scenario": {"path": "p", "layout": "f"},
           "sweep": {"layout.count": [0, 5], "seeds": 2}}
    specs, _ = grid.expand(config.parse(doc, "f.toml"))
    assert sorted(len(s.layout["circles"]) for s in specs) == [0, 0, 5, 5]
    assert len({s.run_id for s in specs}) == 4


def test_bad_generator_is_a_config_error():
    doc = {"paths": {"p": WPS}, "layouts": {"f": {**FOREST, "generate": {"kind": "maze"}}},
           "scenario": {"path": "p", "layout": "f"}}
    with pytest.raises(config.ConfigError, match="layouts.f.generate.kind"):
        config.parse(doc, "f.toml")
