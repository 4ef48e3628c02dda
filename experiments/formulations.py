"""The one registry of training formulations: what ``make main``, the studies and tuning train.

A formulation is what it takes to train a tabular controller: the env's task keywords
(``envs.task.make_task_config`` fields, e.g. ``observation``, ``reward``, ``action_mode``),
the ``TabularQ`` keywords and the number of training episodes. ``tabularq_kwargs`` may
name a :mod:`experiments.presets` preset under the key ``"preset"``; the other entries
override the preset's (:func:`resolve_tabularq_kwargs`). The FAA settings are the
``TabularQ`` keyword ``faa`` (a dict of :class:`sb3_tabq.FAAConfig` fields, e.g.
``{"sigma_scale": 0.65}``: sigma as a fraction of the cell width, the paper's is 0.5), so
they travel with the formulation and are saved with the model. Keeping the entries
JSON-able (preset names, not schedule objects) lets every result file record exactly what
was trained.

:data:`DEFAULT_FORMULATION` is the one ``make main`` trains first (beside the paper's MDP
and POMDP, :data:`MAIN_FORMULATIONS`): the hand-made ``flyable``, unless the tuning study's
chosen point (:data:`TUNED_PARAMS_FILE`, registered as ``tuned`` whenever the file exists)
dominated ``flyable`` on fresh training seeds on both objectives, as the file records
(:func:`default_formulation`). Add a formulation with :func:`register_formulation`
(or a literal entry below); ``benchmarks/reproduction/reproduce_paper.py --formulation NAME``
then trains it beside the paper's. A tuning result file becomes a formulation with
:func:`formulation_from_params`.
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Mapping
from typing import Any, NamedTuple

from experiments.params import DEFAULT_EPISODES, load_param_file
from experiments.presets import (
    TRACKING_ELEVATOR_OFFSETS_RAD,
    TRACKING_Q_EDGES_RADPS,
    TRACKING_THETA_EDGES_RAD,
    get_preset,
)

__all__ = [
    "DEFAULT_FORMULATION",
    "FORMULATIONS",
    "HAND_MADE_DEFAULT",
    "MAIN_FORMULATIONS",
    "TUNED_PARAMS_FILE",
    "Formulation",
    "default_formulation",
    "formulation_from_params",
    "get_formulation",
    "register_formulation",
    "register_tuned",
    "resolve_tabularq_kwargs",
]

#: The hand-made default: what ``make main`` trains first unless a tuned point beat it.
HAND_MADE_DEFAULT = "flyable"
#: The tuning study's chosen point as a parameter file
#: (``benchmarks/tuning_study/tuning_benchmark.py --register`` writes it).
TUNED_PARAMS_FILE = pathlib.Path(__file__).resolve().with_name("tuned_params.json")

#: Training conditions of the paper (section 4, Table 5): 5 s episodes, theta_des 1 deg,
#: theta0 uniform in [0, 2] deg, cruise derivatives, the paper's reward.
PAPER_TASK: dict[str, Any] = {
    "phase": "cruise",
    "reference": "constant",
    "reward": "paper",
    "theta0_range_deg": (0.0, 2.0),
    "episode_seconds": 5.0,
}


class Formulation(NamedTuple):
    """``(task_kwargs, tabularq_kwargs, episodes)`` plus a label and a one-line description.

    :ivar task_kwargs: keyword arguments of the training env (``ChakaPitchVecEnv``).
    :ivar tabularq_kwargs: keyword arguments of ``TabularQ``; ``"preset"`` names a preset.
    :ivar episodes: training episodes of the full budget.
    :ivar label: short name for tables and plots.
    :ivar description: one line for reports.
    :ivar flight: how the FAA policy is flown, keywords of
        :class:`envs.flight_policy.HeldFilteredPolicy` (``hold_steps``, ``lowpass_tau_s``);
        empty: the FAA policy as it is.
    """

    task_kwargs: Mapping[str, Any]
    tabularq_kwargs: Mapping[str, Any]
    episodes: int
    label: str = ""
    description: str = ""
    flight: Mapping[str, Any] = {}


FORMULATIONS: dict[str, Formulation] = {
    "paper_mdp": Formulation(
        {**PAPER_TASK, "observation": "mdp"},
        {"preset": "paper_mdp"},
        20_000,
        "MDP",
        "paper: observe [theta - theta_des, q], Table 5 bins, 21 levels, reward Eqs. 11-13",
    ),
    "paper_pomdp": Formulation(
        {**PAPER_TASK, "observation": "pomdp"},
        {"preset": "paper_pomdp"},
        20_000,
        "POMDP",
        "paper: observe theta - theta_des only, Table 5 bins, 21 levels, reward Eqs. 11-13",
    ),
}


def resolve_tabularq_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``TabularQ`` keywords: the preset named by ``kwargs["preset"]`` updated by the rest.

    :param kwargs: keywords, optionally with ``"preset"``.
    """
    kwargs = dict(kwargs)
    name = kwargs.pop("preset", None)
    return {**(get_preset(name) if name else {}), **kwargs}


def get_formulation(name: str) -> Formulation:
    """The registered formulation ``name``.

    :param name: a key of :data:`FORMULATIONS`.
    :raises ValueError: for an unknown name (the message lists the registered ones).
    """
    if name not in FORMULATIONS:
        raise ValueError(f"unknown formulation {name!r}; registered: {sorted(FORMULATIONS)}")
    return FORMULATIONS[name]


def register_formulation(name: str, formulation: Formulation, overwrite: bool = False) -> None:
    """Add a formulation to the registry.

    :param name: registry key.
    :param formulation: the formulation.
    :param overwrite: replace an existing entry instead of raising.
    :raises ValueError: if ``name`` exists and ``overwrite`` is False, or the episode count
        is not a positive integer.
    """
    if name in FORMULATIONS and not overwrite:
        raise ValueError(f"formulation {name!r} is already registered")
    if int(formulation.episodes) != formulation.episodes or formulation.episodes < 1:
        raise ValueError(f"episodes must be a positive integer, got {formulation.episodes}")
    FORMULATIONS[name] = formulation


# ------------------------------------------------------------------ the formulation ladder
# Each rung adds one change to the one before; benchmarks/formulation/formulation_study.py
# trains and evaluates them all. The last rung is the improved formulation ("tracking").
_TRIM = {**PAPER_TASK, "observation": "mdp", "action_mode": "trim_offset"}
_FINE_LEVELS = [float(v) for v in TRACKING_ELEVATOR_OFFSETS_RAD]
_FINE_EDGES = [[float(v) for v in TRACKING_THETA_EDGES_RAD],
               [float(v) for v in TRACKING_Q_EDGES_RADPS]]
_TRACKING_TQ = {"preset": "tracking_mdp"}
FORMULATIONS.update({
    "ladder_trim_centred": Formulation(
        _TRIM, {"preset": "paper_mdp"}, 20_000, "+trim-centred levels",
        "paper MDP, but the 21 levels are offsets from trim (a level sits at trim)",
    ),
    "ladder_fine_levels": Formulation(
        _TRIM,
        {"preset": "paper_mdp", "action_levels": _FINE_LEVELS},
        20_000, "+fine levels",
        "+ 19 offsets from trim, finest near trim (0, +-1, +-2 ... +-128 mrad, +-0.25 rad)",
    ),
    "ladder_fine_bins": Formulation(
        _TRIM,
        {"preset": "paper_mdp", "action_levels": _FINE_LEVELS, "obs_edges": _FINE_EDGES},
        20_000, "+fine bins",
        "+ geometric theta/q edges finest at zero (0.1 mrad, 0.2 mrad/s)",
    ),
    "ladder_tracking_reward": Formulation(
        {**_TRIM, "reward": "tracking_tight"}, {**_TRACKING_TQ, "gamma": 0.994}, 20_000,
        "+tracking reward",
        "+ reward tracking_tight (quadratic error/rate cost, small bonuses) and its schedules "
        "(gamma 0.994: a 1.7 s horizon at 100 Hz)",
    ),
    "ladder_10hz": Formulation(
        {**_TRIM, "reward": "tracking_tight", "dt_s": 0.1}, _TRACKING_TQ, 320_000, "+10 Hz",
        "+ decisions at 10 Hz in training (dt 0.1 s, gamma 0.94: the same 1.7 s horizon; "
        "320,000 episodes = 16 M steps)",
    ),
    "tracking": Formulation(
        {**_TRIM, "reward": "tracking_tight", "dt_s": 0.1, "theta0_range_deg": (-1.0, 3.0),
         "turbulence_sigma_mps": 5.0},
        _TRACKING_TQ, 320_000, "tracking",
        "+ wider start (theta0 in [-1, 3] deg) and Dryden turbulence (sigma_w 5 m/s) in "
        "training; flown at 100 Hz",
    ),
    # the flyable controller: trained through the regional-jet elevator servo and flown with
    # a low-pass on the FAA output that takes the sensor noise out of the elevator
    "flyable": Formulation(
        {**_TRIM, "reward": "tracking_tight", "dt_s": 0.1, "theta0_range_deg": (-1.0, 3.0),
         "turbulence_sigma_mps": 5.0, "servo_time_constant_s": 0.05,
         "servo_rate_limit_dps": 40.0},
        _TRACKING_TQ, 320_000, "flyable",
        "+ the elevator servo (tau 0.05 s, 40 deg/s) in training; flown with a 0.05 s "
        "low-pass on the FAA output",
        flight={"lowpass_tau_s": 0.05},
    ),
})



def formulation_from_params(path: str | os.PathLike[str]) -> tuple[str, Formulation]:
    """A formulation from a parameter file, named ``params:<file stem>``.

    The episode budget is the file's ``training.total_timesteps`` over the episode length
    (:data:`experiments.params.DEFAULT_EPISODES` when absent).

    :param path: a file written by :func:`experiments.params.save_params`
    :return: ``(name, formulation)``; nothing is registered
    """
    import envs

    doc = load_param_file(path)
    task_kwargs, tabq_kwargs = dict(doc["task_kwargs"]), dict(doc["tabularq_kwargs"])
    steps = envs.make_task_config(**task_kwargs).episode_steps
    total = (doc.get("training") or {}).get("total_timesteps")
    episodes = max(1, int(total) // steps) if total else DEFAULT_EPISODES
    stem = pathlib.Path(path).stem
    return f"params:{stem}", Formulation(task_kwargs, tabq_kwargs, episodes, stem,
                                         f"tuned parameters from {path}",
                                         flight=dict(doc["flight"]))


def register_tuned(path: str | os.PathLike[str] = TUNED_PARAMS_FILE) -> bool:
    """Register the parameter file ``path`` as the formulation ``tuned`` (when it exists).

    :param path: a parameter file whose ``study.selection`` records the choice on fresh
        seeds (``dominates_default``: whether it dominated the hand-made default there)
    :return: whether ``tuned`` should be the default (False when there is no file)
    :raises ValueError: for a file that is not a parameter file
    """
    path = pathlib.Path(path)
    if not path.is_file():
        return False
    _, formulation = formulation_from_params(path)
    selection = (load_param_file(path).get("study") or {}).get("selection") or {}
    FORMULATIONS["tuned"] = formulation._replace(
        label="tuned", description=f"the tuning study's chosen point ({path.name}); "
                                   f"{selection.get('verdict', 'no recorded verdict')}")
    return bool(selection.get("dominates_default", False))


def default_formulation(path: str | os.PathLike[str] = TUNED_PARAMS_FILE) -> str:
    """``tuned`` if the tuned parameter file ``path`` records that it dominated the hand-made
    default on fresh seeds on both objectives, else :data:`HAND_MADE_DEFAULT`."""
    return "tuned" if register_tuned(path) else HAND_MADE_DEFAULT


#: The formulation ``make main`` trains and flies first, ``benchmarks/fly.py`` and the docs'
#: quick start use (see :func:`default_formulation`).
DEFAULT_FORMULATION = default_formulation()

#: What ``make main`` trains by default: the default formulation beside the paper's two.
MAIN_FORMULATIONS: tuple[str, ...] = tuple(
    dict.fromkeys((DEFAULT_FORMULATION, "paper_mdp", "paper_pomdp")))
