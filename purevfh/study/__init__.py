"""Studies: config files, sweep spaces, plans, executors, sweeps, benchmarks."""
