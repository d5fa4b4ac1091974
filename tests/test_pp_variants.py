"""Pure Pursuit variants pure_pursuit.variant = "matlab" | "regulated": the documented reference
values (MATLAB controllerPurePursuit, Nav2 Regulated Pure Pursuit's tests), a hand-derived case
per regulation heuristic, the single-robot controllers, reference = kernel stage by stage, the
variants in the loop, and the config's refusals. Engine agreement and lane independence of whole
runs: the registry-parametrized tests of tests/test_algorithms.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.engine.batching import make_batch
from purevfh.kernels.follow import matlab_pure_pursuit as kmat
from purevfh.kernels.follow.pure_pursuit import lookahead_target as k_lookahead_target
from purevfh.kernels.layout import COLUMN, N_PARAMS
from purevfh.model import params
from purevfh.model.errors import ConfigError
from purevfh.sim.follow import matlab_pure_pursuit as mat
from purevfh.sim.follow.pure_pursuit import make_paths, project_forward
from purevfh.study import config, space

from .conftest import SEED_CONFIG, make_config

DIAG = 1.0 / math.sqrt(2.0)  # (0.7071, 0.7071): 1 m along the 45 deg path [[0, 0], [1, 1]]


def lane_params(**over) -> dict[str, np.ndarray]:
    """Every lane parameter at its default (one lane, arrays), with dotted overrides."""
    p = {k: np.array([float(config.PARAMS[k].default) if not config.PARAMS[k].choices else 0.0])
         for k in COLUMN}
    for k, v in over.items():
        p[k] = np.array([float(v)])
    return p


def row(p: dict[str, np.ndarray]) -> np.ndarray:
    """The kernels' parameter row of lane_params."""
    out = np.empty(N_PARAMS)
    for k, j in COLUMN.items():
        out[j] = p[k][0]
    return out


def a1(*vals):
    return tuple(np.array([float(v)]) for v in vals)


# --------------------------------------------------------------------------- matlab


def test_matlab_documented_reference_lookahead_point_and_saturation():
    # MATLAB's documented example: waypoints [[0,0],[1,1]], lookahead 1 m, pose (0,0,0): the
    # lookahead point is 1 m along the path, (0.7071, 0.7071); alpha = pi/4, so omega =
    # 2 sin(pi/4) / 1 = 1.414, saturated at the default 1 rad/s; v = the default 0.1 m/s
    ctrl = mat.MatlabPurePursuit([[0, 0], [1, 1]])
    v, omega, point = ctrl((0.0, 0.0, 0.0))
    assert v == 0.1 and omega == 1.0
    assert point == pytest.approx((DIAG, DIAG), abs=1e-12)
    # unsaturated, omega = 2 sin(pi/4) / L_d = sqrt(2), whatever v (omega does not scale with v)
    for speed in (0.1, 0.5, 2.0):
        v, omega, _ = mat.MatlabPurePursuit([[0, 0], [1, 1]], desired_linear_velocity=speed,
                                            max_angular_velocity=5.0)((0.0, 0.0, 0.0))
        assert v == speed and omega == pytest.approx(math.sqrt(2.0), rel=1e-15)
    # L_d = 2: the point clamps to the last waypoint (1, 1), still at pi/4: omega = 2 sin / 2
    _, omega, point = mat.MatlabPurePursuit([[0, 0], [1, 1]], lookahead_distance=2.0,
                                            max_angular_velocity=5.0)((0.0, 0.0, 0.0))
    assert point == (1.0, 1.0) and omega == pytest.approx(DIAG * 1.0 * 2 / 2, rel=1e-15)


def test_matlab_kernel_functions_give_the_documented_reference():
    path = make_paths([[[0.0, 0.0], [1.0, 1.0]]])
    pts, seg_len, cum = path.points[0], path.seg_len[0], path.cum[0]
    s = kmat.project_from_segment(0.0, 0.0, pts, seg_len, cum, path.total[0], 2, 0.0, 1.0)
    assert s == 0.0
    target, xl, yl = k_lookahead_target(0.0, 0.0, 1.0, 0.0, pts, seg_len, cum, path.total[0], 2,
                                        s, 1.0)
    assert (xl, yl) == pytest.approx((DIAG, DIAG), abs=1e-12)
    assert kmat.matlab_command(target, 0.1, 1.0, 1.0) == (0.1, 1.0)
    # straight behind (|alpha| = pi): MATLAB turns at 1 rad/s (sin(pi) ~ 0 would not turn)
    assert kmat.matlab_command(math.pi, 0.1, 1.0, 5.0) == (0.1, 1.0)
    assert mat.matlab_command(np.array([math.pi]), 0.1, 1.0, 5.0)[1][0] == 1.0


def test_matlab_projection_searches_forward_from_the_last_segment():
    # path (0,0) -> (2,0) -> (2,2); segment 0 holds arc length 1.5
    path = make_paths([[[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]])
    x, y, s_prev, la = a1(1.0, 0.1, 1.5, 1.0)
    # back within the last segment: the closest point (1, 0), s = 1.0; the report's
    # forward-only projection keeps 1.5
    assert mat.project_from_segment(x, y, path, s_prev, la)[0] == 1.0
    assert project_forward(x, y, path, s_prev, la)[0] == 1.5
    # never back to an earlier segment: from s = 2.5 (segment 1) the point (1, 0) projects to
    # segment 1's start (2, 0), s = 2.0, although segment 0 passes through it
    assert mat.project_from_segment(x, y * 0, path, a1(2.5)[0], la)[0] == 2.0
    # a later segment counts only if it starts within L_d of arc length: from s = 0.5 with
    # L_d = 1 (segment 1 starts at 2.0 > 1.5) the point (2.1, 1) projects onto segment 0: s = 2
    px, py = a1(2.1, 1.0)
    assert mat.project_from_segment(px, py, path, *a1(0.5, 1.0))[0] == 2.0
    assert mat.project_from_segment(px, py, path, *a1(0.5, 2.0))[0] == 3.0  # L_d 2: at (2, 1)
    # the kernel agrees on every case
    pts, sl, cum, tot = path.points[0], path.seg_len[0], path.cum[0], path.total[0]
    for args, want in [((1.0, 0.1, 1.5, 1.0), 1.0), ((1.0, 0.0, 2.5, 1.0), 2.0),
                       ((2.1, 1.0, 0.5, 1.0), 2.0), ((2.1, 1.0, 0.5, 2.0), 3.0)]:
        px, py, sp, la_m = args
        assert kmat.project_from_segment(px, py, pts, sl, cum, tot, 3, sp, la_m) == want


def test_matlab_nav_fields_make_the_blend_law_give_matlabs_omega():
    # speed 0.5, L_d 1, target pi/4: MATLAB's omega is min(sqrt(2), 1) = 1; kappa = omega / v =
    # 2 so the blend law's v kappa is 1; turn gain 2 / L_d = 2 rad/s (not scaled by v)
    p = lane_params(**{"pure_pursuit.speed_mps": 0.5})
    v, theta_t, sin_t, kappa, gain = mat.nav_fields(a1(math.pi / 4)[0], p)
    assert (v[0], kappa[0], gain[0]) == (0.5, 2.0, 2.0)
    assert theta_t[0] == math.pi / 4 and sin_t[0] == math.sin(math.pi / 4)
    assert kmat.nav_fields(math.pi / 4, row(p)) == (0.5, math.pi / 4, math.sin(math.pi / 4),
                                                    2.0, 2.0)


# --------------------------------------------------------------------------- regulated


# Nav2's own test expectations, the cases and the regulated functions' hand cases:
# tests/test_rpp_nav2.py


# --------------------------------------------------------------------------- in the loop


def _wall_runs(variant: str):
    # straight path (1, 2) -> (9, 2) with a wall across it at x = 5; Pure Pursuit alone (no VFH)
    cfg = make_config(layouts={"box": {"bounds": [-6.0, -4.0, 16.0, 8.0],
                                       "walls": [[5.0, -1.0, 5.0, 5.0]]}},
                      navigator={"law": "pure_pursuit_only"},
                      pure_pursuit={"variant": variant}, sim={"max_time_s": 16.0})
    specs, _ = space.expand(cfg)
    return make_batch(specs)


def test_regulated_lane_stops_before_a_wall_the_report_drives_into():
    # Pure Pursuit alone drives into the wall (collision at x ~ 4.8); the regulated variant's
    # collision check stops it (v = 0 from 0.5 m/s within 0.5 s, 0.125 m at the 1 m/s^2 limit,
    # well inside the 0.5 m horizon), so it never collides: it ends stuck (no progress for the
    # 20 s stall timeout is beyond 16 s) - a timeout - with positive clearance, in both engines
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.model.interface import COLLISION, TIMEOUT
    from purevfh.sim.simulate import simulate_reference

    for engine in (simulate_reference, simulate_numba):
        report = engine(_wall_runs("report"))
        assert report.outcome[0] == COLLISION
        res = engine(_wall_runs("regulated"))
        assert res.outcome[0] == TIMEOUT
        clear = res.traj["clearance"][0]
        assert 0.0 < clear.min() < 0.5  # stopped close to the wall, never in it
        assert res.traj["x"][0].max() < 5.0 - 0.2


def test_matlab_lane_drives_at_constant_speed_with_bounded_omega():
    # matlab: v = speed_mps (0.5) at every running step after the acceleration limit's ramp
    # (0.5 m/s at 1 m/s^2: 10 steps of 0.05 s), never slowed near the goal; omega saturates at
    # max_omega_radps 0.5 in the corner (2 sin(alpha) / 1 m > 0.5 once alpha > 14.5 deg)
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.model.interface import GOAL

    cfg = make_config(navigator={"law": "pure_pursuit_only"}, pure_pursuit={"variant": "matlab"},
                      pure_pursuit_matlab={"max_omega_radps": 0.5},
                      paths={"straight": [[1.0, 2.0], [5.0, 2.0], [5.0, 6.0]]})
    res = simulate_numba(make_batch(space.expand(cfg)[0]))
    end = res.end_step[0]
    v, w = res.traj["v"][0][:end], res.traj["omega"][0][:end]
    assert np.all(v[10:] == pytest.approx(0.5, abs=1e-12))
    assert res.outcome[0] == GOAL
    assert np.abs(w).max() == pytest.approx(0.5, abs=1e-12)


# --------------------------------------------------------------------------- config


def test_min_lookahead_above_max_is_refused_with_the_closest_valid_value():
    cfg = make_config(regulated={"min_lookahead_dist": 1.2})
    with pytest.raises(ConfigError) as e:
        space.expand(cfg)
    assert str(e.value).endswith("regulated.min_lookahead_dist: must be <= regulated."
                                 "max_lookahead_dist = 0.9 (got 1.2; closest valid value 0.9)")
    assert space.expand(make_config(regulated={"min_lookahead_dist": 0.9}))  # equal is fine


@pytest.mark.parametrize("setting,message", [
    ("pure_pursuit.variant=matlb", "pure_pursuit.variant: unknown variant 'matlb' (did you mean "
                                   "matlab?)"),
    ("pure_pursuit.variant=regulatd", "(did you mean regulated?)"),
    ("regulated.min_lookahead_dist=1.2", "regulated.min_lookahead_dist: must be <= regulated."
                                         "max_lookahead_dist = 0.9 (got 1.2; closest valid value "
                                         "0.9)"),
    ("regulated.rotate_to_heading_min_angle=4", "regulated.rotate_to_heading_min_angle: must be "
                                                ">= 0 and <= 3.14159 (got 4.0)"),
    ("regulated.cost_scaling_gain=-1", "regulated.cost_scaling_gain: must be >= 0"),
    ("regulated.allow_reversing=true", "regulated.allow_reversing: cannot be true while "
                                       "regulated.use_rotate_to_heading is true"),
    ("pure_pursuit_matlab.max_omega_radps=0", "pure_pursuit_matlab.max_omega_radps: must be > 0"),
    ("regulated.lookahed_time=1", "(did you mean regulated.lookahead_time?)"),
])
def test_bad_variant_settings_fail_with_one_line(setting, message, tmp_path):
    r = CliRunner().invoke(app, ["run", str(SEED_CONFIG), "--set", setting, "--record", "none",
                                 "--root", str(tmp_path / "exp")])
    assert r.exit_code == 2, r.output
    assert len(r.output.strip().splitlines()) == 1 and message in r.output, r.output
    assert "Traceback" not in r.output and not (tmp_path / "exp").exists()


def test_variant_parameters_stay_out_of_run_ids_at_their_defaults():
    # runs stored before the variants existed keep their ids: every new key is id-optional
    new = [k for k in config.PARAMS if k.startswith(("regulated.", "pure_pursuit_matlab."))]
    # 33 regulated.* (Nav2's parameters modelled, docs/regulated_pure_pursuit.md) + 1 matlab
    assert len(new) == 34 and all(k in params.ID_OPTIONAL for k in new)
    specs, _ = space.expand(config.load(SEED_CONFIG))
    assert any(s.run_id.startswith("cdd7d010") for s in specs)  # README's wp1/open id


def test_variants_agree_between_engines_on_barn_grids():
    # the registry test's random worlds have no occupancy grid: here the regulated collision
    # check and the matlab projection run against BARN grids (goal and path modes); same
    # outcomes, and the first 60 steps within 1e-9 m (test_kernels_grid's BARN tolerance)
    from purevfh.kernels.simulate import simulate_numba
    from purevfh.sim.simulate import simulate_reference

    cfg = make_config(sim={"max_time_s": 6.0},
                      sweep={"scenario.barn_world": [0, 29, 171],
                             "scenario.barn_mode": ["goal", "path"],
                             "pure_pursuit.variant": ["matlab", "regulated"]})
    b = make_batch(space.expand(cfg)[0])
    ref, fast = simulate_reference(b), simulate_numba(b)
    np.testing.assert_array_equal(fast.outcome, ref.outcome)
    for i in range(b.n):
        k = min(60, int(ref.end_step[i])) + 1
        for f in ("x", "y", "theta", "v", "omega", "progress"):
            np.testing.assert_allclose(fast.traj[f][i, :k], ref.traj[f][i, :k], atol=1e-9,
                                       err_msg=f)
