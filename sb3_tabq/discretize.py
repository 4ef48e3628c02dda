"""Observation discretizers (observation -> flat table row) and action grids.

Three observation indexers share one small interface (``index``, ``n_cells``, ``shape``):

- :class:`DiscreteIndexer` for ``spaces.Discrete`` (the observation is the row),
- :class:`MultiDiscreteIndexer` for ``spaces.MultiDiscrete`` (C-order ravel of the entries),
- :class:`BoxDiscretizer` for ``spaces.Box`` (bins given by strictly increasing edges per dim).

A cell of a :class:`BoxDiscretizer` along one dimension is the half-open interval
``[e_i, e_{i+1})``; values below the first edge go to the first cell and values at or above
the last edge go to the last cell, so every finite observation has a cell. NaN goes to the
last cell (``np.searchsorted`` orders NaN last); environments should never emit NaN.

:class:`ActionGrid` maps action indices to the continuous actions sent to a ``Box``
action space (and back, to the nearest level).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numba import njit

ArrayLike = Sequence[float] | np.ndarray


def check_count(value: Any, name: str, minimum: int = 1) -> int:
    """``value`` as an int after checking it is an integer (not a bool) of at least ``minimum``.

    :raises ValueError: for 2.7, True, "3", or a value below ``minimum``
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return int(value)


def _as_numbers(values: Any, name: str) -> np.ndarray:
    """``values`` as a float64 array; strings and other non-numbers are refused by name
    (numpy would turn ``"0.5"`` into 0.5 and ``"abc"`` into a message naming nothing)."""
    if isinstance(values, (str, bytes)):
        raise ValueError(f"{name} must be numbers, got {values!r}")
    try:
        arr = np.asarray(values)
        if arr.dtype.kind not in "biuf":  # strings, objects, None entries
            raise TypeError
        return arr.astype(np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {values!r}") from None


def check_bin_counts(n_bins: int | Sequence[int], n_dims: int) -> np.ndarray:
    """``n_bins`` (one integer, or one per dimension) as ``(n_dims,)`` int64, each >= 1."""
    values = list(n_bins) if isinstance(n_bins, (Sequence, np.ndarray)) else [n_bins]
    if len(values) not in (1, n_dims):
        raise ValueError(f"n_bins needs 1 or {n_dims} values, got {len(values)}: {n_bins!r}")
    counts = [check_count(v, "n_bins") for v in values]
    return np.broadcast_to(np.asarray(counts, dtype=np.int64), (n_dims,))


def _check_edges(edges: ArrayLike, dim: int) -> np.ndarray:
    """Return ``edges`` as a float64 array after checking it is finite and strictly increasing."""
    arr = _as_numbers(edges, f"bin edges of observation dim {dim}")
    if arr.ndim != 1 or arr.size < 2:
        raise ValueError(
            f"bin edges of observation dim {dim} must be a 1-D sequence of at least 2 values, "
            f"got shape {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"bin edges of observation dim {dim} must be finite, got {arr.tolist()}")
    if not np.all(np.diff(arr) > 0):
        raise ValueError(
            f"bin edges of observation dim {dim} must be strictly increasing, got {arr.tolist()}"
        )
    return arr


@njit(cache=True)
def box_cell_one(row: np.ndarray, inner: np.ndarray, lengths: np.ndarray,
                 shape: np.ndarray) -> int:
    """The flat cell of one observation: per dimension the count of inner edges at or below
    the value (``bisect_right``, as ``searchsorted(side="right")``; NaN counts all of them),
    raveled in C order.

    :param row: ``(d,)`` observation (float32 values are compared as float64)
    :param inner: ``(d, m)`` inner edges per dimension, padded
    :param lengths: ``(d,)`` inner edges per dimension
    :param shape: ``(d,)`` cells per dimension
    """
    flat = 0
    for d in range(shape.shape[0]):
        x = float(row[d])
        lo, hi = 0, lengths[d]
        while lo < hi:
            mid = (lo + hi) // 2
            if x < inner[d, mid]:
                hi = mid
            else:
                lo = mid + 1
        flat = flat * shape[d] + lo
    return flat


@njit(cache=True)
def box_cells(obs: np.ndarray, inner: np.ndarray, lengths: np.ndarray, shape: np.ndarray,
              out: np.ndarray) -> None:
    """:func:`box_cell_one` for every row of ``obs`` ``(N, d)``, into ``out`` ``(N,)``."""
    for i in range(obs.shape[0]):
        out[i] = box_cell_one(obs[i], inner, lengths, shape)


class DiscreteIndexer:
    """Row index of a ``spaces.Discrete`` observation (``obs - start``).

    :param n: number of discrete observations
    :param start: the smallest observation value (``spaces.Discrete.start``)
    """

    def __init__(self, n: int, start: int = 0) -> None:
        self.n = int(n)
        self.start = int(start)
        self.shape = (self.n,)
        self.n_cells = self.n
        self.obs_dim = 0

    def index(self, obs: np.ndarray) -> np.ndarray:
        """:param obs: observations of shape ``(N,)`` (or ``(N, 1)``)
        :return: ``(N,)`` int64 rows"""
        idx = np.asarray(obs).reshape(-1).astype(np.int64)
        return idx - self.start if self.start else idx


class MultiDiscreteIndexer:
    """Row index of a ``spaces.MultiDiscrete`` observation (C-order ravel, as
    ``np.ravel_multi_index``).

    :param nvec: number of values of each entry
    :param start: smallest value of each entry (``spaces.MultiDiscrete.start``)
    """

    def __init__(self, nvec: ArrayLike, start: ArrayLike | None = None) -> None:
        self.nvec = np.asarray(nvec, dtype=np.int64).reshape(-1)
        self.start = np.zeros_like(self.nvec) if start is None else np.asarray(start).reshape(-1)
        self.shape = tuple(int(n) for n in self.nvec)
        self.n_cells = math.prod(self.shape)  # Python ints: no int64 overflow
        self.obs_dim = len(self.shape)
        # strides of a C-order table: last dim varies fastest
        self._strides = np.array(
            [int(np.prod(self.nvec[d + 1 :])) for d in range(self.obs_dim)], dtype=np.int64
        )

    def index(self, obs: np.ndarray) -> np.ndarray:
        """:param obs: ``(N, d)`` observations
        :return: ``(N,)`` int64 rows"""
        obs = np.asarray(obs, dtype=np.int64).reshape(-1, self.obs_dim)
        return (obs - self.start) @ self._strides


class BoxDiscretizer:
    """Bins a ``Box`` observation into a flat cell index, one set of edges per dimension.

    :param edges: per dimension, the strictly increasing, finite bin edges ``e_0 < ... < e_K``
        (``K`` cells). Values outside ``[e_0, e_K]`` go to the outer cells.
    """

    def __init__(self, edges: Sequence[ArrayLike]) -> None:
        if isinstance(edges, np.ndarray) and edges.ndim == 1:
            edges = [edges]
        if len(edges) == 0:
            raise ValueError("BoxDiscretizer needs bin edges for at least one dimension")
        self.edges = [_check_edges(e, d) for d, e in enumerate(edges)]
        self._inner = [e[1:-1].copy() for e in self.edges]
        self.shape = tuple(len(e) - 1 for e in self.edges)
        self.n_cells = math.prod(self.shape)
        self.obs_dim = len(self.shape)
        # the edges as the compiled binning reads them (one padded row per dimension)
        self._lengths = np.array([len(e) for e in self._inner], dtype=np.int64)
        self._padded = np.zeros((self.obs_dim, max(1, int(self._lengths.max()))))
        for d, e in enumerate(self._inner):
            self._padded[d, : len(e)] = e
        self._shape = np.array(self.shape, dtype=np.int64)

    @classmethod
    def uniform(
        cls, low: ArrayLike, high: ArrayLike, n_bins: int | Sequence[int]
    ) -> BoxDiscretizer:
        """Equal-width bins between ``low`` and ``high`` in every dimension.

        :param low: lower bound per dimension (finite)
        :param high: upper bound per dimension (finite, above ``low``)
        :param n_bins: number of cells, one int for all dimensions or one per dimension
        """
        low = np.atleast_1d(np.asarray(low, dtype=np.float64)).reshape(-1)
        high = np.atleast_1d(np.asarray(high, dtype=np.float64)).reshape(-1)
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(
                f"uniform bins need finite bounds, got low={low.tolist()}, high={high.tolist()}; "
                "pass explicit obs_edges for unbounded dimensions"
            )
        bins = check_bin_counts(n_bins, len(low))
        triples = zip(low, high, bins, strict=True)
        return cls([np.linspace(lo, hi, int(n) + 1) for lo, hi, n in triples])

    def index_per_dim(self, obs: np.ndarray) -> list[np.ndarray]:
        """:param obs: ``(N, d)`` observations
        :return: one ``(N,)`` int64 array of cell indices per dimension"""
        obs = np.asarray(obs).reshape(-1, self.obs_dim)
        inner = self._inner
        return [np.searchsorted(inner[d], obs[:, d], side="right") for d in range(self.obs_dim)]

    def index(self, obs: np.ndarray) -> np.ndarray:
        """:param obs: ``(N, d)`` observations (or one ``(d,)`` observation)
        :return: ``(N,)`` int64 flat cell indices (C order, last dimension fastest), compiled
            (:func:`box_cells`)"""
        obs = np.asarray(obs)
        if obs.dtype != np.float32 and obs.dtype != np.float64:
            obs = obs.astype(np.float64)
        obs = obs.reshape(-1, self.obs_dim)
        out = np.empty(len(obs), dtype=np.int64)
        box_cells(obs, self._padded, self._lengths, self._shape, out)
        return out

    def index_one(self, obs: np.ndarray) -> int:
        """The flat cell of one ``(d,)`` observation (:func:`box_cell_one`)."""
        obs = np.asarray(obs)
        if obs.dtype != np.float32 and obs.dtype != np.float64:
            obs = obs.astype(np.float64)
        return box_cell_one(obs.reshape(self.obs_dim), self._padded, self._lengths,
                            self._shape)

    @property
    def centers(self) -> list[np.ndarray]:
        """Geometric centre of every cell, per dimension."""
        return [0.5 * (e[1:] + e[:-1]) for e in self.edges]

    @property
    def widths(self) -> list[np.ndarray]:
        """Geometric width of every cell, per dimension."""
        return [np.diff(e) for e in self.edges]

    def membership_params(self) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """Centres and widths used by the fuzzy membership functions (FAA, paper Eq. 15).

        Inner cells use their geometric centre and width. An outer cell is usually a catch-all
        (the paper's edges at +-10 rad), whose geometric centre would sit far outside the
        region the table resolves. So an outer cell keeps its inner edge and gets the width
        ``min(own width, neighbour's width)``: e.g. the paper's cell ``[0.024, 10]`` gets
        centre 0.025 and width 0.002 like its neighbour ``[0.022, 0.024]``. With uniform
        bins nothing changes. A dimension with a single cell keeps its geometric values.

        :return: ``(centres, widths)``, one array per dimension
        """
        centres, widths = [], []
        for e in self.edges:
            w = np.diff(e)
            if len(w) >= 2:
                w = w.copy()
                w[0] = min(w[0], w[1])
                w[-1] = min(w[-1], w[-2])
            c = 0.5 * (e[1:] + e[:-1])
            if len(w) >= 2:
                c[0] = e[1] - 0.5 * w[0]
                c[-1] = e[-2] + 0.5 * w[-1]
            centres.append(c)
            widths.append(w)
        return centres, widths

    def __repr__(self) -> str:
        return f"BoxDiscretizer(shape={self.shape})"


def _fill_uniform(
    space: spaces.Box, obs_edges: Sequence[ArrayLike | None], n_bins: int | Sequence[int]
) -> list[ArrayLike]:
    """Replace ``None`` entries of ``obs_edges`` with uniform edges between the space bounds."""
    if isinstance(obs_edges, np.ndarray):
        return [obs_edges] if obs_edges.ndim == 1 else list(obs_edges)
    bins = check_bin_counts(n_bins, space.shape[0])
    out = []
    for d, e in enumerate(obs_edges):
        if e is None:
            lo, hi = float(space.low[d]), float(space.high[d])
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise ValueError(f"observation dim {d} is unbounded ({lo}, {hi}): give its edges")
            e = np.linspace(lo, hi, int(bins[d]) + 1)
        out.append(e)
    return out


Indexer = DiscreteIndexer | MultiDiscreteIndexer | BoxDiscretizer


def make_indexer(
    observation_space: spaces.Space,
    obs_edges: Sequence[ArrayLike] | BoxDiscretizer | None = None,
    n_bins: int | Sequence[int] = 10,
) -> Indexer:
    """Build the indexer for an observation space.

    :param observation_space: ``Discrete``, ``MultiDiscrete`` or ``Box``
    :param obs_edges: for a ``Box``: bin edges per dimension (an entry ``None``: uniform bins for
        that dimension), or a ready ``BoxDiscretizer``; ``None`` gives ``n_bins`` uniform bins
        between the space's (finite) bounds
    :param n_bins: bins per dimension when ``obs_edges`` is ``None``
    """
    if obs_edges is not None and not isinstance(observation_space, spaces.Box):
        raise ValueError(f"obs_edges is only for Box observation spaces; this one is "
                         f"{observation_space}, whose values are the cells already")
    if isinstance(obs_edges, (str, bytes)) or not (
            obs_edges is None or isinstance(obs_edges, (BoxDiscretizer, Sequence, np.ndarray))):
        raise ValueError("obs_edges must be one sequence of bin edges per observation dim "
                         f"(None entries: uniform bins), or a BoxDiscretizer; got {obs_edges!r}")
    if isinstance(observation_space, spaces.Discrete):
        return DiscreteIndexer(int(observation_space.n), int(observation_space.start))
    if isinstance(observation_space, spaces.MultiDiscrete):
        if observation_space.nvec.ndim != 1:
            raise ValueError("only 1-D MultiDiscrete observation spaces are supported")
        return MultiDiscreteIndexer(observation_space.nvec, observation_space.start)
    if isinstance(observation_space, spaces.Box):
        if len(observation_space.shape) != 1:
            raise ValueError(
                "only 1-D Box observation spaces are supported, got shape "
                f"{observation_space.shape}"
            )
        if isinstance(obs_edges, BoxDiscretizer):
            disc = obs_edges
        elif obs_edges is None:
            disc = BoxDiscretizer.uniform(observation_space.low, observation_space.high, n_bins)
        else:
            disc = BoxDiscretizer(_fill_uniform(observation_space, obs_edges, n_bins))
        if disc.obs_dim != observation_space.shape[0]:
            raise ValueError(
                f"bin edges given for {disc.obs_dim} dims but the observation space has "
                f"{observation_space.shape[0]}"
            )
        return disc
    raise ValueError(
        f"unsupported observation space {observation_space}: TabularQ supports Discrete, "
        "MultiDiscrete and 1-D Box observations"
    )


class ActionGrid:
    """The finite set of continuous actions a tabular agent chooses from.

    :param levels: ``(K,)`` levels of a 1-D action, or ``(K, act_dim)`` action vectors
    """

    def __init__(self, levels: ArrayLike) -> None:
        arr = _as_numbers(levels, "action_levels")
        if arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[0] < 1:
            raise ValueError(f"action levels must have shape (K,) or (K, act_dim), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("action levels must be finite")
        self.levels = arr
        self.n_actions = arr.shape[0]
        self.act_dim = arr.shape[1]

    @classmethod
    def uniform(cls, low: ArrayLike, high: ArrayLike, n_levels: int) -> ActionGrid:
        """``n_levels`` evenly spaced levels per dimension (product grid for several dims).

        :param low: lower action bound per dimension
        :param high: upper action bound per dimension
        :param n_levels: levels per dimension (>= 1; 1 gives the midpoint)
        """
        low = np.atleast_1d(np.asarray(low, dtype=np.float64)).reshape(-1)
        high = np.atleast_1d(np.asarray(high, dtype=np.float64)).reshape(-1)
        n_levels = check_count(n_levels, "n_action_levels")
        if n_levels == 1:
            axes = [np.array([0.5 * (lo + hi)]) for lo, hi in zip(low, high, strict=True)]
        else:
            axes = [np.linspace(lo, hi, n_levels) for lo, hi in zip(low, high, strict=True)]
        mesh = np.meshgrid(*axes, indexing="ij")
        return cls(np.stack([m.reshape(-1) for m in mesh], axis=1))

    def check_within(self, action_space: spaces.Box, atol: float = 1e-9) -> None:
        """Raise ``ValueError`` if a level lies outside ``action_space`` or has the wrong size."""
        if self.act_dim != int(np.prod(action_space.shape)):
            raise ValueError(
                f"action levels have {self.act_dim} dims but the action space has shape "
                f"{action_space.shape}"
            )
        low = action_space.low.reshape(-1).astype(np.float64)
        high = action_space.high.reshape(-1).astype(np.float64)
        bad = np.any((self.levels < low - atol) | (self.levels > high + atol), axis=1)
        if np.any(bad):
            raise ValueError(
                f"action levels {self.levels[bad].tolist()} lie outside the action space "
                f"[{low.tolist()}, {high.tolist()}]"
            )

    def nearest(self, actions: np.ndarray) -> np.ndarray:
        """Index of the nearest level (Euclidean) for each action.

        :param actions: ``(N, act_dim)`` continuous actions
        :return: ``(N,)`` int64 indices
        """
        actions = np.asarray(actions, dtype=np.float64).reshape(-1, self.act_dim)
        if self.act_dim == 1:
            return np.abs(actions - self.levels[:, 0][None, :]).argmin(axis=1)
        d2 = ((actions[:, None, :] - self.levels[None, :, :]) ** 2).sum(axis=2)
        return d2.argmin(axis=1)

    def __repr__(self) -> str:
        return f"ActionGrid(n_actions={self.n_actions}, act_dim={self.act_dim})"


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """Raise ``ValueError`` for spaces a Q-table cannot represent."""
    if not isinstance(observation_space, (spaces.Discrete, spaces.MultiDiscrete, spaces.Box)):
        raise ValueError(
            f"unsupported observation space {observation_space}: TabularQ supports Discrete, "
            "MultiDiscrete and 1-D Box observations"
        )
    if isinstance(action_space, spaces.Box):
        if not np.all(np.isfinite(action_space.low)) or not np.all(np.isfinite(action_space.high)):
            raise ValueError(f"a Box action space needs finite bounds, got {action_space}")
    elif not isinstance(action_space, spaces.Discrete):
        raise ValueError(
            f"unsupported action space {action_space}: TabularQ supports Discrete and Box actions"
        )


def make_action_grid(
    action_space: spaces.Space, action_levels: Any | None, n_action_levels: int
) -> ActionGrid | None:
    """The action grid of a Box action space (checked against its bounds); None for Discrete."""
    if isinstance(action_space, spaces.Discrete):
        if action_levels is not None:
            raise ValueError("action_levels is only for Box action spaces; this one is Discrete")
        return None
    if action_levels is None:
        grid = ActionGrid.uniform(action_space.low, action_space.high, n_action_levels)
    else:
        grid = action_levels if isinstance(action_levels, ActionGrid) else ActionGrid(action_levels)
    grid.check_within(action_space)
    return grid


def cell_function(indexer: Indexer) -> Any:
    """``obs -> int``: the flat cell of one observation (``indexer.index`` on one row)."""
    if isinstance(indexer, BoxDiscretizer):
        return indexer.index_one
    return lambda obs: int(indexer.index(np.asarray(obs))[0])
