"""Issue 26, "what the tool says and what it does differ" (cases 1-3): a sweep runs what its
header and manifest say, or is refused in one line naming the key; legal but almost surely
mistaken configs get one warning line; and the report does not count runs that are identical
in everything but their seed as independent samples.

Each case is reproduced through the CLI (``purevfh sweep``, CliRunner) and the library
(:func:`purevfh.study.space.expand`), with the exact message asserted. ``B`` and ``Z`` are the
issue's configs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from purevfh.cli.app import app
from purevfh.model.errors import ConfigError
from purevfh.report import aggregate as ag
from purevfh.store.experiment import Experiment
from purevfh.study import config, space

from .conftest import assert_one_line_error, config_toml

runner = CliRunner()

#: The issue's B.toml: a 4 m path (1, 1) -> (5, 1) in an open 10 x 5 m box, lookahead {0.5, 1}.
B = {
    "sim": {"max_time_s": 5.0},
    "paths": {"wp": [[1, 1], [5, 1]]},
    "layouts": {"open": {"bounds": [0, 0, 10, 5]}},
    "scenario": {"path": "wp", "layout": "open"},
    "sweep": {"pure_pursuit.lookahead_m": [0.5, 1.0]},
}
#: Z.toml's zip group (sectors and s_max vary together).
ZIP = {"zip": [{"vfh.sectors": [90, 180], "vfh.s_max": [5, 10]}]}


def _sweep(cfg_path, root, *args):
    return runner.invoke(app, ["sweep", str(cfg_path), "--root", str(root), *args])


def _expand(cf, overrides=()):
    return space.expand(config.parse(cf.doc, str(cf.path)), space.parse_overrides(list(overrides)))


def _refused(cf, root, message, *args):
    """``sweep`` and ``sweep --dry-run`` of ``cf`` both exit 2 with exactly ``error:
    message``, write nothing; the library raises the same line."""
    for extra in ([], ["--dry-run"]):
        r = _sweep(cf.path, root, *args, *extra)
        assert_one_line_error(r)
        assert r.output.strip() == f"error: {message}", r.output
    assert not any(root.glob("*/metrics")), "nothing may be written"
    with pytest.raises(ConfigError) as e:
        _expand(cf, [a for a in args if a != "--set"])
    assert str(e.value) == message


# ------------------------------------------------------------------ case 1: --set of a zip key


def test_set_of_a_zipped_key_is_refused(tmp_path):
    """Was: the header and manifest.json listed ``vfh.sectors: [36, 72, 144]`` while the runs
    used the zip's 90 and 180. Refused: a new list for one key of the group cannot keep the
    group's pairs (3 sector counts for 2 s_max values), and which pairing was meant is the
    user's to say in the config."""
    z = config_toml(tmp_path, "z", base=B, sweep=ZIP)
    msg = (f"--set vfh.sectors: vfh.sectors varies together with vfh.s_max in {z.path}: "
           "sweep.zip[0]; change the zip group in the config (an override cannot keep its "
           "pairs)")
    _refused(z, tmp_path, msg, "--set", "vfh.sectors=36,72,144")
    # a single value would silently collapse the group's sector column the same way
    _refused(z, tmp_path, msg, "--set", "vfh.sectors=90")


def test_set_of_an_unzipped_key_still_replaces_or_fixes_it(tmp_path):
    """The documented overrides stay: a list replaces an axis, a value fixes it."""
    z = config_toml(tmp_path, "z", base=B, sweep=ZIP)
    specs, grid = _expand(z, ["pure_pursuit.lookahead_m=0.25,0.5,2"])
    assert grid.axes["pure_pursuit.lookahead_m"] == [0.25, 0.5, 2.0]
    assert len(specs) == 6  # 3 lookaheads x the zip's 2 (sectors, s_max) pairs
    specs, grid = _expand(z, ["pure_pursuit.lookahead_m=2"])
    assert "pure_pursuit.lookahead_m" not in grid.axes and len(specs) == 2


# ------------------------------------------------------------ case 2: an axis and a zip key


def test_key_both_axis_and_zipped_is_refused(tmp_path):
    """Was: both printed, 2 runs made, the axis values 0.25 and 2.0 vanished (the zip's point
    overwrote them)."""
    both = config_toml(tmp_path, "both", base=B, sweep={
        "pure_pursuit.lookahead_m": [0.25, 2.0],
        "zip": [{"pure_pursuit.lookahead_m": [0.5, 1.0], "vfh.sectors": [90, 180]}]})
    _refused(both, tmp_path, f"{both.path}: sweep.pure_pursuit.lookahead_m: "
             "pure_pursuit.lookahead_m is both a [sweep] axis and in sweep.zip[0]; give it in "
             "one place")


def test_key_in_two_zip_groups_and_seeds_twice_are_refused(tmp_path):
    two = config_toml(tmp_path, "two", base=B, sweep={"zip": [
        {"vfh.sectors": [90, 180], "vfh.s_max": [5, 10]},
        {"vfh.sectors": [36, 72], "vfh.a": [5.0, 6.0]}]})
    _refused(two, tmp_path, f"{two.path}: sweep.zip[1].vfh.sectors: vfh.sectors is in "
             "sweep.zip[0] too; give it in one zip group")
    seeds = config_toml(tmp_path, "seeds", base=B, sweep={"scenario.seed": [5, 6], "seeds": 3})
    _refused(seeds, tmp_path, f"{seeds.path}: sweep.seeds: scenario.seed is also a sweep axis "
             "(sweep.seeds repeats every point with its seeds); give the seeds in one place")


def test_set_of_the_seed_replaces_the_configs_seeds(tmp_path):
    """``--set scenario.seed=5`` fixed every run's seed while the header still listed seeds
    0..2 (the runs collapsed to one); now it replaces ``seeds`` as a value replaces an axis."""
    cf = config_toml(tmp_path, "s", base=B, sweep={"seeds": 3},
                     sensor={"noise_std_m": 0.02})
    specs, grid = _expand(cf, ["scenario.seed=5"])
    assert grid.seeds is None and "scenario.seed" not in grid.describe()
    assert sorted({s.params["scenario.seed"] for s in specs}) == [5]
    specs, grid = _expand(cf, ["scenario.seed=7,8"])
    assert grid.seeds is None and grid.axes["scenario.seed"] == [7, 8] and len(specs) == 4


# ---------------------------------------------- case 3: the impossible is refused in one line


@pytest.mark.parametrize("sections,message", [
    # smoothing over 2 x 1000 + 1 = 2001 sectors of an 8-sector histogram: the window wraps
    # the circle 250 times, every sector gets the same mean
    ({"vfh": {"sectors": 8, "smoothing_window": 1000, "s_max": 3600}},
     "vfh.smoothing_window: a window of 2 x 1000 + 1 = 2001 sectors is wider than the "
     "histogram (vfh.sectors = 8); at most 3"),
    # s_max beyond the sector count: no valley (at most 8 sectors) can ever be wide
    ({"vfh": {"sectors": 8, "smoothing_window": 3, "s_max": 3600}},
     "vfh.s_max: 3600 sectors is more than the histogram has (vfh.sectors = 8), so no valley "
     "could ever be wide; at most 8"),
    ({"sim": {"dt_s": 0.5, "max_time_s": 0.01}},
     "sim.dt_s: a step of 0.5 s is longer than the whole run (sim.max_time_s = 0.01 s); "
     "need sim.dt_s <= sim.max_time_s"),
])
def test_impossible_values_are_refused(tmp_path, sections, message):
    """Was: accepted without a word (the robot never moved; a run of one 0.5 s step)."""
    cf = config_toml(tmp_path, "c", base=B, **sections)
    _refused(cf, tmp_path, f"{cf.path}: {message}")


def test_vfh_plus_ignores_the_report_vfh_smoothing(tmp_path):
    """VFH+ reads neither vfh.smoothing_window nor vfh.s_max: no refusal for it."""
    cf = config_toml(tmp_path, "c", base=B, vfh={"sectors": 8, "smoothing_window": 1000,
                                                 "s_max": 3600, "variant": "vfh_plus"})
    assert len(_expand(cf)[0]) == 2


def test_zero_length_wall_is_refused(tmp_path):
    cf = config_toml(tmp_path, "w", base=B, layouts={
        "open": {"bounds": [0, 0, 10, 5], "walls": [[3, 3, 3, 3]]}})
    _refused(cf, tmp_path, f"{cf.path}: layouts.open.walls[0]: the wall has zero length (both "
             "ends at (3, 3)); give two distinct ends")


def test_layout_count_without_a_generator_is_refused(tmp_path):
    """Was: identical runs with different ids (layout.count enters the id, nothing else)."""
    cf = config_toml(tmp_path, "n", base=B, sweep={"layout.count": [0, 5]})
    _refused(cf, tmp_path, f"{cf.path}: layout.count: layout 'open' has no circles generator "
             "(layouts.open.generate), so layout.count = 0 would change nothing but the run id")


def test_layout_count_on_a_u_trap_is_refused(tmp_path):
    cf = config_toml(tmp_path, "u", base=B, layouts={"open": {
        "bounds": [0, -3, 12, 5], "generate": {"kind": "utrap"}}},
        paths={"wp": [[0.5, 1], [8, 1]]}, sweep={"layout.count": [3]})
    _refused(cf, tmp_path, f"{cf.path}: layout.count: layout 'open' has no circles generator "
             "(it generates a U trap), so layout.count = 3 would change nothing but the run id")


def test_repeated_set_of_one_key_is_refused(tmp_path):
    """Was: the last --set won silently."""
    b = config_toml(tmp_path, "b", base=B)
    msg = ("--set vfh.sectors: given twice (36,72 and 90,180); give each key once (a,b,c "
           "makes an axis)")
    for extra in ([], ["--dry-run"]):
        r = _sweep(b.path, tmp_path, "--set", "vfh.sectors=36,72", "--set", "vfh.sectors=90,180",
                   *extra)
        assert_one_line_error(r)
        assert r.output.strip() == f"error: {msg}"
    with pytest.raises(ConfigError) as e:
        space.parse_overrides(["vfh.sectors=36,72", " vfh.sectors =90,180"])
    assert str(e.value) == msg


# ------------------------------------------- case 3: the legal but suspicious get a warning


def test_standing_patrol_is_a_warning(tmp_path):
    """A patrol mover with a == b is legal (it stands at a, like a circle) but almost surely a
    mistake: one warning line, said once for all the runs, and the sweep goes on."""
    cf = config_toml(tmp_path, "p", base=B, layouts={"open": {
        "bounds": [0, 0, 10, 5], "movers": [{"kind": "patrol", "radius": 0.3, "a": [3, 4],
                                             "b": [3, 4], "speed_mps": 0.5}]}})
    line = (f"{cf.path}: layouts.open.movers[0]: patrol a = b = (3, 4), so the mover stands "
            "still there (a circle of radius 0.3 m); give b another point to make it move")
    specs, _ = _expand(cf)
    assert space.run_notes(specs) == [f"{line} (2 runs)"]
    r = _sweep(cf.path, tmp_path, "--dry-run")
    assert r.exit_code == 0, r.output
    assert [x for x in r.output.splitlines() if x.startswith("warning:")] == [
        f"warning: {line} (2 runs)"]


SEEDS_NOTE = ("sweep.seeds: nothing in these runs is random (sensor.noise_std_m, "
              "sensor.dropout_prob, localization.pose_noise_* and layout.jitter_m are 0 and no "
              "layout generator), so runs "
              "that differ only in scenario.seed are identical; the report counts them as one "
              "sample")


def test_seeds_with_nothing_random_warn_and_count_once_in_the_report(tmp_path):
    """``seeds = 3`` on a noiseless run in a fixed world: 3 identical runs. Was: no word, and
    the report's intervals counted them as 3 independent samples. Now a warning, and the
    report's summary counts one sample (a Wilson interval of 1 of 1, not 3 of 3)."""
    cf = config_toml(tmp_path, "s3", base=B, sweep={"pure_pursuit.lookahead_m": [1.0],
                                                    "seeds": 3})
    specs, _ = _expand(cf)
    assert len(specs) == 3 and len({s.run_id for s in specs}) == 3  # the seed is in the id
    assert space.run_notes(specs) == [f"{cf.path}: {SEEDS_NOTE} (3 runs)"]
    r = _sweep(cf.path, tmp_path, "--workers", "1", "--record", "none")
    assert r.exit_code == 0, r.output
    assert f"warning: {cf.path}: {SEEDS_NOTE} (3 runs)" in r.output
    df = Experiment("s3", tmp_path).read_metrics()
    assert len(df) == 3 and df["cte_rms_m"].nunique() == 1  # identical but for the seed
    s = ag.summarize(df, [], ["cte_rms_m"]).iloc[0]
    goal = bool(df["success"].iloc[0])
    assert (s["n_runs"], s["n_completed"], s["n_identical"]) == (1, 1, 2)
    assert (s["success_ci_lo"], s["success_ci_hi"]) == ag.wilson_interval(int(goal), 1)
    assert s["cte_rms_m_n"] == 1 and math.isnan(s["cte_rms_m_ci_lo"])  # one value: no interval


def test_seeds_that_drive_something_give_no_warning(tmp_path):
    """Sensor noise, dropout, jitter or a generator: the seed changes the run, so no note (and
    the report keeps every run)."""
    box = {"bounds": [0, 0, 10, 5], "circles": [[3, 3.5, 0.3]]}
    gen = {"bounds": [0, 0, 10, 5], "generate": {"kind": "circles", "count": 3,
                                                 "region": [2, 2.5, 8, 4.5]}}
    for sections in ({"sensor": {"noise_std_m": 0.01}}, {"sensor": {"dropout_prob": 0.1}},
                     {"layout": {"jitter_m": 0.2}, "layouts": {"open": box}},
                     {"layouts": {"open": gen}}):
        cf = config_toml(tmp_path, "d", base=B, sweep={"seeds": 2}, **sections)
        assert space.run_notes(_expand(cf)[0]) == [], sections
    # a U trap of fixed size and place repeats one world, but it is a generator: the rule
    # (the report's too) treats every generator as random, and says nothing
    trap = {"bounds": [0, -3, 12, 5], "generate": {"kind": "utrap"}}
    cf = config_toml(tmp_path, "u", base=B, sweep={"seeds": 2}, layouts={"open": trap},
                     paths={"wp": [[0.5, 1], [8, 1]]})
    assert space.run_notes(_expand(cf)[0]) == []


def _runs(n_seeds: int, noise: float, cte) -> pd.DataFrame:
    """Metric rows of one configuration over ``n_seeds`` seeds as the store holds them."""
    return pd.DataFrame({
        "run_id": [f"r{i}" for i in range(n_seeds)], "label": "wp/open",
        "pure_pursuit.lookahead_m": 1.0, "sensor.noise_std_m": noise,
        "sensor.dropout_prob": 0.0, "layout.jitter_m": 0.0, "layout_obtained_count": pd.NA,
        "scenario.name": "", "scenario.path": "wp", "scenario.layout": "open",
        "scenario.seed": range(n_seeds), "seed": range(n_seeds), "scenario.barn_world": -1,
        "status": "ok", "outcome": "goal", "success": True, "cte_rms_m": cte,
        "wall_time_s": np.linspace(0.1, 0.2, n_seeds)})


def test_report_folds_identical_runs_only():
    """Oracle: identical rows (all but seed, id and wall time) of a noiseless configuration are
    one sample; with noise the same values are kept as independent draws (they happen to
    agree); a run with a generated layout (layout_obtained_count) is never folded."""
    same = _runs(4, 0.0, 0.3)
    s = ag.summarize(same, [], ["cte_rms_m"]).iloc[0]
    assert (s["n_runs"], s["n_success"], s["n_identical"], s["cte_rms_m_n"]) == (1, 1, 3, 1)
    assert (s["success_ci_lo"], s["success_ci_hi"]) == ag.wilson_interval(1, 1)
    noisy = _runs(4, 0.02, 0.3)
    s = ag.summarize(noisy, [], ["cte_rms_m"]).iloc[0]
    assert (s["n_runs"], s["n_identical"], s["cte_rms_m_n"]) == (4, 0, 4)
    generated = same.assign(layout_obtained_count=5)
    assert ag.summarize(generated, [], []).iloc[0]["n_runs"] == 4
    # different results (a U trap drawn per seed, which no column shows) are not identical
    trap = same.assign(cte_rms_m=[0.3, 0.31, 0.32, 0.33])
    assert ag.summarize(trap, [], ["cte_rms_m"]).iloc[0]["cte_rms_m_n"] == 4
    # grouped by the seed, each group keeps its own run
    assert list(ag.summarize(same, ["scenario.seed"], [])["n_runs"]) == [1, 1, 1, 1]


def test_compare_counts_identical_pairs_once():
    """Two noiseless experiments over 4 seeds each: the 4 pairs are one repeated pair, so
    the comparison has 1 pair, not 4 (a single pair gives the independent comparison's NaN
    interval rather than a paired one of zero width over 4 'independent' pairs)."""
    a = _runs(4, 0.0, 0.3)
    b = _runs(4, 0.0, 0.5).assign(**{"pure_pursuit.lookahead_m": 1.5})
    c = ag.compare({"a": a, "b": b}, [], ["cte_rms_m"]).set_index("metric")
    assert c.loc["cte_rms_m", "n_baseline"] == 1 and c.loc["cte_rms_m", "n_other"] == 1
    assert not c.loc["cte_rms_m", "paired"]
    assert c.loc["cte_rms_m", "difference"] == pytest.approx(0.2)
    assert math.isnan(c.loc["cte_rms_m", "diff_ci_lo"])
    # a noisy other keeps its 4 seeds, paired with the baseline's one repeated run
    n = _runs(4, 0.02, [0.5, 0.52, 0.54, 0.56]).assign(**{"pure_pursuit.lookahead_m": 1.5})
    c = ag.compare({"a": a, "n": n}, [], ["cte_rms_m"]).set_index("metric")
    assert bool(c.loc["cte_rms_m", "paired"]) and c.loc["cte_rms_m", "n_pairs"] == 4
    assert c.loc["cte_rms_m", "difference"] == pytest.approx(0.23)
