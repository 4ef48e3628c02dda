"""Trajectories of the pitch task under every task option, for comparing implementations.

``python tests/_task_trajectories.py OUT.npz [STEPS]`` writes them; the compiled-step tests
run it with ``NUMBA_DISABLE_JIT=1`` (the same source as plain Python) and compare with the
compiled code in the test process. Each configuration flies a few aircraft with random
actions (half of them outside the action space), resetting done envs as the VecEnv does,
and one episode that diverges.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from envs.task import PitchTrackingTask, make_task_config

SERVO = {"servo_time_constant_s": 0.05, "servo_rate_limit_dps": 40.0}
#: every task option at least once (references, action modes, observations, servo, gust,
#: sensor noise, trim reference and error, reward terms)
CONFIGS: dict[str, dict] = {
    "default": {},
    "noisy_full_obs": {"turbulence": True, "sensor_noise": True, "observe_error_integral": True,
                       "observe_previous_action": True},
    "incremental_pomdp": {"action_mode": "incremental", "reward": "tracking",
                          "observation": "pomdp"},
    "trim_offset_tracking": {"action_mode": "trim_offset", "reference": "tracking",
                             "episode_seconds": 1.0},
    "random_steps": {"reference": {"kind": "random_steps", "hold_s": 0.5}, "turbulence": 4.0,
                     "reward": {"preset": "tracking", "error_integral_weight": 3.0}},
    "takeoff_sine": {"phase": "takeoff", "sensor_noise": 0.05, "reference": "sine"},
    "random_phase_ramp": {"reference": {"kind": "sum", "parts": [
        {"kind": "sine", "random_phase": True}, {"kind": "ramp", "rate_degps": 0.2,
                                                 "t_end_s": 2.0}]},
        "episode_seconds": 1.5},
    "steps": {"reference": {"kind": "steps", "times_s": [0.0, 0.3], "values_deg": [1.0, -1.0]},
              "reward": "paper_absolute_rate"},
    "servo_lag": {"servo_time_constant_s": 0.05, "action_mode": "trim_offset"},
    "servo_rate_only": {"servo_rate_limit_dps": 40.0, "observe_previous_action": True},
    "servo_full_design_trim": {**SERVO, "trim_reference": "design", "airspeed_mps": 140.0,
                               "action_mode": "trim_offset", "trim_error_deg": 0.5,
                               "reward": {"preset": "tracking_tight",
                                          "elevator_offset_weight": 2.0}},
    "flyable": {**SERVO, "action_mode": "trim_offset", "reward": "tracking_tight", "dt_s": 0.1,
                "theta0_range_deg": (-1.0, 3.0), "turbulence_sigma_mps": 5.0},
}
KEYS = ("obs", "reward", "terminated", "truncated", "state", "theta_des_rad", "error_rad",
        "delta_e_rad", "delta_e_command_rad", "gust_w_mps", "action_clipped", "rate_penalty",
        "bonus", "quadratic", "reset_obs")


def trajectory(kwargs: dict, steps: int, num_envs: int = 2, seed: int = 11
               ) -> dict[str, np.ndarray]:
    """Every output of ``steps`` steps (and of the resets) of one configuration."""
    task = PitchTrackingTask(num_envs, make_task_config(**kwargs), seed=seed)
    rng = np.random.default_rng(1)
    limit = float(task.action_space.high[0])
    out: dict[str, list] = {k: [] for k in KEYS}
    out["reset_obs"].append(task.reset())
    for k in range(steps):
        if k == steps // 2:  # an episode that leaves the envelope
            out["reset_obs"].append(task.reset(theta0_rad=math.radians(75.0)))
        action = rng.uniform(-1.5 * limit, 1.5 * limit, (num_envs, 1))
        obs, reward, terminated, truncated, info = task.step(action)
        for key, value in (("obs", obs), ("reward", reward), ("terminated", terminated),
                           ("truncated", truncated)):
            out[key].append(value.copy())
        for key in KEYS[4:-1]:
            out[key].append(np.array(info[key], copy=True))
        done = terminated | truncated
        if done.any():
            out["reset_obs"].append(task.reset(mask=done))
    return {key: np.array(values) for key, values in out.items()}


def all_trajectories(steps: int) -> dict[str, np.ndarray]:
    """``{f"{config}/{key}": array}`` for every configuration."""
    return {f"{name}/{key}": value for name, kwargs in CONFIGS.items()
            for key, value in trajectory(kwargs, steps).items()}


if __name__ == "__main__":
    np.savez(sys.argv[1], **all_trajectories(int(sys.argv[2]) if len(sys.argv) > 2 else 1200))
