"""Benchmarks: one folder per study, shared helpers in :mod:`benchmarks.common`."""
