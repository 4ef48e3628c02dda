"""``DiscretizeObservation``: a gymnasium wrapper that turns a Box observation into a cell index.

It uses the same :class:`~sb3_tabq.discretize.BoxDiscretizer` as ``TabularQ``, so a table
learned on the wrapped env and one learned by ``TabularQ`` on the raw env index cells alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_tabq.discretize import BoxDiscretizer


class DiscretizeObservation(gym.ObservationWrapper):
    """Replace a 1-D ``Box`` observation with its flat cell index (``Discrete(n_cells)``).

    :param env: env with a 1-D Box observation space
    :param edges_or_discretizer: bin edges per dimension, a ``BoxDiscretizer``, or ``None``
        for ``n_bins`` uniform bins between the (finite) observation bounds
    :param n_bins: bins per dimension when no edges are given
    """

    def __init__(
        self,
        env: gym.Env,
        edges_or_discretizer: Sequence[Any] | BoxDiscretizer | None = None,
        n_bins: int | Sequence[int] = 10,
    ) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(
                f"DiscretizeObservation needs a 1-D Box observation space, got {space}"
            )
        if isinstance(edges_or_discretizer, BoxDiscretizer):
            self.discretizer = edges_or_discretizer
        elif edges_or_discretizer is None:
            self.discretizer = BoxDiscretizer.uniform(space.low, space.high, n_bins)
        else:
            self.discretizer = BoxDiscretizer(edges_or_discretizer)
        if self.discretizer.obs_dim != space.shape[0]:
            raise ValueError(
                f"edges for {self.discretizer.obs_dim} dims, observation has {space.shape[0]}"
            )
        self.observation_space = spaces.Discrete(self.discretizer.n_cells)

    def observation(self, observation: np.ndarray) -> int:
        """:param observation: a Box observation
        :return: its flat cell index"""
        if not np.all(np.isfinite(observation)):
            raise ValueError(f"non-finite observation {observation}")
        return int(self.discretizer.index(observation)[0])
