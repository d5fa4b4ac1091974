"""The experiment store: files, locks, atomic writes and temporaries (atomic), parts (parts),
recording files as the store sees them (recordings), integrity checks (check), provenance."""
