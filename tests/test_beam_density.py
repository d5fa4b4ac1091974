"""vfh.beam_spacing_weight: a histogram independent of the beam density (issue 14, point 5).

The case: a 4 m path (0, 0) -> (4, 0) past one circle (2, 0, r 0.3) in a 10 x 6 m box. With the
report's count (each return adds 1 to c_ij) the same world reads denser with more beams
(c ~ beams, m ~ c^2): 90 and 180 beams reach the goal, 360 times out, 720 never move (no free
sector at the start). With each return weighted by its beam spacing over the report's 2 deg,
360 and 720 beams reach the goal and steer as 180 beams do."""

from __future__ import annotations

import math

import numpy as np
import pytest

from purevfh.engine.batching import make_batch
from purevfh.kernels.avoid import vfh as kvfh
from purevfh.kernels.pack import _tables, beam_layout
from purevfh.kernels.simulate import simulate_numba
from purevfh.model.interface import GOAL, STUCK, TIMEOUT
from purevfh.sim import simulate as sm
from purevfh.sim.avoid import vfh
from purevfh.sim.sense import lidar
from purevfh.study import config, space


def _specs(beams, on, **extra):
    doc = {"paths": {"p": [[0.0, 0.0], [4.0, 0.0]]},
           "layouts": {"pillar": {"bounds": [-3, -3, 7, 3], "circles": [[2.0, 0.0, 0.3]]}},
           "scenario": {"path": "p", "layout": "pillar"}, "sim": {"max_time_s": 30.0},
           "sensor": {"beams": beams}, "vfh": {"beam_spacing_weight": on, **extra}}
    specs, _ = space.expand(config.parse(doc, "case.toml"))
    return specs


def _decision(beams, on, x):
    """VFH's chosen sector k_c (NaN: no free sector) at (x, 0) heading and aiming along +x."""
    b = make_batch(_specs(beams, on))
    w, ang = b.world, sm.beam_angles(b)
    r = lidar.scan(np.array([x]), np.zeros(1), np.zeros(1), ang, b["sensor.range_max_m"],
                   w.bounds, sm.all_circles(w, 0.0), w.rects, w.walls)
    res = vfh.vfh_step(r, ang, np.zeros(1), range_max_m=b["sensor.range_max_m"], a=b["vfh.a"],
                       d_max_m=b["vfh.d_max_m"], cell_size_m=b["vfh.cell_size_m"], sectors=180,
                       smoothing_window=b["vfh.smoothing_window"],
                       valley_threshold=b["vfh.valley_threshold"],
                       s_max=b["vfh.s_max"],
                       return_weight=vfh.return_weight(b.beams, b["sensor.fov_deg"],
                                                       b["vfh.beam_spacing_weight"]))
    return res.k_c[0]


def test_weights_are_the_beam_spacing_over_two_degrees():
    # 360 deg: spacing 2 pi / B, weight 180 / B; 180 deg with 181 beams: spacing 1 deg -> 1/2
    on = np.array([True])
    assert vfh.return_weight(180, np.array([360.0]), on)[0] == 1.0
    assert vfh.return_weight(720, np.array([360.0]), on)[0] == pytest.approx(0.25, rel=1e-15)
    assert vfh.return_weight(90, np.array([360.0]), on)[0] == pytest.approx(2.0, rel=1e-15)
    assert vfh.return_weight(181, np.array([180.0]), on)[0] == pytest.approx(0.5, rel=1e-15)
    # off, per lane, and with a single beam (no spacing): the report's count
    assert list(vfh.return_weight(720, np.full(2, 360.0), np.array([False, True]))) == [1.0, 0.25]
    assert vfh.return_weight(1, np.array([360.0]), on)[0] == 1.0
    # the kernels read pack.beam_layout's spacing: the same number
    for nb, fov in ((180, 360.0), (720, 360.0), (181, 180.0), (64, 270.0)):
        ang = lidar.beam_angles(nb, math.radians(fov))
        spacing = beam_layout(ang, math.radians(fov))[1]
        assert vfh.beam_spacing_rad(nb, math.radians(fov)) == spacing
        assert kvfh.return_weight(spacing, 1.0) == vfh.return_weight(nb, np.array([fov]), on)[0]


def test_the_default_is_the_reports_count_and_stays_out_of_run_ids():
    assert config.PARAMS["vfh.beam_spacing_weight"].default is False
    off, = _specs(720, False)
    p = {k: v for k, v in off.params.items() if k != "vfh.beam_spacing_weight"}
    assert space.run_id_of(p, off.waypoints, off.layout) == off.run_id  # runs stored before
    on, = _specs(720, True)
    assert on.run_id != off.run_id


def test_decision_changes_from_180_to_720_beams_with_the_count_but_not_with_the_option():
    # the reproduction: 720 beams find no free sector where 180 steer (the circle's side)
    for x in (0.0, 0.5, 1.0):
        assert not math.isnan(_decision(180, False, x)) and math.isnan(_decision(720, False, x))
    # spacing-weighted: at (0.5, 0) both choose sector 28 (16 deg to the right); at the other
    # poses they differ by at most one sector (2 deg: the cells a sparser scan leaves empty)
    assert _decision(720, True, 0.5) == _decision(180, True, 0.5) == 28.0
    for x in (0.0, 1.0):
        assert abs(_decision(720, True, x) - _decision(180, True, x)) <= 1.0
    # at the report's 180 beams the option changes nothing (weight 1)
    assert _decision(180, True, 0.5) == _decision(180, False, 0.5)


def test_run_outcomes_on_the_case():
    """Kernel engine: 180 beams reach the goal either way; 720 beams never move with the count
    (no valley from the start: turning in place, rotating or boundary following, until the
    run ends), reach the goal with the option."""
    out = {}
    for beams in (180, 720):
        for on in (False, True):
            res = simulate_numba(make_batch(_specs(beams, on)))
            out[beams, on] = (int(res.outcome[0]), float(res.traj["x"][0].max()))
    assert out[180, False][0] == out[180, True][0] == out[720, True][0] == GOAL
    assert out[720, False][0] in (STUCK, TIMEOUT) and out[720, False][1] == 0.0  # never moved


@pytest.mark.parametrize("cell", [0.1, 0.001])  # window table; hashed cells (no table)
def test_weighted_histogram_kernel_is_bit_identical_to_the_reference(cell):
    rng = np.random.default_rng(7)
    n, S, nb = 12, 90, 240
    ang = lidar.beam_angles(nb, 2 * math.pi)
    r = rng.uniform(0.5, 7.0, (n, nb))
    r[:, 20:60] = rng.uniform(1.0, 1.05, (n, 1))  # an arc: many beams per cell
    rmax, a, dmax = np.full(n, 6.0), rng.uniform(1, 10, n), np.full(n, 5.0)
    cs = np.full(n, cell)
    wgt = np.where(np.arange(n) % 3 == 0, 1.0, 0.75)  # 0.75 = 240 beams over 360 deg
    ref = vfh.certainty_histogram(r, ang, rmax, a, dmax, cs, S, wgt)
    lane_tab, td, ts, te = _tables(cs, dmax, S)
    out = np.zeros((n, S))
    kvfh.histogram_batch(r, np.cos(ang), np.sin(ang), rmax, a, dmax, cs, S, td, ts, te,
                         lane_tab, 1024, out, wgt)
    np.testing.assert_array_equal(out, ref)
    # weight 1 is the count, bit for bit; 0.75 scales every c^2 term by 0.5625
    plain = vfh.certainty_histogram(r, ang, rmax, a, dmax, cs, S)
    np.testing.assert_array_equal(ref[::3], plain[::3])
    np.testing.assert_allclose(ref[1::3], 0.5625 * plain[1::3], rtol=1e-12)


def test_engines_agree_with_the_option_on():
    specs = _specs(360, True)  # reaches the goal (209 steps)
    b = make_batch(specs)
    ref, fast = sm.simulate_reference(b), simulate_numba(b)
    np.testing.assert_array_equal(fast.outcome, ref.outcome)
    np.testing.assert_array_equal(fast.end_step, ref.end_step)
    for f in ("x", "y", "theta", "steer"):
        np.testing.assert_allclose(fast.traj[f], ref.traj[f], rtol=0, atol=1e-10,
                                   equal_nan=True, err_msg=f)
