"""Mover tracking and predictive avoidance (``vfh.prediction``, ``track.*``; docs/tracking.md):
:mod:`.tracker` follows movers through the scans, :mod:`.prediction` is the stage's table of
variants and its dispatch (what VFH sees of where movers will be)."""
