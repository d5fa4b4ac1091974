"""Bad values are refused up front (issue 12): every case raises a ConfigError naming the key and
the limit from ``config.parse`` / ``space.expand``, before anything is simulated.

``no_simulation`` makes any simulation fail the test, so each refusal is shown to happen while
loading or expanding; none of these tests simulates a run.
"""

from __future__ import annotations

import copy
import math

import pytest

from purevfh.engine.batching import group_into_batches
from purevfh.model import budget, params
from purevfh.study import config, space
from purevfh.worlds import validate

BASE = {"paths": {"p": [[1.0, 2.0], [9.0, 2.0]]},
        "layouts": {"box": {"bounds": [-6.0, -4.0, 16.0, 8.0]}},
        "scenario": {"path": "p", "layout": "box"}}


def doc(sections: dict | None = None, layout: dict | None = None, path=None, sweep=None) -> dict:
    """BASE with parameter sections, layout keys, the path or a sweep table replaced."""
    d = copy.deepcopy(BASE)
    for sec, table in (sections or {}).items():
        d.setdefault(sec, {}).update(table)
    d["layouts"]["box"].update(layout or {})
    if path is not None:
        d["paths"]["p"] = path
    if sweep is not None:
        d["sweep"] = sweep
    return d


@pytest.fixture(autouse=True)
def no_simulation(monkeypatch):
    """Any simulation (either engine) fails the test: refusals happen before it."""
    from purevfh.engine import dispatch as engine
    from purevfh.engine import runner

    def boom(*a, **k):
        raise AssertionError("a simulation ran")

    monkeypatch.setattr(engine, "simulate", boom)
    monkeypatch.setattr(runner, "simulate", boom)


def refused(d: dict, *needles: str, overrides=None) -> str:
    with pytest.raises(config.ConfigError) as e:
        space.expand(config.parse(d, "x.toml"), overrides)
    msg = str(e.value)
    assert msg.startswith("x.toml: ") or msg.startswith("--set"), msg
    assert "\n" not in msg
    for n in needles:
        assert n in msg, msg
    return msg


# --- sizes that explode ------------------------------------------------------------------------
@pytest.mark.parametrize("section,key,value,limit", [
    # each limit is the upper end of the key's documented range in config.PARAMS
    ("sensor", "beams", 10_000_000, "<= 3600"),
    ("sim", "max_time_s", 1e9, "<= 86400"),
    ("sim", "dt_s", 1e-9, ">= 0.0001"),
    ("scenario", "seed", 18446744073709551616, "<= 9223372036854775807"),  # 2**64 > int64
    ("pure_pursuit", "speed_mps", 1e308, "<= 50"),
    ("vfh", "sectors", 100_000, "<= 3600"),
    ("navigator", "stall_timeout_s", 1e12, "<= 86400"),
    ("layout", "count", 100_000_000, "<= 10000"),
])
def test_each_out_of_range_value_names_key_and_limit(section, key, value, limit):
    refused(doc({section: {key: value}}), f"{section}.{key}", limit, "(got ")


def test_float_key_given_an_int_beyond_float_range():
    # 10**400 is a valid TOML integer but has no float: refused as "a finite float", no
    # OverflowError from float().
    refused(doc({"robot": {"radius_m": 10**400}}), "robot.radius_m", "finite float")


def test_steps_per_run_are_limited_across_keys():
    # 60 s at dt = 0.0001 s: 600,000 steps > MAX_STEPS_PER_RUN = 200,000 (both keys in range).
    refused(doc({"sim": {"dt_s": 1e-4, "max_time_s": 60.0}}), "sim.max_time_s / sim.dt_s",
            "600000 steps", f"limit {budget.MAX_STEPS_PER_RUN}")
    # 20 s at 0.0001 s is exactly 200,000 steps: allowed.
    specs, _ = space.expand(config.parse(doc({"sim": {"dt_s": 1e-4, "max_time_s": 20.0}}),
                                        "x.toml"))
    assert budget.steps_per_run(20.0, 1e-4) == 200_000 and len(specs) == 1


def test_one_run_over_the_batch_memory_budget_is_refused():
    # 3600 beams and sectors, 3000 s at 0.05 s: 60,001 rows x (216 + 2 (4*3600 + 4*3600 + 24))
    # = 60,001 x 57,864 B = 3.2 GiB recorded for a replay, over MAX_BATCH_BYTES = 1 GiB.
    assert budget.capture_bytes_per_lane_step(3600, 3600, 0) == 57_864
    refused(doc({"sensor": {"beams": 3600}, "vfh": {"sectors": 3600},
                 "sim": {"max_time_s": 3000.0}}), "sensor.beams", "60001 recorded steps",
            "57864 B per step", "3.2 GiB", "1.0 GiB")


def test_sweep_axis_is_counted_before_it_is_built():
    # (1e9 - 0.5) / 0.001 + 1 = 999,999,999,501 values; refused from the count alone.
    axis = {"pure_pursuit.lookahead_m": {"start": 0.5, "stop": 1e9, "step": 0.001}}
    refused(doc(sweep=axis), "sweep.pure_pursuit.lookahead_m", "999999999501 values",
            f"limit of {budget.MAX_GRID_RUNS}")
    refused(doc(sweep={"vfh.sectors": {"start": 8, "stop": 9, "num": 10**12}}),
            "sweep.vfh.sectors.num", "1000000000000")
    # a step so small the count overflows a float
    refused(doc(sweep={"pure_pursuit.lookahead_m": {"start": 0, "stop": 1, "step": 1e-320}}),
            "sweep.pure_pursuit.lookahead_m", "more than 1e308")


def test_grid_product_is_counted_before_it_is_built():
    # 1000 x 1000 seeds = 1,000,000 runs > 500,000, though each factor is within the limit.
    sweep = {"pure_pursuit.lookahead_m": {"start": 0.1, "stop": 100, "num": 1000},
             "seeds": 1000}
    refused(doc(sweep=sweep), "sweep: the grid has 1000000 runs",
            "pure_pursuit.lookahead_m 1000 x seeds 1000", "limit of 500000")
    refused(doc(sweep={"seeds": 10**12}), "sweep.seeds", "1000000000000")
    refused(doc(sweep={"mode": "random", "samples": 10**9}), "sweep.samples", "500000")
    refused(doc(sweep={"mode": "random", "samples": 2, "random_seed": "x"}),
            "sweep.random_seed")


def test_random_sampling_of_a_space_larger_than_sys_maxsize():
    # 8 axes of 1000 values: 1e24 points, more than random.sample can index; 3 samples drawn.
    ax = {"start": 0.1, "stop": 100.0, "num": 1000}
    keys = ["pure_pursuit.lookahead_m", "pure_pursuit.goal_radius_m", "vfh.a", "vfh.d_max_m",
            "vfh.valley_threshold", "navigator.h_m", "navigator.stall_distance_m",
            "pure_pursuit.search_window_m"]
    d = doc(sweep={**{k: ax for k in keys}, "mode": "random", "samples": 3, "random_seed": 1})
    specs, g = space.expand(config.parse(d, "x.toml"))
    assert len(specs) == 3 == g.size()
    again, _ = space.expand(config.parse(d, "x.toml"))
    assert [s.run_id for s in specs] == [s.run_id for s in again]  # seeded, stable


def test_range_bounds_must_be_numbers():
    refused(doc(sweep={"vfh.a": {"start": "a", "stop": 2, "step": 1}}), "sweep.vfh.a.start",
            "finite number")
    refused(doc(sweep={"vfh.a": {"start": 1, "stop": 2, "step": math.nan}}),
            "sweep.vfh.a.step", "finite number")


def test_generator_count_is_bounded():
    gen = {"count": 100_000_000, "region": [2, -2, 8, 2]}
    refused(doc(layout={"generate": gen}), "layouts.box.generate.count", "[0, 10000]")
    refused(doc(layout={"generate": {"region": [2, -2, 8, 2], "clearance_m": "x"}}),
            "layouts.box.generate.clearance_m")
    refused(doc(layout={"generate": {"region": [2, -2, 8, 2], "radius_m": ["a", 1]}}),
            "layouts.box.generate.radius_m")
    # layout.count within its own range, but with 9,990 hand-made circles the layout would
    # hold 10,090 obstacles > MAX_OBSTACLES.
    circles = [[-5.0 + 0.001 * i, 7.0, 0.1] for i in range(9_990)]
    d = doc({"layout": {"count": 100}}, layout={"circles": circles,
                                                "generate": {"region": [2, -2, 8, 2]}})
    refused(d, "layout.count", "10090", "10000")


# --- geometry ----------------------------------------------------------------------------------
NAN, INF = math.nan, math.inf


@pytest.mark.parametrize("layout,key", [
    ({"circles": [[NAN, 1.5, 0.3]]}, "layouts.box.circles[0]"),
    ({"circles": [[3.0, 1.5, INF]]}, "layouts.box.circles[0]"),
    ({"circles": [[3.0, 1.5, -0.3]]}, "layouts.box.circles[0]"),
    ({"bounds": [-6, -4, INF, 8]}, "layouts.box.bounds"),
    ({"rectangles": [[3, 1, NAN, 1]]}, "layouts.box.rectangles[0]"),
    ({"rectangles": [[3, 1, -1, 1]]}, "layouts.box.rectangles[0]"),
    ({"rectangles": [[3, 1, 1, 1, INF]]}, "layouts.box.rectangles[0]"),
    ({"walls": [[3, 1, NAN, 1]]}, "layouts.box.walls[0]"),
    ({"movers": [{"radius": 0.3, "position": [3, 3], "velocity": [NAN, 0]}]},
     "layouts.box.movers[0].velocity"),
    ({"movers": [{"kind": "patrol", "radius": 0.3, "a": [3, 3], "b": [5, 3],
                  "speed_mps": INF}]}, "layouts.box.movers[0].speed_mps"),
    ({"movers": [{"radius": 0.3, "position": [3], "velocity": [0, 0]}]},
     "layouts.box.movers[0].position"),
    ({"movers": [{"radius": 0.3, "position": "x", "velocity": [0, 0]}]},
     "layouts.box.movers[0].position"),
    ({"movers": [{"radius": NAN, "position": [3, 3], "velocity": [0, 0]}]},
     "layouts.box.movers[0].radius"),
    ({"movers": [{"kind": "patrol", "radius": 0.3, "a": [3, NAN], "b": [5, 3],
                  "speed_mps": 0.3}]}, "layouts.box.movers[0].a"),
    ({"movers": "x"}, "layouts.box.movers"),
])
def test_bad_geometry_is_refused_with_its_key(layout, key):
    msg = refused(doc(layout=layout), key)
    assert "finite" in msg or "expected" in msg or "must be" in msg


def test_geometry_limits_are_stated():
    # circle radius: the limit (0, 1e6] m is in the message
    refused(doc(layout={"circles": [[NAN, 1.5, 0.3]]}), "(0, 1e+06] m", "[nan, 1.5, 0.3]")
    # a bounce mover faster than MAX_MOVER_SPEED_MPS = 50 m/s: |(30, 40)| = 50 passes, 60 not
    ok = {"movers": [{"radius": 0.3, "position": [3, 3], "velocity": [30, 40]}]}
    space.expand(config.parse(doc(layout=ok), "x.toml"))
    fast = {"movers": [{"radius": 0.3, "position": [3, 3], "velocity": [36, 48]}]}
    refused(doc(layout=fast), "layouts.box.movers[0].velocity", "speed 60 m/s", "50 m/s")


# --- paths, start and goal ---------------------------------------------------------------------
def test_zero_length_path_is_refused():
    refused(doc(path=[[1, 1], [1, 1]]), "paths.p", "zero length")
    refused(doc(path=[[1, 1], [NAN, 1]]), "paths.p[1]", "finite")


def test_start_inside_an_obstacle_is_an_error():
    # circle of radius 0.5 centred on the start: clearance = -0.5 - 0.2 (robot) = -0.7 m
    refused(doc(layout={"circles": [[1.0, 2.0, 0.5]]}), "paths.p[0]", "start (1, 2)",
            "clearance -0.7 m", "collision at t = 0")
    # a patrol mover whose t = 0 position (phase 0: at a) covers the start
    mover = {"kind": "patrol", "radius": 0.3, "a": [1.2, 2.0], "b": [1.2, 6.0],
             "speed_mps": 0.5}
    refused(doc(layout={"movers": [mover]}), "paths.p[0]", "collision at t = 0")
    # touching is not overlapping (the time loop collides only when clearance < 0): a circle
    # of radius 0.25 at 0.5 m from the start leaves 0.5 - 0.25 - 0.25 = 0 (all exact in binary)
    d = doc({"robot": {"radius_m": 0.25}}, layout={"circles": [[1.5, 2.0, 0.25]]})
    specs, _ = space.expand(config.parse(d, "x.toml"))
    assert len(specs) == 1 and specs[0].notes == ()


def test_goal_inside_an_obstacle_is_a_one_line_warning():
    specs, _ = space.expand(config.parse(doc(layout={"circles": [[9.0, 2.0, 0.5]]}), "x.toml"))
    notes = space.run_notes(specs)
    assert len(notes) == 1 and "\n" not in notes[0]
    assert "paths.p[1]" in notes[0] and "goal (9, 2)" in notes[0] and "-0.7 m" in notes[0]
    # several runs sharing one note: said once, with the count
    d = doc(layout={"circles": [[9.0, 2.0, 0.5]]}, sweep={"vfh.a": [5.0, 6.0, 7.0]})
    specs, _ = space.expand(config.parse(d, "x.toml"))
    assert space.run_notes(specs) == [notes[0] + " (3 runs)"]


def test_endpoint_clearances_are_remembered_by_content():
    # endpoint_clearance_m remembers its results by the content of its arguments: a repeat
    # gives the same numbers, another layout or robot its own (a circle of radius 0.5 at 1 m
    # from the start: 1 - 0.5 - 0.2 = 0.3 m; moved to 2 m: 1.3 m; a 0.4 m robot: 0.1 m)
    from purevfh.sim.endpoints import endpoint_clearance_m

    lay = {"bounds": [-10.0, -10.0, 20.0, 10.0], "circles": [[2.0, 2.0, 0.5]]}  # walls far
    first = endpoint_clearance_m(lay, [1.0, 2.0], [9.0, 2.0], 0.2)
    assert first[0] == pytest.approx(0.3, abs=1e-12)
    assert endpoint_clearance_m(copy.deepcopy(lay), [1.0, 2.0], [9.0, 2.0], 0.2) == first
    moved = {**lay, "circles": [[3.0, 2.0, 0.5]]}
    assert endpoint_clearance_m(moved, [1.0, 2.0], [9.0, 2.0], 0.2)[0] == pytest.approx(1.3)
    assert endpoint_clearance_m(lay, [1.0, 2.0], [9.0, 2.0], 0.4)[0] == pytest.approx(0.1)


def test_coinciding_first_waypoints_note_the_start_heading():
    specs, _ = space.expand(config.parse(doc(path=[[1, 2], [1, 2], [9, 2]]), "x.toml"))
    (note,) = space.run_notes(specs)
    assert "paths.p" in note and "first two waypoints coincide" in note


# --- --set suggestions -------------------------------------------------------------------------
@pytest.mark.parametrize("item,hint", [
    ("foo.bar=1", "(sections: layout, localization, navigator, pure_pursuit, "
                  "pure_pursuit_matlab, regulated, "
                  "robot, scenario, sensor, sim, track, vfh, vfh_plus)"),
    ("vfh.sector=3", "(did you mean vfh.sectors?)"),
    ("pure_persuit.lookahead_m=1", "(did you mean pure_pursuit.lookahead_m?)"),
    ("lookahead_m=1", "(did you mean pure_pursuit.lookahead_m?)"),
    ("seed=1", "(did you mean scenario.seed?)"),
    ("vfh.foo=1", "(vfh has: a, sectors, d_max_m"),
])
def test_unknown_set_key_suggests_only_close_names(item, hint):
    with pytest.raises(config.ConfigError) as e:
        space.expand(config.parse(doc(), "x.toml"), space.parse_overrides([item]))
    msg = str(e.value)
    assert msg.startswith(f"--set: unknown key {item.split('=')[0]} {hint}"), msg
    assert "vfh.a?" not in msg  # the old meaningless suggestion for foo.bar


def test_unknown_key_in_a_file_uses_the_same_suggestions():
    refused(doc({"vfh": {"sector": 90}}), "unknown key vfh.sector", "did you mean vfh.sectors")
    refused({**doc(), "fooo": {}}, "unknown key fooo", "(known: experiment, layout")


# --- the schema ----------------------------------------------------------------------------------
def test_every_numeric_parameter_has_a_stated_finite_range_and_unit():
    for key, p in config.PARAMS.items():
        if p.kind in (int, float):
            assert p.low is not None and p.high is not None and math.isfinite(p.high), key
            assert p.unit, key
            assert params.fmt_number(p.high) in p.rule and params.fmt_number(p.low) in p.rule, key
            assert p.check(p.default), key  # the default lies in the range
            assert not p.check(p.high * 2 + 1), key  # beyond the upper end: refused
        else:
            assert p.check is None and p.unit == "", key
    # units follow the names' suffixes
    assert config.PARAMS["robot.max_accel_mps2"].unit == "m/s^2"
    assert config.PARAMS["sim.dt_s"].unit == "s"
    assert config.PARAMS["sensor.fov_deg"].unit == "deg"
    # an open end excludes its value, a closed one includes it
    fov = config.PARAMS["sensor.fov_deg"]
    assert fov.low_open and not fov.high_open and fov.check(360.0) and not fov.check(0.0)
    assert config.PARAMS["scenario.seed"].check(2**63 - 1)


def test_largest_seed_fits_the_batch_arrays():
    # 2**63 - 1 is accepted and survives the int64 lane array and the uint64 noise seed.
    from purevfh.engine.batching import make_batch

    specs, _ = space.expand(config.parse(doc({"scenario": {"seed": 2**63 - 1}}), "x.toml"))
    b = make_batch(specs)
    assert int(b.lanes["scenario.seed"][0]) == 2**63 - 1 == int(b.seeds[0])


# --- batches within the memory budget ----------------------------------------------------------
def _specs(n: int, max_time_s: float, **sections):
    d = doc({"sim": {"max_time_s": max_time_s}, **sections},
            sweep={"vfh.a": [1.0 + i for i in range(n)]})
    specs, _ = space.expand(config.parse(d, "x.toml"))
    return specs


def test_a_large_valid_grid_is_chunked_to_the_batch_budget():
    # 10,000 s at dt 0.05 s: 200,001 rows x 256 B = 51.2 MB per lane; 20 lanes = 1.024 GB fit
    # in 1 GiB = 1.0737 GB, 21 do not. 50 such runs -> 20 + 20 + 10.
    specs = _specs(50, 10_000.0)
    assert [len(b) for b in group_into_batches(specs, 256)] == [20, 20, 10]
    assert [s.run_id for b in group_into_batches(specs, 256) for s in b] == \
        [s.run_id for s in specs]  # order preserved
    # Re-simulating with capture (recordings): 200,001 x 3,144 B = 629 MB per lane -> 1 each.
    assert [len(b) for b in group_into_batches(specs[:3], 256, capture=True)] == [1, 1, 1]
    # Short runs are not split below max_lanes: 1,201 rows x 256 B x 256 lanes = 79 MB.
    short = _specs(300, 60.0)
    assert [len(b) for b in group_into_batches(short, 256)] == [256, 44]


def test_group_into_batches_refuses_a_run_over_the_budget():
    specs = _specs(2, 60.0)  # 1,201 rows x 256 B = 307,456 B per lane
    assert [len(b) for b in group_into_batches(specs, 8, budget_bytes=700_000)] == [2]
    assert [len(b) for b in group_into_batches(specs, 8, budget_bytes=400_000)] == [1, 1]
    with pytest.raises(config.ConfigError, match="1201 recorded steps x 256 B per step"):
        group_into_batches(specs, 8, budget_bytes=300_000)


def test_obstacle_count_counts_every_kind():
    lay = {"bounds": [0, 0, 1, 1], "circles": [[0, 0, 1]] * 2, "rectangles": [[0, 0, 1, 1]],
           "walls": [[0, 0, 1, 1]] * 3, "movers": [{}], "generate": {"count": 5}}
    assert validate.obstacle_count(lay) == 2 + 1 + 3 + 1 + 5


def test_option_checks_for_the_cli():
    # library checks the CLI's sweep --workers / --batch-lanes call (0 = automatic in both)
    assert budget.check_workers(0) == 0 and budget.check_workers(budget.MAX_WORKERS) == 64
    with pytest.raises(config.ConfigError, match=r"--workers: must be an integer >= 0 and <= 64"):
        budget.check_workers(-1)
    with pytest.raises(config.ConfigError, match="--workers: .* got 65"):
        budget.check_workers(65)
    assert budget.check_batch_lanes(0) == 0
    with pytest.raises(config.ConfigError, match="--batch-lanes: .*<= 500000.* got -5"):
        budget.check_batch_lanes(-5)


def test_unknown_set_axis_is_blamed_on_set_not_the_file():
    with pytest.raises(config.ConfigError) as e:
        space.expand(config.parse(doc(), "x.toml"), space.parse_overrides(["vfh.sector=90,180"]))
    assert str(e.value) == "--set: unknown key vfh.sector (did you mean vfh.sectors?)"
