"""The SAC baseline on the same task."""
