"""Rerun recordings: run, batch and overview files, their chunks, blueprint and viewer."""
