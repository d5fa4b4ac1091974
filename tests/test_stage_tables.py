"""Issue 23, points 7 and 9: one dispatch per stage for the algorithm variants, and one spelling
per parameter from the config to the kernel.

* Every choice parameter of the registry has exactly one stage table in the reference
  (purevfh.sim.variants.StageTable), holding exactly its registered variants; the shared
  ``StageTable.run`` evaluates each variant on its own lanes and puts the outputs back in lane
  order.
* The time loops have no per-variant branch: ``sim.simulate.step`` calls each stage's dispatch
  once and names no variant; the kernels' ``run_lane`` reads no variant code (the kernels'
  dispatch functions branch on it, one function per stage).
* The parameters keep the schema's names in the reference's and the kernels' function
  arguments (VFH+'s distance limits had four spellings: ``vfh_plus.distance_min_m``,
  ``d_min_m``, ``dmin``, ``distance_limits[0]``).
"""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

import purevfh.sim
from purevfh.model import algorithms, params
from purevfh.sim.variants import StageTable, scatter, take

PACKAGE = Path(purevfh.sim.__file__).resolve().parents[1]


def stage_tables() -> list[tuple[str, StageTable]]:
    """(module, table) of every module-level StageTable of purevfh.sim."""
    out = []
    for m in pkgutil.walk_packages(purevfh.sim.__path__, "purevfh.sim."):
        mod = importlib.import_module(m.name)
        out += [(m.name, v) for v in vars(mod).values() if isinstance(v, StageTable)]
    return out


def test_every_choice_has_one_stage_table_with_exactly_its_variants():
    tables = stage_tables()
    keys = sorted(t.key for _, t in tables)
    assert keys == sorted(algorithms.REGISTRY)  # one table per choice, none twice
    for module, t in tables:
        assert set(t.variants) == set(algorithms.names(t.key)), module
    where = {t.key: module for module, t in tables}
    assert where == {"vfh.variant": "purevfh.sim.avoid.avoidance",
                     "pure_pursuit.variant": "purevfh.sim.follow.follower",
                     "navigator.law": "purevfh.sim.navigate.navigator",
                     "navigator.recovery": "purevfh.sim.navigate.recovery",
                     "vfh.prediction": "purevfh.sim.track.prediction"}


def test_a_table_that_misses_or_adds_a_variant_is_refused_naming_them():
    *kept, last = algorithms.names("vfh.variant")
    with pytest.raises(ValueError, match=rf"vfh.variant: .*missing \['{last}'\]"):
        StageTable("vfh.variant", dict.fromkeys(kept, print))
    with pytest.raises(ValueError, match=r"not registered \['vfh_plu'\]"):
        StageTable("vfh.variant", dict.fromkeys([*kept, last, "vfh_plu"], print))


class Q(NamedTuple):
    a: np.ndarray
    b: np.ndarray
    none: None


class Out(NamedTuple):
    value: np.ndarray
    row: np.ndarray


def test_run_gives_each_variant_its_own_lanes_and_scatters_back_in_lane_order():
    seen = {}

    def variant(name, offset):
        def fn(q, p, shared):
            seen[name] = (q.a.copy(), p["x"].copy(), p["scalar"], shared, q.none)
            return Out(q.a * 10.0 + offset, np.stack([q.b, q.b], axis=1))
        return fn

    # every registered law (a new law changes nothing here); three of them on five lanes
    offsets = {"vfh_pursuit": 1.0, "blend": 2.0, "pure_pursuit_only": 3.0}
    table = StageTable("navigator.law", {n: variant(n, offsets.get(n, 9.0))
                                         for n in algorithms.names("navigator.law")})
    code = algorithms.codes("navigator.law")
    laws = ["blend", "vfh_pursuit", "blend", "pure_pursuit_only", "vfh_pursuit"]
    p = {"navigator.law": np.array([code[n] for n in laws]), "x": np.arange(5) * 1.5,
         "scalar": 7.0}
    q = Q(np.arange(5, dtype=float), np.arange(5) + 100, None)
    out = table.run(p, q, "shared")
    # each law saw its lanes only, in lane order, with their parameters; scalars, None and the
    # shared argument unchanged
    assert seen["blend"][0].tolist() == [0.0, 2.0] and seen["blend"][1].tolist() == [0.0, 3.0]
    assert seen["vfh_pursuit"][0].tolist() == [1.0, 4.0]
    assert seen["pure_pursuit_only"][0].tolist() == [3.0]
    assert all(s[2:] == (7.0, "shared", None) for s in seen.values())
    # outputs in lane order: lane i holds 10 i + (1, 2, 3 for the law), a NamedTuple again
    assert isinstance(out, Out)
    assert out.value.tolist() == [2.0, 11.0, 22.0, 33.0, 41.0]
    assert out.row.tolist() == [[100, 100], [101, 101], [102, 102], [103, 103], [104, 104]]


def test_run_with_one_variant_calls_it_on_the_arrays_as_given():
    got = {}

    def fn(q, p):
        got["q"], got["p"] = q, p
        return q.a

    table = StageTable("vfh.variant", dict.fromkeys(algorithms.names("vfh.variant"), fn))
    p = {"vfh.variant": np.array([1, 1, 1])}
    q = Q(np.ones(3), np.zeros(3), None)
    assert table.run(p, q) is q.a and got["q"] is q and got["p"] is p  # no copies, no scatter
    with pytest.raises(ValueError, match="vfh.variant: no variant has code 99"):
        table.run({"vfh.variant": np.array([0, 99])}, q)


def test_take_and_scatter_are_inverse_over_lane_groups():
    # oracle: splitting lanes into groups and scattering the groups back restores the arrays
    x = np.arange(12.0).reshape(6, 2)
    groups = [np.array([0, 3, 5]), np.array([1, 2]), np.array([4])]
    parts = [(g, take((x, x[:, 0]), g)) for g in groups]
    back = scatter(parts, 6)
    np.testing.assert_array_equal(back[0], x)
    np.testing.assert_array_equal(back[1], x[:, 0])
    assert take(3.0, groups[0]) == 3.0 and take(None, groups[0]) is None


# --------------------------------------------------------------------------- the loops

CHOICE_WORDS = ("vfh_plus", "vfhp", "plus", "matlab", "regulated", "report", "boundary",
                "rotate", "blend", "pure_pursuit_only", "vfh_pursuit")


def _function(path: Path, name: str) -> ast.FunctionDef:
    tree = ast.parse(path.read_text())
    return next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == name)


def _names(node: ast.AST) -> set[str]:
    out = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Name):
            out.add(n.id)
        elif isinstance(n, ast.Attribute):
            out.add(n.attr)
        elif isinstance(n, ast.Constant) and isinstance(n.value, str):
            out.add(n.value)
    return out


def _calls(node: ast.AST) -> list[str]:
    return [ast.unparse(n.func) for n in ast.walk(node) if isinstance(n, ast.Call)]


def test_the_reference_step_calls_each_stage_dispatch_once_and_names_no_variant():
    step = _function(PACKAGE / "sim" / "simulate.py", "step")
    calls = _calls(step)
    for dispatch in ("follower.pursue", "prediction.predict", "recovery.plan", "avoidance.avoid",
                     "navigate", "recovery.command", "follower.override"):
        assert calls.count(dispatch) == 1, dispatch
    names = _names(step)
    assert not [w for w in names if any(c in w for c in CHOICE_WORDS)], names
    assert not set(algorithms.REGISTRY) & names  # no p["vfh.variant"] and the like


def test_the_kernel_loop_reads_no_variant_code():
    run_lane = _function(PACKAGE / "kernels" / "simulate.py", "run_lane")
    names = _names(run_lane)
    codes = {k.replace(".", "_") for k in algorithms.REGISTRY}  # P.vfh_variant, V.vfh_variant
    assert not names & codes and "V" not in names, names & (codes | {"V"})
    assert not [w for w in names if any(c in w for c in CHOICE_WORDS)], names
    calls = _calls(run_lane)
    for dispatch in ("follower.pursue", "prediction.predict", "recovery.plan", "avoidance.avoid",
                     "navigate", "recovery.command", "follower.override"):
        assert calls.count(dispatch) == 1, dispatch


# --------------------------------------------------------------------------- one spelling

#: Spellings the parameters had besides their schema names (issue 23, point 9).
OLD_SPELLINGS = {"d_min_m", "dmin", "d_max", "dmax", "distance_limits", "r_min_m", "rmin",
                 "narrow_rad", "nr", "w_target", "w_current", "w_prev_dir", "wt", "wc", "wp",
                 "safety_m", "safety", "robot_radius_m", "robot_radius", "rmax", "cs", "thr",
                 "threshold", "smax", "mu_in", "window", "prev_weight", "half_w", "std", "drop",
                 "noise", "lookahead", "speed", "min_speed", "max_omega", "radius",
                 "follow_distance", "follow_range", "search_m", "histogram_thresholds"}


def _arguments(layer: str):
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef):
                for a in node.args.args + node.args.kwonlyargs:
                    yield f"{path.relative_to(PACKAGE)}:{node.name}", a.arg


@pytest.mark.parametrize("layer", ["sim", "kernels"])
def test_no_function_takes_a_parameter_under_another_spelling(layer):
    bad = [f"{where}({arg})" for where, arg in _arguments(layer) if arg in OLD_SPELLINGS]
    assert bad == []


def test_vfh_plus_parameters_have_one_name_from_config_to_kernel():
    from purevfh.kernels.avoid import vfh_plus as kp
    from purevfh.sim.avoid import vfh_plus as vp

    section = tuple(k.split(".", 1)[1] for k in params.PARAMS if k.startswith("vfh_plus."))
    assert set(vp.PARAMS) == set(section)  # the config's keys, by their names in the section
    ref = inspect.signature(vp.vfh_plus_step).parameters
    ker = list(inspect.signature(kp.vfh_plus_lane.py_func).parameters)
    for name in (*section, "range_max_m", "radius_m"):
        assert ref[name].kind is inspect.Parameter.KEYWORD_ONLY and name in ker
    # the kernel's loop call passes P.vfh_plus_<name> as argument <name>, in order
    src = inspect.getsource(kp.vfh_plus_params.py_func)
    columns = [c.removeprefix("vfh_plus_") for c in
               (s.split("]")[0] for s in src.split("p[P.")[1:])]
    assert columns[2:] == ker[ker.index("distance_min_m"):ker.index("previous_weight") + 1]
    assert set(vp.DEFAULTS) == {"vfh.sectors", "sensor.range_max_m", "robot.radius_m"} | {
        f"vfh_plus.{n}" for n in section}
