"""Fixtures of the tests and benchmarks, outside the runtime package: the detector's recorded bench sessions,
scoring against ground truth, shapes of known geometry, where the shared/ folder is.

Tests import them as `support.x` (pytest puts tests/ on the import path); benchmarks put tests/ there first.
"""
