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

Besides SB3's ``step``, :meth:`ChakaPitchVecEnv.step_arrays` offers the step as arrays
(the observations before and after the auto-reset, rewards, dones, truncations) and the
infos as a :class:`SparseInfos`, whose empty dicts are only made when read. An algorithm
may use it where it finds it on the env's class (``TabularQ`` does); it is the same step,
the same numbers, without building N dicts every step.
"""

from __future__ import annotations

import operator
import time
from collections.abc import Iterable, Iterator, Sequence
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


class SparseInfos(Sequence):
    """The N info dicts of one step: empty but for the done envs', each made when first read
    (and then kept, so a callback may write into one).

    :param num_envs: N
    :param filled: the dicts of the done envs, by env index
    """

    __slots__ = ("_dicts", "_n")

    def __init__(self, num_envs: int, filled: dict[int, dict[str, Any]]) -> None:
        self._n = num_envs
        self._dicts = filled

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, index):  # type: ignore[override]
        if isinstance(index, slice):
            return [self[j] for j in range(*index.indices(self._n))]
        j = operator.index(index)
        if j < 0:
            j += self._n
        if not 0 <= j < self._n:
            raise IndexError(f"env index {index} out of range for {self._n} envs")
        info = self._dicts.get(j)
        if info is None:
            info = self._dicts[j] = {}
        return info

    def __iter__(self) -> Iterator[dict[str, Any]]:
        dicts = self._dicts
        for j in range(self._n):
            info = dicts.get(j)
            if info is None:
                info = dicts[j] = {}
            yield info

    def __eq__(self, other: object) -> bool:
        return list(self) == list(other) if isinstance(other, Sequence) else NotImplemented

    def __repr__(self) -> str:
        return f"SparseInfos({self._n} envs, filled {sorted(self._dicts)})"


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
        obs, reward, done, infos, _, _ = self.step_arrays(self._actions)
        return obs, reward, done, list(infos)

    def step_arrays(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                        SparseInfos, np.ndarray, np.ndarray]:
        """One step of every env, as ``step`` but with the infos left sparse.

        :param actions: ``(N, 1)`` actions
        :return: ``(obs, rewards, dones, infos, truncated, step_obs)``: float32 ``(N, d)``
            observations (of the new episode where done), float32 rewards, bool dones and
            truncations ``(N,)``, the :class:`SparseInfos` (``terminal_observation``,
            ``TimeLimit.truncated`` and ``episode`` in the done envs' dicts) and the float32
            observations the step reached, before any reset (``step_obs[i]`` is
            ``infos[i]["terminal_observation"]`` where ``dones[i]``)
        """
        obs64, reward64, terminated, truncated, info = self.task.step(actions)
        self.last_info = info
        self._episode_returns += reward64
        done = terminated | truncated
        step_obs = obs64.astype(np.float32)
        reward = reward64.astype(np.float32)
        filled: dict[int, dict[str, Any]] = {}
        obs = step_obs
        if done.any():
            obs = self._finish_episodes(step_obs, done, truncated, filled)
        return obs, reward, done, SparseInfos(self.num_envs, filled), truncated, step_obs

    def _finish_episodes(self, step_obs: np.ndarray, done: np.ndarray, truncated: np.ndarray,
                         filled: dict[int, dict[str, Any]]) -> np.ndarray:
        ids = np.flatnonzero(done)
        terminal = step_obs[ids]  # a fresh array: its rows are the terminal observations
        elapsed = round(time.time() - self._t0, 6)
        for k, (i, trunc, ret, length) in enumerate(zip(
                ids.tolist(), truncated[ids].tolist(), self._episode_returns[ids].tolist(),
                self.task.step_count[ids].tolist(), strict=True)):
            filled[i] = {"terminal_observation": terminal[k], "TimeLimit.truncated": trunc,
                         "episode": {"r": ret, "l": length, "t": elapsed}}
        self._episode_returns[ids] = 0.0
        # only the reset rows change: the others keep this step's (noisy) measurement
        obs = step_obs.copy()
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
