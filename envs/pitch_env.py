"""``ChakaPitch-v0``: the Chaka-50 pitch-attitude task as a gymnasium environment.

A thin face of :class:`envs.task.PitchTrackingTask` with one aircraft; the physics,
reward and termination are documented there and in :mod:`envs.dynamics`.

### Observation space
``Box(float32)``, the *measured* tracking error and pitch rate:

| index | observation                       | unit  | limits   |
|-------|-----------------------------------|-------|----------|
| 0     | theta - theta_des                 | rad   | +-pi     |
| 1     | q (MDP only)                      | rad/s | +-5      |
| +     | integral of the error (optional)  | rad s | +-limit  |
| +     | previous elevator (optional)      | rad   | +-0.25   |

``ChakaPitchPOMDP-v0`` observes only the error.

### Action space
``Box(-0.25, 0.25, (1,), float32)``: the elevator deflection delta_e in rad (positive
trailing edge down, nose down), or an offset from trim (``action_mode="trim_offset"``) or
an increment, +-0.01 rad a step (``"incremental"``). An action outside the bounds is
clipped, and so is an elevator command beyond +-0.25 rad; either sets
``info["action_clipped"]``. A NaN or infinite action raises ``ValueError``.

### Episode
Starts in trimmed level flight with theta0 ~ U(0 deg, 2 deg) (or
``reset(options={"theta0_deg": x})``), theta_des = 1 deg by default; terminates when the
aircraft leaves the physical envelope (``info["diverged"]``), truncates after
``episode_seconds`` (5 s = 500 steps of 0.01 s). The env truncates itself, so the ids are
registered without ``max_episode_steps`` (a TimeLimit wrapper would ignore
``episode_seconds``).

### Info
Floats of the true (noise-free) aircraft after the step: ``theta_rad``, ``q_radps``,
``u_mps``, ``w_mps``, ``alpha_rad``, ``altitude_m``, ``theta_des_rad``,
``error_rad`` (= theta - theta_des), ``delta_e_rad`` (applied elevator: the surface
position), ``delta_e_command_rad`` (the commanded elevator; equal to the applied one unless
the elevator servo, ``servo_time_constant_s`` / ``servo_rate_limit_dps``, is on), ``time_s``; after
a step also ``gust_w_mps``, ``action_clipped``, ``diverged`` and ``reward_terms``
(``rate_penalty``, ``bonus``, ``quadratic``, ``alive``: they sum to the reward).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from .dynamics import THETA
from .task import PitchTrackingTask, make_task_config
from .task_config import RESET_OPTIONS, check_reset_options

__all__ = ["RESET_OPTIONS", "ChakaPitchEnv"]


class ChakaPitchEnv(gym.Env):
    """Chaka-50 pitch tracking for one aircraft.

    :param render_mode: ``None`` or ``"rgb_array"`` (a small time-history plot).
    :param task_kwargs: any :class:`envs.task.TaskConfig` field, plus ``turbulence``
        (bool or sigma_w m/s) and ``sensor_noise`` (bool or fraction); for example
        ``phase="takeoff"``, ``reference="tracking"``, ``reward="paper"``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(self, render_mode: str | None = None, **task_kwargs: Any):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: "
                             f"{self.metadata['render_modes']} or None")
        self.render_mode = render_mode
        self.task = PitchTrackingTask(1, make_task_config(**task_kwargs))
        self.observation_space = self.task.observation_space
        self.action_space = self.task.action_space
        self._history: list[tuple[float, float, float, float]] = []
        self._ended: str | None = None  # "terminated"/"truncated" until the next reset
        self._warned_after_end = False

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode.

        :param seed: seeds the env's generator (gymnasium's rules: ``None`` continues it).
        :param options: ``{"theta0_deg": x}`` fixes the initial pitch angle (deg, inside the
            envelope's +-60 deg); the random draw still happens, so the generator stays on
            the same stream. Unknown keys raise ``ValueError``.
        """
        super().reset(seed=seed)
        # The task draws from the env's own generator, so seeding follows gymnasium's rules.
        self.task.generators[0] = self.np_random
        theta0 = None
        check_reset_options(options)
        if options and options.get("theta0_deg") is not None:
            theta0 = math.radians(float(options["theta0_deg"]))
        obs = self.task.reset(theta0_rad=theta0)
        self._ended, self._warned_after_end = None, False
        self._history = []
        self._record()
        return obs[0].astype(np.float32), self._state_info(self.task.state[0].tolist())

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._ended is not None and not self._warned_after_end:
            gym.logger.warn(
                f"You are calling 'step()' even though this environment has already returned "
                f"{self._ended} = True. You should always call 'reset()' once you receive "
                f"'{self._ended} = True' -- any further steps are undefined behavior.")
            self._warned_after_end = True
        obs, reward, terminated, truncated, info = self.task.step_single(action)
        if self._ended is None and (terminated or truncated):
            self._ended = "terminated" if terminated else "truncated"
        out = self._state_info(info["state"])
        out["gust_w_mps"] = info["gust_w_mps"]
        out["action_clipped"] = info["action_clipped"]
        out["diverged"] = info["diverged"]
        out["reward_terms"] = {name: info[name] for name in self.task.reward_term_names}
        if self.render_mode is not None:
            self._record()
        return np.array(obs, dtype=np.float32), reward, terminated, truncated, out

    def _state_info(self, state: list[float] | tuple[float, ...]) -> dict[str, Any]:
        u, w, q, theta, _, z = state
        task = self.task
        theta_des = task.theta_des_rad.item()
        return {"theta_rad": theta, "q_radps": q, "u_mps": u, "w_mps": w,
                "alpha_rad": math.atan2(w, u), "altitude_m": -z,
                "theta_des_rad": theta_des, "error_rad": theta - theta_des,
                "delta_e_rad": task.delta_e_rad.item(),
                "delta_e_command_rad": task.delta_e_command_rad.item(),
                "time_s": task.step_count.item() * task.dt_s}

    def _record(self) -> None:
        if self.render_mode is None:
            return
        s = self.task.state[0]
        self._history.append((float(self.task.step_count[0] * self.task.dt_s),
                              float(s[THETA]), float(self.task.theta_des_rad[0]),
                              float(self.task.delta_e_rad[0])))

    def render(self) -> np.ndarray | None:
        """An RGB array (H, W, 3) of theta, theta_des and delta_e over the episode."""
        if self.render_mode != "rgb_array":
            return None
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        hist = np.array(self._history) if self._history else np.zeros((1, 4))
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(4, 3), dpi=80, sharex=True)
        ax1.plot(hist[:, 0], np.rad2deg(hist[:, 1]), label="theta")
        ax1.plot(hist[:, 0], np.rad2deg(hist[:, 2]), "--", label="theta_des")
        ax1.set_ylabel("deg")
        ax1.legend(fontsize=6)
        ax2.plot(hist[:, 0], np.rad2deg(hist[:, 3]), color="C2")
        ax2.set_ylabel("delta_e deg")
        ax2.set_xlabel("t [s]")
        fig.tight_layout()
        fig.canvas.draw()
        image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)
        return image

