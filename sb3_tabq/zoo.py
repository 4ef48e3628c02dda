"""rl-zoo3 plugin: train, replay, record and tune ``TabularQ`` from rl-zoo3's command line.

::

    python -m sb3_tabq.zoo train --algo tabq --env FrozenLake-v1
    python -m sb3_tabq.zoo enjoy --algo tabq --env FrozenLake-v1 -f logs --no-render
    python -m sb3_tabq.zoo record --algo tabq --env CartPole-v1 -f logs
    python -m sb3_tabq.zoo train --algo tabq --env FrozenLake-v1 --optimize --n-trials 20

The commands and their arguments are rl-zoo3's own (``train``, ``enjoy``, and ``record`` for
``rl_zoo3.record_video``); this module only registers ``TabularQ`` as the algorithm ``tabq``
(``rl_zoo3.utils.ALGOS``, and the ``--optimize`` sampler and converter in
``rl_zoo3.hyperparams_opt``) and, for ``--algo tabq``, points rl-zoo3 at TabularQ's
hyper-parameters. ``--algo`` defaults to ``tabq``; other algorithms run as plain rl-zoo3.

Hyper-parameters (``train --algo tabq`` without ``--conf-file``): the entries of
``sb3_tabq/hyperparams/tabq.yml`` (gymnasium's tabular and classic-control envs), together
with those of ``hyperparams/tabq.yml`` inside each ``--gym-packages`` package that ships one,
so an env package can ship its own. ``--conf-file`` replaces them, as in rl-zoo3.

Two gaps of rl-zoo3 2.8-2.9 are closed for ``tabq``: an entry's ``env_kwargs`` reach the
evaluation env too, updated rather than replaced by ``--env-kwargs``/``--eval-env-kwargs``
(:func:`env_kwargs_args`), and ``record`` films the task the model was trained on and accepts
``--gym-packages`` (rl-zoo3's ``record_video`` has neither).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.resources
import importlib.util
import runpy
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml
from gymnasium import spaces

ALGO = "tabq"
COMMANDS = ("train", "enjoy", "record")
INSTALL_HINT = "the rl-zoo3 plugin needs rl-zoo3: pip install -e '.[zoo]' (or pip install rl_zoo3)"
#: The hyper-parameter file of an env package, relative to the package.
PACKAGE_HYPERPARAMS = ("hyperparams", "tabq.yml")

# ``--optimize`` search space. Bounds are for tabular problems: a table entry averages its
# targets over about 1/alpha visits, and epsilon stays a probability.
_GAMMA_MAX_ONE_MINUS = 0.1  # gamma in [0.9, 0.9999]
_N_BINS_RANGE = (2, 20)


def _import_zoo() -> Any:
    """``rl_zoo3``, or an ``ImportError`` that says how to install it."""
    try:
        import rl_zoo3
        import rl_zoo3.hyperparams_opt  # noqa: F401
    except ImportError as exc:
        raise ImportError(INSTALL_HINT) from exc
    return rl_zoo3


# --------------------------------------------------------------------------- optimisation
def sample_tabq_params(
    trial: Any,
    n_actions: int,
    n_envs: int,
    additional_args: dict[str, Any],
    box_observations: bool = False,
) -> dict[str, Any]:
    """rl-zoo3 sampler for ``tabq``: gamma, the learning-rate and epsilon schedules, and for
    ``Box`` observations the uniform bins per dimension.

    The schedules are the DQN-style keywords (a linear move over a sampled fraction of
    training). ``learning_rate`` and ``epsilon`` are returned as ``None``, so that in a trial
    the sampled schedules replace a ``learning_rate`` or ``epsilon`` of the file.

    :param trial: the Optuna trial
    :param n_actions: rl-zoo3's action-dimension count (unused)
    :param n_envs: number of training envs (unused)
    :param additional_args: rl-zoo3's extra arguments (unused)
    :param box_observations: also sample ``n_bins`` (it discretises ``Box`` dimensions
        without explicit ``obs_edges``)
    """
    params: dict[str, Any] = {
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-4, _GAMMA_MAX_ONE_MINUS,
                                               log=True),
        "learning_rate_initial": trial.suggest_float("learning_rate_initial", 0.01, 1.0, log=True),
        "learning_rate_final_ratio": trial.suggest_float("learning_rate_final_ratio", 0.01, 1.0,
                                                         log=True),
        "learning_rate_fraction": trial.suggest_float("learning_rate_fraction", 0.1, 1.0),
        "exploration_initial_eps": trial.suggest_float("exploration_initial_eps", 0.05, 1.0),
        "exploration_final_eps_ratio": trial.suggest_float("exploration_final_eps_ratio", 0.0,
                                                           1.0),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.1, 1.0),
    }
    if box_observations:
        params["n_bins"] = trial.suggest_int("n_bins", *_N_BINS_RANGE)
    return {"learning_rate": None, "epsilon": None, **convert_tabq_params(params)}


def convert_tabq_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """rl-zoo3 converter for ``tabq``: Optuna's sampled values -> ``TabularQ`` keywords (what
    ``train --trial-id N`` trains with, on top of the file's entry).

    The final values are sampled as ratios of the initial ones (a schedule never rises);
    gamma as ``1 - gamma`` on a log scale. No ``learning_rate``/``epsilon`` key: rl-zoo3
    rejects ``None`` there, so an entry used with ``--trial-id`` writes its schedules with
    the DQN-style keywords too (as the shipped files do).

    :param sampled_params: the values of :func:`sample_tabq_params` (``trial.params``)
    """
    p = dict(sampled_params)
    out: dict[str, Any] = {
        "gamma": 1.0 - p.pop("one_minus_gamma"),
        "learning_rate_final": p["learning_rate_initial"] * p.pop("learning_rate_final_ratio"),
        "exploration_final_eps": p["exploration_initial_eps"]
        * p.pop("exploration_final_eps_ratio"),
    }
    return {**p, **out}


def register(env_id: str | None = None) -> None:
    """Register ``TabularQ`` with rl-zoo3 as ``"tabq"`` (``ALGOS``, ``HYPERPARAMS_SAMPLER``,
    ``HYPERPARAMS_CONVERTER``). Idempotent.

    :param env_id: the env being tuned: the sampler also samples ``n_bins`` when its
        observation space is a ``Box`` (looked up at the first trial, once rl-zoo3 has
        imported the env's package)
    :raises ImportError: if rl-zoo3 is not installed (the message says how to install it)
    """
    rl_zoo3 = _import_zoo()
    from sb3_tabq.tabular_q import TabularQ

    rl_zoo3.utils.ALGOS[ALGO] = TabularQ
    opt = rl_zoo3.hyperparams_opt
    is_box: list[bool] = []

    def sampler(trial: Any, n_actions: int, n_envs: int, additional_args: dict) -> dict:
        if not is_box:
            is_box.append(env_id is not None and _is_box_env(env_id))
        return sample_tabq_params(trial, n_actions, n_envs, additional_args, is_box[0])

    opt.HYPERPARAMS_SAMPLER[ALGO] = sampler
    opt.HYPERPARAMS_CONVERTER[ALGO] = convert_tabq_params


# --------------------------------------------------------------------------- hyper-parameters
def default_hyperparams_path() -> Path:
    """The hyper-parameter file shipped with sb3_tabq (gymnasium's envs)."""
    return Path(str(importlib.resources.files("sb3_tabq").joinpath("hyperparams", "tabq.yml")))


def _read_entries(path: Path | Any) -> dict[str, Any]:
    with path.open() as f:
        entries = yaml.safe_load(f) or {}
    if not isinstance(entries, dict):
        raise ValueError(f"{path}: expected a mapping of env ids to hyper-parameters")
    return entries


def hyperparams_files(gym_packages: Sequence[str] = ()) -> list[Path]:
    """sb3_tabq's hyper-parameter file, then each gym package's ``hyperparams/tabq.yml``.

    The packages are located, not imported (rl-zoo3 imports them).

    :param gym_packages: package names (``--gym-packages``); plain modules, packages
        without the file and names that are not found are skipped
    """
    files = [default_hyperparams_path()]
    for name in gym_packages:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None  # rl-zoo3 reports a missing package itself
        for folder in (spec.submodule_search_locations or []) if spec else []:
            path = Path(folder).joinpath(*PACKAGE_HYPERPARAMS)
            if path.is_file():
                files.append(path)
                break
    return files


def collect_hyperparams(gym_packages: Sequence[str] = ()) -> dict[str, Any]:
    """The entries of all :func:`hyperparams_files`, merged.

    :param gym_packages: importable package names (``--gym-packages``)
    :raises ValueError: if two files give the same env id
    """
    merged: dict[str, Any] = {}
    origin: dict[str, Any] = {}
    for path in hyperparams_files(gym_packages):
        for env_id, params in _read_entries(path).items():
            if env_id in merged:
                raise ValueError(
                    f"hyper-parameters for {env_id!r} are given twice: {origin[env_id]} and "
                    f"{path}; pass --conf-file to choose"
                )
            merged[env_id], origin[env_id] = params, path
    return merged


# --------------------------------------------------------------------------- command line
def _peek(argv: Sequence[str]) -> argparse.Namespace:
    """The few rl-zoo3 options this plugin needs before rl-zoo3 parses the command line."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default=None)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("--gym-packages", nargs="+", default=[])
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-optimize", "--optimize-hyperparameters", action="store_true")
    parser.add_argument("--env-kwargs", nargs="+", default=None)
    parser.add_argument("--eval-env-kwargs", nargs="+", default=None)
    return parser.parse_known_args(list(argv))[0]


def read_conf(conf: str) -> dict[str, Any]:
    """The entries of a ``--conf-file`` YAML or Python file, read as rl-zoo3 reads them; a
    Python module name gives no entries here (its ``env_kwargs`` then work as in rl-zoo3)."""
    if conf.endswith((".yml", ".yaml")):
        return _read_entries(Path(conf))
    if conf.endswith(".py"):
        namespace: dict[str, Any] = {}
        exec(Path(conf).read_text(), namespace)
        return namespace["hyperparams"]
    return {}


def _tokens(kwargs: dict[str, Any]) -> list[str]:
    """``kwargs`` as rl-zoo3's ``key:value`` arguments (each value is ``eval``-ed back)."""
    return [f"{key}:{value!r}" for key, value in kwargs.items()]


def env_kwargs_args(
    entries: dict[str, Any],
    env_id: str,
    env_kwargs: Sequence[str] | None = None,
    eval_env_kwargs: Sequence[str] | None = None,
) -> list[str]:
    """``--env-kwargs`` and ``--eval-env-kwargs`` arguments built on the ``env_kwargs`` of the
    env's hyper-parameter entry.

    rl-zoo3 2.8-2.9 give a file's ``env_kwargs`` to the training env only (evaluation, and so
    the ``--optimize`` objective, would run another task), and ``--env-kwargs`` replaces them
    instead of updating them. Here the training env gets the entry's ``env_kwargs`` updated
    by ``--env-kwargs``, and the evaluation env those updated by ``--eval-env-kwargs``.

    :param entries: the hyper-parameter file's entries
    :param env_id: the trained env id
    :param env_kwargs: the command line's ``--env-kwargs`` values (``key:value`` strings)
    :param eval_env_kwargs: the command line's ``--eval-env-kwargs`` values
    :return: the arguments, empty when the entry gives no ``env_kwargs`` (the command line's
        then stand as they are)
    """
    entry = entries.get(env_id, entries.get("default", {}))
    file_kwargs = entry.get("env_kwargs") if isinstance(entry, dict) else None
    if not file_kwargs:
        return []
    # rl-zoo3 fills the dict in order, so a later key:value wins
    train = [*_tokens(file_kwargs), *(env_kwargs or [])]
    return ["--env-kwargs", *train, "--eval-env-kwargs", *train, *(eval_env_kwargs or [])]


def _is_box_env(env_id: str) -> bool:
    """Whether ``env_id``'s observation space is a ``Box`` (decides the sampler's bins)."""
    if env_id not in gym.envs.registry:
        return False  # rl-zoo3 reports the unknown id itself
    env = gym.make(env_id)
    try:
        return isinstance(env.observation_space, spaces.Box)
    finally:
        env.close()


def _strip_option(argv: list[str], option: str) -> list[str]:
    """``argv`` without ``option`` (``--opt v1 v2`` or ``--opt=v``) and its values."""
    out, skipping = [], False
    for arg in argv:
        if arg == option:
            skipping = True
            continue
        if arg.startswith(f"{option}="):
            continue
        if skipping and not arg.startswith("-"):
            continue
        skipping = False
        out.append(arg)
    return out


def _usage() -> str:
    return (
        f"usage: python -m sb3_tabq.zoo {{{','.join(COMMANDS)}}} [rl-zoo3 arguments]\n"
        "  train   rl-zoo3's train.py (also --optimize)\n"
        "  enjoy   rl-zoo3's enjoy.py\n"
        "  record  rl-zoo3's record_video.py (also --gym-packages)\n"
        "--algo defaults to tabq; see `python -m sb3_tabq.zoo COMMAND --help`."
    )


def main(argv: Sequence[str] | None = None) -> None:
    """Run an rl-zoo3 command with ``tabq`` registered.

    :param argv: ``[command, *rl-zoo3 arguments]`` (default: ``sys.argv[1:]``)
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        raise SystemExit(0 if argv else 2)
    command, args = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"unknown command {command!r}\n{_usage()}", file=sys.stderr)
        raise SystemExit(2)
    try:
        _import_zoo()
    except ImportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(1) from None
    peek = _peek(args)
    if peek.algo is None:
        args = ["--algo", ALGO, *args]
    is_tabq = peek.algo in (None, ALGO)
    register(env_id=peek.env)
    if command == "record":
        _import_gym_packages(peek.gym_packages)  # rl-zoo3's record_video does not
        _run_record(args)
    elif command == "enjoy":
        from rl_zoo3.enjoy import enjoy

        _run(["enjoy", *args], enjoy)
    elif not is_tabq:
        from rl_zoo3.train import train

        _run(["train", *args], train)
    else:
        _run_tabq_train(args, peek)


def _import_gym_packages(names: Sequence[str]) -> None:
    """Import the ``--gym-packages`` modules (they register their envs), as rl-zoo3's train
    and enjoy do: the one import by name of this package, because the user names them."""
    for name in names:
        importlib.import_module(name)


def _run_tabq_train(args: list[str], peek: argparse.Namespace) -> None:
    """rl-zoo3's train for ``tabq``: our hyper-parameters unless ``--conf-file`` is given,
    and the entry's ``env_kwargs`` for both envs (see :func:`env_kwargs_args`)."""
    with tempfile.TemporaryDirectory(prefix="sb3_tabq_zoo_") as tmp:
        if peek.conf_file is None:
            entries = collect_hyperparams(peek.gym_packages)
            files = ", ".join(str(f) for f in hyperparams_files(peek.gym_packages))
            print(f"sb3_tabq.zoo: tabq hyper-parameters from {files}")
            conf = Path(tmp) / "tabq.yml"
            conf.write_text(yaml.safe_dump(entries))
            args = [*args, "--conf-file", str(conf)]
        else:
            entries = read_conf(peek.conf_file)
        extra = env_kwargs_args(entries, peek.env, peek.env_kwargs, peek.eval_env_kwargs)
        if extra:
            args = _strip_option(_strip_option(args, "--env-kwargs"), "--eval-env-kwargs")
            args = [*args, *extra]
        from rl_zoo3.train import train

        _run(["train", *args], train)


def _run(argv: list[str], entry: Any) -> None:
    """Call rl-zoo3's command ``entry()`` with ``sys.argv`` set to ``argv``."""
    saved = sys.argv
    sys.argv = [f"sb3_tabq.zoo {argv[0]}", *argv[1:]]
    try:
        entry()
    finally:
        sys.argv = saved


def _saved_env_kwargs_args(args: list[str]) -> list[str]:
    """``--env-kwargs`` arguments holding the ``env_kwargs`` saved with the model that
    ``record`` will load (rl-zoo3's ``record_video`` reads only the command line's, so a
    model trained with a file's ``env_kwargs`` would be filmed on another task)."""
    from huggingface_sb3 import EnvironmentName
    from rl_zoo3.utils import get_model_path, get_saved_hyperparams

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-f", "--folder", default="rl-trained-agents")
    parser.add_argument("--algo", default=ALGO)
    parser.add_argument("--exp-id", type=int, default=0)
    parser.add_argument("--load-best", action="store_true")
    parser.add_argument("--load-checkpoint", type=int, default=None)
    parser.add_argument("--load-last-checkpoint", action="store_true")
    parser.add_argument("--env-kwargs", nargs="+", default=None)
    opts = parser.parse_known_args(args)[0]
    if opts.env_kwargs is not None:
        return []
    env_name = EnvironmentName(opts.env)
    try:
        _, _, log_path = get_model_path(opts.exp_id, opts.folder, opts.algo, env_name,
                                        opts.load_best, opts.load_checkpoint,
                                        opts.load_last_checkpoint)
    except (AssertionError, ValueError, OSError):
        return []  # rl-zoo3 reports the missing model itself
    # as enjoy does: the saved file's env_kwargs, unless the training command line gave some
    hyperparams, _ = get_saved_hyperparams(str(Path(log_path) / env_name))
    env_kwargs = hyperparams.get("env_kwargs") or {}
    args_file = Path(log_path) / env_name / "args.yml"
    if args_file.is_file():
        saved_args = yaml.load(args_file.read_text(), Loader=yaml.UnsafeLoader)
        if saved_args.get("env_kwargs") is not None:
            env_kwargs = saved_args["env_kwargs"]
    return ["--env-kwargs", *_tokens(env_kwargs)] if env_kwargs else []


def _run_record(args: list[str]) -> None:
    """rl-zoo3's ``record_video`` script (it has no function to call), without our
    ``--gym-packages`` (already imported), on the task the model was trained on."""
    args = _strip_option(args, "--gym-packages")
    args = [*args, *_saved_env_kwargs_args(args)]
    saved = sys.argv
    sys.argv = ["sb3_tabq.zoo record", *args]
    try:
        runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=True)
    finally:
        sys.argv = saved


if __name__ == "__main__":
    main()
