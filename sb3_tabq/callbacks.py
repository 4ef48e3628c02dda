"""TensorBoard heatmaps of the greedy-policy and value tables of a ``TabularQ`` model."""

from __future__ import annotations

import warnings

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image

_NOT_TEXT = ("stdout", "log", "json", "csv")


def policy_and_value_grids(model) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """Greedy action value and ``max_a Q`` per cell, shaped like the observation grid.

    :param model: a ``TabularQ`` model
    :return: ``(policy, value)`` arrays of shape ``indexer.shape``; the policy is the first
        component of the greedy grid level (Box actions) or the action index (Discrete)
    """
    pol = model.policy
    shape = pol.indexer.shape
    return pol.greedy_action_values()[:, 0].reshape(shape), pol.value_table()


def heatmap_image(grid: np.ndarray, title: str) -> np.ndarray:
    """Render a 1-D or 2-D grid as an ``(H, W, 3)`` uint8 heatmap.

    :param grid: values per cell (1-D: one row; 2-D: dim 0 on the vertical axis)
    :param title: figure title
    """
    data = np.atleast_2d(grid) if grid.ndim == 1 else grid
    # a bare Figure on an Agg canvas: no pyplot, so the user's backend is left alone
    fig = Figure(figsize=(5, 4), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    im = ax.imshow(data, aspect="auto", origin="lower", cmap="viridis", interpolation="nearest")
    fig.colorbar(im, ax=ax)
    ax.set_title(title)
    if grid.ndim == 2:
        ax.set_ylabel("obs dim 0 cell")
        ax.set_xlabel("obs dim 1 cell")
    else:
        ax.set_xlabel("obs dim 0 cell")
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class TableHeatmapCallback(BaseCallback):
    """Every ``log_freq`` env steps (and at the end of training), log the greedy policy and
    the value table as heatmap images (keys ``tables/policy`` and ``tables/value``) to
    TensorBoard. Works for 1-D and 2-D observation grids; larger grids are skipped with a
    warning.

    :param log_freq: env steps (summed over envs) between images
    :param verbose: verbosity
    """

    def __init__(self, log_freq: int = 10_000, verbose: int = 0) -> None:
        super().__init__(verbose)
        if log_freq < 1:
            raise ValueError(f"log_freq must be >= 1, got {log_freq}")
        self.log_freq = int(log_freq)
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = self.num_timesteps + self.log_freq
        if len(self.model.policy.indexer.shape) > 2:
            warnings.warn("TableHeatmapCallback draws only 1-D and 2-D grids", stacklevel=2)

    def log_tables(self) -> None:
        """Record both images and dump them at the current step."""
        if len(self.model.policy.indexer.shape) > 2:
            return
        policy, value = policy_and_value_grids(self.model)
        self.logger.record(
            "tables/policy", Image(heatmap_image(policy, "greedy action"), "HWC"), _NOT_TEXT
        )
        self.logger.record("tables/value", Image(heatmap_image(value, "max_a Q"), "HWC"), _NOT_TEXT)
        self.logger.dump(self.num_timesteps)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.log_tables()
            self._next = self.num_timesteps + self.log_freq
        return True

    def _on_training_end(self) -> None:
        self.log_tables()
