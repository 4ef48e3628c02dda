"""Observation/action scaling between the pitch task and SAC, and the SAC controller.

The task speaks physical units: observation [theta - theta_des (rad), q (rad/s), ...], action
the elevator (absolute or an offset from trim) in [-limit, limit] rad. SB3's SAC wants
actions in [-1, 1] (tanh squashing) and works best on O(1) inputs. :class:`PitchScaling`
holds the two fixed maps (:func:`scaling_for_task` builds the one of a task), used by the
training wrappers (:class:`ScaledVecEnv` for ``ChakaPitchVecEnv``, :func:`make_scaled_env`
for the gymnasium env, built on ``gymnasium.wrappers.RescaleAction``) and by
:class:`SACController`, so that training and
evaluation see exactly the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from envs.task import OBSERVATION_FIELD_UNITS

# Factor on the training reward by preset (see benchmarks/sac/sac_baseline.py).
DEFAULT_REWARD_SCALES = {"paper": 1e-3, "paper_absolute_rate": 1e-3, "tracking": 1.0}
# What a SACController saved by the earlier paper-task runs expects of the evaluation task.
EVAL_TASK_OVERRIDES = {"observation": "mdp", "action_mode": "absolute"}
#: Physical size of one model unit per observed field (the task's columns,
#: ``TaskConfig.observed_fields``): 0.02 rad (1.15 deg) of pitch error, 0.05 rad/s of pitch
#: rate, 0.01 rad s of error integral, 0.1 rad of previous elevator.
FIELD_SCALES: dict[str, float] = {"error": 0.02, "q": 0.05, "error_integral": 0.01,
                                  "previous_action": 0.1}


def scaling_for_task(config: Any, obs_scales: tuple[float, ...] | None = None) -> PitchScaling:
    """The fixed scaling of a task: :data:`FIELD_SCALES` per observed field (or
    ``obs_scales``) and the task's action range onto [-1, 1].

    :param config: an ``envs.task.TaskConfig``.
    :param obs_scales: one scale per observed field; ``None``: :data:`FIELD_SCALES`.
    :raises ValueError: if ``obs_scales`` does not have one entry per observed field.
    """
    fields = config.observed_fields
    if obs_scales is None:
        obs_scales = tuple(FIELD_SCALES[f] for f in fields)
    elif len(obs_scales) != len(fields):
        raise ValueError(f"obs_scales has {len(obs_scales)} entries, the task observes "
                         f"{len(fields)} ({', '.join(fields)})")
    limit = float(config.resolved_action_limit_rad)
    return PitchScaling(tuple(obs_scales), -limit, limit, fields)


@dataclass(frozen=True)
class PitchScaling:
    """Fixed affine maps between physical and model units.

    :param obs_scales: physical size of one model unit, per observation entry
        (default 0.02 rad of pitch error, 0.05 rad/s of pitch rate).
    :param action_low_rad: physical action at model action -1.
    :param action_high_rad: physical action at model action +1.
    :param fields: the observed field of each entry (for the record); ``None``: error, q.
    """

    obs_scales: tuple[float, ...] = (0.02, 0.05)
    action_low_rad: float = -0.25
    action_high_rad: float = 0.25
    fields: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        scales = tuple(float(s) for s in self.obs_scales)
        if not scales or not all(np.isfinite(s) and s > 0 for s in scales):
            raise ValueError(f"obs_scales must be finite and > 0, got {self.obs_scales}")
        object.__setattr__(self, "obs_scales", scales)
        fields = self.fields
        if fields is None:
            fields = ("error", "q", *(f"obs{i}" for i in range(2, len(scales))))[: len(scales)]
        if len(tuple(fields)) != len(scales):
            raise ValueError(f"fields {fields} do not match the {len(scales)} obs_scales")
        object.__setattr__(self, "fields", tuple(fields))
        if not (
            np.isfinite(self.action_low_rad)
            and np.isfinite(self.action_high_rad)
            and self.action_low_rad < self.action_high_rad
        ):
            raise ValueError(
                f"need finite action_low_rad < action_high_rad, got "
                f"{self.action_low_rad}, {self.action_high_rad}"
            )

    def scale_observation(self, obs: np.ndarray) -> np.ndarray:
        """Physical observation (..., d) -> model observation (float32)."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape[-1] != len(self.obs_scales):
            raise ValueError(
                f"observation has {obs.shape[-1]} entries, scaling expects {len(self.obs_scales)}"
            )
        return (obs / np.asarray(self.obs_scales)).astype(np.float32)

    def action_to_raw(self, action: np.ndarray) -> np.ndarray:
        """Model action in [-1, 1] -> elevator in rad (RescaleAction's affine map)."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        lo, hi = self.action_low_rad, self.action_high_rad
        return lo + (a + 1.0) * 0.5 * (hi - lo)

    def action_to_model(self, delta_e_rad: np.ndarray) -> np.ndarray:
        """Elevator in rad -> model action (the inverse of :meth:`action_to_raw`)."""
        lo, hi = self.action_low_rad, self.action_high_rad
        return 2.0 * (np.asarray(delta_e_rad, dtype=np.float64) - lo) / (hi - lo) - 1.0

    def observation_space(self, raw: spaces.Box) -> spaces.Box:
        """The model's observation space for a raw Box space."""
        return spaces.Box(
            self.scale_observation(raw.low), self.scale_observation(raw.high), dtype=np.float32
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "obs_scales": list(self.obs_scales),
            "action_low_rad": self.action_low_rad,
            "action_high_rad": self.action_high_rad,
            "fields": list(self.fields),
            "obs_units": [OBSERVATION_FIELD_UNITS.get(f, f) for f in self.fields],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PitchScaling:
        fields = d.get("fields")
        return cls(tuple(d["obs_scales"]), float(d["action_low_rad"]), float(d["action_high_rad"]),
                   None if fields is None else tuple(fields))


class ScaledVecEnv(VecEnvWrapper):
    """A VecEnv in model units: scaled observations, [-1, 1] actions, scaled reward.

    :param venv: the physical-unit VecEnv (e.g. ``VecMonitor(ChakaPitchVecEnv(n))``; put
        the monitor *inside* so that episode returns stay in physical reward units).
    :param scaling: the maps.
    :param reward_scale: factor on the reward (training only).
    """

    def __init__(self, venv: VecEnv, scaling: PitchScaling, reward_scale: float = 1.0):
        box = venv.action_space
        if not np.allclose(
            [box.low[0], box.high[0]], [scaling.action_low_rad, scaling.action_high_rad]
        ):
            lo_hi = (scaling.action_low_rad, scaling.action_high_rad)
            raise ValueError(
                f"scaling action range {lo_hi} does not match the env's {box.low, box.high}"
            )
        super().__init__(
            venv,
            observation_space=scaling.observation_space(venv.observation_space),
            action_space=spaces.Box(-1.0, 1.0, box.shape, dtype=np.float32),
        )
        self.scaling = scaling
        self.reward_scale = float(reward_scale)

    def reset(self) -> np.ndarray:
        return self.scaling.scale_observation(self.venv.reset())

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self.scaling.action_to_raw(actions))

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.scaling.scale_observation(
                    info["terminal_observation"]
                )
        return (
            self.scaling.scale_observation(obs),
            (reward * self.reward_scale).astype(np.float32),
            done,
            infos,
        )


def make_scaled_env(
    scaling: PitchScaling | None = None, reward_scale: float = 1.0, **task_kwargs: Any
):
    """``ChakaPitchEnv`` in model units (gymnasium wrappers; for single-env use)."""
    import gymnasium as gym
    from gymnasium.wrappers import RescaleAction, TransformObservation, TransformReward

    from envs import ChakaPitchEnv

    scaling = scaling or PitchScaling()
    env: gym.Env = ChakaPitchEnv(**task_kwargs)
    ones = np.ones(env.action_space.shape, dtype=np.float32)
    env = RescaleAction(env, min_action=-ones, max_action=ones)
    env = TransformObservation(
        env, scaling.scale_observation, scaling.observation_space(env.observation_space)
    )
    return TransformReward(env, lambda r: r * reward_scale)


class SACController:
    """A SAC model behind the scaling: raw observation in, raw elevator (rad) out.

    :param model: a trained SB3 ``SAC`` (model units).
    :param scaling: the maps it was trained with.
    """

    def __init__(self, model: Any, scaling: PitchScaling):
        self.model = model
        self.scaling = scaling

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style: ``(N, d)`` raw observations -> ``(N, 1)`` elevator in rad."""
        obs = np.asarray(observation)
        single = obs.ndim == 1
        scaled = self.scaling.scale_observation(obs.reshape(-1, obs.shape[-1]))
        action, _ = self.model.predict(scaled, deterministic=deterministic)
        raw = self.scaling.action_to_raw(np.asarray(action).reshape(scaled.shape[0], -1))
        return (raw[0] if single else raw), state
