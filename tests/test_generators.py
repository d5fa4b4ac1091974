"""Layout generators and seeded jitter."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from purevfh.study import config, space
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
    specs, _ = space.expand(config.parse(doc, "f.toml"))
    assert sorted(len(s.layout["circles"]) for s in specs) == [0, 0, 5, 5]
    assert len({s.run_id for s in specs}) == 4


def test_bad_generator_is_a_config_error():
    doc = {"paths": {"p": WPS}, "layouts": {"f": {**FOREST, "generate": {"kind": "maze"}}},
           "scenario": {"path": "p", "layout": "f"}}
    with pytest.raises(config.ConfigError, match="layouts.f.generate.kind"):
        config.parse(doc, "f.toml")


def _one_by_one(gen, waypoints, seed, n):
    """The generator's definition, candidate by candidate: x, y, r drawn with Generator.uniform
    in that order, kept unless within r + clearance of a waypoint, at most 200 tries per circle
    (MAX_TRIES_PER_OBSTACLE)."""
    rng = np.random.default_rng([seed, 1])
    (x0, y0, x1, y1), (r_lo, r_hi) = gen["region"], gen["radius_m"]
    wps = np.asarray(waypoints, dtype=np.float64)
    out, tries = [], 0
    while len(out) < n and tries < 200 * max(n, 1):
        tries += 1
        x, y, r = rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(r_lo, r_hi)
        if np.min(np.hypot(wps[:, 0] - x, wps[:, 1] - y)) >= r + gen["clearance_m"]:
            out.append([round(x, 6), round(y, 6), round(r, 6)])
    return out


def test_block_sampling_draws_the_same_circles_as_one_candidate_at_a_time():
    from purevfh.worlds.generators import generate_circles

    rng = np.random.default_rng(7)
    for case in range(40):
        x0, y0 = rng.uniform(-10, 10, 2)
        w, h = rng.uniform(0.5, 15, 2)
        lo = float(rng.uniform(0.05, 0.8))
        gen = {"region": [float(x0), float(y0), float(x0 + w), float(y0 + h)],
               "radius_m": [lo, lo + float(rng.uniform(0, 0.6))],
               "clearance_m": float(rng.uniform(0, 2.5)), "count": int(rng.integers(0, 40))}
        # up to 60 waypoints, many far from the region (filtered out before testing)
        wps = rng.uniform(-40, 40, (int(rng.integers(2, 60)), 2)).tolist()
        seed = int(rng.integers(0, 2**62))
        assert generate_circles(gen, wps, seed) == _one_by_one(gen, wps, seed, gen["count"]), case


def test_shortfall_is_counted_and_reported_in_one_line():
    # The region [0.5, 1.5] x [1.5, 2.5] lies within 0.71 m of the start (1, 2): every circle
    # would be closer than r + clearance >= 1.2 m to it, so none of 400 fits.
    lay = {"bounds": [-6, -4, 16, 8],
           "generate": {"count": 400, "region": [0.5, 1.5, 1.5, 2.5], "clearance_m": 1.0}}
    doc = {"paths": {"p": [[1.0, 2.0], [9.0, 2.0]]}, "layouts": {"f": lay},
           "scenario": {"path": "p", "layout": "f"}, "sweep": {"seeds": 3}}
    specs, _ = space.expand(config.parse(doc, "f.toml"))
    assert [(s.requested_count, s.obtained_count) for s in specs] == [(400, 0)] * 3
    (note,) = space.run_notes(specs)
    assert note.startswith("layouts.f.generate: drew fewer circles than asked in 3 of 3 runs "
                           "(fewest: 0 of 400 at scenario.seed = 0)")
    assert "layout_obtained_count" in note
    # layout.count asks for another number: the shortfall follows it
    specs, _ = space.expand(config.parse(doc, "f.toml"), {"layout.count": 5, "seeds": 1})
    assert (specs[0].requested_count, specs[0].obtained_count) == (5, 0)
    # enough room: no note, obtained = requested
    doc["layouts"]["f"]["generate"]["region"] = [3, -3, 7, 7]
    specs, _ = space.expand(config.parse(doc, "f.toml"))
    assert space.run_notes(specs) == [] and {s.obtained_count for s in specs} == {400}


def test_obtained_count_is_a_metrics_column():
    from purevfh.engine.runner import run_batch

    # Only the corners of the 2 x 2 m region centred on the start (1, 2) lie beyond r +
    # clearance = 1.35 m of it (the corners are 1.414 m away): ~0.4 % of the candidates pass,
    # so 200 x 50 tries draw fewer than 50 circles.
    lay = {"bounds": [-6, -4, 16, 8],
           "generate": {"count": 50, "region": [0.0, 1.0, 2.0, 3.0], "radius_m": [0.1, 0.1],
                        "clearance_m": 1.25}}
    doc = {"paths": {"p": [[1.0, 2.0], [9.0, 2.0]]},
           "layouts": {"f": lay, "open": {"bounds": [-6, -4, 16, 8]}},
           "scenario": {"path": "p", "layout": "f"}, "sim": {"max_time_s": 0.2},
           "sweep": {"scenario.layout": ["f", "open"]}}
    specs, _ = space.expand(config.parse(doc, "f.toml"))
    m = run_batch(specs, trajectories="none", engine="numpy").metrics  # 4 steps each
    by_layout = dict(zip(m["scenario.layout"], m["layout_obtained_count"], strict=True))
    gen_spec = next(s for s in specs if s.params["scenario.layout"] == "f")
    assert 0 < gen_spec.obtained_count < 50
    assert by_layout["f"] == gen_spec.obtained_count == len(gen_spec.layout["circles"])
    assert by_layout["open"] is pd.NA  # no generator
    assert str(m["layout_obtained_count"].dtype) == "Int64"
