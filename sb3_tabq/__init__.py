"""Tabular Q-learning for Stable-Baselines3 (built in issue 3)."""
