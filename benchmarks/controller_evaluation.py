"""Flying a :class:`benchmarks.controllers.Controller` on the fixed evaluation sets of
:mod:`envs.evaluation`: :func:`evaluate_controller` returns the JSON-able metrics and the
trajectories (for plots), :func:`reduced_sets` cuts the sets for smoke tests and
:func:`mean_metric` reads one mean back."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from benchmarks.controllers import Controller


def reduced_sets(names: Iterable[str], n_ic: int | None, max_seconds: float | None) -> list[Any]:
    """Evaluation sets, optionally cut to ``n_ic`` evenly spaced initial conditions and at
    most ``max_seconds`` long (smoke tests); ``None`` keeps the set as fixed."""
    from envs.evaluation import get_evaluation_set

    out = []
    for name in names:
        s = get_evaluation_set(name)
        theta0 = s.theta0_deg
        if n_ic is not None and n_ic < len(theta0):
            idx = np.unique(np.linspace(0, len(theta0) - 1, n_ic).round().astype(int))
            theta0 = tuple(theta0[i] for i in idx)
        kwargs = dict(s.task_kwargs)
        if max_seconds is not None:
            kwargs["episode_seconds"] = min(kwargs.get("episode_seconds", 5.0), max_seconds)
        out.append(replace(s, theta0_deg=tuple(theta0), task_kwargs=kwargs))
    return out


def evaluate_controller(
    controller: Controller, sets: Sequence[Any]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Roll a controller out on each set.

    :param controller: the controller.
    :param sets: ``EvaluationSet`` objects (or names).
    :return: ``(metrics, trajectories)``, both keyed by set name; metrics as
        :func:`envs.evaluation.evaluate` returns them.
    """
    from envs.evaluation import get_evaluation_set, rollout, summarize

    metrics, trajs = {}, {}
    for spec in sets:
        s = get_evaluation_set(spec)
        predictor = controller.for_phase(s.task_kwargs.get("phase", "cruise"))
        tr = rollout(predictor, s, controller.task_overrides)
        metrics[s.name] = {"description": s.description, "seed": s.seed, **summarize(tr)}
        trajs[s.name] = tr
    return metrics, trajs


def mean_metric(result: Mapping[str, Any], set_name: str, metric: str) -> float | None:
    """Mean over initial conditions of one metric of one set (``None`` if absent)."""
    try:
        return result[set_name]["aggregate"][metric]["mean"]
    except (KeyError, TypeError):
        return None
