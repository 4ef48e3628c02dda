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

The scale-free pair (``objectives=("itae_ratio", "effort_ratio")``, :data:`RATIO_OBJECTIVES`)
divides, on each set, the controller's mean ITAE and effort by the tuned PID's on that set
(:func:`reference_parts`) and combines the sets by the geometric mean::

    itae_ratio   = (prod over sets of ITAE_set / ITAE_PID,set) ^ (1 / n_sets)
    effort_ratio = (prod over sets of effort_set / effort_PID,set) ^ (1 / n_sets)

so a set whose numbers are 100 times larger (a 20 s variable reference against a 5 s step)
counts exactly as much as any other, and 1 is the PID's level on both. Envelope exits are
not added to these values: they are a constraint, :func:`exit_fraction` (the largest
fraction of episodes that left the envelope on any set; > 0 is infeasible), which the
study hands to Optuna's ``constraints_func``.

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

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from experiments.params import TrialSpec
from tuning.search_space import DEFAULT_GROUPS

#: the scale-free pair: ratios to the tuned PID per set, geometric mean over sets
RATIO_OBJECTIVES = ("itae_ratio", "effort_ratio")
OBJECTIVES = ("score", "itae", "effort", *RATIO_OBJECTIVES)
#: what each objective is, the names the study gives them (``study.set_metric_names``)
METRIC_NAMES = {
    "score": "score: ITAE + effort_weight * effort + 1000 * exits",
    "itae": "ITAE + 1000 * exits (deg s^2, mean over sets)",
    "effort": "effort sum|d dE| (rad, mean over sets)",
    "itae_ratio": "ITAE / tuned PID's (geometric mean over sets)",
    "effort_ratio": "effort / tuned PID's (geometric mean over sets)",
}
#: per-set ratios are floored here before the logarithm (a zero ITAE is not -inf)
RATIO_FLOOR = 1e-6
#: the ratio of a set whose numbers are not finite (a diverged rollout)
RATIO_OF_NON_FINITE = 1e3
_PAIRS = (("score",), ("itae", "effort"), RATIO_OBJECTIVES)
#: the robust evaluation sets, in this order, of those ``envs.evaluation`` defines
ROBUST_SET_CANDIDATES = ("nominal", "turbulence_noise", "tracking_disturbed", "servo",
                         "servo_turbulence_noise", "servo_tracking_disturbed")

__all__ = [
    "METRIC_NAMES",
    "OBJECTIVES",
    "RATIO_OBJECTIVES",
    "ROBUST_SETS",
    "ObjectiveConfig",
    "ScoreCallback",
    "exit_fraction",
    "fly_cached_seeds",
    "objective_values",
    "parse_eval_sets",
    "parse_objectives",
    "ratio_values",
    "reference_parts",
    "report_flown",
    "robust_sets",
    "score_controller",
    "score_controllers",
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
    """``"score"`` (the weighted single objective), ``"itae,effort"`` (the Pareto pair) or
    ``"itae_ratio,effort_ratio"`` (the scale-free pair; ``"ratio"`` for short).

    :raises ValueError: for anything else, naming it
    """
    names = tuple(n.strip() for n in (spec.split(",") if isinstance(spec, str) else spec)
                  if n.strip())
    if names == ("ratio",):
        return RATIO_OBJECTIVES
    if names not in (*_PAIRS, *(p[::-1] for p in _PAIRS[1:])):
        raise ValueError(f"objectives must be 'score', 'itae,effort' or "
                         f"'itae_ratio,effort_ratio' ('ratio'), got {spec!r}")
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
    :param objectives: ``("score",)``, ``("itae", "effort")`` or :data:`RATIO_OBJECTIVES`
        (see the module docstring)
    :param flight_variants: trials with the same training and new flight parameters (the
        ``faa`` group) queued after each trial that trained, flown from the cached tables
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
    flight_variants: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from tuning.search_space import parse_groups

        fv = self.flight_variants
        if isinstance(fv, bool) or not isinstance(fv, int) or fv < 0:
            raise ValueError(f"flight_variants must be an integer >= 0, got {fv!r}")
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


@functools.cache
def _pid_parts(eval_sets: tuple[str, ...]) -> dict[str, dict[str, float]]:
    from envs.pid import TUNED_GAINS, PIDController

    return score_controller(PIDController(**TUNED_GAINS), eval_sets)[1]


def reference_parts(eval_sets: Sequence[str]) -> dict[str, dict[str, float]]:
    """The tuned PID's (``envs.pid.TUNED_GAINS``) parts on each set, the denominators of
    the ratio objectives (computed once per process; the sets are seeded)."""
    return {k: dict(v) for k, v in _pid_parts(tuple(eval_sets)).items()}


def _geometric_mean(ratios: Sequence[float]) -> float:
    clean = [r if math.isfinite(r) else RATIO_OF_NON_FINITE for r in ratios]
    return float(np.exp(np.mean(np.log(np.maximum(clean, RATIO_FLOOR)))))


def ratio_values(parts: Mapping[str, Mapping[str, float]],
                 reference: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """The scale-free objectives: on each set the ratio of mean ITAE and of mean effort to
    the reference's on that set, combined by the geometric mean over the sets.

    :param parts: the controller's per-set parts (:func:`score_controller`)
    :param reference: the reference's per-set parts on (at least) the same sets
    :return: ``{"itae_ratio", "effort_ratio"}``
    :raises ValueError: if the reference lacks a set or has a non-positive number there
    """
    out = {}
    for name, key in (("itae_ratio", "itae_deg_s2"), ("effort_ratio", "control_effort_rad")):
        ratios = []
        for set_name, part in parts.items():
            ref = reference.get(set_name, {}).get(key)
            if ref is None or not (math.isfinite(ref) and ref > 0):
                raise ValueError(f"the reference has no positive {key} on set {set_name!r}: "
                                 f"{ref!r}")
            ratios.append(float(part[key]) / float(ref))
        out[name] = _geometric_mean(ratios)
    return out


def exit_fraction(parts: Mapping[str, Mapping[str, float]]) -> float:
    """The constraint: the largest fraction of episodes that left the envelope on any set
    (1 where a set's numbers are not finite); feasible when it is 0."""
    worst = 0.0
    for part in parts.values():
        values = [float(part[k]) for k in ("itae_deg_s2", "control_effort_rad",
                                           "terminated_fraction")]
        worst = max(worst, values[2] if all(map(math.isfinite, values)) else 1.0)
    return worst


def objective_values(parts: Mapping[str, Mapping[str, float]],
                     objectives: Sequence[str],
                     reference: Mapping[str, Mapping[str, float]] | None = None) -> list[float]:
    """The values of ``objectives`` from the per-set parts of :func:`score_controller`.

    :param parts: ``{set: {"itae_deg_s2", "control_effort_rad", "terminated_fraction",
        "score"}}``
    :param objectives: names of :data:`OBJECTIVES`
    :param reference: the ratio objectives' per-set denominators (None: the tuned PID's,
        :func:`reference_parts`)
    """
    from envs.evaluation import TERMINATED_PENALTY

    if any(name in RATIO_OBJECTIVES for name in objectives):
        ratios = ratio_values(parts, reference if reference is not None
                              else reference_parts(tuple(parts)))
        return [ratios[name] if name in ratios else objective_values(parts, [name])[0]
                for name in objectives]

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
    return score_controllers([controller], eval_sets, task_kwargs, effort_weight)[0]


def score_controllers(
    controllers: Sequence[Any],
    eval_sets: Sequence[str] = ("nominal",),
    task_kwargs: Mapping[str, Any] | None = None,
    effort_weight: float = 1.0,
) -> list[tuple[float, dict[str, dict[str, float]]]]:
    """:func:`score_controller` of several controllers with the same interface, flown
    together: one batched rollout per set (``envs.evaluation.StackedControllers``, every
    controller on the set's own random streams), the same numbers as one rollout each.

    :return: one ``(score, parts)`` per controller, in order
    """
    from envs.evaluation import (
        StackedControllers,
        controller_interface,
        evaluation_score,
        get_evaluation_set,
        rollout,
    )

    overrides = controller_interface(task_kwargs or {})
    k = len(controllers)
    flown = controllers[0] if k == 1 else StackedControllers(controllers)
    parts: list[dict[str, dict[str, float]]] = [{} for _ in range(k)]
    for name in eval_sets:
        n_ic = len(get_evaluation_set(name).theta0_deg)
        trajs = rollout(flown, name, overrides, repeats=k, same_streams=True)
        got = evaluation_score(trajs, effort_weight, group_size=n_ic)
        for i in range(k):
            parts[i][name] = {key: float(v[i]) for key, v in got.items()}
    return [(float(np.mean([p["score"] for p in one.values()])), one) for one in parts]


class ScoreCallback(BaseCallback):
    """Scores the model's FAA policy at given env-step counts during ``learn``.

    :param eval_at: increasing env-step counts at which to score
    :param score_fn: model -> (score, parts)
    :param report: ``(score, parts, step) -> stop``; returning True stops training (pruned)
    """

    def __init__(self, eval_at: Sequence[int], score_fn: Callable[[Any], tuple[float, dict]],
                 report: Callable[[float, dict, int], bool] | None = None):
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
        if self.report is not None and self.report(score, self.last_parts, self.num_timesteps):
            self.stopped = True
            return False
        return True


def eval_points(total_timesteps: int, n_envs: int, n_evals: int) -> list[int]:
    """Env-step counts of the ``n_evals`` evaluations: equal fractions, the last at the end,
    rounded up to whole vectorised steps (the counts ``learn`` actually reaches)."""
    steps = [math.ceil(total_timesteps * k / n_evals / n_envs) * n_envs
             for k in range(1, n_evals + 1)]
    return sorted(set(steps))


def _make_model(spec: TrialSpec, n_envs: int, seed: int,
                tensorboard_log: str | None = None) -> Any:
    import envs
    from sb3_tabq import TabularQ

    env = envs.ChakaPitchVecEnv(n_envs, seed=seed, **spec.task_kwargs)
    kwargs = {"policy": "TabularQPolicy", **spec.tabularq_kwargs}
    return TabularQ(env=env, seed=seed, tensorboard_log=tensorboard_log, **kwargs)


def _train(spec: TrialSpec, config: ObjectiveConfig, report: Any, tensorboard_log: str | None,
           seed: int) -> tuple[float, dict[str, Any], Any]:
    from envs.flight_policy import flown_with

    model = _make_model(spec, config.n_envs, seed, tensorboard_log)

    def score_fn(m: Any) -> tuple[float, dict]:
        return score_controller(flown_with(m.faa_policy(), spec.flight), config.eval_sets,
                                spec.task_kwargs, config.effort_weight)

    cb = ScoreCallback(eval_points(config.total_timesteps, config.n_envs, config.n_evals),
                       score_fn, report)
    # log the rollout statistics each time every env has finished one more episode
    model.learn(config.total_timesteps, callback=cb, log_interval=config.n_envs,
                tb_log_name="tabq")
    model.env.close()
    if not cb.history:
        raise RuntimeError("training ended before the first evaluation")
    info = {"parts": cb.last_parts, "history": cb.history, "stopped": cb.stopped,
            "trained": True}
    return cb.history[-1][1], info, model


def _cached_model(spec: TrialSpec, seed: int, table: tuple[np.ndarray, np.ndarray]) -> Any:
    """A model of ``spec`` holding a cached final table (no training)."""
    model = _make_model(spec, 1, seed)
    model.env.close()
    q, visited = table
    model.policy.q_np[...] = q
    model.policy.visited_np[...] = visited
    return model


def _flown_info(score: float, parts: dict[str, Any], config: ObjectiveConfig,
                report: Any) -> dict[str, Any]:
    """The info of a cached table's one evaluation, at the end of the budget, reported like
    the training's last one."""
    step = eval_points(config.total_timesteps, config.n_envs, 1)[-1]
    stopped = bool(report is not None and report(score, parts, step))
    return {"parts": parts, "history": [(step, score)], "stopped": stopped, "trained": False}


def _fly_cached(spec: TrialSpec, config: ObjectiveConfig, report: Any, seed: int,
                table: tuple[np.ndarray, np.ndarray]) -> tuple[float, dict[str, Any], Any]:
    """Score a cached final table as ``spec`` flies it (no training)."""
    from envs.flight_policy import flown_with

    model = _cached_model(spec, seed, table)
    score, parts = score_controller(flown_with(model.faa_policy(), spec.flight), config.eval_sets,
                                    spec.task_kwargs, config.effort_weight)
    return score, _flown_info(score, parts, config, report), model


def fly_cached_seeds(spec: TrialSpec, config: ObjectiveConfig, seeds: Sequence[int],
                     cache: Any) -> list[tuple[float, dict[str, Any]]] | None:
    """Every seed's cached table of ``spec``, flown together (:func:`score_controllers`):
    what :func:`train_and_score` scores for each seed from the cache, in one batched rollout
    per set. None when a seed's table is not (yet) cached: then train or wait per seed.

    :return: one ``(score, parts)`` per seed, or None
    """
    from envs.flight_policy import flown_with
    from tuning.table_cache import training_key

    tables = [cache.get(training_key(spec, seed, config.total_timesteps, config.n_envs))
              for seed in seeds]
    if not seeds or any(table is None for table in tables):
        return None
    controllers = [flown_with(_cached_model(spec, seed, table).faa_policy(), spec.flight)
                   for seed, table in zip(seeds, tables, strict=True)]
    return score_controllers(controllers, config.eval_sets, spec.task_kwargs,
                             config.effort_weight)


def report_flown(flown: tuple[float, dict[str, Any]], config: ObjectiveConfig,
                 report: Callable[[float, dict, int], bool] | None = None) -> dict[str, Any]:
    """The info :func:`train_and_score` returns for a cached table, from one seed's result
    of :func:`fly_cached_seeds` (``report`` is called as there)."""
    score, parts = flown
    return _flown_info(score, parts, config, report)


def train_and_score(
    spec: TrialSpec,
    config: ObjectiveConfig,
    report: Callable[[float, dict, int], bool] | None = None,
    tensorboard_log: str | None = None,
    seed: int | None = None,
    cache: Any = None,
) -> tuple[float, dict[str, Any], Any]:
    """Train TabularQ with ``spec`` on ``ChakaPitchVecEnv`` and score its FAA policy, or,
    when ``cache`` holds the table this training makes, fly the cached table instead.

    :param spec: the parameters
    :param config: budget, envs, evaluation sets
    :param report: see :class:`ScoreCallback`
    :param tensorboard_log: TensorBoard folder of this run (None: none)
    :param seed: training seed (None: ``config.seed``)
    :param cache: a :class:`tuning.table_cache.TableCache` (None: always train)
    :return: ``(final score, info, model)``; ``info`` has ``parts`` (per set), ``history``
        ``[(steps, score), ...]``, ``stopped`` (True when ``report`` stopped it) and
        ``trained`` (False when the table came from the cache)
    """
    seed = config.seed if seed is None else seed
    if cache is None:
        return _train(spec, config, report, tensorboard_log, seed)
    from tuning.table_cache import training_key

    key = training_key(spec, seed, config.total_timesteps, config.n_envs)
    with cache.lock(key):  # a process that needs the same table waits for this training
        table = cache.get(key)
        if table is not None:
            return _fly_cached(spec, config, report, seed, table)
        score, info, model = _train(spec, config, report, tensorboard_log, seed)
        if not info["stopped"]:  # only a training that ran to its end is the key's table
            cache.put(key, (model.q_table.copy(), model.policy.visited_np.copy()))
        return score, info, model
