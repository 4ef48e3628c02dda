"""ChakaPitch-v0 / ChakaPitchPOMDP-v0: gymnasium and SB3 checkers, seeding, options, render."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import envs  # noqa: F401  (registers the ids)
from envs.pitch_env import ChakaPitchEnv

IDS = ["ChakaPitch-v0", "ChakaPitchPOMDP-v0"]
NOISY = {"turbulence": True, "sensor_noise": True}


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("kwargs", [{}, NOISY, {"observe_error_integral": True,
                                                "observe_previous_action": True}])
def test_gymnasium_and_sb3_checkers_pass(env_id, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium's checker reports problems as warnings
        gym_check_env(gym.make(env_id, **kwargs).unwrapped)
    with warnings.catch_warnings():
        # SB3 only recommends a [-1, 1] action space; the paper's is +-0.25 rad.
        warnings.simplefilter("error")
        warnings.filterwarnings("ignore", message=".*symmetric and normalized Box action")
        sb3_check_env(gym.make(env_id, **kwargs).unwrapped)


def test_spaces():
    env = gym.make("ChakaPitch-v0")
    assert env.observation_space.shape == (2,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (1,)
    np.testing.assert_array_equal(env.action_space.high, [0.25])
    assert gym.make("ChakaPitchPOMDP-v0").observation_space.shape == (1,)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_action_raises(bad):
    env = gym.make("ChakaPitch-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad], dtype=np.float32))


def test_clipped_action_is_reported():
    env = gym.make("ChakaPitch-v0")
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.7], dtype=np.float32))
    assert info["delta_e_rad"] == 0.25 and info["action_clipped"]
    _, _, _, _, info = env.step(np.array([-0.1], dtype=np.float32))
    assert info["delta_e_rad"] == pytest.approx(-0.1) and not info["action_clipped"]


def test_observation_is_theta_minus_theta_des_and_info_keys():
    env = gym.make("ChakaPitch-v0")
    obs, info = env.reset(seed=4)
    assert obs[0] == np.float32(info["theta_rad"] - info["theta_des_rad"])
    assert 0.0 <= info["theta_rad"] <= math.radians(2.0)
    assert info["theta_des_rad"] == pytest.approx(math.radians(1.0))
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert obs.dtype == np.float32
        assert obs[0] == np.float32(info["error_rad"])
        assert info["error_rad"] == info["theta_rad"] - info["theta_des_rad"]
        assert obs[1] == np.float32(info["q_radps"])
        assert sum(info["reward_terms"].values()) == pytest.approx(reward)
    assert {"u_mps", "w_mps", "alpha_rad", "altitude_m", "delta_e_rad", "gust_w_mps",
            "action_clipped", "diverged", "time_s"} <= info.keys()
    assert info["time_s"] == pytest.approx(0.1)


def test_truncation_at_500_steps():
    env = gym.make("ChakaPitch-v0")
    env.reset(seed=0, options={"theta0_deg": 1.0})
    trim_de = np.array([env.unwrapped.task.trim_point.delta_e_rad], dtype=np.float32)
    for k in range(1, 501):
        _, _, terminated, truncated, _ = env.step(trim_de)
        assert not terminated
        assert truncated == (k == 500)


def test_theta0_option_and_unknown_option():
    env = gym.make("ChakaPitchPOMDP-v0")
    obs, info = env.reset(seed=0, options={"theta0_deg": 1.5})
    assert info["theta_rad"] == pytest.approx(math.radians(1.5))
    assert obs[0] == pytest.approx(math.radians(0.5), rel=1e-6)
    with pytest.raises(ValueError, match="theta0_deg"):
        env.reset(options={"theta_0": 1.0})


def test_seeding_and_noise_off_determinism():
    def run(seed, **kwargs):
        env = gym.make("ChakaPitch-v0", **kwargs)
        out = [env.reset(seed=seed)[0]]
        actions = np.linspace(-0.1, 0.05, 50, dtype=np.float32)
        for a in actions:
            out.append(env.step(np.array([a]))[0])
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    np.testing.assert_array_equal(run(3, **NOISY), run(3, **NOISY))
    assert not np.array_equal(run(3), run(4))
    assert not np.array_equal(run(3), run(3, **NOISY))


def test_diverged_episode_terminates_with_finite_obs():
    env = gym.make("ChakaPitch-v0", episode_seconds=10.0)
    env.reset(seed=0)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(np.array([0.25], np.float32))
        assert np.isfinite(obs).all() and math.isfinite(reward)
        if terminated:
            break
    assert terminated and info["diverged"] and not truncated
    with pytest.raises(ValueError, match="envelope"):  # a start outside is refused
        env.reset(options={"theta0_deg": 85.0})


def test_render_rgb_array():
    env = ChakaPitchEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(30):
        env.step(env.action_space.sample())
    image = env.render()
    assert image.ndim == 3 and image.shape[2] == 3 and image.dtype == np.uint8
    assert image.shape[0] > 50 and image.shape[1] > 50 and image.std() > 0
    assert ChakaPitchEnv().render() is None
    with pytest.raises(ValueError, match="rgb_array"):
        ChakaPitchEnv(render_mode="human")
