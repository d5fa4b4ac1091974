"""The avoidance stage (purevfh.sim.avoid.avoidance) for one lane, by its ``vfh.variant``.

:func:`avoid` is the stage's dispatch, the time loop's one call per step: one branch per
variant (the reference's table, purevfh.sim.avoid.avoidance.VARIANTS), each computing what the
loop needs of the stage (steering direction, density straight ahead, valley bounds) and, when
the step is captured, the histogram a recording shows. :func:`lane_buffers` allocates a lane's
variant buffers and state once per lane (the dispatch cannot allocate: common.stage).
"""

from __future__ import annotations

import math

import numpy as np

from purevfh.kernels.capture import capture_hist
from purevfh.kernels.common import jit, stage
from purevfh.kernels.layout import P, V

from .vfh import (
    certainty_histogram,
    density_ahead,
    free_from_sums,
    histogram_grid,
    pad_circular,
    select_steering_free,
    window_sums,
    wrap_pad,
)
from .vfh_plus import sector_of as plus_sector_of
from .vfh_plus import vfh_plus_params


@jit
def lane_buffers(p, S):
    """A lane's avoidance buffers at its start, sized for its variant, as one tuple (the loop
    passes it to :func:`avoid` unopened): ``vfh_plus``: its density h (S,), blocked sectors
    (S,) (the binary histogram it keeps between steps, all free), masked free sectors (S,) and
    its previous direction (1,) (0). The report's VFH works in the loop's scratch
    (simulate.LoopScratch) and its previous direction is the loop's, so its buffers are
    empty."""
    n = S if p[P.vfh_variant] == V.vfh_variant.vfh_plus else 0
    return np.zeros(n), np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_), np.zeros(1)


@stage
def avoid(ranges, nb, beam_angles, beam_cos, beam_sin, aim, prev_rel, S, p, bufs, stamp,
          extent, stride, td_flat, win, cell, tl, h, wgt, no_table, hp, smoothing_window, pa, pb,
          acc, free, k0, cap_hist, row):
    """The lane's avoidance at one step: (steering direction [rad] (NaN: none), density
    straight ahead, valley bounds (-1: none), the next histogram stamp). Inputs: the scan
    (``ranges``, ``nb`` beams; beam angles and unit vectors), the direction to aim at and the
    previous steering direction [rad, robot frame], S sectors, the lane's parameter row ``p``
    and its :func:`lane_buffers`; the report's VFH's per-lane constants and the loop's scratch
    (``stamp`` .. ``k0``, see run_lane; ``no_table`` the cell tables and hash of
    certainty_histogram, for lanes without a window table); the capture's histogram rows and
    this step's row (-1: not captured)."""
    variant = p[P.vfh_variant]
    if variant == V.vfh_variant.report:  # kernels.avoid.vfh
        stamp += 1
        range_max_m, a = p[P.sensor_range_max_m], p[P.vfh_a]
        d_max_m, cell_size_m = p[P.vfh_d_max_m], p[P.vfh_cell_size_m]
        valley_threshold = p[P.vfh_valley_threshold]
        if extent >= 0:  # the histogram on the window table
            ncell = histogram_grid(ranges, beam_cos, beam_sin, range_max_m, a, d_max_m,
                                   cell_size_m, extent, stride, td_flat, win, cell, tl, h, wgt)
        else:  # cells too fine or beams too many for a window table
            tab_d, tab_sec, hkey, hstamp, hslot, slot_cnt, slot_sec, slot_d = no_table
            ncell = certainty_histogram(ranges, beam_cos, beam_sin, range_max_m, a, d_max_m,
                                        cell_size_m, S, tab_d, tab_sec, extent, stamp, hkey,
                                        hstamp, hslot, slot_cnt, slot_sec, slot_d, h, wgt)
        if ncell == 0:  # the free sectors: h~ < valley_threshold (an empty histogram has h~ = 0)
            fz = 0.0 < valley_threshold
            for q in range(S):
                free[q] = fz
        else:
            if smoothing_window <= S:  # h is the middle of hp: complete the padding in place
                wrap_pad(hp, S, smoothing_window)
            else:
                pad_circular(h, smoothing_window, hp)
            window_sums(hp, S, smoothing_window, pa, pb, acc)
            free_from_sums(acc, S, smoothing_window, valley_threshold, free)
        steer, valley_lo, valley_hi, _ = select_steering_free(
            free, S, aim, p[P.vfh_s_max], prev_rel, p[P.vfh_prev_direction_weight])
        if row >= 0:  # the smoothed histogram: the window sums / (2 smoothing_window + 1)
            capture_hist(cap_hist, row, acc, S, float(2 * smoothing_window + 1), 0, ncell == 0)
        return steer, density_ahead(acc, k0, smoothing_window, ncell), valley_lo, valley_hi, stamp
    if variant == V.vfh_variant.vfh_plus:  # kernels.avoid.vfh_plus
        vp_h, vp_blocked, vp_free, state = bufs
        steer = vfh_plus_params(ranges, beam_angles, beam_cos, beam_sin, nb, aim, state[0], S,
                                p, vp_h, vp_blocked, vp_free)
        state[0] = 0.0 if math.isnan(steer) else steer  # MATLAB's previous direction
        if row >= 0:  # its polar density in the report's sector order, no valley
            capture_hist(cap_hist, row, vp_h, S, 1.0, S // 4, False)
        return steer, vp_h[plus_sector_of(0.0, S)], -1, -1, stamp
    raise ValueError("unknown vfh.variant code")
