"""TabularQ learning: known optima, the batched update rule, truncation bootstrapping."""

import gymnasium as gym
import numpy as np
import pytest
from _tabq_envs import OneStepEnv
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_tabq import TabularQ
from sb3_tabq.schedules import linear_schedule


def greedy_return(model, env_id, n=1, **kwargs):
    mean, _ = evaluate_policy(model, gym.make(env_id, **kwargs), n_eval_episodes=n, warn=False)
    return mean


@pytest.mark.parametrize("n_envs", [1, 8])
def test_frozenlake_deterministic_reaches_goal(n_envs):
    env = make_vec_env("FrozenLake-v1", n_envs=n_envs, seed=0, env_kwargs={"is_slippery": False})
    # off-policy: a random behaviour policy still teaches the greedy one
    model = TabularQ(env=env, learning_rate=0.5, epsilon=1.0, gamma=0.95, seed=0)
    model.learn(12_000)
    assert greedy_return(model, "FrozenLake-v1", is_slippery=False) == 1.0
    # optimal values on the shortest path: Q(start) = gamma^5 (6 steps, reward at the end)
    assert model.q_table[0].max() == pytest.approx(0.95**5, rel=1e-3)


@pytest.mark.parametrize("n_envs", [1, 8])
def test_cliffwalking_learns_optimal_path(n_envs):
    env = make_vec_env("CliffWalking-v1", n_envs=n_envs, seed=0)
    model = TabularQ(env=env, learning_rate=0.5, epsilon=0.2, gamma=1.0, seed=1)
    model.learn(30_000)
    ep_rewards, ep_lengths = evaluate_policy(
        model, gym.make("CliffWalking-v1"), 1, return_episode_rewards=True, warn=False
    )
    assert ep_rewards == [-13.0] and ep_lengths == [13]


def test_cartpole_learns_through_box_binning():
    # CartPole's velocity dims are unbounded: custom edges for every dim
    edges = [[-4.8, 4.8], [-10.0, 10.0], np.linspace(-0.21, 0.21, 7), [-3.0, -0.5, 0.5, 3.0]]
    model = TabularQ(
        env=gym.make("CartPole-v1"),
        obs_edges=edges,
        learning_rate=linear_schedule(0.5, 0.05),
        epsilon=linear_schedule(0.5, 0.01, 0.5),
        gamma=0.99,
        seed=0,
    )
    model.learn(30_000)
    assert model.q_table.shape == (1 * 1 * 6 * 3, 2)
    # random play scores about 22
    assert greedy_return(model, "CartPole-v1", n=5) > 150


def test_duplicate_hits_average_td_errors_mean_rule():
    # two envs in the same (cell, action) in one step, TD errors 1 and 3 -> one update by 2
    env = DummyVecEnv([lambda: OneStepEnv(1.0), lambda: OneStepEnv(3.0)])
    model = TabularQ(env=env, learning_rate=0.5, epsilon=0.0, gamma=0.9, seed=0,
                     duplicate_update="mean")
    model.learn(2)
    assert model.q_table[0, 0] == pytest.approx(0.5 * (1.0 + 3.0) / 2)  # not 0.5 * (1 + 3)
    # the same as one env seeing the mean TD error sequentially
    single = TabularQ(env=DummyVecEnv([lambda: OneStepEnv(2.0)]), learning_rate=0.5, epsilon=0.0)
    single.learn(1)
    assert single.q_table[0, 0] == model.q_table[0, 0]


def test_duplicate_hits_compound_equals_sequential_updates_to_the_mean():
    # compound rule: n duplicates with mean target m move Q like n sequential updates toward m
    env = DummyVecEnv([lambda: OneStepEnv(1.0), lambda: OneStepEnv(3.0)])
    model = TabularQ(env=env, learning_rate=0.5, epsilon=0.0, gamma=0.9, seed=0)
    model.learn(2)
    sequential = 0.0
    for _ in range(2):
        sequential += 0.5 * (2.0 - sequential)
    assert model.q_table[0, 0] == pytest.approx(sequential)  # 1.5, vs 1.0 for the mean rule


def test_unknown_duplicate_rule_rejected():
    with pytest.raises(ValueError, match="duplicate_update"):
        TabularQ(env=DummyVecEnv([lambda: OneStepEnv(1.0)]), duplicate_update="sum")


def test_many_duplicates_stay_stable():
    # 64 envs on one entry with lr=1: averaging converges in one step; summing would explode
    env = DummyVecEnv([lambda r=r: OneStepEnv(float(r)) for r in range(64)])
    model = TabularQ(env=env, learning_rate=1.0, epsilon=0.0, gamma=0.0)
    model.learn(64 * 5)
    assert model.q_table[0, 0] == pytest.approx(np.mean(np.arange(64)))


@pytest.mark.parametrize("truncate, expected", [(True, 10.0 + (0.5 * 10.0 - 10.0)), (False, 0.0)])
def test_truncation_bootstraps_termination_does_not(truncate, expected):
    # q_init=10 everywhere; reward 0; lr=1: Q <- 0 + gamma * 10 * (truncated)
    env = DummyVecEnv([lambda: OneStepEnv(0.0, truncate=truncate, n_states=2)])
    model = TabularQ(env=env, learning_rate=1.0, epsilon=0.0, gamma=0.5, q_init=10.0)
    model.learn(1)
    assert model.q_table[0, 0] == pytest.approx(expected)
    assert model.q_table[1, 0] == 10.0


def test_box_action_grid_actions_reach_env():
    from _tabq_envs import PointEnv

    env = PointEnv(obs_dim=1)
    model = TabularQ(env=env, n_bins=4, n_action_levels=3, epsilon=1.0, seed=0)
    model.learn(40)
    assert model.q_table.shape == (4, 3)
    assert float(env.last_action[0]) in (-0.25, 0.0, 0.25)
