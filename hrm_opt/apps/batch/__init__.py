"""Batch runs: cross products of problems, methods, seeds and options, one process per run,
durable SQLite results, reports."""
