"""Algorithms chosen by name (purevfh.model.algorithms): validated names, codes in the batch, sweep
axes, run ids of default choices unchanged, old experiments without the columns rebuilt."""

from __future__ import annotations

import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.engine.batching import make_batch
from purevfh.model import algorithms, params
from purevfh.model.errors import ConfigError
from purevfh.study import config, space

from .conftest import SEED_CONFIG, make_config

CHOICES = sorted(algorithms.REGISTRY)


def test_registry_and_schema_agree():
    assert CHOICES == ["navigator.law", "navigator.recovery", "pure_pursuit.variant",
                       "vfh.prediction", "vfh.variant"]
    for key in CHOICES:
        p = config.PARAMS[key]
        assert p.kind is str and p.scope == "lane" and not p.id_when_default
        assert p.choices == algorithms.names(key) and p.default == p.choices[0]
        codes = algorithms.codes(key)
        assert sorted(codes.values()) == list(range(len(codes)))  # small, dense, stable codes
    assert config.PARAMS["navigator.law"].rule.startswith("one of vfh_pursuit, blend")


@pytest.mark.parametrize("key,typo,hint", [
    ("vfh.variant", "reprot", "(did you mean report?)"),
    ("pure_pursuit.variant", "Report", "(did you mean report?)"),
    ("navigator.law", "blnd", "(did you mean blend?)"),
    ("navigator.law", "zzz", "(known: "),
])
def test_a_misspelt_algorithm_is_refused_with_the_closest_name(key, typo, hint):
    section, name = key.split(".")
    with pytest.raises(ConfigError) as e:
        make_config(**{section: {name: typo}})
    assert str(e.value) == f"test.toml: {key}: unknown variant {typo!r} {hint}" or (
        hint == "(known: " and f"{key}: unknown variant 'zzz' (known: " in str(e.value))
    # also as a sweep axis and through --set, before anything runs (one line, exit code 2)
    with pytest.raises(ConfigError, match=f"{key}: unknown variant"):
        space.expand(make_config(sweep={key: [config.PARAMS[key].default, typo]}))
    r = CliRunner().invoke(app, ["sweep", str(SEED_CONFIG), "--dry-run", "--set",
                                 f"{key}={typo}"])
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1, r.output
    assert f"{key}: unknown variant {typo!r}" in r.output and "Traceback" not in r.output


def test_algorithm_axes_give_codes_in_the_batch():
    cfg = make_config(sweep={key: list(algorithms.names(key)) for key in CHOICES})
    specs, g = space.expand(cfg, {"sim.max_time_s": 1.0})
    assert len(specs) == len(g.points())
    b = make_batch(specs)
    for key in CHOICES:
        assert b.lanes[key].dtype.kind == "i"
        assert [int(c) for c in b.lanes[key]] == [algorithms.code(key, s.params[key])
                                                  for s in specs]


def test_default_algorithms_stay_out_of_run_ids():
    # a choice at its default is not hashed: the README's example id of the seed scenarios
    # (purevfh record seed cdd7d010, model version 5) is the id of wp1/open
    specs, _ = space.expand(config.load(SEED_CONFIG))
    assert any(s.run_id.startswith("cdd7d010") for s in specs)
    s = specs[0]
    legacy = {k: v for k, v in s.params.items() if k not in params.ID_OPTIONAL}
    assert space.run_id_of(legacy, s.waypoints, s.layout) == s.run_id
    other = {**s.params, "vfh.variant": "report", "navigator.law": "vfh_pursuit",
             "navigator.recovery": "boundary"}
    assert space.run_id_of(other, s.waypoints, s.layout) == s.run_id  # the defaults, explicit


def test_an_experiment_without_the_algorithm_columns_is_rebuilt(tmp_path):
    from purevfh.store.experiment import Experiment
    from purevfh.study.rebuild import specs_from_metrics

    cfg = tmp_path / "c.toml"
    cfg.write_text(SEED_CONFIG.read_text())
    r = CliRunner().invoke(app, ["run", str(cfg), "--root", str(tmp_path / "exp"), "--name", "c",
                                 "--record",
                                 "none", "--set", "sim.max_time_s=1.0"])
    assert r.exit_code == 0, r.output
    exp = Experiment("c", tmp_path / "exp")
    rows = pd.read_parquet(exp.dir / "metrics")
    assert set(rows["navigator.law"]) == {"vfh_pursuit"}
    old = rows.drop(columns=CHOICES)  # as written before the keys existed
    mixed = pd.concat([old, rows], ignore_index=True)  # old and new parts read together: nulls
    for frame in (old, mixed):
        specs = specs_from_metrics(exp, frame)
        assert [s.run_id for s in specs] == list(frame["run_id"])
        assert all(s.params["navigator.law"] == "vfh_pursuit" for s in specs)


# --------------------------------------------------------------------------- every variant

VARIANTS = [(key, v.name) for key, vs in algorithms.REGISTRY.items() for v in vs]


def _with(spec, **params):
    from purevfh.model.spec import RunSpec, run_id_of

    p = {**spec.params, **params}
    return RunSpec(run_id_of(p, spec.waypoints, spec.layout), p, spec.waypoints, spec.layout)


@pytest.mark.parametrize("key,name", VARIANTS, ids=[f"{k}={n}" for k, n in VARIANTS])
def test_engines_agree_and_lanes_are_independent_for_every_variant(key, name):
    """Every registered variant, on random worlds (circles, rectangles, walls, movers, noise):
    the kernel follows the reference (same outcomes and end steps, every recorded value within
    test_kernels.ENGINE_ATOL, equal recovery times), and in both engines every lane equals that
    run alone and in the reversed batch, bit for bit."""
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.sim.simulate import simulate_reference

    from .test_kernels import assert_engines_agree, assert_lane_independent, random_specs

    specs = [_with(s, **{key: name}) for s in random_specs(6, seed=41, max_time=8.0)]
    b = make_batch(specs)
    ref, fast = simulate_reference(b), simulate_numba(b)
    assert_engines_agree(ref, fast)
    assert_lane_independent(specs, fast, simulate_numba)
    assert_lane_independent(specs, ref, simulate_reference)


def test_lanes_of_different_variants_share_a_batch():
    """A sweep over an algorithm puts its variants in one batch (one compiled kernel, branching on
    the code): every lane of such a mixed batch equals the same run alone, bit for bit, in both
    engines (the reference evaluates each variant on its own lanes only)."""
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.sim.simulate import simulate_reference

    from .test_kernels import assert_lane_independent, random_specs

    multi = {k: algorithms.names(k) for k in CHOICES if len(algorithms.names(k)) > 1}
    assert multi  # navigator.law has blend and pure_pursuit_only
    base = random_specs(6, seed=43, max_time=6.0)
    specs = [_with(s, **{k: names[i % len(names)] for k, names in multi.items()})
             for i, s in enumerate(base)]
    b = make_batch(specs)
    assert len({int(c) for c in b.lanes["navigator.law"]}) == len(multi["navigator.law"])
    for engine in (simulate_numba, simulate_reference):
        assert_lane_independent(specs, engine(b), engine)
