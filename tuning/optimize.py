"""Tune TabularQ + FAA on the Chaka-50 pitch task with Optuna.

Usage (from the repository root, after ``pip install -e .``; ``make test`` does it)::

    python tuning/optimize.py --n-trials 50 --timesteps 5000000 --study-name s1
    python tuning/optimize.py --n-trials 20 --study-name s1          # continues s1
    python tuning/optimize.py --workers 2 --storage journal:runs/tuning/s1.log ...
    python tuning/optimize.py --objectives itae,effort --sampler nsga2 ...   # Pareto front
    python tuning/optimize.py --objectives ratio --flight-variants 2 ...     # scale-free pair

Each trial trains on ``envs.ChakaPitchVecEnv`` (on ``--train-seeds`` seeds) and is scored on
the fixed evaluation sets (:mod:`tuning.objective`; never the training reward), with
intermediate reports that the pruner uses. Every option and the whole trial configuration
are checked before the study is created or loaded: a bad one exits with status 2 and a
message naming it, and nothing is stored. Outputs: the study in the storage (SQLite by
default), the best parameters as a JSON file (:mod:`experiments.params` schema,
``--best-out``), the Pareto front (``pareto.json``, two objectives), PNG plots and each
trial's TensorBoard logs under ``<run-dir>/<study>/``.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import logging
import math
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time
import warnings
from typing import Any

import optuna

from experiments.formulations import DEFAULT_FORMULATION
from experiments.params import TrialSpec
from tuning import study as study_lib
from tuning.objective import (
    RATIO_OBJECTIVES,
    ObjectiveConfig,
    parse_eval_sets,
    parse_objectives,
)
from tuning.report import save_study_plots
from tuning.search_space import DEFAULT_GROUPS, base_params, parse_groups, suggest
from tuning.table_cache import TableCache


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--n-trials", type=int, default=20,
                   help="trials this invocation runs (summed over workers), >= 1")
    p.add_argument("--outputs-only", action="store_true",
                   help="run no trial: only write best.json, pareto.json and the plots")
    p.add_argument("--timeout", type=float, default=None, help="seconds per worker, > 0")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--timesteps", type=int, default=None,
                        help="training env steps per trial and seed (default 2,000,000)")
    budget.add_argument("--episodes", type=int, default=None,
                        help="training episodes per trial (times the task's steps per "
                             "episode, episode_seconds / dt_s)")
    p.add_argument("--n-envs", type=int, default=4096, help="envs of the training VecEnv")
    p.add_argument("--n-evals", type=int, default=8, help="scored evaluations per trial")
    p.add_argument("--eval-sets", default="robust",
                   help="comma-separated envs.evaluation sets averaged in the score; "
                        "'robust' is tuning.objective.ROBUST_SETS")
    p.add_argument("--objectives", default="score",
                   help="'score' (ITAE + effort_weight * effort, one objective), "
                        "'itae,effort' (a Pareto front) or 'ratio' (the scale-free pair "
                        "itae_ratio,effort_ratio: ratios to the tuned PID per set, geometric "
                        "mean over sets, envelope exits a constraint)")
    p.add_argument("--effort-weight", type=float, default=None,
                   help="weight of sum|d dE| (rad), finite and >= 0; default: the PID's")
    p.add_argument("--train-seeds", type=int, default=3,
                   help="training seeds per trial; the value is their mean (the worst is "
                        "recorded)")
    p.add_argument("--flight-variants", type=int, default=0,
                   help="after each trial that trained, queue this many trials with its "
                        "training and new flight (faa group) parameters, flown from the "
                        "cached tables")
    p.add_argument("--table-cache", default=None,
                   help="folder of the trained tables (train once, fly many); default "
                        "<run-dir>/<study>/tables; 'none': always train")
    p.add_argument("--sampler", choices=study_lib.SAMPLERS, default="tpe")
    p.add_argument("--pruner", choices=study_lib.PRUNERS, default="median",
                   help="median: Optuna's median rule for one objective; for two, a trial "
                        "dominated by the per-objective median at the same step is stopped "
                        "(tuning.study.ParetoMedianPruner)")
    p.add_argument("--prune-startup-trials", type=int, default=5)
    # the score of a Q-table is far from monotone while epsilon and alpha are still high
    # (measured: 256 -> 295 -> 29 -> 5.9 at 25/50/75/100 %), so prune in the second half only
    p.add_argument("--prune-warmup-evals", type=int, default=4,
                   help="a trial may be pruned from its K-th evaluation on")
    p.add_argument("--seed", type=int, default=0,
                   help="first training seed; part of each process's sampler seed")
    p.add_argument("--study-name", default="tabq")
    p.add_argument("--storage", default=None,
                   help="Optuna storage URL, or journal:<file>; default "
                        "sqlite:///<run-dir>/studies.db")
    p.add_argument("--heartbeat-interval", type=int, default=study_lib.HEARTBEAT_INTERVAL_S,
                   help="seconds between a running trial's heartbeats (crash detection)")
    p.add_argument("--grace-period", type=int, default=None,
                   help="seconds without heartbeat after which a trial is failed and "
                        "retried (default twice the interval)")
    p.add_argument("--max-retry", type=int, default=study_lib.MAX_RETRY,
                   help="retries of a trial whose worker died")
    p.add_argument("--run-dir", default="runs/tuning",
                   help="trial TensorBoard logs go to <run-dir>/<study>/trial_<n>")
    p.add_argument("--groups", default=",".join(DEFAULT_GROUPS),
                   help="tuned groups (tuning.search_space.GROUPS) or all; order is free")
    p.add_argument("--formulation", default=DEFAULT_FORMULATION,
                   help="experiments.formulations entry whose task, TabularQ and flight "
                        "keywords are the base of the untuned groups")
    p.add_argument("--reward-base", default=None,
                   help="instead of --formulation: an envs.reward preset as the base "
                        "(with --tabq-base; paper when only --tabq-base is given)")
    p.add_argument("--tabq-base", default=None,
                   help="instead of --formulation: an experiments.presets preset as the base "
                        "(paper_mdp when only --reward-base is given)")
    p.add_argument("--task", default="{}", help="JSON task keywords fixed for every trial")
    p.add_argument("--enqueue-base", action="store_true",
                   help="a new study's first trial is the base itself (its schedules, FAA "
                        "and gamma values; see tuning.search_space.base_params)")
    p.add_argument("--best-out", default=None,
                   help="best parameters JSON (default <run-dir>/<study>/best.json)")
    p.add_argument("--reference-points", default=None,
                   help="JSON of (ITAE, effort) points drawn beside the Pareto front "
                        "(default benchmarks/results/tuning_reference_points.json, used "
                        "when it was measured on the study's sets)")
    p.add_argument("--workers", type=int, default=1,
                   help="worker processes sharing the study (use a journal or server "
                        "storage for more than one)")
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--worker-index", type=int, default=0, help=argparse.SUPPRESS)
    p.add_argument("--worker-only", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("-v", "--verbose", action="store_true")
    return p


def base_spec(reward_base: str, tabq_base: str, task: dict[str, Any]) -> TrialSpec:
    """The values of untuned groups: a reward preset, a TabularQ preset, fixed task keys."""
    from envs.reward import get_reward_config
    from experiments.presets import get_preset

    get_reward_config(reward_base)  # ValueError lists the presets
    return TrialSpec({**task, "reward": task.get("reward", reward_base)}, get_preset(tabq_base))


def formulation_spec(name: str, task: dict[str, Any]) -> TrialSpec:
    """The values of untuned groups from a registered formulation (its flight settings
    included), ``task`` on top."""
    from experiments.formulations import get_formulation, resolve_tabularq_kwargs

    f = get_formulation(name)
    return TrialSpec({**f.task_kwargs, **task}, resolve_tabularq_kwargs(f.tabularq_kwargs),
                     dict(f.flight))


def _parse_task(text: str) -> dict[str, Any]:
    try:
        task = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--task is not JSON ({exc}): {text!r}") from None
    if not isinstance(task, dict):
        raise ValueError(f"--task must be a JSON object, got {text!r}")
    return task


def _check_task(task_kwargs: dict[str, Any], where: str) -> None:
    """Task keywords through envs' TaskConfig and the reward through its config."""
    from envs.reward import get_reward_config
    from envs.task import make_task_config

    try:
        make_task_config(**task_kwargs)
        get_reward_config(task_kwargs.get("reward", "paper"))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def _check_spec(spec: TrialSpec, where: str) -> None:
    """A spec builds a TabularQ on a one-env task (every TabularQ keyword checked)."""
    import envs
    from sb3_tabq import TabularQ

    _check_task(spec.task_kwargs, where)
    try:
        env = envs.ChakaPitchVecEnv(1, seed=0, **spec.task_kwargs)
        TabularQ(env=env, **{"policy": "TabularQPolicy", **spec.tabularq_kwargs})
        env.close()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None


def _check_search_space(config: ObjectiveConfig) -> None:
    """Draw a few points of the search space and check each builds (groups that do not
    combine with the base, e.g. bins for a state the base does not have, fail here)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        probe = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
        for _ in range(2):
            trial = probe.ask()
            try:
                spec = suggest(trial, config.base, config.groups)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"--groups {','.join(config.groups)}: {exc}") from None
            _check_spec(spec, f"--groups {','.join(config.groups)}")
            probe.tell(trial, 0.0)


def _check_options(args: argparse.Namespace) -> None:
    """Every plain option: ranges and combinations (ValueError naming the option)."""
    def at_least(name: str, value: int | None, low: int) -> None:
        if value is not None and value < low:
            raise ValueError(f"--{name} must be >= {low}, got {value}")

    if not args.outputs_only:
        at_least("n-trials", args.n_trials, 1)
    at_least("workers", args.workers, 1)
    at_least("n-envs", args.n_envs, 1)
    at_least("n-evals", args.n_evals, 1)
    at_least("train-seeds", args.train_seeds, 1)
    at_least("flight-variants", args.flight_variants, 0)
    at_least("timesteps", args.timesteps, 1)
    at_least("episodes", args.episodes, 1)
    at_least("seed", args.seed, 0)
    at_least("prune-startup-trials", args.prune_startup_trials, 0)
    at_least("prune-warmup-evals", args.prune_warmup_evals, 0)
    at_least("heartbeat-interval", args.heartbeat_interval, 1)
    at_least("max-retry", args.max_retry, 0)
    if args.grace_period is not None and args.grace_period <= args.heartbeat_interval:
        raise ValueError(f"--grace-period ({args.grace_period} s) must exceed "
                         f"--heartbeat-interval ({args.heartbeat_interval} s)")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0):
        raise ValueError(f"--timeout must be a finite number of seconds > 0, got {args.timeout}")
    w = args.effort_weight
    if w is not None and not (math.isfinite(w) and w >= 0.0):
        raise ValueError(f"--effort-weight must be finite and >= 0, got {w}")
    if args.reference_points is not None and not pathlib.Path(args.reference_points).is_file():
        raise ValueError(f"--reference-points: no file {args.reference_points!r}")
    if not args.study_name.strip():
        raise ValueError("--study-name must not be empty")
    objectives = parse_objectives(args.objectives)
    if len(objectives) > 1:
        if args.sampler not in study_lib.MULTI_OBJECTIVE_SAMPLERS:
            raise ValueError(f"--sampler {args.sampler} handles one objective only; with "
                             f"--objectives {args.objectives} use one of "
                             f"{list(study_lib.MULTI_OBJECTIVE_SAMPLERS)}")
    study_lib.check_storage(args.storage)


def objective_config(args: argparse.Namespace) -> ObjectiveConfig:
    """The whole trial configuration from the options, checked (see :func:`check_args`)."""
    from envs.pid import DEFAULT_EFFORT_WEIGHT
    from envs.task import make_task_config

    task = _parse_task(args.task)
    if args.reward_base is None and args.tabq_base is None:
        base = formulation_spec(args.formulation, task)
    else:
        base = base_spec(args.reward_base or "paper", args.tabq_base or "paper_mdp", task)
    _check_task(base.task_kwargs, "--task")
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
        eval_sets=parse_eval_sets(args.eval_sets),
        effort_weight=float(DEFAULT_EFFORT_WEIGHT if args.effort_weight is None
                            else args.effort_weight),
        seed=args.seed, base=base, groups=parse_groups(args.groups),
        n_seeds=args.train_seeds, objectives=parse_objectives(args.objectives),
        flight_variants=args.flight_variants,
    )


def check_args(args: argparse.Namespace) -> ObjectiveConfig:
    """Check every option and the whole trial configuration, before any storage is touched.

    :return: the trial configuration
    :raises ValueError: naming the first bad option
    """
    _check_options(args)
    config = objective_config(args)
    _check_spec(config.base, "the base configuration (--task, --formulation, --tabq-base)")
    _check_search_space(config)
    return config


def split_trials(n_trials: int, workers: int) -> list[int]:
    """``n_trials`` shared as evenly as possible by ``workers`` (earlier ones get more)."""
    return [n_trials // workers + (i < n_trials % workers) for i in range(workers)]


def _open(args: argparse.Namespace, config: ObjectiveConfig) -> tuple[optuna.Study, int]:
    """The study, with this process's own sampler; returns ``(study, sampler seed)``."""
    warmup = math.ceil(config.total_timesteps * args.prune_warmup_evals / config.n_evals)
    pruner = study_lib.make_pruner(args.pruner, args.prune_startup_trials, warmup,
                                   config.multi_objective)
    label = study_lib.storage_label(args.storage, args.run_dir)
    if args.outputs_only and label.startswith("sqlite:///") \
            and not pathlib.Path(label[len("sqlite:///"):]).is_file():
        raise ValueError(f"--outputs-only: no study {args.study_name!r}: {label} does not exist")
    with study_lib.creation_lock(args.storage, args.run_dir):
        storage = study_lib.make_storage(args.storage, args.run_dir, args.heartbeat_interval,
                                         args.grace_period, args.max_retry)
        if args.outputs_only:
            _check_study_exists(args, storage)
        study = study_lib.open_study(args.study_name, storage, config, None, pruner)
    seed = study_lib.process_sampler_seed(args.seed, args.worker_index,
                                          len(study.get_trials(deepcopy=False)))
    study.sampler = study_lib.make_sampler(args.sampler, seed)
    return study, seed


def table_cache(args: argparse.Namespace) -> TableCache | None:
    """The study's table cache (``--table-cache``), None for ``none``."""
    if args.table_cache == "none":
        return None
    root = args.table_cache or pathlib.Path(args.run_dir) / args.study_name / "tables"
    return TableCache(root)


def _check_study_exists(args: argparse.Namespace, storage: Any) -> None:
    """``--outputs-only`` reads a study: one that is not in the storage is an error (a
    misspelt ``--study-name``), not a new empty study."""
    names = sorted(s.study_name for s in storage.get_all_studies())
    if args.study_name not in names:
        label = study_lib.storage_label(args.storage, args.run_dir)
        raise ValueError(f"--outputs-only: no study {args.study_name!r} in {label}; "
                         f"studies there: {names}")


def _grace(args: argparse.Namespace) -> float:
    return float(args.grace_period or 2 * args.heartbeat_interval)


def run_trials(args: argparse.Namespace, config: ObjectiveConfig, n_trials: int) -> None:
    """Run this process's share of trials on the shared study (stale trials of dead
    workers are failed and re-queued first)."""
    study, seed = _open(args, config)
    study_lib.fail_stale_trials(study, _grace(args), study_lib.retry_callback(args.max_retry))
    log_dir = None if args.no_tensorboard else pathlib.Path(args.run_dir) / args.study_name
    if n_trials > 0:
        objective = study_lib.make_objective(config, log_dir, args.heartbeat_interval,
                                             args.grace_period, args.max_retry, seed,
                                             cache=table_cache(args))
        study_lib.optimize(study, objective, n_trials, args.timeout)


def _die_with_parent() -> None:
    """In a worker (before exec): ask Linux to SIGKILL it when its parent dies."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the worker's own watch (_watch_parent) covers it


def _watch_parent(parent_pid: int, interval_s: float = 1.0) -> None:
    """A worker exits when its parent is gone (portable backstop of PR_SET_PDEATHSIG)."""
    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)  # its trial stays RUNNING: the next run fails and retries it
            time.sleep(interval_s)

    if os.getppid() != parent_pid:
        os._exit(1)
    threading.Thread(target=watch, daemon=True).start()


def launch_workers(argv: list[str], shares: list[int]) -> list[subprocess.Popen]:
    """Start workers 1..n-1 as subprocesses of this script (worker 0 is this process);
    each dies with this process."""
    script = str(pathlib.Path(__file__).resolve())
    procs = []
    for i, share in enumerate(shares[1:], start=1):
        if share < 1:
            continue
        cmd = [sys.executable, script, *argv, "--workers", "1", "--n-trials", str(share),
               "--worker-index", str(i), "--worker-only", "--parent-pid", str(os.getpid())]
        preexec = _die_with_parent if sys.platform.startswith("linux") else None
        procs.append(subprocess.Popen(cmd, preexec_fn=preexec))  # noqa: PLW1509
    return procs


def write_outputs(args: argparse.Namespace, config: ObjectiveConfig) -> dict[str, Any]:
    """Best parameters JSON, the Pareto front (two objectives) and plots of the whole study;
    returns a summary."""
    from tuning.report import load_reference_points, save_pareto_plot

    study, _ = _open(args, config)
    label = study_lib.storage_label(args.storage, args.run_dir)
    out_dir = pathlib.Path(args.run_dir) / args.study_name
    best_out = pathlib.Path(args.best_out) if args.best_out else out_dir / "best.json"
    best_path = study_lib.export_best(study, best_out, config, label)
    pareto_path = study_lib.export_pareto(study, out_dir / "pareto.json", config)
    plots = save_study_plots(study, out_dir)
    if config.multi_objective and pareto_path is not None:
        refs = load_reference_points(config, args.reference_points)
        if set(config.objectives) == set(RATIO_OBJECTIVES):
            refs = {"tuned PID (1, 1 by definition)": [(1.0, 1.0)], **refs}
        plots["pareto"] = save_pareto_plot(study, out_dir / "pareto.png", config, refs)
    trials = study.get_trials(deepcopy=False)
    states = [t.state.name for t in trials]
    best_value = None
    if best_path is not None:
        best_value = json.loads(best_path.read_text())["score"]
    counts = study_lib.study_counts(study)
    summary = {"study": study.study_name, "storage": label, "n_trials": len(states),
               "states": {s: states.count(s) for s in sorted(set(states))},
               **{k: counts[k] for k in ("n_retried", "n_duplicates", "n_infeasible",
                                         "n_flight_variants", "n_trainings",
                                         "n_trainings_saved")},
               "objectives": list(config.objectives),
               "best_params": None if best_path is None else str(best_path),
               "best_value": best_value,
               "pareto": None if pareto_path is None else str(pareto_path),
               "plots": plots}
    print(json.dumps(summary, indent=2))
    return summary


def main(argv: list[str] | None = None) -> dict[str, Any] | None:
    """Command-line entry point; returns the output summary (None for a worker).

    :raises ValueError: for a bad option or configuration, before anything is stored
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING)
    optuna.logging.set_verbosity(optuna.logging.INFO if args.verbose else optuna.logging.WARNING)
    config = check_args(args)
    if args.worker_only:
        if args.parent_pid is not None:
            _watch_parent(args.parent_pid)
        run_trials(args, config, args.n_trials)
        return None
    n_trials = 0 if args.outputs_only else args.n_trials
    study, _ = _open(args, config)  # create the study (and its tables) once, before workers
    if args.enqueue_base and n_trials and not study.get_trials(deepcopy=False):
        study.enqueue_trial(base_params(config.base, config.groups))
    shares = split_trials(n_trials, args.workers)
    t0 = time.time()
    procs = launch_workers(argv, shares) if args.workers > 1 and n_trials else []
    try:
        run_trials(args, config, shares[0])
    finally:
        codes = [p.wait() for p in procs]
    summary = write_outputs(args, config)
    summary["wall_s"] = time.time() - t0
    summary["worker_exit_codes"] = codes
    return summary


def cli(argv: list[str] | None = None) -> int:
    """``main`` for the shell: a bad option or configuration exits 2 with its message; a
    ``--workers`` run one of whose workers failed (killed, crashed) exits 1 once the outputs
    of what the study holds are written (a rerun retries the worker's unfinished trial)."""
    prog = pathlib.Path(sys.argv[0]).name
    try:
        summary = main(argv)
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    codes = (summary or {}).get("worker_exit_codes") or []
    if any(codes):
        print(f"{prog}: error: worker processes exited with codes {codes} (negative: killed "
              f"by that signal); the study keeps every finished trial, and a rerun fails and "
              f"retries the unfinished ones", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(cli())
