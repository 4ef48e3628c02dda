"""Tracking quality against training cost, from the other studies' results."""
