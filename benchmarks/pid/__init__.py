"""Tuning of the PID baseline."""
