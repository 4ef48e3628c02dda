"""Train one parameter set on the batched env and score it without the training reward.

The score is the one the PID is tuned with, :func:`envs.evaluation.evaluation_score`,
applied to the FAA policy of the learned table and averaged over the chosen fixed
evaluation sets (``envs.evaluation.EVALUATION_SETS``; by default :data:`ROBUST_SETS`: the
nominal step, the step in turbulence with sensor noise, the disturbed variable reference
and, where ``envs.evaluation`` has them, the servo sets)::

    score = mean over sets of [ mean_IC ITAE (deg s^2)
                                + effort_weight * mean_IC sum|d dE| (rad)
                                + terminated_penalty * fraction of ICs that left the envelope ]

Lower is better. It never looks at the reward, so trials with different rewards compare
fairly, and a reward that pays for sitting still (the paper's pays its bonuses to a
constant elevator) scores badly.

Two objectives instead of the weighted score (``objectives=("itae", "effort")``, a Pareto
front): ``itae`` is the mean over sets of mean ITAE + terminated_penalty * terminated
fraction (a controller that leaves the envelope is never on the front for its small
effort), ``effort`` the mean over sets of mean sum|d dE| (rad).

Each trial trains on ``n_seeds`` training seeds (``seed``, ``seed + 1``, ...); its value is
the **mean** over the seeds (the worst seed is recorded beside it): the mean is the
expected quality of retraining the parameters, the quantity a user gets, while the worst
of two seeds is a noisy order statistic. Training runs once per seed for the whole budget
(schedules see the true progress); on the first seed a callback scores the policy
``n_evals`` times, at equal fractions of the budget, logs ``eval/score`` to the trial's
TensorBoard run and hands the value to a ``report`` function, which may stop training
(pruning); the other seeds are scored once, at the end.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from experiments.params import TrialSpec
from tuning.search_space import DEFAULT_GROUPS

OBJECTIVES = ("score", "itae", "effort")
#: the robust evaluation sets, in this order, of those ``envs.evaluation`` defines
ROBUST_SET_CANDIDATES = ("nominal", "turbulence_noise", "tracking_disturbed", "servo",
                         "servo_turbulence_noise", "servo_tracking_disturbed")

__all__ = [
    "OBJECTIVES",
    "ROBUST_SETS",
    "ObjectiveConfig",
    "ScoreCallback",
    "objective_values",
    "parse_eval_sets",
    "parse_objectives",
    "robust_sets",
    "score_controller",
    "train_and_score",
]


def robust_sets() -> tuple[str, ...]:
    """The robust score's sets: :data:`ROBUST_SET_CANDIDATES` that ``envs.evaluation`` has."""
    from envs.evaluation import EVALUATION_SETS

    return tuple(s for s in ROBUST_SET_CANDIDATES if s in EVALUATION_SETS)


ROBUST_SETS = robust_sets()


def parse_eval_sets(spec: str | Sequence[str]) -> tuple[str, ...]:
    """``"nominal,tracking"`` (or a list) -> validated set names; ``robust`` expands to
    :data:`ROBUST_SETS`. Duplicates are dropped, the order is kept.

    :raises ValueError: for an empty list or an unknown set (naming it)
    """
    from envs.evaluation import get_evaluation_set

    names = [n.strip() for n in (spec.split(",") if isinstance(spec, str) else spec)]
    out: list[str] = []
    for name in names:
        if not name:
            continue
        out.extend(robust_sets() if name == "robust" else [name])
    if not out:
        raise ValueError(f"no evaluation set given (got {spec!r}); e.g. 'robust' or 'nominal'")
    for name in out:
        get_evaluation_set(name)  # ValueError lists the valid names
    return tuple(dict.fromkeys(out))


def parse_objectives(spec: str | Sequence[str]) -> tuple[str, ...]:
    """``"score"`` (the weighted single objective) or ``"itae,effort"`` (the Pareto pair).

    :raises ValueError: for anything else, naming it
    """
    names = tuple(n.strip() for n in (spec.split(",") if isinstance(spec, str) else spec)
                  if n.strip())
    if names not in (("score",), ("itae", "effort"), ("effort", "itae")):
        raise ValueError(f"objectives must be 'score' or 'itae,effort', got {spec!r}")
    return names


@dataclass
class ObjectiveConfig:
    """How each trial is trained and scored.

    :param total_timesteps: training budget per trial, env steps summed over envs
        (episodes times the task's episode_steps)
    :param n_envs: envs of the batched training env
    :param n_evals: scored evaluations during training (the last one at the end)
    :param eval_sets: evaluation set names averaged in the score
    :param effort_weight: weight of sum|d dE| (rad) against ITAE (deg s^2); the PID's
    :param seed: first training seed (the same for every trial: common random numbers)
    :param base: values of the groups that are not tuned
    :param groups: the tuned groups (kept in the canonical order of
        :data:`tuning.search_space.GROUPS`, so their order never matters)
    :param n_seeds: training seeds per trial (``seed ... seed + n_seeds - 1``); the value
        is the mean over them
    :param objectives: ``("score",)`` or ``("itae", "effort")`` (see the module docstring)
    """

    total_timesteps: int = 2_000_000
    n_envs: int = 4096
    n_evals: int = 8
    eval_sets: tuple[str, ...] = ROBUST_SETS
    effort_weight: float = 1.0
    seed: int = 0
    base: TrialSpec | None = None
    groups: tuple[str, ...] = DEFAULT_GROUPS
    n_seeds: int = 1
    objectives: tuple[str, ...] = ("score",)
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from tuning.search_space import parse_groups

        for name in ("total_timesteps", "n_envs", "n_evals", "n_seeds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.total_timesteps < self.n_envs:
            raise ValueError(f"total_timesteps ({self.total_timesteps}) must be at least "
                             f"n_envs ({self.n_envs})")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        w = self.effort_weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (
                math.isfinite(w) and w >= 0.0):
            raise ValueError(f"effort_weight must be finite and >= 0, got {w!r}")
        self.eval_sets = parse_eval_sets(self.eval_sets)
        self.objectives = parse_objectives(self.objectives)
        if isinstance(self.groups, str):
            self.groups = parse_groups(self.groups)
        if not self.groups:
            raise ValueError("no tuning group given; e.g. 'reward,bins' or 'all'")
        self.groups = parse_groups(self.groups)

    @property
    def multi_objective(self) -> bool:
        """Two objectives (a Pareto front) rather than the weighted score."""
        return len(self.objectives) > 1

    @property
    def train_seeds(self) -> list[int]:
        """The training seeds of every trial."""
        return [self.seed + k for k in range(self.n_seeds)]


def objective_values(parts: Mapping[str, Mapping[str, float]],
                     objectives: Sequence[str]) -> list[float]:
    """The values of ``objectives`` from the per-set parts of :func:`score_controller`.

    :param parts: ``{set: {"itae_deg_s2", "control_effort_rad", "terminated_fraction",
        "score"}}``
    :param objectives: names of :data:`OBJECTIVES`
    """
    from envs.evaluation import TERMINATED_PENALTY

    def mean(fn: Callable[[Mapping[str, float]], float]) -> float:
        return float(np.mean([fn(p) for p in parts.values()]))

    fns = {
        "score": lambda p: p["score"],
        "itae": lambda p: p["itae_deg_s2"] + TERMINATED_PENALTY * p["terminated_fraction"],
        "effort": lambda p: p["control_effort_rad"],
    }
    # a diverged rollout's NaN is no value: it counts as ten full penalties, as in the score
    values = [mean(fns[name]) for name in objectives]
    return [v if math.isfinite(v) else 10.0 * TERMINATED_PENALTY for v in values]


def score_controller(
    controller: Any,
    eval_sets: Sequence[str] = ("nominal",),
    task_kwargs: Mapping[str, Any] | None = None,
    effort_weight: float = 1.0,
) -> tuple[float, dict[str, dict[str, float]]]:
    """The tuning score of a controller and its parts per set.

    :param controller: anything with SB3's ``predict``
    :param eval_sets: evaluation set names
    :param task_kwargs: the training task's keywords; only the interface keys
        (observation, action mode, ...) are passed on, the sets fix the conditions
    :param effort_weight: weight of the control effort
    :return: ``(score, {set: {"itae_deg_s2", "control_effort_rad", "terminated_fraction",
        "score"}})``
    """
    from envs.evaluation import controller_interface, evaluation_score, rollout

    overrides = controller_interface(task_kwargs or {})
    parts: dict[str, dict[str, float]] = {}
    for name in eval_sets:
        got = evaluation_score(rollout(controller, name, overrides), effort_weight)
        parts[name] = {k: float(v[0]) for k, v in got.items()}
    score = float(np.mean([p["score"] for p in parts.values()]))
    return score, parts


class ScoreCallback(BaseCallback):
    """Scores the model's FAA policy at given env-step counts during ``learn``.

    :param eval_at: increasing env-step counts at which to score
    :param score_fn: model -> (score, parts)
    :param report: ``(score, step) -> stop``; returning True stops training (pruned)
    """

    def __init__(self, eval_at: Sequence[int], score_fn: Callable[[Any], tuple[float, dict]],
                 report: Callable[[float, int], bool] | None = None):
        super().__init__(verbose=0)
        self.eval_at = list(eval_at)
        self.score_fn = score_fn
        self.report = report
        self.history: list[tuple[int, float]] = []
        self.last_parts: dict[str, Any] = {}
        self.stopped = False

    def _on_step(self) -> bool:
        if not self.eval_at or self.num_timesteps < self.eval_at[0]:
            return True
        while self.eval_at and self.num_timesteps >= self.eval_at[0]:
            self.eval_at.pop(0)
        score, self.last_parts = self.score_fn(self.model)
        self.history.append((self.num_timesteps, score))
        self.logger.record("eval/score", score)
        for set_name, part in self.last_parts.items():
            self.logger.record(f"eval/{set_name}_itae_deg_s2", part["itae_deg_s2"])
            self.logger.record(f"eval/{set_name}_control_effort_rad", part["control_effort_rad"])
        self.logger.dump(step=self.num_timesteps)
        if self.report is not None and self.report(score, self.num_timesteps):
            self.stopped = True
            return False
        return True


def eval_points(total_timesteps: int, n_envs: int, n_evals: int) -> list[int]:
    """Env-step counts of the ``n_evals`` evaluations: equal fractions, the last at the end,
    rounded up to whole vectorised steps (the counts ``learn`` actually reaches)."""
    steps = [math.ceil(total_timesteps * k / n_evals / n_envs) * n_envs
             for k in range(1, n_evals + 1)]
    return sorted(set(steps))


def flown_policy(model: Any, spec: TrialSpec) -> Any:
    """The FAA policy of ``model`` as ``spec`` flies it: wrapped in
    :class:`envs.flight_policy.HeldFilteredPolicy` with ``spec.flight`` (hold, output
    low-pass), or as it is when the spec has no flight settings."""
    if not spec.flight:
        return model.faa_policy()
    from envs.flight_policy import HeldFilteredPolicy

    return HeldFilteredPolicy(model.faa_policy(), **spec.flight)


def train_and_score(
    spec: TrialSpec,
    config: ObjectiveConfig,
    report: Callable[[float, int], bool] | None = None,
    tensorboard_log: str | None = None,
    seed: int | None = None,
) -> tuple[float, dict[str, Any], Any]:
    """Train TabularQ with ``spec`` on ``ChakaPitchVecEnv`` and score its FAA policy.

    :param spec: the parameters
    :param config: budget, envs, evaluation sets
    :param report: see :class:`ScoreCallback`
    :param tensorboard_log: TensorBoard folder of this run (None: none)
    :param seed: training seed (None: ``config.seed``)
    :return: ``(final score, info, model)``; ``info`` has ``parts`` (per set), ``history``
        ``[(steps, score), ...]`` and ``stopped`` (True when ``report`` stopped it)
    """
    import envs
    from sb3_tabq import TabularQ

    seed = config.seed if seed is None else seed
    env = envs.ChakaPitchVecEnv(config.n_envs, seed=seed, **spec.task_kwargs)
    kwargs = {"policy": "TabularQPolicy", **spec.tabularq_kwargs}
    model = TabularQ(env=env, seed=seed, tensorboard_log=tensorboard_log, **kwargs)

    def score_fn(m: Any) -> tuple[float, dict]:
        return score_controller(flown_policy(m, spec), config.eval_sets, spec.task_kwargs,
                                config.effort_weight)

    cb = ScoreCallback(eval_points(config.total_timesteps, config.n_envs, config.n_evals),
                       score_fn, report)
    # log the rollout statistics each time every env has finished one more episode
    model.learn(config.total_timesteps, callback=cb, log_interval=config.n_envs,
                tb_log_name="tabq")
    env.close()
    if not cb.history:
        raise RuntimeError("training ended before the first evaluation")
    info = {"parts": cb.last_parts, "history": cb.history, "stopped": cb.stopped}
    return cb.history[-1][1], info, model
