"""Tabular Q-learning with fuzzy action assignment (FAA) for Stable-Baselines3."""

#: the release (the one home of the version: pyproject.toml reads it; docs/changelog.md)
__version__ = "0.1.0"

from sb3_tabq.discretize import ActionGrid, BoxDiscretizer
from sb3_tabq.policies import FAAConfig, FAAPolicy, TabularQPolicy
from sb3_tabq.tabular_q import TabularQ
from sb3_tabq.wrappers import DiscretizeObservation

__all__ = [
    "ActionGrid",
    "BoxDiscretizer",
    "DiscretizeObservation",
    "FAAConfig",
    "FAAPolicy",
    "TabularQ",
    "TabularQPolicy",
]
