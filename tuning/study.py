"""Optuna plumbing: storages, samplers, pruners, the trial objective, workers, best export.

Storages (``--storage``):

- ``None`` -> ``sqlite:///<run_dir>/studies.db`` (one file, resumable, optuna-dashboard reads it);
- ``journal:<path>`` -> ``JournalStorage(JournalFileBackend(path))``, the safest choice for
  several processes on one machine (appends with a file lock, no database);
- any other string is an Optuna/SQLAlchemy URL (``postgresql://...`` for several machines).

A study is opened with ``load_if_exists=True``: rerunning with the same name and storage
continues it. The trial configuration (groups, budget, base, evaluation sets) is stored as
study user attributes, and a rerun with another configuration is refused, because its
scores would not compare with the earlier trials'.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import logging
import pathlib
import warnings
from typing import Any

import optuna

from experiments.params import save_params
from tuning import objective as objective_module
from tuning.search_space import suggest

SAMPLERS = ("tpe", "random", "cmaes")
PRUNERS = ("median", "none")
_CONFIG_ATTR = "tuning_config"

__all__ = [
    "PRUNERS",
    "SAMPLERS",
    "config_fingerprint",
    "export_best",
    "make_objective",
    "make_pruner",
    "make_sampler",
    "make_storage",
    "open_study",
]


def make_storage(storage: str | None, run_dir: str | pathlib.Path) -> Any:
    """An Optuna storage from ``--storage`` (see the module docstring).

    :param storage: None, ``journal:<path>`` or an Optuna storage URL
    :param run_dir: folder of the default SQLite file
    """
    if storage is None:
        path = pathlib.Path(run_dir) / "studies.db"
        path.parent.mkdir(parents=True, exist_ok=True)
        return f"sqlite:///{path}"
    if storage.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        path = pathlib.Path(storage[len("journal:"):])
        if not path.name:
            raise ValueError(f"journal storage needs a file path, got {storage!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    if storage.startswith("sqlite:///"):
        pathlib.Path(storage[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    return storage


def storage_label(storage: str | None, run_dir: str | pathlib.Path) -> str:
    """The storage as a string for reports (the default SQLite URL spelled out)."""
    return f"sqlite:///{pathlib.Path(run_dir) / 'studies.db'}" if storage is None else storage


def make_sampler(name: str, seed: int | None = None) -> optuna.samplers.BaseSampler:
    """``tpe`` (default), ``random`` or ``cmaes`` (needs the ``cmaes`` package).

    :raises ValueError: for an unknown name or a missing ``cmaes`` package
    """
    if name == "tpe":
        # multivariate TPE models the interactions of e.g. bin widths and reward weights
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, group=True,
                                              n_startup_trials=8)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "cmaes":
        if importlib.util.find_spec("cmaes") is None:
            raise ValueError("the cmaes sampler needs the 'cmaes' package: pip install cmaes")
        # CMA-ES handles only numeric parameters; categorical ones fall back to random
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    raise ValueError(f"unknown sampler {name!r}; valid: {list(SAMPLERS)}")


def make_pruner(name: str, n_startup_trials: int = 5,
                n_warmup_steps: int = 0) -> optuna.pruners.BasePruner:
    """``median`` (default) or ``none``.

    :param n_startup_trials: trials that are never pruned (the median needs a population)
    :param n_warmup_steps: env steps before which a trial is never pruned
    """
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials,
                                           n_warmup_steps=n_warmup_steps)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise ValueError(f"unknown pruner {name!r}; valid: {list(PRUNERS)}")


def config_fingerprint(config: objective_module.ObjectiveConfig) -> dict[str, Any]:
    """What must stay the same for the trials of one study to be comparable (JSON)."""
    data = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
            if f.name not in ("base", "extra")}
    data["eval_sets"] = list(data["eval_sets"])
    data["groups"] = list(data["groups"])
    data["base"] = config.base.to_json() if config.base is not None else None
    return json.loads(json.dumps(data))


def open_study(name: str, storage: Any, config: objective_module.ObjectiveConfig,
               sampler: optuna.samplers.BaseSampler | None = None,
               pruner: optuna.pruners.BasePruner | None = None) -> optuna.Study:
    """Create or continue the study ``name`` (minimising the score).

    :raises ValueError: if the stored study was run with another configuration
    """
    study = optuna.create_study(study_name=name, storage=storage, sampler=sampler,
                                pruner=pruner, direction="minimize", load_if_exists=True)
    fingerprint = config_fingerprint(config)
    stored = study.user_attrs.get(_CONFIG_ATTR)
    if stored is None:
        study.set_user_attr(_CONFIG_ATTR, fingerprint)
    elif stored != fingerprint:
        diff = sorted(k for k in set(stored) | set(fingerprint)
                      if stored.get(k) != fingerprint.get(k))
        raise ValueError(f"study {name!r} was run with another configuration (differs in "
                         f"{diff}); use a new --study-name")
    return study


def make_objective(config: objective_module.ObjectiveConfig,
                   trial_log_dir: str | pathlib.Path | None = None):
    """The Optuna objective: suggest, train with intermediate reports, return the score.

    :param config: budget, base, groups, evaluation sets
    :param trial_log_dir: TensorBoard logs go to ``<trial_log_dir>/trial_<n>`` (None: none)
    """
    base = config.base

    def objective(trial: optuna.Trial) -> float:
        spec = suggest(trial, base, config.groups)
        trial.set_user_attr("params", spec.to_json())

        def report(score: float, step: int) -> bool:
            trial.report(score, step)
            return trial.should_prune()

        tb = None if trial_log_dir is None else str(
            pathlib.Path(trial_log_dir) / f"trial_{trial.number}")
        score, info, _ = objective_module.train_and_score(spec, config, report, tb)
        trial.set_user_attr("parts", info["parts"])
        if info["stopped"]:
            raise optuna.TrialPruned(f"pruned at {info['history'][-1][0]} env steps")
        return score

    return objective


def export_best(study: optuna.Study, path: str | pathlib.Path,
                config: objective_module.ObjectiveConfig,
                storage_name: str) -> pathlib.Path | None:
    """Write the best trial's parameter file (``experiments.params`` schema), or None if no trial
    completed."""
    completed = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not completed:
        logging.getLogger(__name__).warning("no completed trial: no best parameters written")
        return None
    best = study.best_trial
    p = best.user_attrs["params"]
    states = [t.state.name for t in study.get_trials(deepcopy=False)]
    return save_params(
        path, p["task_kwargs"], p["tabularq_kwargs"],
        training={"total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                  "seed": config.seed},
        score=best.value,
        study={"name": study.study_name, "storage": storage_name, "trial": best.number,
               "n_trials": len(states),
               "n_complete": states.count("COMPLETE"), "n_pruned": states.count("PRUNED"),
               "n_failed": states.count("FAIL"), "groups": list(config.groups),
               "eval_sets": list(config.eval_sets),
               "metric": "mean ITAE (deg s^2) + effort_weight * mean sum|d dE| (rad) "
                         "+ 1000 * terminated fraction, FAA policy",
               "effort_weight": config.effort_weight,
               "optuna_params": best.params},
    )
