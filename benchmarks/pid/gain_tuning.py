"""Tuning of the PID baseline's gains: the cost of gain triples and the search over them.

:func:`tune_pid` minimises, over an evaluation set's initial pitch angles in one batched
task, ``mean ITAE (deg s^2) + effort_weight * mean sum|d dE| (rad)`` (plus the penalty per
terminated episode: :func:`envs.evaluation.evaluation_score`) with
:func:`scipy.optimize.differential_evolution` (fixed seed, bounds on log10 gains). Every
candidate of a DE generation runs in the same task (``vectorized=True``), each env carrying
its own gains, so a whole generation is one batched rollout. ``tune_pid.py`` and
``pid_front.py`` beside this module run it; the gains it found are tracked in
:data:`envs.pid.TUNED_GAINS`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from envs.evaluation import TERMINATED_PENALTY, evaluation_score, get_evaluation_set, rollout
from envs.pid import DEFAULT_EFFORT_WEIGHT, PIDController

#: Bounds of the tuned gains (kp 1/1, ki 1/s, kd s), searched on a log10 scale.
DEFAULT_GAIN_BOUNDS: dict[str, tuple[float, float]] = {
    "kp": (0.05, 20.0),
    "ki": (0.001, 20.0),
    "kd": (0.01, 20.0),
}


def _as_set_names(sets: str | Sequence[str]) -> tuple[str, ...]:
    names = (sets,) if isinstance(sets, str) else tuple(sets)
    if not names:
        raise ValueError("need at least one evaluation set to tune on")
    return names


def pid_objective(
    gains: np.ndarray,
    sets: str | Sequence[str] = "nominal",
    effort_weight: float = DEFAULT_EFFORT_WEIGHT,
    terminated_penalty: float = TERMINATED_PENALTY,
) -> np.ndarray:
    """Tuning cost of each gain triple, all of them rolled out in one batched task per set.

    The cost is :func:`envs.evaluation.evaluation_score` of each candidate's initial
    conditions, averaged over ``sets``.

    :param gains: ``(S, 3)`` rows ``(kp, ki, kd)``.
    :param sets: evaluation set name(s) whose conditions and initial angles are used.
    :param effort_weight: weight of the control-effort term.
    :param terminated_penalty: cost added per unit fraction of terminated episodes.
    :return: ``(S,)`` costs.
    """
    gains = np.atleast_2d(np.asarray(gains, dtype=np.float64))
    if gains.ndim != 2 or gains.shape[1] != 3:
        raise ValueError(f"gains must have shape (S, 3) of (kp, ki, kd), got {gains.shape}")
    names = _as_set_names(sets)
    cost = np.zeros(gains.shape[0])
    for name in names:
        n_ic = len(get_evaluation_set(name).theta0_deg)
        per_env = np.repeat(gains, n_ic, axis=0)  # candidate-major: env = s * n_ic + ic
        controller = PIDController(per_env[:, 0], per_env[:, 1], per_env[:, 2])
        trajs = rollout(controller, name, repeats=gains.shape[0])
        parts = evaluation_score(trajs, effort_weight, terminated_penalty, group_size=n_ic)
        cost += parts["score"] / len(names)
    return cost


def tune_pid(
    sets: str | Sequence[str] = "nominal",
    effort_weight: float = DEFAULT_EFFORT_WEIGHT,
    bounds: dict[str, tuple[float, float]] | None = None,
    seed: int = 0,
    maxiter: int = 40,
    popsize: int = 12,
    tol: float = 1e-4,
) -> dict[str, Any]:
    """Tune (kp, ki, kd) by differential evolution on log10 gains.

    :param sets: evaluation set name(s) supplying conditions and initial pitch angles; the
        cost is averaged over them.
    :param effort_weight: weight on sum|d dE| (rad) against ITAE (deg s^2).
    :param bounds: per-gain ``(low, high)``; defaults to :data:`DEFAULT_GAIN_BOUNDS`.
    :param seed: DE seed, fixed so that the tuning is reproducible.
    :param maxiter: DE generations.
    :param popsize: DE population multiplier (population = popsize * 3).
    :param tol: DE relative convergence tolerance.
    :return: dict with ``gains``, ``objective``, ``effort_weight``, ``method``,
        ``n_evaluations``, ``wall_time_s`` and the optimiser's message.
    """
    from scipy.optimize import differential_evolution

    bounds = dict(DEFAULT_GAIN_BOUNDS if bounds is None else bounds)
    names = _as_set_names(sets)
    gain_names = ("kp", "ki", "kd")
    missing = [n for n in gain_names if n not in bounds]
    if missing:
        raise ValueError(f"bounds lack {missing}; need (low, high) for each of {gain_names}")
    log_bounds: Sequence[tuple[float, float]] = []
    for name in gain_names:
        low, high = bounds[name]
        if not 0 < low < high:
            raise ValueError(f"bounds[{name!r}] must satisfy 0 < low < high, got {(low, high)}")
        log_bounds.append((np.log10(low), np.log10(high)))

    def cost(log_gains: np.ndarray) -> np.ndarray:  # (3, S) from DE's vectorized mode
        return pid_objective(10.0 ** np.asarray(log_gains).T, names, effort_weight)

    start = time.perf_counter()
    result = differential_evolution(
        cost,
        log_bounds,
        seed=seed,
        maxiter=maxiter,
        popsize=popsize,
        tol=tol,
        polish=False,  # polishing would call the cost one point at a time
        vectorized=True,
        updating="deferred",
    )
    gains = {n: float(10.0**v) for n, v in zip(gain_names, result.x, strict=True)}
    return {
        "gains": gains,
        "objective": float(result.fun),
        "effort_weight": float(effort_weight),
        "sets": list(names),
        "method": (
            f"scipy.optimize.differential_evolution on log10 gains, seed={seed}, "
            f"maxiter={maxiter}, popsize={popsize}, tol={tol}, vectorized, no polish"
        ),
        "bounds": {n: list(bounds[n]) for n in gain_names},
        "n_evaluations": int(result.nfev),
        "converged": bool(result.success),
        "message": str(result.message),
        "wall_time_s": time.perf_counter() - start,
    }
