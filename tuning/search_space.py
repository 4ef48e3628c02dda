"""What a trial may change, group by group, and the parametrised families it draws from.

Groups (``--groups``; the four first are the default):

``reward``
    Fields of :class:`envs.reward.RewardConfig` on top of the base's reward preset:
    ``err_weight`` (log-uniform 1 ... 1000) and ``q_weight`` (log-uniform 0.5 ... 500), the
    quadratic cost on the elevator change, off or on (``reward.delta_e_change_on``) with
    ``delta_e_change_weight`` log-uniform 0.01 ... 100 1/rad,
    ``bonus_scale`` (log-uniform 1e-4 ... 1 times the base bonuses), one scale each for the
    error and pitch-rate bonus thresholds (log-uniform 0.5 ... 20 times the base
    thresholds), and ``quadratic_always`` (pay the quadratic cost on every step or, as the
    paper, only when no bonus is paid).
``bins``
    theta-error and q edges from the symmetric family :func:`experiments.presets.ratio_edges`:
    per side ``n`` edges growing by a ratio ``growth`` up to ``span`` (so the smallest is
    ``span / g^(n - 1)``), then a catch-all cell to the outer limit (10, as Table 5); the
    tracking preset's edges (10 per side doubling to 51.2 mrad and 102.4 mrad/s) are in
    it. The theta edges (``n`` 3 ... 14, ``growth`` 1.1 ... 3, ``span`` log-uniform
    0.004 ... 0.1 rad) have an edge at 0; the q edges (``n`` 2 ... 12, ``growth``
    1.1 ... 3, ``span`` log-uniform 0.01 ... 0.5 rad/s) have the base's layout at 0 (an
    edge, as the tracking preset, or a central cell, as Table 5's ``+-0.005``). Always
    strictly increasing.
``schedules``
    Linear epsilon and learning-rate schedules: start value (log-uniform, epsilon
    0.02 ... 0.5, learning rate 0.002 ... 0.5) and end value as a fraction of the start
    (log-uniform, epsilon 0.02 ... 1, learning rate 0.01 ... 1).
``faa``
    TabularQ's FAA settings (``faa``, the fields of :class:`sb3_tabq.FAAConfig` listed in
    :data:`FAA_SEARCH`): the membership width ``sigma_scale`` (log-uniform 0.125 ... 2;
    sigma as a fraction of the cell width, 0.5 is the paper's half a cell), ``window`` (one
    of None = all cells, 1, 2, 4) and the time constant of the first-order low-pass the FAA
    output is flown through (``flight.lowpass_tau_s``, uniform 0 ... 0.2 s; 0 is none).
    They only change how the learned table is flown, not the training (``train_with_faa``
    stays False).
``gamma`` (optional)
    the discount factor, ``1 - gamma`` log-uniform in [0.001, 0.1].
``actions`` (optional)
    the number of elevator levels (11, 21, 31 or 41), their spacing (``uniform``: Table 5's
    even grid; ``geometric``: offsets from trim ``+-limit g^(k - m)``, k = 1 ... m, finest
    near trim, growth ``g`` uniform 1.3 ... 3, plus the limits themselves) and, for the
    uniform grid of absolute actions, whether it is shifted so that one level sits at the
    cruise trim (Table 5's 21 levels miss it). With ``action_mode="trim_offset"`` the
    levels are offsets from trim and 0 is always one of them.
``training`` (optional)
    the training conditions that made the improved formulation track: the decision step in
    training ``dt_s`` (0.01, 0.05 or 0.1 s; the table is always flown at 0.01 s), Dryden
    turbulence in training ``turbulence_sigma_mps`` (uniform 0 ... 10 m/s), relative sensor
    noise in training ``sensor_noise`` (uniform 0 ... 0.1; the evaluation sets' is 0.1) and
    a margin widening the initial pitch range ``theta0_range_deg`` on both sides (uniform
    0 ... 2 deg), and whether training flies through the elevator servo
    (``training.servo``: the regional-jet actuator of ``envs.evaluation.SERVO``, tau 0.05 s
    and 40 deg/s, as the servo sets fly it; or none).
``elevator_cost`` (optional)
    a cost on the elevator's distance from trim, off or on (``elevator_cost.on``) with the
    reward's ``elevator_offset_weight`` log-uniform 0.1 ... 100 1/rad. (The cost on the
    elevator *rate* is the reward group's ``delta_e_change_weight``.)
``state`` (optional)
    what the table sees beyond the error and pitch rate: ``observe_previous_action`` and
    ``observe_error_integral`` (each on or off). An added dimension gets its bins from the
    ``bins`` group when that is tuned (previous action: ``n`` 2 ... 6 edges per side of
    ratio 1.1 ... 3 spanning log-uniform 0.01 ... 0.2 rad around the trim elevator, central
    cell; error integral: ``n`` 2 ... 6, ratio 1.1 ... 3, span log-uniform 0.002 ... 0.05
    rad s, edge at 0), else fixed ones (4 edges per side, ratio 2, spans 0.1 rad and
    0.02 rad s).

The groups are applied in the order of :data:`GROUPS` (``state`` before ``bins``, which
bins the state's dimensions), whatever order ``--groups`` lists them in.

Every ``suggest_*`` function takes an Optuna trial and a
:class:`experiments.params.TrialSpec` to modify, so a group that is not tuned keeps the base
values. The edge family is :func:`experiments.presets.ratio_edges`. The ``faa`` group is
the flight group (:data:`FLIGHT_GROUPS`): a trial that differs from an earlier one only
there trains nothing (:mod:`tuning.table_cache`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import optuna

from experiments.params import TrialSpec
from experiments.presets import ratio_edges, ratio_edges_of
from sb3_tabq.policies import FAAConfig
from sb3_tabq.schedules import linear_schedule

GROUPS = ("reward", "bins", "schedules", "faa", "gamma", "actions", "training",
          "elevator_cost", "state")
#: the order in which the groups are applied (``state`` decides the dimensions ``bins`` bins)
APPLY_ORDER = ("state", "reward", "bins", "schedules", "faa", "gamma", "actions", "training",
               "elevator_cost")
DEFAULT_GROUPS = ("reward", "bins", "schedules", "faa")
#: groups that only change how a trained table is flown, never the training
FLIGHT_GROUPS = ("faa",)
ELEVATOR_LIMIT_RAD = 0.25

__all__ = [
    "DEFAULT_GROUPS",
    "FLIGHT_GROUPS",
    "base_params",
    "GROUPS",
    "is_flight_param",
    "parse_groups",
    "suggest",
    "trim_centred_levels",
]


def is_flight_param(name: str) -> bool:
    """Whether the Optuna parameter ``name`` belongs to a :data:`FLIGHT_GROUPS` group."""
    return name.split(".", 1)[0] in FLIGHT_GROUPS


def parse_groups(spec: str | Sequence[str]) -> tuple[str, ...]:
    """``"reward,bins"`` (or a list) -> validated group names in the canonical order of
    :data:`GROUPS` (so ``"bins,reward"`` and ``"reward,bins"`` are one configuration);
    ``"all"`` is every group.

    :raises ValueError: naming unknown groups
    """
    names = [g.strip() for g in (spec.split(",") if isinstance(spec, str) else spec)]
    names = [g for g in names if g]
    if names == ["all"]:
        return GROUPS
    unknown = sorted(set(names) - set(GROUPS))
    if unknown:
        raise ValueError(f"unknown tuning group(s) {unknown}; valid: {list(GROUPS)} or 'all'")
    return tuple(g for g in GROUPS if g in names)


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
    change_on = trial.suggest_categorical("reward.delta_e_change_on", [False, True])
    reward.update(
        err_weight=trial.suggest_float("reward.err_weight", 1.0, 1000.0, log=True),
        q_weight=trial.suggest_float("reward.q_weight", 0.5, 500.0, log=True),
        delta_e_change_weight=trial.suggest_float(
            "reward.delta_e_change_weight", 0.01, 100.0, log=True) if change_on else 0.0,
        bonus_scale=trial.suggest_float("reward.bonus_scale", 1e-4, 1.0, log=True),
        quadratic_always=trial.suggest_categorical("reward.quadratic_always", [False, True]),
        err_thresholds_deg=[t * err_scale for t in base.err_thresholds_deg],
        q_thresholds_degps=[t * q_scale for t in base.q_thresholds_degps],
    )
    get_reward_config(reward)  # validate now: a bad combination fails this trial clearly
    spec.task_kwargs["reward"] = reward


def _zero_edge(spec: TrialSpec, dim: int, default: bool) -> bool:
    """Whether the base's edges of dimension ``dim`` have an edge at 0 (an odd count)."""
    edges = list(spec.tabularq_kwargs.get("obs_edges") or [])
    return default if dim >= len(edges) or edges[dim] is None else len(edges[dim]) % 2 == 1


def suggest_bins(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Theta-error edges (edge at 0) and q edges (the base's layout at 0) growing by a
    ratio, and the state's extra dimensions."""
    obs = spec.task_kwargs.get("observation", "mdp")
    theta = ratio_edges(
        trial.suggest_int("bins.theta_n_per_side", 3, 14),
        trial.suggest_float("bins.theta_growth", 1.1, 3.0),
        span=trial.suggest_float("bins.theta_span_rad", 0.004, 0.1, log=True),
        zero_edge=True,
    )
    edges = [theta]
    if obs == "mdp":
        edges.append(ratio_edges(
            trial.suggest_int("bins.q_n_per_side", 2, 12),
            trial.suggest_float("bins.q_growth", 1.1, 3.0),
            span=trial.suggest_float("bins.q_span_radps", 0.01, 0.5, log=True),
            zero_edge=_zero_edge(spec, 1, False),
        ))
    if spec.task_kwargs.get("observe_error_integral"):
        edges.append(ratio_edges(
            trial.suggest_int("bins.integral_n_per_side", 2, 6),
            trial.suggest_float("bins.integral_growth", 1.1, 3.0),
            span=trial.suggest_float("bins.integral_span_rads", 0.002, 0.05, log=True),
            zero_edge=True,
        ))
    if spec.task_kwargs.get("observe_previous_action"):
        edges.append(_previous_action_edges(
            spec,
            trial.suggest_int("bins.previous_action_n_per_side", 2, 6),
            trial.suggest_float("bins.previous_action_growth", 1.1, 3.0),
            trial.suggest_float("bins.previous_action_span_rad", 0.01, 0.2, log=True),
        ))
    spec.tabularq_kwargs["obs_edges"] = edges


def _trim_rad(spec: TrialSpec) -> float:
    from envs.trim import trim

    return float(trim(spec.task_kwargs.get("phase", "cruise")).delta_e_rad)


def _previous_action_edges(spec: TrialSpec, n: int, growth: float, span: float) -> np.ndarray:
    """Edges of the previous elevator (rad, absolute), a central cell at the trim elevator."""
    edges = ratio_edges(n, growth, span=span, zero_edge=False)
    edges[1:-1] += _trim_rad(spec)  # the catch-all cells keep the outer limits
    return edges


def suggest_state(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Previous action and error integral in the state, with fixed bins for new dimensions
    (the bins group, applied after this one, replaces them when it is tuned)."""
    prev = trial.suggest_categorical("state.observe_previous_action", [False, True])
    integral = trial.suggest_categorical("state.observe_error_integral", [False, True])
    spec.task_kwargs["observe_previous_action"] = prev
    spec.task_kwargs["observe_error_integral"] = integral
    n_base = 2 if spec.task_kwargs.get("observation", "mdp") == "mdp" else 1
    edges = list(spec.tabularq_kwargs["obs_edges"])[:n_base]
    if integral:
        edges.append(ratio_edges(4, 2.0, span=0.02, zero_edge=True))
    if prev:
        edges.append(_previous_action_edges(spec, 4, 2.0, 0.1))
    spec.tabularq_kwargs["obs_edges"] = edges


def suggest_schedules(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Linear epsilon and learning-rate schedules (start, end = start * fraction)."""
    eps0 = trial.suggest_float("schedules.epsilon_start", 0.02, 0.5, log=True)
    eps_frac = trial.suggest_float("schedules.epsilon_end_fraction", 0.02, 1.0, log=True)
    lr0 = trial.suggest_float("schedules.learning_rate_start", 0.002, 0.5, log=True)
    lr_frac = trial.suggest_float("schedules.learning_rate_end_fraction", 0.01, 1.0, log=True)
    spec.tabularq_kwargs["epsilon"] = linear_schedule(eps0, eps0 * eps_frac)
    spec.tabularq_kwargs["learning_rate"] = linear_schedule(lr0, lr0 * lr_frac)


#: the ``FAAConfig`` fields the ``faa`` group draws: field -> (Optuna name, draw). The names
#: are those of earlier studies, so their storages and result files stay comparable.
FAA_SEARCH: dict[str, tuple[str, Callable[[optuna.Trial, str], Any]]] = {
    "sigma_scale": ("faa.faa_sigma_scale",
                    lambda trial, name: trial.suggest_float(name, 0.125, 2.0, log=True)),
    "window": ("faa.window", lambda trial, name: trial.suggest_categorical(name, [None, 1, 2, 4])),
}


def suggest_faa(trial: optuna.Trial, spec: TrialSpec) -> None:
    """The FAA settings of :data:`FAA_SEARCH` (membership width as a fraction of the cell
    width, neighbourhood window) over the spec's, and the time constant of the low-pass the
    FAA output is flown through (0: none)."""
    drawn = {field: draw(trial, name) for field, (name, draw) in FAA_SEARCH.items()}
    base = FAAConfig.from_value(spec.tabularq_kwargs.get("faa"))
    spec.tabularq_kwargs["faa"] = base.replace(**drawn)
    spec.flight["lowpass_tau_s"] = trial.suggest_float("faa.lowpass_tau_s", 0.0, 0.2)


def suggest_gamma(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Discount factor, ``1 - gamma`` log-uniform in [0.001, 0.1]."""
    spec.tabularq_kwargs["gamma"] = 1.0 - trial.suggest_float(
        "gamma.one_minus_gamma", 0.001, 0.1, log=True)


def suggest_actions(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Number of elevator levels, their spacing, and whether one sits at the cruise trim."""
    n = trial.suggest_categorical("actions.n_levels", [11, 21, 31, 41])
    spacing = trial.suggest_categorical("actions.spacing", ["uniform", "geometric"])
    growth = trial.suggest_float("actions.geometric_growth", 1.3, 3.0)
    offsets_mode = spec.task_kwargs.get("action_mode", "absolute") == "trim_offset"
    if spacing == "geometric":
        m = (n - 1) // 2
        half = ELEVATOR_LIMIT_RAD * growth ** (np.arange(1, m + 1) - float(m))
        offsets = np.r_[-half[::-1], 0.0, half]
        if offsets_mode:
            levels = offsets
        else:
            # around trim, and the full authority at both limits
            inside = np.clip(offsets + _trim_rad(spec), -ELEVATOR_LIMIT_RAD, ELEVATOR_LIMIT_RAD)
            levels = np.unique(np.r_[-ELEVATOR_LIMIT_RAD, inside, ELEVATOR_LIMIT_RAD])
    elif offsets_mode:
        levels = np.linspace(-ELEVATOR_LIMIT_RAD, ELEVATOR_LIMIT_RAD, n)
    elif trial.suggest_categorical("actions.trim_centred", [False, True]):
        levels = trim_centred_levels(n, _trim_rad(spec))
    else:
        levels = np.linspace(-ELEVATOR_LIMIT_RAD, ELEVATOR_LIMIT_RAD, n)
    spec.tabularq_kwargs["action_levels"] = np.round(levels, 12)


def suggest_training(trial: optuna.Trial, spec: TrialSpec) -> None:
    """Training decision step, training turbulence and a wider initial pitch range."""
    spec.task_kwargs["dt_s"] = trial.suggest_categorical("training.dt_s", [0.01, 0.05, 0.1])
    spec.task_kwargs["turbulence_sigma_mps"] = trial.suggest_float(
        "training.turbulence_sigma_mps", 0.0, 10.0)
    spec.task_kwargs["sensor_noise"] = trial.suggest_float("training.sensor_noise", 0.0, 0.1)
    servo = trial.suggest_categorical("training.servo", [False, True])
    spec.task_kwargs.update(_servo_keywords(servo))
    margin = trial.suggest_float("training.theta0_margin_deg", 0.0, 2.0)
    low, high = spec.task_kwargs.get("theta0_range_deg", (0.0, 2.0))
    spec.task_kwargs["theta0_range_deg"] = (float(low) - margin, float(high) + margin)


def _servo_keywords(on: bool) -> dict[str, Any]:
    """Task keywords of the evaluation sets' elevator servo (on) or of no servo (off)."""
    from envs.evaluation import SERVO

    return dict(SERVO) if on else {k: None for k in SERVO}


def suggest_elevator_cost(trial: optuna.Trial, spec: TrialSpec) -> None:
    """The reward's cost on the elevator's distance from trim."""
    from envs.reward import get_reward_config

    reward = _base_reward(spec)
    on = trial.suggest_categorical("elevator_cost.on", [False, True])
    reward["elevator_offset_weight"] = trial.suggest_float(
        "reward.elevator_offset_weight", 0.1, 100.0, log=True) if on else 0.0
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
    "state": suggest_state,
}


def _linear_point(value: Any) -> tuple[float, float] | None:
    """``(start, end / start)`` of a linear schedule over the whole run, else None."""
    if all(hasattr(value, a) for a in ("start", "end", "end_fraction")):
        if value.end_fraction == 1.0 and value.start > 0:
            return float(value.start), float(value.end) / float(value.start)
    return None


def _reward_point(base: TrialSpec, chosen: Sequence[str]) -> dict[str, Any]:
    """The ``reward`` and ``elevator_cost`` values that give back the base's reward."""
    from envs.reward import get_reward_config

    reward = get_reward_config(_base_reward(base))
    point: dict[str, Any] = {}
    if "reward" in chosen:
        point.update({"reward.err_threshold_scale": 1.0, "reward.q_threshold_scale": 1.0,
                      "reward.err_weight": reward.err_weight,
                      "reward.q_weight": reward.q_weight,
                      "reward.delta_e_change_on": reward.delta_e_change_weight > 0,
                      "reward.bonus_scale": reward.bonus_scale,
                      "reward.quadratic_always": reward.quadratic_always})
        if reward.delta_e_change_weight > 0:
            point["reward.delta_e_change_weight"] = reward.delta_e_change_weight
    if "elevator_cost" in chosen:
        point["elevator_cost.on"] = reward.elevator_offset_weight > 0
        if reward.elevator_offset_weight > 0:
            point["reward.elevator_offset_weight"] = reward.elevator_offset_weight
    return point


def _bins_point(base: TrialSpec) -> dict[str, Any]:
    """The ``bins`` values of the base's theta and q edges, where they are of the family."""
    edges = list(base.tabularq_kwargs.get("obs_edges") or [])
    point: dict[str, Any] = {}
    names = ["theta"] + (["q"] if base.task_kwargs.get("observation", "mdp") == "mdp" else [])
    span_names = {"theta": "bins.theta_span_rad", "q": "bins.q_span_radps"}
    for dim, name in enumerate(names):
        family = ratio_edges_of(edges[dim]) if dim < len(edges) else None
        if family is None:
            continue
        n, ratio, span, _ = family
        point.update({f"bins.{name}_n_per_side": n, f"bins.{name}_growth": ratio,
                      span_names[name]: span})
    return point


def base_params(base: TrialSpec, groups: Sequence[str]) -> dict[str, Any]:
    """The Optuna parameters of ``groups`` that reproduce ``base``, for
    ``study.enqueue_trial``: the study's first trial is then the base itself.

    Covered: ``reward`` (the base preset's weights, its bonuses and thresholds unscaled),
    ``bins`` (theta and q edges of the :func:`experiments.presets.ratio_edges` family, as the
    tracking preset's), ``state`` (what the base observes), ``elevator_cost`` (the base's
    cost, off when it has none), ``schedules`` (linear schedules over the whole run),
    ``faa`` and ``gamma``; other groups (``actions``, ``training``), edges of another
    family, and values outside a group's range are left to the sampler.

    :param base: the values of the untuned groups (e.g. a registered formulation's)
    :param groups: the tuned groups
    """
    chosen, tq, point = parse_groups(groups), base.tabularq_kwargs, {}
    point.update(_reward_point(base, chosen))
    if "state" in chosen:
        point["state.observe_previous_action"] = bool(
            base.task_kwargs.get("observe_previous_action", False))
        point["state.observe_error_integral"] = bool(
            base.task_kwargs.get("observe_error_integral", False))
    if "bins" in chosen:
        point.update(_bins_point(base))
    if "schedules" in chosen:
        for key in ("epsilon", "learning_rate"):
            got = _linear_point(tq.get(key))
            if got is not None:
                point[f"schedules.{key}_start"], point[f"schedules.{key}_end_fraction"] = got
    if "faa" in chosen:
        faa = FAAConfig.from_value(tq.get("faa"))
        point.update({name: getattr(faa, field) for field, (name, _) in FAA_SEARCH.items()})
        point["faa.lowpass_tau_s"] = float(base.flight.get("lowpass_tau_s", 0.0))
    if "gamma" in chosen and "gamma" in tq:
        point["gamma.one_minus_gamma"] = 1.0 - float(tq["gamma"])
    # the groups' own distributions, from draws that reach every branch: a value outside
    # its range is left out
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    dists: dict[str, Any] = {}
    for _ in range(32):
        trial = study.ask()
        suggest(trial, base, groups)
        dists.update(trial.distributions)
        study.tell(trial, 0.0)
    return {k: v for k, v in point.items() if k in dists and _inside(dists[k], v)}


def _inside(dist: optuna.distributions.BaseDistribution, value: Any) -> bool:
    if isinstance(dist, optuna.distributions.CategoricalDistribution):
        return value in dist.choices
    rel = 1e-9 * max(1.0, abs(dist.high))  # round-off of end / start
    return dist.low - rel <= value <= dist.high + rel


def suggest(trial: optuna.Trial, base: TrialSpec, groups: Sequence[str]) -> TrialSpec:
    """A new :class:`TrialSpec`: ``base`` with every group in ``groups`` drawn by ``trial``.

    :param trial: the Optuna trial
    :param base: the values of the groups that are not tuned
    :param groups: group names (see :data:`GROUPS`)
    """
    spec = base.copy()
    chosen = parse_groups(groups)
    for name in APPLY_ORDER:
        if name in chosen:
            SUGGESTERS[name](trial, spec)
    return spec
