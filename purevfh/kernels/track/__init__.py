"""Mover tracking and predictive avoidance (purevfh.sim.track) for one lane: :mod:`.tracker`
and the stage's dispatch :mod:`.prediction`."""
