"""The vectorised training step, hand-computed: bootstrapping of terminated and truncated
episodes, duplicate entries on both update branches, and the schedules' progress."""

from __future__ import annotations

import numpy as np
import pytest
from _tabq_envs import JumpEnv, OneStepEnv
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_tabq import TabularQ, td_update
from sb3_tabq.schedules import linear_schedule

GAMMA, LR = 0.9, 0.5


def _distinct_table(model: TabularQ) -> np.ndarray:
    """Q[s] = [10 s + 1, 10 s + 2]: action 1 is greedy everywhere (no ties) and every state
    has its own value max_a Q(s, a) = 10 s + 2."""
    s = np.arange(model.q_table.shape[0], dtype=np.float64)[:, None]
    model.q_table[:] = 10.0 * s + np.array([1.0, 2.0])
    return model.q_table.copy()


# (start, end, reward, truncated): states 0, 1 start episodes (max Q 2 and 12), states 2, 3
# end them (max Q 22 and 32); each start state is hit by two envs in the same step
FOUR_ENVS = [(0, 2, 1.0, True), (1, 3, 2.0, False), (1, 3, -1.0, True), (0, 3, 3.0, False)]


@pytest.mark.parametrize("n_states", [4, 9])
def test_batched_step_bootstraps_truncated_envs_only_from_their_terminal_state(n_states):
    # 4 states (8 entries for 4 envs): the dense update branch; 9 (18 entries): the sparse one
    assert (2 * n_states <= td_update.DENSE_RATIO * 4) == (n_states == 4)
    env = DummyVecEnv([lambda spec=spec: JumpEnv(*spec, n_states=n_states)
                       for spec in FOUR_ENVS])
    model = TabularQ(env=env, learning_rate=LR, epsilon=0.0, gamma=GAMMA, seed=0)
    expected = _distinct_table(model)
    model.learn(4)  # one vectorised step
    # TD errors (greedy action 1; a terminated env has no bootstrap, a truncated one
    # bootstraps from terminal_observation, never from the reset state 0 or 1):
    td_00 = 1.0 + GAMMA * 22.0 - 2.0  # env 0, truncated at state 2: 18.8
    td_03 = 3.0 - 2.0  # env 3, terminated: 1
    td_11 = 2.0 - 12.0  # env 1, terminated: -10
    td_12 = -1.0 + GAMMA * 32.0 - 12.0  # env 2, truncated at state 3: 15.8
    rate = 1.0 - (1.0 - LR) ** 2  # two envs per entry, compound rule
    expected[0, 1] += rate * (td_00 + td_03) / 2  # 2 + 0.75 * 9.9 = 9.425
    expected[1, 1] += rate * (td_11 + td_12) / 2  # 12 + 0.75 * 2.9 = 14.175
    np.testing.assert_allclose(model.q_table, expected, rtol=1e-14)
    assert model.q_table[0, 1] == pytest.approx(9.425)
    assert model.q_table[1, 1] == pytest.approx(14.175)
    assert model._episode_num == 4


@pytest.mark.parametrize("truncate, target", [(True, 1.0 + GAMMA * 22.0), (False, 1.0)])
def test_one_env_bootstraps_a_truncated_episode_from_its_terminal_state(truncate, target):
    env = DummyVecEnv([lambda: JumpEnv(0, 2, 1.0, truncate, n_states=4)])
    model = TabularQ(env=env, learning_rate=LR, epsilon=0.0, gamma=GAMMA, seed=0)
    expected = _distinct_table(model)
    model.learn(1)
    expected[0, 1] += LR * (target - 2.0)  # not from the reset state 0 (max Q 2)
    np.testing.assert_allclose(model.q_table, expected, rtol=1e-14)


@pytest.mark.parametrize("rule, value", [("mean", 0.5 * 2.0), ("compound", 0.75 * 2.0)])
@pytest.mark.parametrize("n_states", [1, 20])  # table 1 (dense) or 20 > 4 x 2 (sparse)
def test_duplicates_in_one_step_update_by_their_mean_on_both_branches(rule, value, n_states):
    assert (n_states > td_update.DENSE_RATIO * 2) == (n_states == 20)
    env = DummyVecEnv([lambda: OneStepEnv(1.0, n_states=n_states),
                       lambda: OneStepEnv(3.0, n_states=n_states)])
    model = TabularQ(env=env, learning_rate=0.5, epsilon=0.0, gamma=0.9, seed=0,
                     duplicate_update=rule)
    model.learn(2)
    # TD errors 1 and 3 (terminated): one update by their mean 2, never by their sum 4
    assert model.q_table[0, 0] == pytest.approx(value)
    assert not model.q_table[1:].any()


class _Record(BaseCallback):
    def __init__(self):
        super().__init__()
        self.eps, self.progress, self.q = [], [], []

    def _on_step(self) -> bool:
        self.eps.append(self.model.exploration_rate)
        self.progress.append(self.model._current_progress_remaining)
        self.q.append(float(self.model.q_table[0, 0]))
        return True


@pytest.mark.parametrize("n_envs", [1, 2])
def test_schedules_run_from_start_to_end_over_the_training(n_envs):
    env = DummyVecEnv([lambda: OneStepEnv(1.0)] * n_envs)
    model = TabularQ(env=env, learning_rate=linear_schedule(0.5, 0.1),
                     epsilon=linear_schedule(1.0, 0.0), gamma=0.9, seed=0)
    rec = _Record()
    model.learn(5 * n_envs, callback=rec)
    # step k of 5 runs at progress_remaining 1 - k/5: alpha 0.5, 0.42, ..., 0.18
    np.testing.assert_allclose(rec.progress, [1.0, 0.8, 0.6, 0.4, 0.2])
    np.testing.assert_allclose(rec.eps, [1.0, 0.8, 0.6, 0.4, 0.2])
    q, expected = 0.0, []
    for lr in (0.5, 0.42, 0.34, 0.26, 0.18):
        q += (1.0 - (1.0 - lr) ** n_envs) * (1.0 - q)  # n_envs duplicates with TD 1 - q
        expected.append(q)
    np.testing.assert_allclose(rec.q, expected, rtol=1e-12)
