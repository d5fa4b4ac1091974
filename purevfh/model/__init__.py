"""The model: parameter schema, algorithm registry, run specs and ids, what every engine returns."""
