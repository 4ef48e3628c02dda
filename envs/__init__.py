"""Chaka-50 pitch-attitude environment (built in issue 2)."""
