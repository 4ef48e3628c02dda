"""TensorBoard for ``TabularQ``: images of the greedy-policy and value tables, and the run's
configuration as text and hyper-parameters.

The tables are drawn on the physical bin edges of the observation (a ``Box`` observation's
``BoxDiscretizer`` edges; the values themselves for ``Discrete`` and ``MultiDiscrete``), so a
geometric grid, fine near zero, is drawn as it bins the state. An axis whose edges span more
than two decades is drawn on a symmetric-log scale, and a catch-all outer cell (one that
reaches far beyond its neighbour, out to the observation limits) is drawn twice as wide
as its neighbour, its true extent named on the axis. Values use a diverging colour map centred on
zero with a labelled colour bar; cells never visited are grey. A 1-D table is a line plot.

This module knows nothing of the env: names, units and scales of the axes come from the
caller (:class:`TableAxis`).
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, Normalize, TwoSlopeNorm
from matplotlib.figure import Figure
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, Image

from sb3_tabq.discretize import BoxDiscretizer

_NOT_TEXT = ("stdout", "log", "json", "csv")
#: an axis whose |edges| span more than this ratio is drawn on a symmetric-log scale
SYMLOG_RATIO = 100.0
#: an outer cell wider than this many times its inner edge is a catch-all: it is drawn
#: twice as wide as its neighbour
CATCH_ALL_RATIO = 4.0
#: colour limits of a value table: these percentiles of its visited cells (the colour bar
#: extends beyond them), so that a few extreme cells do not wash out the rest
VALUE_PERCENTILES = (2.0, 98.0)


@dataclass(frozen=True)
class TableAxis:
    """How to label one quantity of a table image: an observation dimension, the action or
    the value.

    :param label: what it is (``"theta - theta_des"``)
    :param unit: the unit after scaling (``"deg"``); empty: none
    :param scale: display units per env unit (``180 / pi`` for rad -> deg); finite, > 0
    """

    label: str
    unit: str = ""
    scale: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label:
            raise ValueError(f"TableAxis.label must be a non-empty string, got {self.label!r}")
        if not isinstance(self.unit, str):
            raise ValueError(f"TableAxis.unit must be a string, got {self.unit!r}")
        if not (isinstance(self.scale, (int, float)) and math.isfinite(self.scale)
                and self.scale > 0):
            raise ValueError(f"TableAxis.scale must be a finite number > 0, got {self.scale!r}")

    @property
    def title(self) -> str:
        """``"label (unit)"``, or the label alone without a unit."""
        return f"{self.label} ({self.unit})" if self.unit else self.label


def policy_and_value_grids(model) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """Greedy action value and ``max_a Q`` per cell, shaped like the observation grid.

    :param model: a ``TabularQ`` model
    :return: ``(policy, value)`` arrays of shape ``indexer.shape``; the policy is the first
        component of the greedy grid level (Box actions) or the action index (Discrete)
    """
    pol = model.policy
    shape = pol.indexer.shape
    return pol.greedy_action_values()[:, 0].reshape(shape), pol.value_table()


def visited_grid(model) -> np.ndarray:  # noqa: ANN001
    """Whether any action of each cell was ever updated, shaped like the observation grid.

    :param model: a ``TabularQ`` model
    """
    pol = model.policy
    return pol.visited_np.reshape(pol.indexer.n_cells, pol.n_actions).any(axis=1).reshape(
        pol.indexer.shape)


def cell_edges(indexer) -> list[np.ndarray]:  # noqa: ANN001
    """Per observation dimension, the edges of its cells in env units: a Box's bin edges,
    or ``value - 0.5 ... value + 0.5`` around each value of a Discrete or MultiDiscrete
    observation.

    :param indexer: the policy's observation indexer
    """
    if isinstance(indexer, BoxDiscretizer):
        return [np.asarray(e, dtype=np.float64) for e in indexer.edges]
    starts = np.broadcast_to(np.asarray(indexer.start), (len(indexer.shape),))
    return [np.arange(n + 1, dtype=np.float64) - 0.5 + s
            for n, s in zip(indexer.shape, starts, strict=True)]


def display_edges(edges: np.ndarray) -> tuple[np.ndarray, str, tuple[float, float]]:
    """The edges as drawn: catch-all outer cells clipped, and the axis scale.

    :param edges: increasing edges of one dimension, display units
    :return: ``(drawn edges, "linear" or "symlog", (lo, hi) true outer edges)``
    """
    drawn = np.array(edges, dtype=np.float64)
    if drawn.size >= 4:
        for outer, inner, nxt in ((0, 1, 2), (-1, -2, -3)):
            width, neighbour = abs(drawn[outer] - drawn[inner]), abs(drawn[inner] - drawn[nxt])
            if width > CATCH_ALL_RATIO * neighbour:
                drawn[outer] = drawn[inner] + np.sign(drawn[outer] - drawn[inner]) * 2 * neighbour
    nonzero = np.abs(drawn[drawn != 0])
    scale = "symlog" if nonzero.size and nonzero.max() / nonzero.min() > SYMLOG_RATIO else "linear"
    return drawn, scale, (float(edges[0]), float(edges[-1]))


def _set_axis(ax, which: str, edges: np.ndarray, axis: TableAxis) -> np.ndarray:  # noqa: ANN001
    drawn, scale, (lo, hi) = display_edges(np.asarray(edges) * axis.scale)
    label = axis.title
    if drawn[0] != lo or drawn[-1] != hi:
        reach = f"±{hi:.3g}" if math.isclose(-lo, hi) else f"{lo:.3g} and {hi:.3g}"
        unit = f" {axis.unit}" if axis.unit else ""
        label += f"\n(outer cells reach {reach}{unit}: drawn clipped)"
    setter = ax.set_xscale if which == "x" else ax.set_yscale
    if scale == "symlog":
        linthresh = float(np.abs(drawn[drawn != 0]).min())
        setter("symlog", linthresh=linthresh, linscale=0.5)
        # 0 and the decades from the finest cell out: no labels on top of each other
        top = np.abs(drawn).max()
        decades = 10.0 ** np.arange(np.ceil(np.log10(linthresh)), np.log10(top) + 1e-9)
        (ax.set_xticks if which == "x" else ax.set_yticks)(
            np.concatenate([-decades[::-1], [0.0], decades]))
    (ax.set_xlim if which == "x" else ax.set_ylim)(drawn[0], drawn[-1])
    (ax.set_xlabel if which == "x" else ax.set_ylabel)(label)
    return drawn


def _colours(values: np.ndarray, visited: np.ndarray, discrete: tuple[int, int] | None,
             percentiles: bool):
    """Colour map and norm: integer actions get one colour each; anything else a diverging
    map centred on zero."""
    import matplotlib

    if discrete:  # one colour per action of the space, the same whatever the table holds
        lo, hi = discrete
        cmap = matplotlib.colormaps["tab10" if hi - lo < 10 else "tab20"].resampled(hi - lo + 1)
        return cmap, BoundaryNorm(np.arange(lo - 0.5, hi + 1.5), cmap.N), "neither"
    shown = values[visited] if visited.any() else values.reshape(-1)
    if percentiles and shown.size:
        lo, hi = np.percentile(shown, VALUE_PERCENTILES)
    else:
        lo, hi = (np.min(shown), np.max(shown)) if shown.size else (-1.0, 1.0)
    cmap = matplotlib.colormaps["RdBu_r"].copy()
    cmap = cmap.with_extremes(bad="0.85")
    if lo < 0 < hi:  # each side scaled to its own range, white at zero
        norm = TwoSlopeNorm(0.0, lo, hi)
    else:
        half = max(abs(lo), abs(hi)) or 1.0
        norm = Normalize(-half, half)
    low, high = shown.size and shown.min() < norm.vmin, shown.size and shown.max() > norm.vmax
    return cmap, norm, {(True, True): "both", (True, False): "min",
                        (False, True): "max"}.get((bool(low), bool(high)), "neither")


def table_figure(
    grid: np.ndarray,
    edges: Sequence[np.ndarray],
    obs_axes: Sequence[TableAxis],
    colour_axis: TableAxis,
    title: str,
    visited: np.ndarray | None = None,
    discrete: tuple[int, int] | None = None,
    percentiles: bool = False,
) -> Figure:
    """A table on its physical cell edges: a line (steps over the cells) for 1-D, a mesh
    with a colour bar for 2-D.

    :param grid: one value per cell, shaped like the observation grid (env units)
    :param edges: per dimension, the cells' edges in env units (:func:`cell_edges`)
    :param obs_axes: per dimension, its label, unit and scale
    :param colour_axis: the plotted quantity's label, unit and scale (values are scaled)
    :param title: figure title
    :param visited: cells to draw (the rest grey, or gaps in a line); None: all
    :param discrete: ``(first, last)`` action of a Discrete action space: one colour each
    :param percentiles: colour limits from :data:`VALUE_PERCENTILES` of the visited cells
    :raises ValueError: if the grid is not 1-D or 2-D, or the axes do not match it
    """
    grid = np.asarray(grid, dtype=np.float64)
    if grid.ndim not in (1, 2):
        raise ValueError(f"table_figure draws 1-D and 2-D tables, got shape {grid.shape}")
    if len(edges) != grid.ndim or len(obs_axes) != grid.ndim:
        raise ValueError(f"a {grid.ndim}-D table needs {grid.ndim} edge arrays and obs axes, "
                         f"got {len(edges)} and {len(obs_axes)}")
    for d, (e, n) in enumerate(zip(edges, grid.shape, strict=True)):
        if len(e) != n + 1:
            raise ValueError(f"dimension {d}: {n} cells need {n + 1} edges, got {len(e)}")
    visited = np.ones(grid.shape, bool) if visited is None else np.asarray(visited, bool)
    values = grid * (1.0 if discrete is not None else colour_axis.scale)
    # a bare Figure on an Agg canvas: no pyplot, so the user's backend is left alone
    fig = Figure(figsize=(6.4, 4.8), dpi=80, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if grid.ndim == 1:
        x = _set_axis(ax, "x", edges[0], obs_axes[0])
        ax.stairs(np.where(visited, values, np.nan), x, baseline=None, lw=1.8, color="C0")
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.set_ylabel(colour_axis.title)
        ax.grid(alpha=0.3, which="both")
    else:
        x = _set_axis(ax, "x", edges[0], obs_axes[0])
        y = _set_axis(ax, "y", edges[1], obs_axes[1])
        cmap, norm, extend = _colours(values, visited, discrete, percentiles)
        mesh = ax.pcolormesh(x, y, np.ma.masked_where(~visited, values).T, cmap=cmap,
                             norm=norm, shading="flat")
        bar = fig.colorbar(mesh, ax=ax, extend=extend)
        bar.set_label(colour_axis.title)
        if discrete is not None:
            bar.set_ticks(np.arange(discrete[0], discrete[1] + 1))
    ax.set_title(title)
    return fig


def figure_image(fig: Figure) -> np.ndarray:
    """The figure as an ``(H, W, 3)`` uint8 image."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


class TableHeatmapCallback(BaseCallback):
    """Every ``log_freq`` env steps (and at the end of training), log the greedy policy and
    the value table as images (keys ``tables/policy`` and ``tables/value``) to TensorBoard,
    on the observation's physical bin edges. Works for 1-D and 2-D observation grids; larger
    grids are skipped with a warning.

    :param log_freq: env steps (summed over envs) between images
    :param obs_axes: per observation dimension, its label, unit and scale (None: ``obs[i]``
        in env units)
    :param action_axis: the action's label, unit and scale (Box actions; None: env units)
    :param value_axis: the value's label and unit (None: ``max_a Q``, no unit)
    :param verbose: verbosity
    :raises ValueError: if ``log_freq < 1``, or at training start if ``obs_axes`` does not
        have one entry per observation dimension of the table
    """

    def __init__(
        self,
        log_freq: int = 10_000,
        obs_axes: Sequence[TableAxis] | None = None,
        action_axis: TableAxis | None = None,
        value_axis: TableAxis | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if log_freq < 1:
            raise ValueError(f"log_freq must be >= 1, got {log_freq}")
        for name, axis in (("action_axis", action_axis), ("value_axis", value_axis),
                           *((f"obs_axes[{i}]", a) for i, a in enumerate(obs_axes or ()))):
            if axis is not None and not isinstance(axis, TableAxis):
                raise ValueError(f"{name} must be a TableAxis, got {axis!r}")
        self.log_freq = int(log_freq)
        self.obs_axes = None if obs_axes is None else tuple(obs_axes)
        self.action_axis = action_axis
        self.value_axis = value_axis or TableAxis("max_a Q")
        self._next = 0

    def _axes(self) -> tuple[TableAxis, ...]:
        ndim = len(self.model.policy.indexer.shape)
        if self.obs_axes is None:
            return tuple(TableAxis(f"obs[{i}]") for i in range(ndim))
        if len(self.obs_axes) != ndim:
            raise ValueError(f"obs_axes has {len(self.obs_axes)} entries, the table has {ndim} "
                             "observation dimensions")
        return self.obs_axes

    def _on_training_start(self) -> None:
        self._next = self.num_timesteps + self.log_freq
        if len(self.model.policy.indexer.shape) > 2:
            warnings.warn("TableHeatmapCallback draws only 1-D and 2-D grids", stacklevel=2)
            return
        self._axes()

    def figures(self) -> dict[str, Figure]:
        """The two figures, ``{"policy": ..., "value": ...}``, of the table as it is now."""
        pol = self.model.policy
        policy, value = policy_and_value_grids(self.model)
        visited = visited_grid(self.model)
        edges, axes = cell_edges(pol.indexer), self._axes()
        discrete = None
        if pol.action_grid is None:
            start = int(getattr(self.model.action_space, "start", 0))
            discrete = (start, start + int(self.model.action_space.n) - 1)
        action = TableAxis("greedy action") if discrete else (
            self.action_axis or TableAxis("greedy action"))
        return {
            "policy": table_figure(policy, edges, axes, action, "greedy action", visited,
                                   discrete=discrete),
            "value": table_figure(value, edges, axes, self.value_axis, "value of the greedy "
                                  "action", visited, percentiles=True),
        }

    def log_tables(self) -> None:
        """Record both images and dump them at the current step."""
        if len(self.model.policy.indexer.shape) > 2:
            return
        for name, fig in self.figures().items():
            self.logger.record(f"tables/{name}", Image(figure_image(fig), "HWC"), _NOT_TEXT)
        self.logger.dump(self.num_timesteps)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.log_tables()
            self._next = self.num_timesteps + self.log_freq
        return True

    def _on_training_end(self) -> None:
        self.log_tables()


def flat_hparams(config: Mapping[str, Any], prefix: str = "") -> dict[str, bool | str | float]:
    """A nested configuration as TensorBoard hyper-parameters: ``a/b`` keys, numbers and
    booleans as they are, everything else (lists, ``None``, objects) as its text.

    :param config: a JSON-like mapping
    :param prefix: key prefix of this level
    """
    out: dict[str, bool | str | float] = {}
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flat_hparams(value, f"{name}/"))
        elif isinstance(value, (bool, str)) or (
                isinstance(value, (int, float, np.integer, np.floating))
                and math.isfinite(float(value))):
            out[name] = value if isinstance(value, (bool, str)) else float(value)
        else:
            out[name] = str(value)
    return out


class RunConfigCallback(BaseCallback):
    """At the start of training, write the run's configuration to TensorBoard: as text
    (key ``config``, a JSON block in the TEXT tab) and as hyper-parameters (the HPARAMS tab,
    beside the final value of each of ``metrics``).

    :param config: the run's configuration, JSON-like (nested mappings are flattened to
        ``a/b`` hyper-parameter names)
    :param metrics: scalar tags the HPARAMS tab shows against the hyper-parameters; each
        must be logged during training (default: ``rollout/ep_rew_mean``)
    :param verbose: verbosity
    :raises ValueError: if ``config`` is not a mapping or ``metrics`` is empty
    """

    def __init__(self, config: Mapping[str, Any],
                 metrics: Sequence[str] = ("rollout/ep_rew_mean",), verbose: int = 0) -> None:
        super().__init__(verbose)
        if not isinstance(config, Mapping):
            raise ValueError(f"config must be a mapping, got {type(config).__name__}")
        if isinstance(metrics, str) or not metrics:
            raise ValueError(f"metrics must be a non-empty sequence of tags, got {metrics!r}")
        self.config = config
        self.metrics = tuple(metrics)

    def _on_training_start(self) -> None:
        text = json.dumps(self.config, indent=2, default=str, sort_keys=False)
        # 4-space indent: TensorBoard renders text as markdown, this keeps it a code block
        self.logger.record("config", "    " + text.replace("\n", "\n    "), _NOT_TEXT)
        hparams = HParam(flat_hparams(self.config), {m: 0.0 for m in self.metrics})
        self.logger.record("hparams", hparams, _NOT_TEXT)
        self.logger.dump(self.num_timesteps)

    def _on_step(self) -> bool:
        return True
