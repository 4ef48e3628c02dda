"""``ChakaPitchVecEnv``: N Chaka-50 aircraft stepped in one numpy call, as an SB3 VecEnv.

A thin face of :class:`envs.task.PitchTrackingTask`. It follows SB3's VecEnv conventions:
done envs are reset automatically, the observation returned for them is the first of the
new episode and the last one is in ``infos[i]["terminal_observation"]``;
``infos[i]["TimeLimit.truncated"]`` tells truncation from termination. Done envs also
carry ``infos[i]["episode"] = {"r", "l", "t"}`` like SB3's ``VecMonitor`` (which may wrap
this env too; it then overwrites the entry with the same numbers).

Seeding follows ``DummyVecEnv``: ``seed(s)`` (or ``ChakaPitchVecEnv(..., seed=s)``) gives
env i the seed ``s + i``, so the trajectories equal those of ``num_envs`` separate
``ChakaPitch-v0`` envs reset with ``seed=s + i`` and auto-reset without a seed: the same
random numbers (initial theta, gust, sensor noise) bit for bit, the same dones, and
observations and rewards equal to rounding (about 1e-13 relative: numpy's vectorised
sin/cos/atan2 and the single env's ``math`` functions may differ in the last bit; one env,
``num_envs=1``, takes the single env's path and is bit-identical). Rewards are float32,
as in ``DummyVecEnv``. ``set_options([{"theta0_deg": x}, ...])`` (or one dict for all
envs) fixes the initial pitch angle of the next ``reset()`` only; auto-resets draw theta0.
Options are checked when set, as the single env checks them at ``reset``: unknown keys and
angles outside the envelope raise ``ValueError``. A batch that cannot fit in the available
memory is refused at construction, naming the memory it would need.

The per-step infos of the single env (true state etc.) are not copied into N dicts: they
are the arrays of :attr:`last_info`, one row per env.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from itertools import repeat
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from .task import PitchTrackingTask, make_task_config
from .task_config import check_reset_options


class ChakaPitchVecEnv(VecEnv):
    """N aircraft of the pitch-tracking task.

    :param num_envs: number of aircraft.
    :param seed: base seed (env i gets ``seed + i``); ``None`` for fresh entropy.
    :param task_kwargs: the same keywords as :class:`envs.pitch_env.ChakaPitchEnv`.
    """

    def __init__(self, num_envs: int, seed: int | None = None, **task_kwargs: Any):
        self.task = PitchTrackingTask(num_envs, make_task_config(**task_kwargs), seed=seed)
        self.render_mode = None
        super().__init__(num_envs, self.task.observation_space, self.task.action_space)
        if seed is not None:
            self.seed(seed)
        self.last_info: dict[str, np.ndarray] = {}
        self._actions: np.ndarray | None = None
        self._episode_returns = np.zeros(num_envs)
        self._t0 = time.time()

    # ----------------------------------------------------------------- VecEnv API
    def reset(self) -> VecEnvObs:
        if any(s is not None for s in self._seeds):
            self.task.seed(list(self._seeds))
        theta0 = self._option_theta0()
        obs = self.task.reset(theta0_rad=theta0)
        self._episode_returns[:] = 0.0
        self._reset_seeds()
        self._reset_options()
        return obs.astype(np.float32)

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """SB3 ``set_options`` after checking every env's options (see the module docstring).

        :param options: one dict for every env, one dict per env, or ``None``
        """
        per_env = [options] if options is None or isinstance(options, dict) else list(options)
        if len(per_env) not in (1, self.num_envs):
            raise ValueError(f"set_options needs one dict or {self.num_envs}, got {len(per_env)}")
        for opts in per_env:
            check_reset_options(opts)
        super().set_options(options)

    def _option_theta0(self) -> np.ndarray | None:
        given = [opts.get("theta0_deg") for opts in self._options]
        if all(v is None for v in given):
            return None
        if any(v is None for v in given):
            raise ValueError("set_options: give theta0_deg for every env or for none")
        return np.deg2rad(np.asarray(given, dtype=np.float64))

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, truncated, info = self.task.step(self._actions)
        self.last_info = info
        self._episode_returns += reward
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in repeat(None, self.num_envs)]  # fastest
        if done.any():
            obs = self._finish_episodes(obs, done, truncated, infos)
        return obs.astype(np.float32), reward.astype(np.float32), done, infos

    def _finish_episodes(self, obs: np.ndarray, done: np.ndarray, truncated: np.ndarray,
                         infos: list[dict[str, Any]]) -> np.ndarray:
        ids = np.flatnonzero(done)
        lengths = self.task.step_count[ids].copy()
        elapsed = round(time.time() - self._t0, 6)
        for k, i in enumerate(ids):
            infos[i]["terminal_observation"] = obs[i].astype(np.float32)
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            infos[i]["episode"] = {"r": float(self._episode_returns[i]), "l": int(lengths[k]),
                                   "t": elapsed}
        self._episode_returns[ids] = 0.0
        # only the reset rows change: the others keep this step's (noisy) measurement
        obs = obs.copy()
        obs[ids] = self.task.reset(mask=done)[ids]
        return obs

    def close(self) -> None:
        return None

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
