"""The optional array protocol of a VecEnv (``step_arrays``): the same step, the same training.

``ChakaPitchVecEnv.step_arrays`` returns the step as arrays with sparse infos; ``TabularQ``
uses it when the env's class has it and SB3's ``step`` otherwise. Both must give the same
observations, rewards, dones and infos, and the same Q-table bit for bit, with callbacks
seeing the same dones and episode statistics.
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback, StopTrainingOnMaxEpisodes
from stable_baselines3.common.vec_env import VecEnvWrapper

from envs import ChakaPitchVecEnv
from envs.vec_env import SparseInfos
from experiments.presets import get_preset
from sb3_tabq import TabularQ

TASK = {"episode_seconds": 0.3, "turbulence": True, "sensor_noise": True}


class PassThrough(VecEnvWrapper):
    """A wrapper that changes nothing: its class has no ``step_arrays``, so SB3's step."""

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        return self.venv.step_wait()


class RecordDones(BaseCallback):
    def __init__(self):
        super().__init__()
        self.dones, self.episodes = [], []

    def _on_step(self) -> bool:
        self.dones.append(self.locals["dones"].copy())
        done = np.flatnonzero(self.locals["dones"])
        self.episodes += [self.locals["infos"][i]["episode"]["l"] for i in done]
        return True


def test_step_arrays_is_the_step_of_sb3_with_sparse_infos():
    a, b = ChakaPitchVecEnv(5, seed=3, **TASK), ChakaPitchVecEnv(5, seed=3, **TASK)
    np.testing.assert_array_equal(a.reset(), b.reset())
    rng = np.random.default_rng(0)
    seen_done = False
    for _ in range(70):  # past two episode ends (30 steps each)
        act = rng.uniform(-0.25, 0.25, (5, 1)).astype(np.float32)
        obs, rew, done, infos = a.step(act)
        obs2, rew2, done2, sparse, truncated, step_obs = b.step_arrays(act)
        for x, y in ((obs, obs2), (rew, rew2), (done, done2)):
            np.testing.assert_array_equal(x, y)
        assert isinstance(sparse, SparseInfos) and len(sparse) == 5
        assert [sorted(i) for i in sparse] == [sorted(i) for i in infos]  # empty unless done
        for i in np.flatnonzero(done):
            seen_done = True
            np.testing.assert_array_equal(step_obs[i], infos[i]["terminal_observation"])
            np.testing.assert_array_equal(sparse[i]["terminal_observation"],
                                          infos[i]["terminal_observation"])
            assert bool(truncated[i]) == infos[i]["TimeLimit.truncated"]
            assert sparse[i]["episode"]["r"] == infos[i]["episode"]["r"]
    assert seen_done


def test_sparse_infos_index_like_a_list_and_keep_what_is_written():
    infos = SparseInfos(4, {2: {"episode": {"r": 1.0}}})
    assert infos[2]["episode"]["r"] == 1.0 and infos[-2] is infos[2]
    assert infos[0] == {} and infos[1:3] == [{}, {"episode": {"r": 1.0}}]
    infos[0]["seen"] = True  # a callback writing into an info keeps it
    assert infos[0] == {"seen": True}
    with pytest.raises(IndexError):
        infos[4]


@pytest.mark.parametrize("faa", [False, True])
def test_training_through_the_protocol_equals_training_through_sb3_step(faa):
    def train(wrap: bool):
        env = ChakaPitchVecEnv(6, seed=1, **TASK)
        model = TabularQ(env=PassThrough(env) if wrap else env, seed=2, train_with_faa=faa,
                         **get_preset("paper_mdp"))
        record = RecordDones()
        model.learn(6 * 100, callback=record)
        return model, record

    fast, fast_cb = train(wrap=False)
    slow, slow_cb = train(wrap=True)
    assert getattr(type(fast.env), "step_arrays", None) is not None
    assert getattr(type(slow.env), "step_arrays", None) is None  # SB3's step
    np.testing.assert_array_equal(fast.q_table, slow.q_table)
    np.testing.assert_array_equal(fast.policy.visited_np, slow.policy.visited_np)
    np.testing.assert_array_equal(np.array(fast_cb.dones), np.array(slow_cb.dones))
    assert fast_cb.episodes == slow_cb.episodes and len(fast_cb.episodes) >= 18
    assert fast._episode_num == slow._episode_num
    assert [e["r"] for e in fast.ep_info_buffer] == [e["r"] for e in slow.ep_info_buffer]
    assert fast._td_abs_sum == slow._td_abs_sum


@pytest.mark.parametrize("wrap", [False, True])
def test_stop_training_on_max_episodes_reads_the_protocol_dones(wrap):
    env = ChakaPitchVecEnv(4, seed=0, episode_seconds=0.1)
    model = TabularQ(env=PassThrough(env) if wrap else env, **get_preset("paper_mdp"))
    model.learn(10_000, callback=StopTrainingOnMaxEpisodes(max_episodes=3))
    # SB3 counts 3 episodes per env: 4 envs end together every 10 steps, 3 rounds
    assert model.num_timesteps == 4 * 10 * 3 and model._episode_num == 12
