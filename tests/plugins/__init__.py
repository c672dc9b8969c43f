"""Method plugins used by the tests (importable as ``tests.plugins.<name>``)."""
