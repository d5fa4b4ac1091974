"""The layout schema (purevfh.worlds.schema) is the one the loader enforces and the one
``purevfh params layouts`` and docs/layouts.md print (issue 26: the schema was only in
docstrings). Every numeric limit of the schema is probed on validation at the limit and one
float step beyond it, every default is checked against what the code does without the key,
and the docs' table is regenerated."""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib

import pytest
from typer.testing import CliRunner

from purevfh.cli import params as cli_params
from purevfh.cli.app import app
from purevfh.model.errors import ConfigError
from purevfh.sim.world import parse_layout
from purevfh.study import config
from purevfh.worlds import generators, movers, occupancy, schema, validate

from .conftest import REPO

runner = CliRunner()
BOUNDS = [0, 0, 20, 10]
WAYPOINTS = [[1.0, 5.0], [19.0, 5.0]]
#: A valid table of each kind with every key given (the keys without a default as examples).
MOVER = {"bounce": {"kind": "bounce", "radius": 0.3, "position": [5.0, 5.0],
                    "velocity": [0.2, 0.1]},
         "patrol": {"kind": "patrol", "radius": 0.3, "a": [5.0, 2.0], "b": [5.0, 8.0],
                    "speed_mps": 0.4, "phase": 0.25}}
GENERATOR = {"circles": {"kind": "circles", "count": 5, "radius_m": [0.2, 0.4],
                         "region": [4, 1, 16, 9], "clearance_m": 0.5},
             "utrap": {"kind": "utrap", "at_m": 8.0, "width_m": 1.6, "depth_m": 1.5,
                       "thickness_m": 0.2, "angle_deg": 0.0, "clearance_m": 1.0},
             "corridor": {"kind": "corridor", "at_m": 8.0, "width_m": 1.0, "length_m": 2.0,
                          "angle_deg": 0.0, "offset_m": 0.0, "wall_m": 3.0,
                          "clearance_m": 1.0},
             # counts 0: each count alone may then reach the obstacle limit
             "movers": {"kind": "movers", "crossers": 0, "head_on": 0, "overtaking": 0,
                        "speed_mps": [0.2, 0.8], "radius_m": 0.3, "meet_at_m": [3.0, 12.0],
                        "robot_speed_mps": 0.5, "time_offset_s": [-1.0, 1.0], "span_m": 3.0,
                        "clearance_m": 1.0}}
#: Obstacles a generator of each kind builds (circles: its default count; a U: three walls;
#: a corridor: two wall blocks; movers: two crossers by default).
WALLS = {"circles": 10, "utrap": 3, "corridor": 2, "movers": 2}


def _layout_with(group: str, kind: str, key: str, value) -> dict:
    if group == "movers":
        return {"bounds": BOUNDS, "movers": [{**MOVER[kind], key: value}]}
    return {"bounds": BOUNDS, "generate": {**GENERATOR[kind], key: value}}


def _accepted(layout: dict) -> bool:
    try:
        validate.check_layout(copy.deepcopy(layout), "layouts.t")
    except ConfigError:
        return False
    return True


def test_key_sets_of_validation_are_the_schemas():
    assert config.LAYOUT_KEYS == {k.name for k in schema.LAYOUT}
    assert validate.MOVER_KEYS == {kind: {"kind", *(k.name for k in keys)}
                                   for kind, keys in schema.MOVERS.items()}
    assert set(generators.UTRAP_DEFAULTS) == {"kind", *(k.name for k in
                                                        schema.GENERATORS["utrap"])}
    assert validate.GENERATOR_KEYS["circles"] == {"kind", *(k.name for k in
                                                            schema.GENERATORS["circles"])}
    assert set(movers.DEFAULTS) == set(GENERATOR["movers"]) == {
        "kind", *(k.name for k in schema.GENERATORS["movers"])}
    assert occupancy.GRID_KEYS == {k.name for k in schema.GRID}


@pytest.mark.parametrize("kind", list(schema.MOVERS))
def test_every_mover_key_is_accepted_and_each_required_one_is_missed(kind):
    assert set(MOVER[kind]) == validate.MOVER_KEYS[kind]  # the example has every key
    assert _accepted({"bounds": BOUNDS, "movers": [MOVER[kind]]})
    for name in schema.required(schema.MOVERS[kind]):
        m = {k: v for k, v in MOVER[kind].items() if k != name}
        with pytest.raises(ConfigError, match=rf"movers\[0\]\.{name}: missing"):
            validate.check_layout({"bounds": BOUNDS, "movers": [m]}, "layouts.t")
    with pytest.raises(ConfigError, match="unknown key layouts.t.movers.0..colour"):
        validate.check_layout({"bounds": BOUNDS, "movers": [{**MOVER[kind], "colour": 1}]},
                              "layouts.t")


def _limits():
    """(group, kind, key) of every schema key with numeric limits that validation checks on a
    mover or generator table."""
    for kind, keys in schema.MOVERS.items():
        yield from (("movers", kind, k) for k in keys if k.low is not None)
    for kind, keys in schema.GENERATORS.items():
        yield from (("generate", kind, k) for k in keys if k.low is not None)


@pytest.mark.parametrize("group,kind,key", [pytest.param(*t, id=f"{t[1]}.{t[2].name}")
                                            for t in _limits()])
def test_validation_enforces_the_schema_limits_exactly(group, kind, key):
    # The limit itself is in the range unless the range is open there; one step beyond it (the
    # next float, or the next integer for an int key) is refused.
    step = (lambda v, d: v + d) if key.type == "int" else (
        lambda v, d: math.nextafter(v, d * math.inf))
    low, high = key.low, key.high
    assert _accepted(_layout_with(group, kind, key.name, low)) is not key.low_open
    assert not _accepted(_layout_with(group, kind, key.name, step(low, -1)))
    assert _accepted(_layout_with(group, kind, key.name, step(low, 1)))
    assert _accepted(_layout_with(group, kind, key.name, high))
    assert not _accepted(_layout_with(group, kind, key.name, step(high, 1)))
    if key.type.startswith("number or"):  # the [low, high] form: a range, low <= high
        inside = step(low, 1)
        assert _accepted(_layout_with(group, kind, key.name, [inside, high]))
        assert not _accepted(_layout_with(group, kind, key.name, [high, inside]))


def test_the_grid_resolution_limit_is_the_schemas(tmp_path):
    key = next(k for k in schema.GRID if k.name == "resolution_m")
    assert (key.low, key.low_open, key.high) == (0.0, True, None)
    grid = str(REPO / "configs" / "maps" / "barn" / "grid_0.npy")

    def parse(res):
        doc = {"paths": {"p": [[0.2, 2.0], [4.0, 2.0]]}, "scenario": {"path": "p",
                                                                      "layout": "g"},
               "layouts": {"g": {"grid": {"file": grid, "resolution_m": res}}}}
        return config.parse(doc, str(tmp_path / "c.toml"))

    with pytest.raises(ConfigError, match="resolution_m: must be a number > 0"):
        parse(0.0)
    assert parse(math.nextafter(0.0, 1.0)).layouts["g"]["grid"]["resolution_m"] > 0


@pytest.mark.parametrize("kind", list(schema.GENERATORS))
def test_generator_defaults_are_what_the_code_uses_without_the_key(kind):
    # A table without its defaulted keys builds the same world as one that writes the schema's
    # defaults out: the generators read no default of their own.
    defaults = schema.generator_defaults(kind)
    required = {k: GENERATOR[kind][k] for k in schema.required(schema.GENERATORS[kind])}
    bare = {"kind": kind, **required}
    full = {**defaults, **required}
    for seed in (0, 1, 2):
        a = generators.resolve({"bounds": BOUNDS, "generate": bare}, WAYPOINTS, seed).layout
        b = generators.resolve({"bounds": BOUNDS, "generate": full}, WAYPOINTS, seed).layout
        assert a == b
        field = {"circles": "circles", "movers": "movers"}.get(kind, "rectangles")
        assert len(a[field]) == WALLS[kind]
    assert validate.obstacle_count({"bounds": BOUNDS, "generate": bare}) == WALLS[kind]


def test_mover_and_rectangle_defaults_are_what_the_simulation_reads():
    # parse_layout (the one reader of the table) without kind, phase and angle: a bounce mover,
    # a patrol starting at a (phase 0) and an unrotated rectangle, as the schema says.
    patrol = {k: v for k, v in MOVER["patrol"].items() if k != "phase"}
    bounce = {k: v for k, v in MOVER["bounce"].items() if k != "kind"}
    lay = parse_layout({"bounds": BOUNDS, "movers": [patrol, bounce],
                        "rectangles": [[5, 5, 1, 2]]})
    assert schema.MOVER_KIND_DEFAULT == "bounce" and len(lay.bounce) == 1
    assert lay.patrol[0].phase == schema.default(schema.MOVERS["patrol"], "phase") == 0.0
    assert lay.rects[0].angle_deg == 0.0


def test_params_layouts_lists_the_schema_in_every_format():
    names = [n for n, _ in schema.entries()]
    r = runner.invoke(app, ["params", "layouts", "--format", "json"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [x["name"] for x in rows] == names and len(names) == 49  # 32 + 7 corridor + 10 movers
    by = {x["name"]: x for x in rows}
    assert by["bounds"]["required"] and by["bounds"]["default"] is None
    assert by["generate[kind=circles].radius_m"]["default"] == [0.2, 0.5]
    assert by["movers[kind=patrol].speed_mps"]["range"] == "in [0, 50]"
    assert by["generate[kind=utrap].angle_deg"]["range"].startswith("in [-360, 360]")
    r = runner.invoke(app, ["params", "layouts"], env={"COLUMNS": "200"})
    assert r.exit_code == 0 and "49 keys of a [layouts.<name>] table" in r.output
    assert "movers[kind=patrol].phase" in r.output
    r = runner.invoke(app, ["params", "layout"])  # the parameters layout.count, jitter_m
    assert r.exit_code == 0 and "layout.count" in r.output
    r = runner.invoke(app, ["params", "layuots"])
    assert r.exit_code == 2 and "did you mean layouts" in r.output.replace("\n", " ")


def test_docs_hold_the_generated_table_and_a_valid_example():
    text = (REPO / "docs" / "layouts.md").read_text()
    table = re.search(r"<!-- purevfh params layouts[^\n]*-->\n(.*?)<!-- end of generated",
                      text, re.S).group(1)
    assert table == cli_params.as_markdown(cli_params.layout_rows(), "key")
    example = tomllib.loads(re.search(r"```toml\n(.*?)```", text, re.S).group(1))
    doc = {"paths": {"p": [[0.0, 0.0], [14.0, 12.0]]}, **example,
           "scenario": {"path": "p", "layout": "static"}}
    assert config.parse(doc, "docs.toml").layouts["static"]["generate"]["count"] == 12
    readme = (REPO / "README.md").read_text()
    assert "purevfh params layouts" in readme and "docs/layouts.md" in readme


def test_a_bad_mover_speed_names_the_key_as_the_docs_say():
    doc = {"paths": {"p": WAYPOINTS}, "scenario": {"path": "p", "layout": "s"},
           "layouts": {"s": {"bounds": BOUNDS, "movers": [{**MOVER["patrol"],
                                                           "speed_mps": 70}]}}}
    with pytest.raises(ConfigError) as e:
        config.parse(doc, "c.toml")
    assert str(e.value) == ("c.toml: layouts.s.movers[0].speed_mps: must be a number in [0, 50] "
                            "m/s, got 70")
