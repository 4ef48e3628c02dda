"""Tune TabularQ + FAA on the Chaka-50 pitch task with Optuna.

Usage (from the repository root, after ``pip install -e .``; ``make test`` does it)::

    python tuning/optimize.py --n-trials 50 --timesteps 5000000 --study-name s1
    python tuning/optimize.py --n-trials 20 --study-name s1          # continues s1
    python tuning/optimize.py --workers 2 --storage journal:runs/tuning/s1.log ...

Each trial trains on ``envs.ChakaPitchVecEnv`` and is scored on the fixed evaluation sets
(:mod:`tuning.objective`; never the training reward), with intermediate reports that the
pruner uses. Outputs: the study in the storage (SQLite by default), the best parameters as
a JSON file (:mod:`experiments.params` schema, ``--best-out``), PNG plots and each trial's
TensorBoard logs under ``<run-dir>/<study>/``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import pathlib
import subprocess
import sys
import time
from typing import Any

import numpy as np
import optuna

from experiments.params import TrialSpec
from tuning import study as study_lib
from tuning.objective import ObjectiveConfig
from tuning.report import save_study_plots
from tuning.search_space import DEFAULT_GROUPS, parse_groups


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--n-trials", type=int, default=20,
                   help="trials this invocation runs (summed over workers)")
    p.add_argument("--timeout", type=float, default=None, help="seconds per worker")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--timesteps", type=int, default=None,
                        help="training env steps per trial (default 2,000,000)")
    budget.add_argument("--episodes", type=int, default=None,
                        help="training episodes per trial (times the task's steps per "
                             "episode, episode_seconds / dt_s)")
    p.add_argument("--n-envs", type=int, default=4096, help="envs of the training VecEnv")
    p.add_argument("--n-evals", type=int, default=8, help="scored evaluations per trial")
    p.add_argument("--eval-sets", default="nominal",
                   help="comma-separated envs.evaluation sets averaged in the score")
    p.add_argument("--effort-weight", type=float, default=None,
                   help="weight of sum|d dE| (rad); default: the PID tuning's")
    p.add_argument("--sampler", choices=study_lib.SAMPLERS, default="tpe")
    p.add_argument("--pruner", choices=study_lib.PRUNERS, default="median")
    p.add_argument("--prune-startup-trials", type=int, default=5)
    # the score of a Q-table is far from monotone while epsilon and alpha are still high
    # (measured: 256 -> 295 -> 29 -> 5.9 at 25/50/75/100 %), so prune in the second half only
    p.add_argument("--prune-warmup-evals", type=int, default=4,
                   help="a trial may be pruned from its K-th evaluation on")
    p.add_argument("--seed", type=int, default=0, help="training seed and sampler seed")
    p.add_argument("--study-name", default="tabq")
    p.add_argument("--storage", default=None,
                   help="Optuna storage URL, or journal:<file>; default "
                        "sqlite:///<run-dir>/studies.db")
    p.add_argument("--run-dir", default="runs/tuning",
                   help="trial TensorBoard logs go to <run-dir>/<study>/trial_<n>")
    p.add_argument("--groups", default=",".join(DEFAULT_GROUPS),
                   help="tuned groups: reward,bins,schedules,faa[,gamma,actions] or all")
    p.add_argument("--reward-base", default="paper", help="envs.reward preset to start from")
    p.add_argument("--tabq-base", default="paper_mdp", help="experiments.presets preset")
    p.add_argument("--task", default="{}", help="JSON task keywords fixed for every trial")
    p.add_argument("--best-out", default=None,
                   help="best parameters JSON (default <run-dir>/<study>/best.json)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes sharing the study (use a journal or server "
                        "storage for more than one)")
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--worker-index", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--worker-only", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def base_spec(reward_base: str, tabq_base: str, task: dict[str, Any]) -> TrialSpec:
    """The values of untuned groups: a reward preset, a TabularQ preset, fixed task keys."""
    from envs.reward import get_reward_config
    from experiments.presets import get_preset

    get_reward_config(reward_base)  # ValueError lists the presets
    return TrialSpec({**task, "reward": reward_base}, get_preset(tabq_base))


def objective_config(args: argparse.Namespace) -> ObjectiveConfig:
    from envs.pid import DEFAULT_EFFORT_WEIGHT
    from envs.task import make_task_config

    task = json.loads(args.task)
    if not isinstance(task, dict):
        raise ValueError(f"--task must be a JSON object, got {args.task!r}")
    base = base_spec(args.reward_base, args.tabq_base, task)
    if args.episodes is not None:
        if args.episodes < 1:
            raise ValueError(f"--episodes must be >= 1, got {args.episodes}")
        # the base task's steps per episode (episode_seconds / dt_s); the training group
        # may change dt_s per trial, so --timesteps is the exact budget there
        timesteps = args.episodes * make_task_config(**base.task_kwargs).episode_steps
    else:
        timesteps = args.timesteps if args.timesteps is not None else 2_000_000
    return ObjectiveConfig(
        total_timesteps=int(timesteps), n_envs=args.n_envs, n_evals=args.n_evals,
        eval_sets=tuple(s.strip() for s in args.eval_sets.split(",") if s.strip()),
        effort_weight=(DEFAULT_EFFORT_WEIGHT if args.effort_weight is None
                       else args.effort_weight),
        seed=args.seed, base=base, groups=parse_groups(args.groups),
    )


def split_trials(n_trials: int, workers: int) -> list[int]:
    """``n_trials`` shared as evenly as possible by ``workers`` (earlier ones get more)."""
    return [n_trials // workers + (i < n_trials % workers) for i in range(workers)]


def _open(args: argparse.Namespace, config: ObjectiveConfig) -> tuple[optuna.Study, Any]:
    storage = study_lib.make_storage(args.storage, args.run_dir)
    warmup = math.ceil(config.total_timesteps * args.prune_warmup_evals / config.n_evals)
    pruner = study_lib.make_pruner(args.pruner, args.prune_startup_trials, warmup)
    study = study_lib.open_study(args.study_name, storage, config, None, pruner)
    # each worker, and each continuation of the study, its own sampler seed: with the same
    # seed they would propose the points already tried (a rerun would replay its trials)
    n_before = len(study.get_trials(deepcopy=False))
    entropy = [args.seed, args.worker_index, n_before]
    seed = int(np.random.SeedSequence(entropy).generate_state(1)[0])
    study.sampler = study_lib.make_sampler(args.sampler, seed)
    return study, storage


def run_trials(args: argparse.Namespace, config: ObjectiveConfig, n_trials: int) -> None:
    """Run this process's share of trials on the shared study."""
    study, _ = _open(args, config)
    log_dir = None if args.no_tensorboard else pathlib.Path(args.run_dir) / args.study_name
    if n_trials > 0:
        study.optimize(study_lib.make_objective(config, log_dir), n_trials=n_trials,
                       timeout=args.timeout, catch=(Exception,), gc_after_trial=True)


def launch_workers(argv: list[str], shares: list[int]) -> list[subprocess.Popen]:
    """Start workers 1..n-1 as subprocesses of this script (worker 0 is this process)."""
    script = str(pathlib.Path(__file__).resolve())
    procs = []
    for i, share in enumerate(shares[1:], start=1):
        cmd = [sys.executable, script, *argv, "--workers", "1", "--n-trials", str(share),
               "--worker-index", str(i), "--worker-only"]
        procs.append(subprocess.Popen(cmd))
    return procs


def write_outputs(args: argparse.Namespace, config: ObjectiveConfig) -> dict[str, Any]:
    """Best parameters JSON and plots of the whole study; returns a summary."""
    study, _ = _open(args, config)
    label = study_lib.storage_label(args.storage, args.run_dir)
    out_dir = pathlib.Path(args.run_dir) / args.study_name
    best_out = pathlib.Path(args.best_out) if args.best_out else out_dir / "best.json"
    best_path = study_lib.export_best(study, best_out, config, label)
    plots = save_study_plots(study, out_dir)
    states = [t.state.name for t in study.get_trials(deepcopy=False)]
    summary = {"study": study.study_name, "storage": label, "n_trials": len(states),
               "states": {s: states.count(s) for s in sorted(set(states))},
               "best_params": None if best_path is None else str(best_path),
               "best_value": None if best_path is None else study.best_value,
               "plots": plots}
    print(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> dict[str, Any] | None:
    """Command-line entry point; returns the output summary (None for a worker)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    optuna.logging.set_verbosity(optuna.logging.INFO if args.verbose else optuna.logging.WARNING)
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    config = objective_config(args)
    if args.worker_only:
        run_trials(args, config, args.n_trials)
        return None
    _open(args, config)  # create the study (and its tables) once, before any worker starts
    shares = split_trials(args.n_trials, args.workers)
    t0 = time.time()
    procs = launch_workers(argv, shares) if args.workers > 1 else []
    try:
        run_trials(args, config, shares[0])
    finally:
        codes = [p.wait() for p in procs]
    if any(codes):
        logging.getLogger(__name__).warning("worker exit codes: %s", codes)
    summary = write_outputs(args, config)
    summary["wall_s"] = time.time() - t0
    return summary


if __name__ == "__main__":
    main()
