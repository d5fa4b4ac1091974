"""Recordings of predictive avoidance (issue 27): the tracker's tracks and the prediction's
swept discs per step (recording.run.track_chunks), read back from the .rrd file."""

from __future__ import annotations

import numpy as np

from purevfh.engine.batching import make_batch
from purevfh.engine.dispatch import simulate
from purevfh.recording import run as recording
from purevfh.sim.simulate import beam_angles
from purevfh.sim.world import make_worlds, mover_circles
from purevfh.study.config import parse
from purevfh.study.space import expand

from .conftest import config_toml

#: One mover of the tracker's assumed radius (track.radius_m = 0.3) crossing the path
#: (1, 2) -> (9, 2) at x = 5, from (5, 5) down to (5, -1) at 0.3 m/s; 6 s of a 10 Hz run.
CROSSER = {"bounds": [-6, -4, 16, 8], "movers": [
    {"kind": "patrol", "radius": 0.3, "a": [5.0, 5.0], "b": [5.0, -1.0], "speed_mps": 0.3}]}


def _record(tmp_path, prediction: str):
    cfg = config_toml(layouts={"box": CROSSER}, sim={"dt_s": 0.1, "max_time_s": 6.0},
                      sensor={"beams": 90, "range_max_m": 8.0}, vfh={"prediction": prediction})
    specs, _ = expand(parse(cfg.doc, "test.toml"))
    batch = make_batch(specs)
    res = simulate(batch, capture=True)
    path = recording.record_run(specs[0], res, 0, tmp_path / "r.rrd", beam_angles(batch)).path
    return specs[0], res, recording.read_recording(path)


def test_swept_recording_shows_the_crossing_movers_track(tmp_path):
    spec, res, rec = _record(tmp_path, "swept")
    pos = rec["temporal"]["/world/tracks"]["Points2D:positions"]
    labels = rec["temporal"]["/world/tracks"]["Points2D:labels"]
    n = int(res.end_step[0]) + 1
    world = make_worlds([spec.layout])
    # from step 20 (2 s: the filter's transient, alpha 0.3, has decayed) the one track sits
    # within 0.1 m of the true centre (the centroid's pi r / 4 outward shift is exact for a
    # circle of the assumed radius; 0.1 m covers the 4 deg beam spacing at ~4 m; 0.066 m
    # measured) and keeps its id (the box's walls within the 8 m range give tracks of their
    # own, which stay still)
    ids = set()
    for k in range(20, n):
        got = np.array(pos[k], dtype=np.float64).reshape(-1, 2) * [1.0, -1.0]  # view y negated
        true = mover_circles(world, 0.1 * k)[0, 0]
        d = np.hypot(got[:, 0] - true[0], got[:, 1] - true[1])
        j = int(np.argmin(d))
        assert d[j] < 0.1, (k, got[j], true)
        ids.add(labels[k][j])
    assert len(ids) == 1 and not ids.pop().endswith("?")  # one id, confirmed
    # the velocity arrows: about the mover's (0, -0.3) m/s, y negated in the view
    vel = rec["temporal"]["/world/tracks/velocity"]["Arrows2D:vectors"]
    v = np.array(vel[n - 1], dtype=np.float64).reshape(-1, 2)
    assert np.min(np.hypot(v[:, 0], v[:, 1] - 0.3)) < 0.1, v
    assert "/world/prediction" in rec["temporal"]


def test_recording_without_prediction_has_no_track_entities(tmp_path):
    _, res, rec = _record(tmp_path, "none")
    assert res.capture["tracks"].shape[2] == 0
    assert not any(e.startswith(("/world/tracks", "/world/prediction")) for e in rec["temporal"])
