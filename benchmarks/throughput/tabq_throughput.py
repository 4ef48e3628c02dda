"""Throughput of ``TabularQ.learn`` on a dummy fast VecEnv (algorithm overhead per env step).

Run: ``.venv/bin/python benchmarks/throughput/tabq_throughput.py [--faa]``. Writes
``benchmarks/results/tabq_throughput.json`` and prints its path.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv

from benchmarks.results_io import RESULTS_DIR
from experiments.presets import get_preset
from sb3_tabq import TabularQ


class FastVecEnv(VecEnv):
    """A 2-D double integrator with the paper's obs/action shapes; fixed 500-step episodes."""

    def __init__(self, num_envs: int, episode_steps: int = 500) -> None:
        obs = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.render_mode = None
        super().__init__(num_envs, obs, spaces.Box(-0.25, 0.25, (1,), np.float32))
        self.rng = np.random.default_rng(0)
        self.episode_steps = episode_steps
        self.x = np.zeros((num_envs, 2))
        self.t = np.zeros(num_envs, dtype=np.int64)
        self._empty = [{} for _ in range(num_envs)]
        self._actions = np.zeros((num_envs, 1))

    def reset(self) -> np.ndarray:
        self.x[:] = self.rng.uniform(-0.02, 0.02, self.x.shape)
        self.t[:] = 0
        return self.x.astype(np.float32)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        a = self._actions.reshape(-1)
        self.x[:, 1] += 0.01 * (a - 0.1 * self.x[:, 0])
        self.x[:, 0] += 0.01 * self.x[:, 1]
        self.t += 1
        rew = (-np.abs(self.x[:, 0])).astype(np.float32)
        dones = self.t >= self.episode_steps
        obs = self.x.astype(np.float32)
        infos = self._empty
        if dones.any():
            infos = [{} for _ in range(self.num_envs)]
            for i in np.flatnonzero(dones):
                infos[i] = {
                    "terminal_observation": obs[i].copy(),
                    "TimeLimit.truncated": True,
                    "episode": {"r": 0.0, "l": self.episode_steps, "t": 0.0},
                }
            self.x[dones] = 0.0
            self.t[dones] = 0
            obs[dones] = 0.0
        return obs, rew, dones, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * self.num_envs

    def set_attr(self, attr_name, value, indices=None) -> None:
        pass

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [None] * self.num_envs

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * self.num_envs

    def seed(self, seed=None):
        return [None] * self.num_envs


def env_only_us(num_envs: int, steps: int) -> float:
    env = FastVecEnv(num_envs)
    env.reset()
    actions = np.zeros((num_envs, 1), np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return (time.perf_counter() - t0) / (steps * num_envs) * 1e6


def learn_us(num_envs: int, steps: int, faa: bool) -> float:
    kwargs = get_preset("paper_mdp")
    model = TabularQ(env=FastVecEnv(num_envs), seed=0, train_with_faa=faa, **kwargs)
    model.learn(min(steps * num_envs, 20_000))  # warm-up
    t0 = time.perf_counter()
    model.learn(steps * num_envs, log_interval=None)
    return (time.perf_counter() - t0) / (steps * num_envs) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--faa", action="store_true", help="also time train_with_faa=True")
    args = parser.parse_args()
    rows = []
    for faa in (False, True) if args.faa else (False,):
        for num_envs, steps in ((1, 50_000), (4096, 300)):
            env_us = env_only_us(num_envs, steps)
            total_us = learn_us(num_envs, steps, faa)
            rows.append(
                {
                    "n_envs": num_envs,
                    "train_with_faa": faa,
                    "env_us_per_step": round(env_us, 4),
                    "learn_us_per_step": round(total_us, 4),
                    "algorithm_us_per_step": round(total_us - env_us, 4),
                    "env_steps_per_s": round(1e6 / total_us),
                }
            )
            print(rows[-1])
    out = RESULTS_DIR / "tabq_throughput.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"dummy_env": "FastVecEnv (2-D, numpy)", "runs": rows}, indent=2))
    print(out)


if __name__ == "__main__":
    main()
