"""Trajectory overlays of generated layouts on a real (small) sweep: each run is drawn over its
own world, and the stored trajectory columns carry their units."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.patches import Circle
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.engine.runner import TRAJ_COLUMNS
from purevfh.report import plots
from purevfh.report.build import build_report
from purevfh.store.experiment import Experiment

# Seeded forests of circles: each seed draws other obstacles. The two lookaheads are chosen so
# that the best configuration's drawn run (its lowest seed, 0) and the worst configuration's
# worst run (seed 2) live in different worlds.
GEN = """
[experiment]
name = "gen"
[sim]
max_time_s = 40.0
[paths]
long = [[1, 5], [15, 5]]
[layouts.forest]
bounds = [-1, 0, 17, 10]
[layouts.forest.generate]
kind = "circles"
count = 14
radius_m = [0.3, 0.6]
region = [3, 2, 13, 8]
clearance_m = 1.0
[scenario]
path = "long"
layout = "forest"
[sweep]
"pure_pursuit.lookahead_m" = [0.75, 1.5]
seeds = 3
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("gen")
    cfg = root / "gen.toml"
    cfg.write_text(GEN)
    r = CliRunner().invoke(app, ["sweep", str(cfg), "--root", str(root / "exp"), "--workers",
                                 "1", "--trajectories", "all", "--record", "none"])
    assert r.exit_code == 0, r.output
    return root


def test_trajectory_parquet_columns_carry_units(swept):
    tr = pd.read_parquet(Experiment("gen", swept / "exp").trajectories_dir)
    assert list(tr.columns) == ["run_id", "step", "t_s", "x_m", "y_m", "theta_rad", "v_mps",
                                "omega_radps", "cte_m", "steer_rad", "target_rad",
                                "clearance_m", "progress_m", "recovering", "heading_error_rad",
                                "est_err_xy_m", "est_err_heading_rad"]
    assert list(tr.columns[2:]) == list(TRAJ_COLUMNS)
    # units check on the data: the time step is the config's default dt (0.05 s), positions
    # stay within the layout's bounds [m], and the distance to the path is never negative.
    one = tr[tr["run_id"] == tr["run_id"].iloc[0]].sort_values("step")
    assert np.diff(one["t_s"].to_numpy()) == pytest.approx(0.05)
    assert tr["x_m"].between(-1, 17).all() and tr["y_m"].between(0, 10).all()
    assert (tr["cte_m"] >= 0).all()


def _circles(ax) -> list[tuple[float, float, float]]:
    return [(p.center[0], p.center[1], p.radius) for p in ax.patches
            if isinstance(p, Circle) and p.get_gid() == "obstacle"]


def _trajectories(ax) -> dict[str, np.ndarray]:
    return {ln.get_gid().split(":", 1)[1]: np.column_stack(ln.get_data()).astype(float)
            for ln in ax.lines if (ln.get_gid() or "").startswith("trajectory:")}


def _inside(xy: np.ndarray, circles) -> int:
    """Trajectory points strictly inside any of the circles."""
    return sum(int((np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) < r).sum()) for cx, cy, r in circles)


def test_each_overlay_run_is_drawn_over_its_own_world(swept, tmp_path, monkeypatch):
    figures = {}
    real = plots.png_bytes

    def keep(fig):
        figures[fig.get_suptitle()] = fig
        return real(fig)

    monkeypatch.setattr(plots, "png_bytes", keep)
    build_report(["gen"], swept / "exp", tmp_path / "rep")
    (fig,) = [f for t, f in figures.items() if t.startswith("Trajectories in layout 'forest'")]
    panels = [ax for ax in fig.axes if ax.get_visible() and _trajectories(ax)]
    drawn = {rid: (ax, xy) for ax in panels for rid, xy in _trajectories(ax).items()}
    table = pd.read_csv(tmp_path / "rep" / "tables" / "trajectories_forest.csv")
    assert set(drawn) == set(table["run_id"])  # the best and the worst run, each drawn once
    # The premise: the two runs have different worlds (two seeds) and so two panels.
    assert len(set(table["seed"])) == 2 and len(panels) == 2
    # No drawn trajectory point lies inside a drawn obstacle of its own panel (the robot's
    # centre stays at least its radius away from every obstacle, even when it collides) ...
    for rid, (ax, xy) in drawn.items():
        assert len(xy) > 10 and _circles(ax)
        assert _inside(xy, _circles(ax)) == 0, rid
    # ... while over the other run's obstacles one of them would appear to drive through
    # some: drawing both over one world (the old overlay) fails the check above.
    crossings = [_inside(xy, _circles(other)) for rid, (ax, xy) in drawn.items()
                 for other in panels if other is not ax]
    assert max(crossings) > 0
    # the panels say whose world they show
    assert all("world of" in ax.get_title() for ax in panels)
