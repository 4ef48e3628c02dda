"""Trim and longitudinal modes against the paper's."""
