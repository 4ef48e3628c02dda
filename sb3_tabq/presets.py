"""The paper's discretisation, elevator levels and schedules (Table 5), by name.

Table 5 lists the negative half of each edge set and says the positive half is symmetric.
For theta the list ends in 0, so 0 is an edge (cells ``[-0.001, 0)`` and ``[0, 0.001)``).
For q the list ends at -0.005, so 0 is *not* an edge: the central q cell is
``[-0.005, 0.005)`` (as SPEC.md fixes). The outer edges +-10 are catch-alls.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_tabq.schedules import paper_epsilon_schedule, paper_learning_rate_schedule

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


PRESETS = {"paper_mdp": _paper_mdp, "paper_pomdp": _paper_pomdp}


def get_preset(name: str) -> dict[str, Any]:
    """TabularQ keyword arguments of a named preset (a fresh dict each call).

    ``"paper_mdp"``: obs edges [theta error, q]; ``"paper_pomdp"``: theta error only. Both use
    the 21 elevator levels, gamma 0.99, epsilon 0.1 -> 0.04 and learning rate
    0.02 -> 0.002 linear over the whole training.

    :param name: the preset name
    :raises ValueError: for an unknown name (the message lists the valid ones)
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; valid presets: {sorted(PRESETS)}")
    return PRESETS[name]()
