"""Tiny gymnasium envs for the sb3_tabq tests (hand-checkable transitions)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class OneStepEnv(gym.Env):
    """One state, one action, the episode ends after one step with a fixed reward.

    :param reward: reward of the single step
    :param truncate: end by truncation (time limit) instead of termination
    """

    def __init__(self, reward: float = 1.0, truncate: bool = False, n_states: int = 1) -> None:
        self.observation_space = spaces.Discrete(n_states)
        self.action_space = spaces.Discrete(1)
        self.reward = reward
        self.truncate = truncate
        self.n_states = n_states

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        nxt = self.n_states - 1
        return nxt, self.reward, not self.truncate, self.truncate, {}


class PointEnv(gym.Env):
    """1-D or 2-D point whose velocity is the action; reward -|x|. Box obs, Box action."""

    def __init__(self, obs_dim: int = 2, max_steps: int = 50) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-0.25, 0.25, (1,), np.float32)
        self.max_steps = max_steps
        self.last_action = None

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-0.8, 0.8, self.observation_space.shape)
        self.t = 0
        return self.x.astype(np.float32), {}

    def step(self, action):
        self.last_action = np.asarray(action).copy()
        self.x = np.clip(self.x + 0.2 * float(np.asarray(action).reshape(-1)[0]), -1, 1)
        self.t += 1
        obs = self.x.astype(np.float32)
        return obs, -float(np.abs(self.x).sum()), False, self.t >= self.max_steps, {}


class JumpEnv(gym.Env):
    """``Discrete`` states and two actions: every episode is one step from ``start`` to
    ``end`` with a fixed reward, ended by termination or by truncation (time limit).

    :param start: the state after reset
    :param end: the state the step leads to (a VecEnv returns it as terminal_observation)
    :param reward: reward of the step
    :param truncate: end by truncation instead of termination
    :param n_states: size of the observation space
    """

    def __init__(self, start: int, end: int, reward: float, truncate: bool,
                 n_states: int) -> None:
        self.observation_space = spaces.Discrete(n_states)
        self.action_space = spaces.Discrete(2)
        self.start, self.end, self.reward, self.truncate = start, end, reward, truncate

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.start, {}

    def step(self, action):
        return self.end, self.reward, not self.truncate, self.truncate, {}
