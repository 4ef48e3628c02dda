"""rl-zoo3 hyper-parameter files of the ChakaPitch envs, generated from the formulation registry.

``python -m sb3_tabq.zoo train --algo tabq --env ChakaPitch-v0 --gym-packages envs`` reads
``envs/hyperparams/tabq.yml`` (:data:`~experiments.formulations.DEFAULT_FORMULATION`); ``--conf-file
envs/hyperparams/tabq_paper.yml`` trains the paper's MDP and POMDP formulations instead. Each
entry is one registered formulation: its task keywords become ``env_kwargs``, its training
budget ``n_timesteps`` (episodes x steps per episode, one env as in the paper), and its
``TabularQ`` keywords are written out, schedules as the DQN-style keywords
(``exploration_initial_eps`` ..., ``learning_rate_initial`` ...).

The files are generated, never edited by hand::

    python -m experiments.zoo_hyperparams          # rewrite them
    python -m experiments.zoo_hyperparams --check  # exit 1 if they are stale

and a test fails when they differ from what the registry gives.
"""

from __future__ import annotations

import argparse
import importlib.resources
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3.common.utils import ConstantSchedule, LinearSchedule

from experiments.formulations import (
    DEFAULT_FORMULATION,
    Formulation,
    get_formulation,
    resolve_tabularq_kwargs,
)
from sb3_tabq.policies import FAAConfig
from sb3_tabq.zoo import PACKAGE_HYPERPARAMS

#: where ``sb3_tabq.zoo`` looks for the ``envs`` package's default file
HYPERPARAMS_DIR = Path(str(importlib.resources.files("envs"))).joinpath(*PACKAGE_HYPERPARAMS[:-1])
#: file name -> formulations it holds (each under the env id of its observation)
FILES: dict[str, tuple[str, ...]] = {
    PACKAGE_HYPERPARAMS[-1]: (DEFAULT_FORMULATION,),
    "tabq_paper.yml": ("paper_mdp", "paper_pomdp"),
}
#: gymnasium id registered by ``envs`` for each ``observation`` task keyword
ENV_IDS = {"mdp": "ChakaPitch-v0", "pomdp": "ChakaPitchPOMDP-v0"}
#: the TabularQ keyword of each schedule and the DQN-style keywords that replace it
SCHEDULE_KEYWORDS = {
    "learning_rate": ("learning_rate_initial", "learning_rate_final", "learning_rate_fraction"),
    "epsilon": ("exploration_initial_eps", "exploration_final_eps", "exploration_fraction"),
}


def _plain(value: Any, key: str) -> Any:
    """``value`` as YAML-safe plain data (numpy arrays and tuples to lists, an ``FAAConfig``
    to the dict of its fields, which ``TabularQ(faa=...)`` reads back)."""
    if isinstance(value, FAAConfig):
        return value.to_dict()
    if isinstance(value, np.ndarray):
        return [_plain(v, key) for v in value.tolist()]
    if isinstance(value, (list, tuple)):
        return [_plain(v, key) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v, f"{key}.{k}") for k, v in value.items()}
    if isinstance(value, (bool, str)) or value is None:
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    raise ValueError(f"{key}={value!r} cannot be written to a YAML hyper-parameter file")


def _schedule_keywords(name: str, value: Any) -> dict[str, Any]:
    """A schedule as the DQN-style keywords; a constant as equal initial and final values (so
    that the values of an ``--optimize`` trial can replace it, see ``sb3_tabq.zoo``)."""
    initial, final, fraction = SCHEDULE_KEYWORDS[name]
    if isinstance(value, LinearSchedule):
        return {initial: float(value.start), final: float(value.end),
                fraction: float(value.end_fraction)}
    if isinstance(value, ConstantSchedule):
        value = value.val
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return {initial: float(value), final: float(value)}
    raise ValueError(
        f"{name} schedule {value!r} is neither constant nor linear and cannot be written to YAML"
    )


def env_id(formulation: Formulation) -> str:
    """The registered ChakaPitch id whose observation the formulation uses."""
    observation = formulation.task_kwargs.get("observation", "mdp")
    if observation not in ENV_IDS:
        raise ValueError(f"no registered ChakaPitch id observes {observation!r}; "
                         f"known: {sorted(ENV_IDS)}")
    return ENV_IDS[observation]


def zoo_entry(formulation: Formulation) -> dict[str, Any]:
    """The rl-zoo3 hyper-parameters of one formulation.

    :param formulation: a registered formulation
    """
    from envs import make_task_config

    task_kwargs = dict(formulation.task_kwargs)
    steps = make_task_config(**task_kwargs).episode_steps
    tabq = resolve_tabularq_kwargs(formulation.tabularq_kwargs)
    entry: dict[str, Any] = {
        "n_timesteps": int(formulation.episodes) * int(steps),
        "n_envs": 1,
        "policy": tabq.pop("policy", "TabularQPolicy"),
        "env_kwargs": _plain(task_kwargs, "env_kwargs"),
    }
    for name in SCHEDULE_KEYWORDS:
        if name in tabq:
            entry.update(_schedule_keywords(name, tabq.pop(name)))
    entry.update({key: _plain(value, key) for key, value in tabq.items()})
    return entry


def render_file(names: tuple[str, ...]) -> str:
    """The text of one hyper-parameter file holding the formulations ``names``."""
    lines = [
        "# Generated by `python -m experiments.zoo_hyperparams` from the formulation registry",
        "# (experiments/formulations.py): do not edit; change the registry and regenerate.",
        "# rl-zoo3 hyper-parameters of TabularQ (`python -m sb3_tabq.zoo --algo tabq`).",
    ]
    for name in names:
        formulation = get_formulation(name)
        body = yaml.safe_dump({env_id(formulation): zoo_entry(formulation)}, sort_keys=False,
                              default_flow_style=None, width=100)
        lines += ["", f"# formulation {name!r}: {formulation.description}", body.rstrip()]
    return "\n".join(lines) + "\n"


def rendered() -> dict[Path, str]:
    """Every generated file and the text it should hold."""
    for names in FILES.values():
        ids = [env_id(get_formulation(n)) for n in names]
        if len(set(ids)) != len(ids):
            raise ValueError(f"formulations {names} share an env id ({ids}): one file each")
    return {HYPERPARAMS_DIR / file: render_file(names) for file, names in FILES.items()}


def main(argv: list[str] | None = None) -> int:
    """Write the files, or with ``--check`` report the stale ones (exit status 1)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check, write nothing")
    args = parser.parse_args(argv)
    stale = [p for p, text in rendered().items()
             if not p.is_file() or p.read_text() != text]
    if args.check:
        for path in stale:
            print(f"stale: {path} (run python -m experiments.zoo_hyperparams)")
        return 1 if stale else 0
    HYPERPARAMS_DIR.mkdir(parents=True, exist_ok=True)
    for path, text in rendered().items():
        path.write_text(text)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
