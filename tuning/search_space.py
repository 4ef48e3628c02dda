"""What a trial may change, group by group, and the parametrised families it draws from.

Groups (``--groups``; the four first are the default):

``reward``
    Fields of :class:`envs.reward.RewardConfig` on top of a base preset (``--reward-base``,
    default ``"paper"``): ``err_weight`` (log-uniform 1 ... 1000) and ``q_weight``
    (log-uniform 0.5 ... 500), the quadratic cost on the elevator change
    ``delta_e_change_weight`` (log-uniform from 0.01, i.e. nearly off, to 100 1/rad),
    ``bonus_scale`` (log-uniform 1e-4 ... 1 times the base bonuses), one scale each for the
    error and pitch-rate bonus thresholds (log-uniform 0.5 ... 20 times the base
    thresholds), and ``quadratic_always`` (pay the quadratic cost on every step or, as the
    paper, only when no bonus is paid).
``bins``
    theta-error and q edges from the symmetric geometric family :func:`geometric_edges`:
    per side ``n`` cells whose widths grow by a ratio ``growth`` and add up to ``span``
    (so the smallest width is ``span (g - 1) / (g^n - 1)``), then a catch-all cell to the
    outer limit (10, as Table 5). The theta edges (``n`` 3 ... 14, ``growth`` 1 ... 2,
    ``span`` log-uniform 0.004 ... 0.1 rad) have an edge at 0 like Table 5's; the q edges
    (``n`` 2 ... 8, ``growth`` 1 ... 3, ``span`` log-uniform 0.01 ... 0.5 rad/s) a central
    cell like Table 5's ``+-0.005``. Always strictly increasing.
``schedules``
    Linear epsilon and learning-rate schedules: start value (log-uniform, epsilon
    0.02 ... 0.5, learning rate 0.002 ... 0.5) and end value as a fraction of the start
    (log-uniform, epsilon 0.02 ... 1, learning rate 0.01 ... 1).
``faa``
    TabularQ's FAA membership width ``faa_sigma_scale`` (log-uniform 0.125 ... 2; sigma as
    a fraction of the cell width, 0.5 is the paper's half a cell) and ``faa_window`` (one of
    None = all cells, 1, 2, 4). Both only change how the learned table is read, not the
    training (``train_with_faa`` stays False).
``gamma`` (optional)
    the discount factor, ``1 - gamma`` log-uniform in [0.001, 0.1].
``actions`` (optional)
    the number of elevator levels (11, 21, 31 or 41) and whether the grid is shifted so that
    one level sits at the cruise trim elevator (Table 5's 21 levels miss it).
``training`` (optional)
    the training conditions that made the improved formulation track: the decision step in
    training ``dt_s`` (0.01, 0.05 or 0.1 s; the table is always flown at 0.01 s), Dryden
    turbulence in training ``turbulence_sigma_mps`` (uniform 0 ... 10 m/s) and a margin
    widening the initial pitch range ``theta0_range_deg`` on both sides (uniform 0 ... 2 deg).
``elevator_cost`` (optional)
    the reward's ``elevator_offset_weight`` (log-uniform 0.1 ... 100 1/rad): a cost on the
    elevator's distance from trim.

Every ``suggest_*`` function takes an Optuna trial and a
:class:`experiments.params.TrialSpec` to modify, so a group that is not tuned keeps the base
values. The edge family is :func:`experiments.presets.geometric_edges`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import optuna

from experiments.params import TrialSpec
from experiments.presets import geometric_edges
from sb3_tabq.schedules import linear_schedule

GROUPS = ("reward", "bins", "schedules", "faa", "gamma", "actions", "training",
          "elevator_cost")
DEFAULT_GROUPS = ("reward", "bins", "schedules", "faa")
ELEVATOR_LIMIT_RAD = 0.25

__all__ = [
    "DEFAULT_GROUPS",
    "GROUPS",
    "parse_groups",
    "suggest",
    "trim_centred_levels",
]


def parse_groups(spec: str | Sequence[str]) -> tuple[str, ...]:
    """``"reward,bins"`` (or a list) -> validated group names; ``"all"`` is every group.

    :raises ValueError: naming unknown groups
    """
    names = [g.strip() for g in (spec.split(",") if isinstance(spec, str) else spec)]
    names = [g for g in names if g]
    if names == ["all"]:
        return GROUPS
    unknown = sorted(set(names) - set(GROUPS))
    if unknown:
        raise ValueError(f"unknown tuning group(s) {unknown}; valid: {list(GROUPS)} or 'all'")
    return tuple(dict.fromkeys(names))


def trim_centred_levels(n_levels: int, trim_rad: float,
                        limit_rad: float = ELEVATOR_LIMIT_RAD) -> np.ndarray:
    """Elevator levels with Table 5's spacing ``2 limit / (n - 1)``, shifted so that one level
    is the trim elevator; levels beyond the limits are replaced by the limits themselves.

    :param n_levels: levels of the unshifted grid (odd, >= 3)
    :param trim_rad: the trim elevator, inside the limits
    :param limit_rad: the elevator limit
    """
    if n_levels < 3:
        raise ValueError(f"n_levels must be >= 3, got {n_levels}")
    if not abs(trim_rad) < limit_rad:
        raise ValueError(f"trim {trim_rad} rad lies outside the limits +-{limit_rad}")
    step = 2.0 * limit_rad / (n_levels - 1)
    k = np.arange(-n_levels, n_levels + 1)
    levels = trim_rad + step * k
    inside = levels[(levels > -limit_rad) & (levels < limit_rad)]
    return np.unique(np.round(np.r_[-limit_rad, inside, limit_rad], 12))


# --------------------------------------------------------------------------- groups
def _base_reward(spec: TrialSpec) -> dict[str, Any]:
    reward = spec.task_kwargs.get("reward", "paper")
    if isinstance(reward, str):
        return {"preset": reward}
    if isinstance(reward, dict):
        return dict(reward)
    raise ValueError(f"the reward base must be a preset name or dict, got {reward!r}")


def suggest_reward(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Reward weights and thresholds on top of the base preset (see the module docstring)."""
    from envs.reward import get_reward_config

    reward = _base_reward(spec)
    base = get_reward_config(reward)
    err_scale = trial.suggest_float("reward.err_threshold_scale", 0.5, 20.0, log=True)
    q_scale = trial.suggest_float("reward.q_threshold_scale", 0.5, 20.0, log=True)
    reward.update(
        err_weight=trial.suggest_float("reward.err_weight", 1.0, 1000.0, log=True),
        q_weight=trial.suggest_float("reward.q_weight", 0.5, 500.0, log=True),
        delta_e_change_weight=trial.suggest_float(
            "reward.delta_e_change_weight", 0.01, 100.0, log=True),
        bonus_scale=trial.suggest_float("reward.bonus_scale", 1e-4, 1.0, log=True),
        quadratic_always=trial.suggest_categorical("reward.quadratic_always", [False, True]),
        err_thresholds_deg=[t * err_scale for t in base.err_thresholds_deg],
        q_thresholds_degps=[t * q_scale for t in base.q_thresholds_degps],
    )
    get_reward_config(reward)  # validate now: a bad combination fails this trial clearly
    spec.task_kwargs["reward"] = reward


def suggest_bins(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Geometric theta-error edges (edge at 0) and q edges (central cell)."""
    obs = spec.task_kwargs.get("observation", "mdp")
    extra = [k for k in ("observe_error_integral", "observe_previous_action")
             if spec.task_kwargs.get(k)]
    if extra:
        raise ValueError(f"the bins group covers theta error and q only; {extra} add dimensions")
    theta = geometric_edges(
        trial.suggest_int("bins.theta_n_per_side", 3, 14),
        trial.suggest_float("bins.theta_growth", 1.0, 2.0),
        span=trial.suggest_float("bins.theta_span_rad", 0.004, 0.1, log=True),
        zero_edge=True,
    )
    edges = [theta]
    if obs == "mdp":
        edges.append(geometric_edges(
            trial.suggest_int("bins.q_n_per_side", 2, 8),
            trial.suggest_float("bins.q_growth", 1.0, 3.0),
            span=trial.suggest_float("bins.q_span_radps", 0.01, 0.5, log=True),
            zero_edge=False,
        ))
    spec.tabularq_kwargs["obs_edges"] = edges


def suggest_schedules(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Linear epsilon and learning-rate schedules (start, end = start * fraction)."""
    eps0 = trial.suggest_float("schedules.epsilon_start", 0.02, 0.5, log=True)
    eps_frac = trial.suggest_float("schedules.epsilon_end_fraction", 0.02, 1.0, log=True)
    lr0 = trial.suggest_float("schedules.learning_rate_start", 0.002, 0.5, log=True)
    lr_frac = trial.suggest_float("schedules.learning_rate_end_fraction", 0.01, 1.0, log=True)
    spec.tabularq_kwargs["epsilon"] = linear_schedule(eps0, eps0 * eps_frac)
    spec.tabularq_kwargs["learning_rate"] = linear_schedule(lr0, lr0 * lr_frac)


def suggest_faa(trial: optuna.Trial, spec: TrialSpec) -> None:
    """FAA membership width (fraction of the cell width) and neighbourhood window."""
    spec.tabularq_kwargs["faa_sigma_scale"] = trial.suggest_float(
        "faa.faa_sigma_scale", 0.125, 2.0, log=True)
    spec.tabularq_kwargs["faa_window"] = trial.suggest_categorical(
        "faa.window", [None, 1, 2, 4])


def suggest_gamma(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Discount factor, ``1 - gamma`` log-uniform in [0.001, 0.1]."""
    spec.tabularq_kwargs["gamma"] = 1.0 - trial.suggest_float(
        "gamma.one_minus_gamma", 0.001, 0.1, log=True)


def suggest_actions(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Number of elevator levels, and whether one sits at the cruise trim."""
    from envs.trim import trim

    n = trial.suggest_categorical("actions.n_levels", [11, 21, 31, 41])
    if trial.suggest_categorical("actions.trim_centred", [False, True]):
        phase = spec.task_kwargs.get("phase", "cruise")
        levels = trim_centred_levels(n, trim(phase).delta_e_rad)
    else:
        levels = np.round(np.linspace(-ELEVATOR_LIMIT_RAD, ELEVATOR_LIMIT_RAD, n), 12)
    spec.tabularq_kwargs["action_levels"] = levels


def suggest_training(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Training decision step, training turbulence and a wider initial pitch range."""
    spec.task_kwargs["dt_s"] = trial.suggest_categorical("training.dt_s", [0.01, 0.05, 0.1])
    spec.task_kwargs["turbulence_sigma_mps"] = trial.suggest_float(
        "training.turbulence_sigma_mps", 0.0, 10.0)
    margin = trial.suggest_float("training.theta0_margin_deg", 0.0, 2.0)
    low, high = spec.task_kwargs.get("theta0_range_deg", (0.0, 2.0))
    spec.task_kwargs["theta0_range_deg"] = (float(low) - margin, float(high) + margin)


def suggest_elevator_cost(trial: optuna.Trial, spec: TrialSpec) -> None:
    """The reward's cost on the elevator's distance from trim."""
    from envs.reward import get_reward_config

    reward = _base_reward(spec)
    reward["elevator_offset_weight"] = trial.suggest_float(
        "reward.elevator_offset_weight", 0.1, 100.0, log=True)
    get_reward_config(reward)
    spec.task_kwargs["reward"] = reward


SUGGESTERS: dict[str, Callable[[optuna.Trial, TrialSpec], None]] = {
    "reward": suggest_reward,
    "bins": suggest_bins,
    "schedules": suggest_schedules,
    "faa": suggest_faa,
    "gamma": suggest_gamma,
    "actions": suggest_actions,
    "training": suggest_training,
    "elevator_cost": suggest_elevator_cost,
}


def suggest(trial: optuna.Trial, base: TrialSpec, groups: Sequence[str]) -> TrialSpec:
    """A new :class:`TrialSpec`: ``base`` with every group in ``groups`` drawn by ``trial``.

    :param trial: the Optuna trial
    :param base: the values of the groups that are not tuned
    :param groups: group names (see :data:`GROUPS`)
    """
    spec = base.copy()
    for name in parse_groups(groups):
        SUGGESTERS[name](trial, spec)
    return spec
