"""The experiment store: files, locks, atomic writes, parts, integrity checks, provenance."""
