"""ChakaPitchVecEnv: equal to N seeded ChakaPitch-v0 envs, SB3 VecEnv semantics, options."""

import math

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecMonitor

import envs  # noqa: F401  (registers the ids)
from envs.vec_env import ChakaPitchVecEnv

NOISY = {"turbulence": True, "sensor_noise": True}


def _actions(num_envs, steps, seed=0):
    """Random actions; env 1 holds full nose-up elevator so that it diverges (and resets)
    at a different step than the others."""
    acts = np.random.default_rng(seed).uniform(-0.3, 0.1, (steps, num_envs, 1))
    acts[:, 1] = -0.25
    return acts.astype(np.float32)


def _run_singles(num_envs, seed, actions, **kwargs):
    envs_ = [gym.make("ChakaPitch-v0", **kwargs) for _ in range(num_envs)]
    first = np.array([e.reset(seed=seed + i)[0] for i, e in enumerate(envs_)])
    obs, rews, dones, terminal = [], [], [], {}
    for t, act in enumerate(actions):
        row_obs, row_rew, row_done = [], [], []
        for i, e in enumerate(envs_):
            o, r, term, trunc, _ = e.step(act[i])
            if term or trunc:
                terminal[(t, i)] = (o, trunc and not term)
                o, _ = e.reset()
            row_obs.append(o)
            row_rew.append(r)
            row_done.append(term or trunc)
        obs.append(row_obs)
        rews.append(row_rew)
        dones.append(row_done)
    return first, np.array(obs), np.array(rews, dtype=np.float32), np.array(dones), terminal


@pytest.mark.parametrize("kwargs", [{}, NOISY])
def test_vec_env_equals_separate_seeded_envs(kwargs):
    n, seed, steps = 3, 21, 1700  # two truncations (8 s) per env, env 1 diverges (~6 s)
    actions = _actions(n, steps)
    first, s_obs, s_rew, s_done, s_terminal = _run_singles(
        n, seed, actions, episode_seconds=8.0, **kwargs)
    venv = ChakaPitchVecEnv(n, seed=seed, episode_seconds=8.0, **kwargs)
    np.testing.assert_array_equal(venv.reset(), first)  # no integration yet: bit-exact
    terminal = {}
    v_obs, v_rew, v_done = [], [], []
    for t, act in enumerate(actions):
        obs, rew, done, infos = venv.step(act)
        assert obs.dtype == np.float32 and rew.dtype == np.float32
        for i in np.flatnonzero(done):
            terminal[(t, i)] = (infos[i]["terminal_observation"], infos[i]["TimeLimit.truncated"])
        v_obs.append(obs)
        v_rew.append(rew)
        v_done.append(done)
    np.testing.assert_array_equal(np.array(v_done), s_done)
    assert s_done[:, 0].sum() == 2 and s_done[:, 1].sum() >= 2
    assert not np.array_equal(s_done[:, 0], s_done[:, 1])  # envs reset at different steps
    # one env or many, every aircraft takes the same compiled step: bit for bit
    np.testing.assert_array_equal(np.array(v_obs), s_obs)
    np.testing.assert_array_equal(np.array(v_rew), s_rew)
    assert terminal.keys() == s_terminal.keys()
    for key, (o, trunc) in terminal.items():
        np.testing.assert_array_equal(o, s_terminal[key][0])
        assert trunc == s_terminal[key][1]


def test_one_env_batch_is_bit_identical_to_the_single_env():
    actions = _actions(2, 600)[:, :1]
    first, s_obs, s_rew, s_done, _ = _run_singles(1, 5, actions, **NOISY)
    venv = ChakaPitchVecEnv(1, seed=5, **NOISY)
    np.testing.assert_array_equal(venv.reset(), first)
    for t, act in enumerate(actions):
        obs, rew, done, _ = venv.step(act)
        np.testing.assert_array_equal(obs, s_obs[t])
        np.testing.assert_array_equal(rew, s_rew[t])
        np.testing.assert_array_equal(done, s_done[t])


def test_episode_info_truncation_and_vecmonitor():
    venv = VecMonitor(ChakaPitchVecEnv(4, seed=0, episode_seconds=0.2))
    venv.reset()
    total = np.zeros(4)
    for k in range(1, 21):
        obs, rew, done, infos = venv.step(np.full((4, 1), -0.02, dtype=np.float32))
        total += rew
        assert done.all() == (k == 20)
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["l"] == 20
        assert info["episode"]["r"] == pytest.approx(total[i], rel=1e-5)
        assert info["terminal_observation"].shape == (2,)
    # after the auto-reset the observation is a new episode's first one
    theta0 = obs[:, 0] + math.radians(1.0)
    assert np.all((theta0 >= -1e-7) & (theta0 <= math.radians(2.0) + 1e-7))


def test_set_options_fixes_theta0_of_the_next_reset():
    venv = ChakaPitchVecEnv(2, seed=0)
    venv.set_options([{"theta0_deg": 0.5}, {"theta0_deg": 1.75}])
    obs = venv.reset()
    np.testing.assert_allclose(obs[:, 0], np.radians([-0.5, 0.75]), rtol=1e-6)
    np.testing.assert_allclose(venv.task.state[:, 3], np.radians([0.5, 1.75]))
    venv.set_options({"theta0_deg": 0.0})  # one dict: every env
    np.testing.assert_allclose(venv.reset()[:, 0], -math.radians(1.0), rtol=1e-6)
    with pytest.raises(ValueError, match="theta0_deg"):
        venv.set_options([{"theta0_deg": 0.5}, {}])
        venv.reset()


def test_reseeding_reproduces_and_last_info():
    venv = ChakaPitchVecEnv(3, seed=1, **NOISY)
    a = venv.reset()
    venv.seed(1)
    np.testing.assert_array_equal(venv.reset(), a)
    venv.step(np.zeros((3, 1), np.float32))
    assert venv.last_info["state"].shape == (3, 6)
    assert venv.last_info["diverged"].dtype == bool


def test_non_finite_action_raises_and_spaces():
    venv = ChakaPitchVecEnv(2, seed=0, observation="pomdp")
    assert venv.observation_space.shape == (1,) and venv.action_space.shape == (1,)
    venv.reset()
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.array([[0.0], [np.nan]], np.float32))
    assert venv.env_is_wrapped(gym.Wrapper) == [False, False]
    assert venv.get_attr("render_mode") == [None, None]
