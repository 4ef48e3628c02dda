"""The paper's discretisation, elevator levels and schedules (Table 5), and improved ones, by name.

Table 5 lists the negative half of each edge set and says the positive half is symmetric.
For theta the list ends in 0, so 0 is an edge (cells ``[-0.001, 0)`` and ``[0, 0.001)``).
For q the list ends at -0.005, so 0 is *not* an edge: the central q cell is
``[-0.005, 0.005)`` (as SPEC.md fixes). The outer edges +-10 are catch-alls.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_tabq.schedules import (
    linear_schedule,
    paper_epsilon_schedule,
    paper_learning_rate_schedule,
)

_THETA_POS = np.r_[0.001, np.arange(1, 13) * 0.002, 10.0]
#: theta-error edges (rad): [-10, -0.024, -0.022, ..., -0.002, -0.001, 0, 0.001, ..., 0.024, 10]
PAPER_THETA_EDGES_RAD: np.ndarray = np.round(np.r_[-_THETA_POS[::-1], 0.0, _THETA_POS], 12)
#: pitch-rate edges (rad/s): central cell +-0.005, no edge at 0
PAPER_Q_EDGES_RADPS: np.ndarray = np.array([-10.0, -0.04, -0.02, -0.005, 0.005, 0.02, 0.04, 10.0])
#: the 21 elevator levels (rad): -0.25 ... 0.25 step 0.025
PAPER_ELEVATOR_LEVELS_RAD: np.ndarray = np.round(np.linspace(-0.25, 0.25, 21), 12)
PAPER_GAMMA = 0.99
PAPER_EPISODES = 20_000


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


def geometric_edges(smallest: float, ratio: float, n: int, outer: float = 10.0) -> np.ndarray:
    """Symmetric edges ``0, +-smallest, +-smallest*ratio, ..., +-smallest*ratio^(n-1), +-outer``.

    Cells are finest at zero, where a tracking controller spends its time, and grow
    geometrically outwards; ``+-outer`` closes the catch-all cells.

    :param smallest: width of the two central cells (> 0)
    :param ratio: growth ratio of successive widths (> 1)
    :param n: number of geometric edges per side
    :param outer: outermost edge (must exceed the last geometric edge)
    """
    if not (smallest > 0 and ratio > 1 and n >= 1):
        raise ValueError(f"need smallest > 0, ratio > 1, n >= 1; got {smallest}, {ratio}, {n}")
    pos = smallest * ratio ** np.arange(n)
    if not outer > pos[-1]:
        raise ValueError(f"outer edge {outer} must exceed the last geometric edge {pos[-1]}")
    pos = np.r_[pos, outer]
    return np.round(np.r_[-pos[::-1], 0.0, pos], 15)


#: theta-error edges of the tracking preset (rad): 0, +-0.1 mrad ... +-51.2 mrad (2.9 deg), +-10
TRACKING_THETA_EDGES_RAD: np.ndarray = geometric_edges(1e-4, 2.0, 10)
#: pitch-rate edges of the tracking preset (rad/s): 0, +-0.2 mrad/s ... +-102 mrad/s, +-10
TRACKING_Q_EDGES_RADPS: np.ndarray = geometric_edges(2e-4, 2.0, 10)
_OFFSETS = np.r_[1e-3 * 2.0 ** np.arange(8), 0.25]  # 1, 2, 4, ..., 128 mrad, then full travel
#: elevator offsets from trim of the tracking preset (rad): 0, +-1 mrad ... +-128 mrad, +-0.25
TRACKING_ELEVATOR_OFFSETS_RAD: np.ndarray = np.round(np.r_[-_OFFSETS[::-1], 0.0, _OFFSETS], 15)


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
    ``"tracking_mdp"`` (issue 8's improved formulation): geometric [theta error, q] edges
    finest at zero (21 x 21 cells), 19 elevator *offsets from trim* (0, +-1, +-2, ... +-128
    mrad, +-0.25 rad; train it on an env with ``action_mode="trim_offset"``), gamma 0.94
    (a 1.7 s horizon at the 10 Hz training decisions of ``dt_s=0.1``), epsilon 0.3 -> 0.02,
    learning rate 0.2 -> 0.002.

    :param name: the preset name
    :raises ValueError: for an unknown name (the message lists the valid ones)
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid presets: {sorted(PRESETS)}")
    return PRESETS[name]()
