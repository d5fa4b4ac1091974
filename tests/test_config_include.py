"""``include``: a config reuses tables of other files (issue 26: seed_study.toml copied
seed.toml's paths and layouts). Merge order, table selection, cycles, missing and broken files,
file references of included tables, errors named with the file they come from, and the promise
that matters most: a config written with ``include`` gives the same runs, run ids, config hash
and experiment as the same config with the tables copied in."""

from __future__ import annotations

import json
import re
import shutil

import pytest
from typer.testing import CliRunner

from purevfh.cli import toml
from purevfh.cli.app import app
from purevfh.model.errors import ConfigError
from purevfh.store.experiment import Experiment, config_hash
from purevfh.study import config, space
from purevfh.study.rebuild import specs_from_metrics

from .conftest import REPO, SWEEP, assert_one_line_error, config_toml

runner = CliRunner()
#: The shared tables of the small sweep (tests/conftest.py SWEEP): path, two layouts, scenario.
SHARED = {k: SWEEP[k] for k in ("paths", "layouts", "scenario")}


def _write(path, doc: dict, include=None):
    text = toml.dumps(doc)
    if include is not None:  # top-level keys come before the first table in TOML
        entries = [json.dumps(e) if not isinstance(e, dict) else "{ " + ", ".join(
            f"{k} = {json.dumps(v)}" for k, v in e.items()) + " }" for e in include]
        text = f"include = [{', '.join(entries)}]\n" + text
    path.write_text(text)
    return path


def test_copied_and_included_tables_give_the_same_runs_ids_and_hash(tmp_path):
    # The same document either way: the composed raw config equals the copied one, so every run
    # id (a hash of the resolved run) and the config hash (which decides whether a sweep may
    # extend an experiment) are equal too.
    copied = config.load(config_toml(tmp_path, "s", base=SWEEP, file="copied.toml").path)
    _write(tmp_path / "shared.toml", SHARED)
    rest = config_toml(name="s", base=SWEEP, paths=None, layouts=None, scenario=None).doc
    inc = config.load(_write(tmp_path / "inc.toml", rest, ["shared.toml"]))
    assert inc.raw == copied.raw and "include" not in inc.raw
    assert config_hash(inc.raw) == config_hash(copied.raw)
    a, b = space.expand(copied)[0], space.expand(inc)[0]
    assert len(a) == 8 and [s.run_id for s in a] == [s.run_id for s in b]
    assert inc.includes == (str((tmp_path / "shared.toml").resolve()),)


def test_a_sweep_with_include_resumes_the_copied_configs_experiment(tmp_path):
    root = tmp_path / "e"
    copied = config_toml(tmp_path, "s", base=SWEEP, file="copied.toml", sweep={"seeds": 1}).path
    _write(tmp_path / "shared.toml", SHARED)
    rest = config_toml(name="s", base=SWEEP, paths=None, layouts=None, scenario=None,
                       sweep={"seeds": 1}).doc
    inc = _write(tmp_path / "inc.toml", rest, [{"file": "shared.toml",
                                               "tables": ["paths", "layouts", "scenario"]}])
    args = ["--root", str(root), "--workers", "1", "--record", "none"]
    r = runner.invoke(app, ["sweep", str(copied), *args])
    assert r.exit_code == 0 and "4 done" in r.output, r.output
    r = runner.invoke(app, ["sweep", str(inc), *args])
    # 4 runs (2 lookaheads x 2 layouts x 1 seed), all already stored: the same ids.
    assert r.exit_code == 0 and "0 errors, 4 skipped" in r.output, r.output
    exp = Experiment("s", root)
    man = exp.read_manifest()
    assert "include" not in man["config"] and man["config"]["layouts"] == SWEEP["layouts"]
    assert man["config_includes"] == [str((tmp_path / "shared.toml").resolve())]
    # The stored config is self-contained: the runs rebuild from it without the shared file.
    (tmp_path / "shared.toml").unlink()
    rows = exp.read_metrics()
    assert [s.run_id for s in specs_from_metrics(exp, rows)] == list(rows["run_id"])


def test_merge_order_later_includes_and_the_including_file_win_key_by_key(tmp_path):
    _write(tmp_path / "a.toml", {**SHARED, "sim": {"max_time_s": 10.0, "dt_s": 0.1},
                                 "vfh": {"sectors": 90}})
    _write(tmp_path / "b.toml", {"sim": {"max_time_s": 20.0}, "vfh": {"s_max": 5}})
    own = {"sim": {"max_time_s": 30.0},
           "layouts": {"pillar": {"circles": [[4.0, 2.0, 0.3]]}}}
    cfg = config.load(_write(tmp_path / "c.toml", own, ["a.toml", "b.toml"]))
    assert cfg.base["sim.max_time_s"] == 30.0  # own > b (20) > a (10)
    assert cfg.base["sim.dt_s"] == 0.1  # only a sets it
    assert (cfg.base["vfh.sectors"], cfg.base["vfh.s_max"]) == (90, 5)  # tables merge
    # A nested table merges too: the pillar keeps a's bounds, its circles are c's.
    assert cfg.layouts["pillar"] == {"bounds": [-6, -4, 16, 8], "circles": [[4.0, 2.0, 0.3]]}
    cfg = config.load(_write(tmp_path / "d.toml", {}, ["a.toml", "b.toml"]))
    assert cfg.base["sim.max_time_s"] == 20.0  # the later include wins over the earlier


def test_tables_select_what_is_taken_and_experiment_is_never_taken(tmp_path):
    _write(tmp_path / "a.toml", {"experiment": {"name": "base"}, **SHARED,
                                 "sim": {"max_time_s": 7.0}})
    cfg = config.load(_write(tmp_path / "c.toml", {}, [{"file": "a.toml",
                                                        "tables": ["paths", "layouts"]}]))
    assert set(cfg.paths) == {"p"} and set(cfg.layouts) == {"box", "pillar"}
    assert cfg.base["sim.max_time_s"] == 60.0  # a's [sim] was not selected: the default
    cfg = config.load(_write(tmp_path / "d.toml", {}, ["a.toml"]))
    assert cfg.base["sim.max_time_s"] == 7.0
    assert cfg.name == "d"  # the including file's experiment, not the included "base"
    for tables, needle in ((["pahts"], "'pahts' cannot be included (did you mean paths?)"),
                           (["experiment"], "'experiment' cannot be included")):
        with pytest.raises(ConfigError, match=re.escape(needle)):
            config.load(_write(tmp_path / "e.toml", {}, [{"file": "a.toml",
                                                          "tables": tables}]))


@pytest.mark.parametrize("case", ["missing", "cycle", "self", "not-toml", "bad-entry"])
def test_bad_includes_are_one_line_naming_the_file(tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    if case == "missing":
        _write(tmp_path / "c.toml", SHARED, ["nope.toml"])
        want = "c.toml: include[0]: cannot read nope.toml (No such file or directory)"
    elif case == "cycle":
        _write(tmp_path / "c.toml", SHARED, ["a.toml"])
        _write(tmp_path / "a.toml", {}, ["b.toml"])
        _write(tmp_path / "b.toml", {}, ["a.toml"])
        want = ("b.toml: include[0]: including a.toml again makes a cycle (c.toml -> a.toml -> "
                "b.toml -> a.toml)")
    elif case == "self":
        _write(tmp_path / "c.toml", SHARED, ["c.toml"])
        want = "c.toml: include[0]: including c.toml again makes a cycle (c.toml -> c.toml)"
    elif case == "not-toml":
        _write(tmp_path / "c.toml", SHARED, ["a.toml"])
        (tmp_path / "a.toml").write_text("[sim\n")
        want = "c.toml: include[0]: a.toml is not valid TOML: "
    else:
        _write(tmp_path / "c.toml", SHARED, [3])
        want = 'c.toml: include[0]: expected a file name or a table {file = "...", tables'
    with pytest.raises(ConfigError) as e:
        config.load("c.toml")
    assert str(e.value).startswith(want), str(e.value)
    assert_one_line_error(runner.invoke(app, ["sweep", "c.toml", "--dry-run"]), want)


def test_a_bad_value_from_an_included_file_is_named_with_that_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    bad = {"layouts": {"box": {"bounds": [-6, -4, 16, 8], "circles": [[1.0, 2.0, -0.4]]}}}
    _write(tmp_path / "shared.toml", bad)
    _write(tmp_path / "c.toml", {"paths": SHARED["paths"], "scenario": SHARED["scenario"]},
           ["shared.toml"])
    with pytest.raises(ConfigError) as e:
        config.load("c.toml")
    assert str(e.value).startswith("shared.toml: layouts.box.circles[0]: expected finite x, y")
    assert str(e.value).endswith("(included by c.toml)")
    # The including file's own mistake stays its own, even where it overrides included tables.
    _write(tmp_path / "shared.toml", SHARED)
    _write(tmp_path / "c.toml", {"layouts": {"box": {"walls": [[0, 0, 1]]}}}, ["shared.toml"])
    with pytest.raises(ConfigError, match=r"^c\.toml: layouts\.box\.walls\[0\]: expected 4"):
        config.load("c.toml")


def test_file_references_of_included_tables_follow_the_included_file(tmp_path):
    # common/grid.toml names its grid relative to common/; included from the parent directory
    # (and through a second file in common/), the reference becomes common/maps/grid_0.npy, what
    # a copy of the table in the parent would have to say: the same run ids as that copy.
    (tmp_path / "common" / "maps").mkdir(parents=True)
    shutil.copy(REPO / "configs" / "maps" / "barn" / "grid_0.npy",
                tmp_path / "common" / "maps" / "grid_0.npy")
    grid = {"paths": {"p": [[0.2, 2.0], [4.0, 2.0]]},
            "layouts": {"g": {"grid": {"file": "maps/grid_0.npy", "format": "barn"}}},
            "scenario": {"path": "p", "layout": "g"}, "sim": {"max_time_s": 5.0}}
    _write(tmp_path / "common" / "grid.toml", grid)
    _write(tmp_path / "common" / "mid.toml", {}, ["grid.toml"])
    inc = config.load(_write(tmp_path / "c.toml", {}, ["common/mid.toml"]))
    assert inc.raw["layouts"]["g"]["grid"]["file"] == "common/maps/grid_0.npy"
    copy = dict(grid, layouts={"g": {"grid": {"file": "common/maps/grid_0.npy",
                                              "format": "barn"}}})
    copied = config.load(_write(tmp_path / "copied.toml", copy))
    assert [s.run_id for s in space.expand(inc)[0]] == [s.run_id for s in
                                                        space.expand(copied)[0]]
    assert inc.includes == (str((tmp_path / "common" / "grid.toml").resolve()),
                            str((tmp_path / "common" / "mid.toml").resolve()))


def test_seed_study_includes_seeds_tables_and_keeps_its_runs():
    # configs/seed_study.toml takes paths, layouts and scenarios from seed.toml: the same 4
    # waypoint sets, 3 layouts and 12 scenarios, and 5 x 3 x 4 x 3 x 2 x 12 x 2 = 8,640 runs.
    study, seed = config.load(REPO / "configs" / "seed_study.toml"), config.load(
        REPO / "configs" / "seed.toml")
    assert "include" in (REPO / "configs" / "seed_study.toml").read_text()
    assert (study.paths, study.layouts, study.scenarios) == (seed.paths, seed.layouts,
                                                             seed.scenarios)
    assert study.name == "seed_study" and study.base["sim.max_time_s"] == 120.0
    specs, _ = space.expand(study)
    assert len(specs) == 8640
    # The config hash the seed study's experiments were written with before the include
    # (configs/seed_study.toml at 332362e, tables copied): the same experiment.
    assert config_hash(study.raw) == "0b0a8872d5460eb0"
