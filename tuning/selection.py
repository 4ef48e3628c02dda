"""Choosing the tuned point: the top front points flown again on fresh seeds, the choice made
on those numbers only.

A study's values are means over its few training seeds, and the best of many noisy trials
is biased low (the winner's curse: a point that looked better on the study's seeds can lose
on others). So, as rl-zoo3's maintainers do before calling settings tuned, the top
``n_points`` feasible points (:func:`top_candidates`) are retrained on ``fresh_seeds`` that
the study never used (:func:`check_fresh_seeds`), beside the reference (the hand-made
default), and :func:`choose` looks at nothing but those fresh-seed rows: of the candidates
that never left the envelope on any fresh seed, those that dominate the reference on the
mean of the fresh seeds, and among them (or, when none does, among all feasible ones) the
smallest :func:`tuning.study.margin` over the reference.

Both rank by the margin, not by a product of the objectives: the point is to beat the
reference, and a product rewards trading one objective away (a table that hardly moves the
elevator has an effort ratio near 0 and so the smallest product, whatever its ITAE).
Without a usable reference (none given, or a value that is not positive) they fall back to
the Pareto rank and :func:`tuning.study.scalarised`. ``dominates_reference`` says whether
the choice dominated the reference.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import optuna

from tuning import objective as objective_module
from tuning.study import base_trial, is_feasible, margin, margin_applies, scalarised, trial_spec

__all__ = ["check_fresh_seeds", "check_validation_seeds", "choose", "dominates", "reevaluate",
           "reevaluate_front", "top_candidates"]


def dominates(a: Sequence[float], b: Sequence[float]) -> bool:
    """Pareto dominance when minimising: ``a`` no worse than ``b`` on every objective and
    better on one."""
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(a_ <= b_) and np.any(a_ < b_))


def _ranks(values: Sequence[Sequence[float]]) -> list[int]:
    """Non-domination rank of each point (0: the Pareto front)."""
    left, rank, out = set(range(len(values))), 0, [0] * len(values)
    while left:
        front = {i for i in left if not any(dominates(values[j], values[i]) for j in left)}
        for i in front:
            out[i] = rank
        left -= front
        rank += 1
    return out


def top_candidates(study: optuna.Study, config: objective_module.ObjectiveConfig,
                   n_points: int = 5, reference: optuna.trial.FrozenTrial | None = None
                   ) -> list[optuna.trial.FrozenTrial]:
    """The ``n_points`` best feasible completed trials of distinct parameters.

    :param reference: the trial to beat (the enqueued base, :func:`tuning.study.base_trial`):
        the candidates are then the trials other than it with the smallest
        :func:`tuning.study.margin` over its values (those that dominate it first).
        Without one, or with a value that is not positive: the Pareto front first, then the
        next fronts, each ordered by :func:`tuning.study.scalarised`.
    """
    seen, trials = set(), []
    if reference is not None:
        seen.add(repr(sorted(reference.params.items())))
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        key = repr(sorted(t.params.items()))
        if is_feasible(t) and key not in seen:
            seen.add(key)
            trials.append(t)
    ranks = _ranks([t.values for t in trials])
    if reference is not None and margin_applies(reference.values):
        order = sorted(range(len(trials)),
                       key=lambda i: (margin(trials[i].values, reference.values), ranks[i]))
    else:
        order = sorted(range(len(trials)), key=lambda i: (
            ranks[i], scalarised(trials[i].values, config.objectives, config.effort_weight)))
    return [trials[i] for i in order[:n_points]]


def _against(values: Sequence[float], reference: Sequence[float], objectives: Sequence[str],
             effort_weight: float) -> float:
    """What a re-evaluated row is ranked by: its :func:`tuning.study.margin` over the
    reference's row, or its :func:`tuning.study.scalarised` value when the margin does not
    apply (a reference value that is not positive)."""
    if margin_applies(reference):
        return margin(values, reference)
    return scalarised(values, objectives, effort_weight)


def _seed_summary(row: Mapping[str, Any]) -> dict[str, Any]:
    """The per-seed and aggregate values of a :func:`reevaluate` row, without its sets."""
    return {k: row[k] for k in ("seeds", "per_seed", "mean", "worst", "exit_fraction")}


def check_fresh_seeds(fresh_seeds: Sequence[int],
                      config: objective_module.ObjectiveConfig) -> list[int]:
    """The fresh seeds, checked: distinct, at least one, none a training seed of the study.

    :raises ValueError: naming the problem
    """
    seeds = [int(s) for s in fresh_seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"fresh seeds must be distinct and at least one, got {seeds}")
    used = sorted(set(seeds) & set(config.train_seeds))
    if used:
        raise ValueError(f"fresh seeds {used} are training seeds of the study "
                         f"{config.train_seeds}: the re-evaluation needs seeds it never used")
    return seeds


def check_validation_seeds(validation_seeds: Sequence[int], fresh_seeds: Sequence[int],
                           config: objective_module.ObjectiveConfig, n_validate: int,
                           n_points: int) -> list[int]:
    """The race's seeds, checked (none: no race): distinct, no training seed of the study,
    no fresh seed, and ``n_validate`` at least ``n_points``.

    :raises ValueError: naming the problem
    """
    seeds = [int(s) for s in validation_seeds]
    if not seeds:
        return []
    check_fresh_seeds(seeds, config)
    shared = sorted(set(seeds) & {int(s) for s in fresh_seeds})
    if shared:
        raise ValueError(f"validation seeds {shared} are also fresh seeds: the choice needs "
                         f"seeds the race never used")
    if n_validate < n_points:
        raise ValueError(f"n_validate ({n_validate}) must be at least n_points ({n_points}): "
                         f"the race keeps n_points of its n_validate")
    return seeds


def reevaluate(spec: Any, config: objective_module.ObjectiveConfig, seeds: Sequence[int],
               cache: Any = None) -> dict[str, Any]:
    """Train ``spec`` on each seed with the study's budget (scored once, at the end) and
    fly it as the study does.

    :return: ``{"seeds", "per_seed" (values per seed), "mean", "worst" (per objective),
        "exit_fraction" (largest over seeds), "sets" (per-set parts, mean over seeds),
        "per_seed_sets"}``
    """
    run = dataclasses.replace(config, n_evals=1)
    per_seed, parts, exits = [], [], []
    for seed in seeds:
        _, info, _ = objective_module.train_and_score(spec, run, seed=int(seed), cache=cache)
        per_seed.append(objective_module.objective_values(info["parts"], config.objectives))
        parts.append(info["parts"])
        exits.append(objective_module.exit_fraction(info["parts"]))
    arr = np.asarray(per_seed, dtype=float)
    sets = {s: {k: float(np.mean([p[s][k] for p in parts])) for k in parts[0][s]}
            for s in parts[0]}
    return {"seeds": [int(s) for s in seeds], "per_seed": arr.tolist(),
            "mean": arr.mean(axis=0).tolist(), "worst": arr.max(axis=0).tolist(),
            "exit_fraction": float(max(exits)), "sets": sets, "per_seed_sets": parts}


def choose(rows: Mapping[Any, Mapping[str, Any]], reference: Mapping[str, Any],
           objectives: Sequence[str], effort_weight: float = 1.0
           ) -> tuple[Any, bool, str]:
    """The candidate to keep, from fresh-seed rows only (:func:`reevaluate`'s).

    :param rows: ``{candidate: row}``
    :param reference: the reference's row on the same fresh seeds
    :param objectives: the study's objectives (for :func:`tuning.study.scalarised`)
    :param effort_weight: the ``itae``/``effort`` pair's weight
    :return: ``(candidate or None, dominates_reference, reason)``
    """
    def value(key: Any) -> float:
        return _against(rows[key]["mean"], reference["mean"], objectives, effort_weight)

    if not rows:
        return None, False, "the study has no feasible completed point to re-evaluate"
    feasible = [k for k, r in rows.items() if r["exit_fraction"] <= 0.0]
    if not feasible:
        return None, False, "every candidate left the envelope on a fresh seed"
    winners = [k for k in feasible if dominates(rows[k]["mean"], reference["mean"])]
    rule = ("margin over the reference (largest ratio of the means to its)"
            if margin_applies(reference["mean"]) else "scalarised value")
    if winners:
        return min(winners, key=value), True, ("dominates the reference on the fresh seeds; "
                                               f"the smallest {rule} of those that do")
    return min(feasible, key=value), False, ("none dominates the reference on the fresh seeds; "
                                             f"the smallest {rule} of the feasible")


def _race(pool: Sequence[optuna.trial.FrozenTrial], config: objective_module.ObjectiveConfig,
          seeds: Sequence[int], reference_spec: Any, cache: Any,
          say: Callable[[str], None]) -> tuple[list[Any], dict[str, Any]]:
    """``pool`` retrained on the validation ``seeds``, as ``(trial, row)`` pairs best first
    (the smallest margin over the reference there; a point that left the envelope last),
    and the reference's row."""
    reference = reevaluate(reference_spec, config, seeds, cache)
    say(f"validation reference: mean {reference['mean']}, exits {reference['exit_fraction']}")
    rows = []
    for t in pool:
        row = reevaluate(trial_spec(t, config), config, seeds, cache)
        say(f"trial {t.number}: study {list(t.values)}, validation mean {row['mean']}, "
            f"exits {row['exit_fraction']}")
        rows.append((t, row))

    def rank(item: tuple[Any, dict[str, Any]]) -> tuple[bool, float]:
        row = item[1]
        return row["exit_fraction"] > 0.0, _against(row["mean"], reference["mean"],
                                                    config.objectives, config.effort_weight)

    return sorted(rows, key=rank), reference


def reevaluate_front(study: optuna.Study, config: objective_module.ObjectiveConfig,
                     fresh_seeds: Sequence[int], reference_spec: Any, n_points: int = 5,
                     cache: Any = None,
                     progress: Callable[[str], None] | None = None,
                     validation_seeds: Sequence[int] = (), n_validate: int = 20
                     ) -> dict[str, Any]:
    """Re-evaluate the top ``n_points`` on ``fresh_seeds`` beside the reference and choose.

    With ``validation_seeds``, a race first: the top ``n_validate`` points are retrained on
    those seeds beside the reference and only the ``n_points`` closest to beating it there
    go on to the fresh seeds. Every trial of a study trains on the same seeds, so the
    search can fit those seeds' random streams; the validation seeds (neither training nor
    fresh) pick the candidates without touching the seeds the choice is made on.

    :param study: the finished study
    :param config: its trial configuration
    :param fresh_seeds: seeds the study never trained on (:func:`check_fresh_seeds`)
    :param reference_spec: the spec to beat (the hand-made default)
    :param n_points: how many candidates
    :param cache: a :class:`tuning.table_cache.TableCache` (candidates that differ only in
        flight settings share their fresh trainings)
    :param progress: called with one line per candidate
    :param validation_seeds: seeds for the race (none: no race); disjoint from the training
        and the fresh seeds
    :param n_validate: how many points the race starts with
    :return: ``{"fresh_seeds", "validation_seeds", "reference", "validation_reference"
        (None without a race), "reference_trial" (the base's own trial in the study, which
        ranked the candidates; None without one), "raced" (per raced trial, best first, its
        study and validation values and whether it was kept), "candidates": [{"trial",
        "study_values", "validation" (or None), "optuna_params", "params", "fresh"}],
        "chosen_trial", "dominates_reference", "reason"}``; the study and validation values
        pick the candidates and are recorded, never used by the choice
    """
    seeds = check_fresh_seeds(fresh_seeds, config)
    validation = check_validation_seeds(validation_seeds, seeds, config, n_validate, n_points)
    say = progress or (lambda line: None)
    in_study = base_trial(study, config)
    validation_reference, raced = None, []
    if validation:
        pool = top_candidates(study, config, n_validate, reference=in_study)
        ranked, validation_reference = _race(pool, config, validation, reference_spec,
                                             cache, say)
        picked = ranked[:n_points]
        raced = [{"trial": t.number, "study_values": list(t.values),
                  "validation_mean": row["mean"], "validation_worst": row["worst"],
                  "exit_fraction": row["exit_fraction"], "kept": i < n_points}
                 for i, (t, row) in enumerate(ranked)]
        say(f"race: kept {[t.number for t, _ in picked]} of {[t.number for t in pool]}")
    else:
        picked = [(t, None) for t in top_candidates(study, config, n_points, reference=in_study)]
    reference = reevaluate(reference_spec, config, seeds, cache)
    say(f"reference: mean {reference['mean']}, exits {reference['exit_fraction']}")
    candidates = []
    for t, row in picked:
        spec = trial_spec(t, config)
        fresh = reevaluate(spec, config, seeds, cache)
        say(f"trial {t.number}: study {list(t.values)}, fresh mean {fresh['mean']}, "
            f"exits {fresh['exit_fraction']}")
        candidates.append({"trial": t.number, "study_values": list(t.values),
                           "validation": None if row is None else _seed_summary(row),
                           "optuna_params": dict(t.params), "params": spec.to_json(),
                           "fresh": fresh})
    chosen, wins, reason = choose({c["trial"]: c["fresh"] for c in candidates}, reference,
                                  config.objectives, config.effort_weight)
    return {"fresh_seeds": seeds, "validation_seeds": validation,
            "objectives": list(config.objectives), "reference": reference,
            "validation_reference": (None if validation_reference is None
                                     else _seed_summary(validation_reference)),
            "reference_trial": None if in_study is None else {
                "trial": in_study.number, "study_values": list(in_study.values)},
            "raced": raced, "candidates": candidates, "chosen_trial": chosen,
            "dominates_reference": wins, "reason": reason}
