"""The parameter schema is the one source of the lane arrays, the batch grouping and the kernels'
parameter matrix (purevfh.model.params.PARAMS -> LANE_KEYS / BATCH_KEYS ->
purevfh.kernels.layout)."""

from __future__ import annotations

import numpy as np
import pytest

from purevfh.engine import batching as batchmod
from purevfh.kernels.layout import COLUMN, N_PARAMS, P, pack_params
from purevfh.model import algorithms, params
from purevfh.study import config, space

from .conftest import make_config


def test_every_parameter_has_one_scope_and_lane_keys_are_numbers():
    assert {p.scope for p in config.PARAMS.values()} == {"lane", "batch", "run"}
    assert params.BATCH_KEYS == ("sim.dt_s", "sensor.beams", "sensor.fov_deg", "vfh.sectors")
    # every lane value is a number the kernels can hold exactly as float64, or an algorithm
    # (held as its code)
    for key in config.LANE_KEYS:
        p = config.PARAMS[key]
        assert p.kind in (int, float, bool) or (p.kind is str and p.choices), key
    # run-scope keys are resolved before simulating: the scenario and the layout generator
    run = {k for k, p in config.PARAMS.items() if p.scope == "run"}
    assert run == {k for k in config.PARAMS if k.split(".")[0] in ("scenario", "layout")}


def test_kernel_columns_are_the_lane_keys_in_schema_order():
    assert N_PARAMS == len(config.LANE_KEYS) == len(P)
    assert list(COLUMN) == list(config.LANE_KEYS) and list(COLUMN.values()) == list(range(N_PARAMS))
    assert P._fields == tuple(k.replace(".", "_") for k in config.LANE_KEYS)
    assert P.pure_pursuit_lookahead_m == config.LANE_KEYS.index("pure_pursuit.lookahead_m")


def test_packing_puts_each_lane_value_in_its_column():
    cfg = make_config()
    specs, _ = space.expand(cfg, {"pure_pursuit.lookahead_m": [0.5, 1.25],
                                 "navigator.speed_reduction": [False, True]})
    b = batchmod.make_batch(specs)
    fp = pack_params(b.lanes, b.n)
    assert fp.shape == (4, N_PARAMS) and fp.dtype == np.float64
    for i, s in enumerate(specs):
        for key, j in COLUMN.items():
            v = s.params[key]
            want = algorithms.code(key, v) if config.PARAMS[key].choices else float(v)
            assert fp[i, j] == want, key  # ints, bools and algorithm codes exactly


def test_runs_with_another_field_of_view_never_share_a_batch():
    # the beam directions are batch-wide (one fan per batch): a sensor.fov_deg sweep is split
    # into one batch per value, each simulated with its own fov
    cfg = make_config()
    specs, _ = space.expand(cfg, {"sensor.fov_deg": [360.0, 180.0], "sim.max_time_s": 1.0})
    groups = batchmod.group_into_batches(specs, max_lanes=64)
    assert sorted(len(g) for g in groups) == [1, 1]
    assert {g[0].params["sensor.fov_deg"] for g in groups} == {360.0, 180.0}
    with pytest.raises(ValueError, match="cannot share a batch"):
        batchmod.make_batch(specs)


def test_recorded_fields_are_one_list_for_every_consumer():
    from purevfh.engine.runner import TRAJ_COLUMNS, run_batch
    from purevfh.kernels.layout import N_REC, R
    from purevfh.model.interface import FIELDS, TRAJ_FIELDS

    assert R._fields == TRAJ_FIELDS and N_REC == len(FIELDS)
    assert TRAJ_COLUMNS == tuple(f.column for f in FIELDS)
    # the README's documented trajectory columns, in file order
    assert TRAJ_COLUMNS == ("t_s", "x_m", "y_m", "theta_rad", "v_mps", "omega_radps", "cte_m",
                            "steer_rad", "target_rad", "clearance_m", "progress_m", "recovering",
                            "heading_error_rad", "est_err_xy_m", "est_err_heading_rad")
    specs, _ = space.expand(make_config(), {"sim.max_time_s": 0.5})
    for engine in ("numpy", "numba"):
        out = run_batch(specs, trajectories="all", engine=engine)
        assert set(out.result.traj) == set(TRAJ_FIELDS)
        tr = out.trajectories
        assert list(tr.columns) == ["run_id", "step", *TRAJ_COLUMNS]
        assert [str(tr[f.column].dtype) for f in FIELDS] == [f.stored for f in FIELDS]


def test_captured_arrays_follow_the_capture_fields():
    from purevfh.engine.dispatch import simulate
    from purevfh.model.interface import CAPTURE_FIELDS

    cfg = make_config(layouts={"box": {"bounds": [-6.0, -4.0, 16.0, 8.0], "movers": [
        {"kind": "bounce", "radius": 0.3, "position": [5.0, 5.0], "velocity": [0.2, 0.0]}]}})
    specs, _ = space.expand(cfg, {"sim.max_time_s": 0.5, "sensor.beams": 40, "vfh.sectors": 36})
    res = simulate(batchmod.make_batch(specs), capture=True)
    size = {"B": 40, "S": 36, "M": 1, "K": 0}  # K: no track rows without vfh.prediction
    rows = res.traj["t"].shape[1]
    assert set(res.capture) == set(CAPTURE_FIELDS)
    for name, (shape, dtype, _) in CAPTURE_FIELDS.items():
        a = res.capture[name]
        assert a.dtype == dtype and a.shape == (1, rows, *(size.get(d, d) for d in shape)), name


def test_kernel_cache_is_dropped_when_a_subpackage_or_the_layout_changes(tmp_path):
    from purevfh.kernels import invalidate_stale_cache

    (tmp_path / "sub" / "__pycache__").mkdir(parents=True)
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub" / "b.py").write_text("y = 2\n")
    cached = tmp_path / "sub" / "__pycache__" / "b.f-1.py311.nbi"

    def cache():
        cached.write_bytes(b"machine code")

    assert invalidate_stale_cache(tmp_path, "layout 1")  # no stamp yet
    cache()
    assert not invalidate_stale_cache(tmp_path, "layout 1") and cached.exists()  # unchanged
    (tmp_path / "sub" / "b.py").write_text("y = 3\n")  # a subpackage's source
    assert invalidate_stale_cache(tmp_path, "layout 1") and not cached.exists()
    cache()
    assert invalidate_stale_cache(tmp_path, "layout 2") and not cached.exists()  # the layout
    # a constant the kernels import from the reference (sim/noise.py's coefficients)
    ref = tmp_path.parent / f"{tmp_path.name}-sim"
    ref.mkdir()
    (ref / "noise.py").write_text("C = 1.0\n")
    assert invalidate_stale_cache(tmp_path, "layout 2", (ref,))  # a new tree in the hash
    cache()
    assert not invalidate_stale_cache(tmp_path, "layout 2", (ref,)) and cached.exists()
    (ref / "noise.py").write_text("C = 0.5\n")
    assert invalidate_stale_cache(tmp_path, "layout 2", (ref,)) and not cached.exists()
