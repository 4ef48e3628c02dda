"""TabularQ presets: the paper's bins, levels and schedules, and the tracking formulation's.

Table 5 of the paper lists the negative half of each edge set and says the positive half
is symmetric. For theta the list ends in 0, so 0 is an edge (cells ``[-0.001, 0)`` and
``[0, 0.001)``). For q the list ends at -0.005, so 0 is *not* an edge: the central q cell
is ``[-0.005, 0.005)``. The outer edges +-10 are catch-alls (beyond the observation bounds).

Edge sets are built by two functions: :func:`symmetric_edges` mirrors a positive half
(Table 5's construction), :func:`geometric_edges` is the parametrised family whose cell
widths grow geometrically away from zero (the tuning's ``bins`` group draws from it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.utils import LinearSchedule

from sb3_tabq.schedules import linear_schedule

#: catch-all outer edge of every edge set, as Table 5 (beyond the observation bounds)
OUTER_LIMIT = 10.0

__all__ = [
    "OUTER_LIMIT",
    "PAPER_ELEVATOR_LEVELS_RAD",
    "PAPER_EPISODES",
    "PAPER_GAMMA",
    "PAPER_Q_EDGES_RADPS",
    "PAPER_THETA_EDGES_RAD",
    "PRESETS",
    "TRACKING_ELEVATOR_OFFSETS_RAD",
    "TRACKING_Q_EDGES_RADPS",
    "TRACKING_THETA_EDGES_RAD",
    "geometric_edges",
    "get_preset",
    "ratio_edges",
    "ratio_edges_of",
    "paper_epsilon_schedule",
    "paper_learning_rate_schedule",
    "symmetric_edges",
]


def symmetric_edges(
    positive: np.ndarray | list[float], outer_limit: float | None = OUTER_LIMIT,
    zero_edge: bool = True,
) -> np.ndarray:
    """Mirror the positive half of an edge set: ``[-outer, -p_n, ..., -p_1, (0), p_1, ..., outer]``.

    :param positive: strictly increasing positive edges
    :param outer_limit: catch-all edge appended on both sides (``None``: none)
    :param zero_edge: put an edge at 0 (Table 5's theta edges); ``False`` leaves one central
        cell ``[-p_1, p_1)`` (Table 5's q edges)
    :raises ValueError: if the half is not positive and strictly increasing, or the outer
        limit does not exceed it
    """
    pos = np.asarray(positive, dtype=np.float64)
    if pos.ndim != 1 or pos.size < 1 or not (pos[0] > 0 and np.all(np.diff(pos) > 0)):
        raise ValueError(f"the positive half must be positive and strictly increasing: {pos}")
    if outer_limit is not None:
        if not outer_limit > pos[-1]:
            raise ValueError(f"outer_limit {outer_limit} must exceed the last edge {pos[-1]}")
        pos = np.r_[pos, outer_limit]
    middle = [0.0] if zero_edge else []
    return np.r_[-pos[::-1], middle, pos]


def geometric_edges(
    n_per_side: int,
    growth: float,
    span: float | None = None,
    smallest_width: float | None = None,
    outer_limit: float = OUTER_LIMIT,
    zero_edge: bool = True,
) -> np.ndarray:
    """Symmetric bin edges whose cell widths grow geometrically away from 0.

    Per side, ``n_per_side`` cells of widths ``w0, w0 g, ..., w0 g^(n-1)`` end at
    ``span = w0 (g^n - 1) / (g - 1)`` (``n w0`` for ``g = 1``); give either ``span`` or
    ``smallest_width`` (= ``w0``). Beyond it one catch-all cell reaches ``outer_limit``.
    ``zero_edge=True`` puts an edge at 0 (Table 5's theta edges); ``False`` makes the first
    cell on each side one central cell ``[-w0, w0]`` (Table 5's q edges).

    Example: ``geometric_edges(2, 2.0, smallest_width=1.0, outer_limit=10)`` is
    ``[-10, -3, -1, 0, 1, 3, 10]``.

    :return: strictly increasing edges, ``2 n + 3`` of them with ``zero_edge``, else ``2 n + 2``
    :raises ValueError: for ``n < 1``, ``growth < 1``, a non-positive width, both or neither
        of ``span``/``smallest_width``, or an outer limit inside the span
    """
    n = int(n_per_side)
    if n != n_per_side or n < 1:
        raise ValueError(f"n_per_side must be an integer >= 1, got {n_per_side!r}")
    if not (math.isfinite(growth) and growth >= 1.0):
        raise ValueError(f"growth must be finite and >= 1, got {growth}")
    if (span is None) == (smallest_width is None):
        raise ValueError("give exactly one of span and smallest_width")
    ratio_sum = float(n) if growth == 1.0 else (growth**n - 1.0) / (growth - 1.0)
    w0 = span / ratio_sum if span is not None else float(smallest_width)
    if not (math.isfinite(w0) and w0 > 0.0):
        raise ValueError(f"the cell widths must be finite and > 0 (span={span}, "
                         f"smallest_width={smallest_width})")
    positive = np.cumsum(w0 * growth ** np.arange(n))
    if not outer_limit > positive[-1]:
        raise ValueError(f"outer_limit {outer_limit} must exceed the span {positive[-1]}")
    if not np.all(np.diff(positive) > 0):  # float underflow with extreme inputs
        raise ValueError(f"edges are not strictly increasing: {positive}")
    return symmetric_edges(positive, outer_limit, zero_edge)


def ratio_edges(
    n_per_side: int,
    ratio: float,
    span: float,
    outer_limit: float = OUTER_LIMIT,
    zero_edge: bool = True,
) -> np.ndarray:
    """Symmetric bin edges that grow by a constant ratio away from 0.

    Per side ``n_per_side`` edges ``span r^(k - n + 1)``, k = 0 ... n - 1 (the last is
    ``span``, the first ``span / r^(n - 1)``), then one catch-all cell to ``outer_limit``;
    ``zero_edge`` as in :func:`geometric_edges`. The tracking preset's edges are this family
    (``ratio_edges(10, 2.0, 0.0512)`` are 0, +-0.1 mrad, +-0.2 mrad ... +-51.2 mrad, +-10).
    Edges are rounded to 1e-15 like the preset's.

    :return: strictly increasing edges, ``2 n + 3`` of them with ``zero_edge``, else ``2 n + 2``
    :raises ValueError: for ``n < 1``, ``ratio <= 1`` (except ``n = 1``), a non-positive
        span, or an outer limit inside the span
    """
    n = int(n_per_side)
    if n != n_per_side or n < 1:
        raise ValueError(f"n_per_side must be an integer >= 1, got {n_per_side!r}")
    if not (math.isfinite(ratio) and (ratio > 1.0 or n == 1)):
        raise ValueError(f"ratio must be finite and > 1, got {ratio}")
    if not (math.isfinite(span) and span > 0.0):
        raise ValueError(f"span must be finite and > 0, got {span}")
    positive = np.round(span * float(ratio) ** (np.arange(n) - (n - 1.0)), 15)
    if not outer_limit > positive[-1]:
        raise ValueError(f"outer_limit {outer_limit} must exceed the span {positive[-1]}")
    if not (positive[0] > 0 and np.all(np.diff(positive) > 0)):
        raise ValueError(f"edges are not positive and strictly increasing: {positive}")
    return symmetric_edges(positive, outer_limit, zero_edge)


def ratio_edges_of(edges: np.ndarray | list[float], outer_limit: float = OUTER_LIMIT
                   ) -> tuple[int, float, float, bool] | None:
    """``(n_per_side, ratio, span, zero_edge)`` with ``ratio_edges(...) == edges``, or None
    when ``edges`` are not of that family (the inverse of :func:`ratio_edges`)."""
    e = np.asarray(edges, dtype=np.float64)
    zero_edge = bool(e.size % 2 == 1)
    positive = e[e.size // 2 + zero_edge:]
    if positive.size < 2 or positive[-1] != outer_limit:
        return None
    inner = positive[:-1]
    n = int(inner.size)
    ratio = float(inner[1] / inner[0]) if n > 1 else 2.0
    try:
        again = ratio_edges(n, ratio, float(inner[-1]), outer_limit, zero_edge)
    except ValueError:
        return None
    if again.shape != e.shape or not np.allclose(again, e, rtol=1e-9, atol=0.0):
        return None
    return n, ratio, float(inner[-1]), zero_edge


# --------------------------------------------------------------------------- the paper
#: theta-error edges (rad): [-10, -0.024, -0.022, ..., -0.002, -0.001, 0, 0.001, ..., 0.024, 10]
PAPER_THETA_EDGES_RAD: np.ndarray = np.round(
    symmetric_edges(np.r_[0.001, np.arange(1, 13) * 0.002]), 12)
#: pitch-rate edges (rad/s): central cell +-0.005, no edge at 0
PAPER_Q_EDGES_RADPS: np.ndarray = symmetric_edges([0.005, 0.02, 0.04], zero_edge=False)
#: the 21 elevator levels (rad): -0.25 ... 0.25 step 0.025
PAPER_ELEVATOR_LEVELS_RAD: np.ndarray = np.round(np.linspace(-0.25, 0.25, 21), 12)
PAPER_GAMMA = 0.99
PAPER_EPISODES = 20_000


def paper_epsilon_schedule() -> LinearSchedule:
    """Table 5: epsilon 0.1 -> 0.04, linear over the whole training."""
    return linear_schedule(0.1, 0.04, 1.0)


def paper_learning_rate_schedule() -> LinearSchedule:
    """Table 5: learning rate 0.02 -> 0.002, linear over the whole training."""
    return linear_schedule(0.02, 0.002, 1.0)


def _paper_common() -> dict[str, Any]:
    return {
        "learning_rate": paper_learning_rate_schedule(),
        "epsilon": paper_epsilon_schedule(),
        "gamma": PAPER_GAMMA,
        "action_levels": PAPER_ELEVATOR_LEVELS_RAD.copy(),
    }


def _paper_mdp() -> dict[str, Any]:
    return {
        **_paper_common(),
        "obs_edges": [PAPER_THETA_EDGES_RAD.copy(), PAPER_Q_EDGES_RADPS.copy()],
    }


def _paper_pomdp() -> dict[str, Any]:
    return {**_paper_common(), "obs_edges": [PAPER_THETA_EDGES_RAD.copy()]}


# --------------------------------------------------------------------------- tracking
def _doubling(smallest: float, n: int) -> np.ndarray:
    """``smallest * 2^k``, k = 0 .. n-1: edges that double away from zero."""
    return np.round(smallest * 2.0 ** np.arange(n), 15)


#: theta-error edges of the tracking preset (rad): 0, +-0.1 mrad ... +-51.2 mrad (2.9 deg), +-10
TRACKING_THETA_EDGES_RAD: np.ndarray = symmetric_edges(_doubling(1e-4, 10))
#: pitch-rate edges of the tracking preset (rad/s): 0, +-0.2 mrad/s ... +-102 mrad/s, +-10
TRACKING_Q_EDGES_RADPS: np.ndarray = symmetric_edges(_doubling(2e-4, 10))
#: elevator offsets from trim of the tracking preset (rad): 0, +-1 mrad ... +-128 mrad, +-0.25
TRACKING_ELEVATOR_OFFSETS_RAD: np.ndarray = symmetric_edges(_doubling(1e-3, 8), 0.25)


def _tracking_mdp() -> dict[str, Any]:
    """Fine bins near zero, levels centred on trim (use the env's ``action_mode="trim_offset"``)."""
    return {
        "learning_rate": linear_schedule(0.2, 0.002, 1.0),
        "epsilon": linear_schedule(0.3, 0.02, 1.0),
        "gamma": 0.94,  # per 0.1 s decision: a 1.7 s horizon
        "action_levels": TRACKING_ELEVATOR_OFFSETS_RAD.copy(),
        "obs_edges": [TRACKING_THETA_EDGES_RAD.copy(), TRACKING_Q_EDGES_RADPS.copy()],
    }


PRESETS = {"paper_mdp": _paper_mdp, "paper_pomdp": _paper_pomdp, "tracking_mdp": _tracking_mdp}


def get_preset(name: str) -> dict[str, Any]:
    """TabularQ keyword arguments of a named preset (a fresh dict each call).

    ``"paper_mdp"``: obs edges [theta error, q]; ``"paper_pomdp"``: theta error only. Both use
    the 21 elevator levels, gamma 0.99, epsilon 0.1 -> 0.04 and learning rate
    0.02 -> 0.002 linear over the whole training.
    ``"tracking_mdp"`` (the improved formulation's): edges doubling away from zero (21 x 21
    cells), 19 elevator *offsets from trim* (0, +-1, +-2, ... +-128 mrad, +-0.25 rad; train
    it on an env with ``action_mode="trim_offset"``), gamma 0.94 (a 1.7 s horizon at the
    10 Hz training decisions of ``dt_s=0.1``), epsilon 0.3 -> 0.02, learning rate
    0.2 -> 0.002.

    :param name: the preset name
    :raises ValueError: for an unknown name (the message lists the valid ones)
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid presets: {sorted(PRESETS)}")
    return PRESETS[name]()
