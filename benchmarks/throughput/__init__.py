"""Throughput of the environment and of TabularQ training."""
