"""Running the model: batching runs, choosing an engine, metrics of a batch."""
