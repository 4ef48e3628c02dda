"""TabularQ inside the SB3 machinery: callbacks, loggers, save/load, resume, predict."""

import glob
import os
from typing import ClassVar

import gymnasium as gym
import numpy as np
import pytest
from _tabq_envs import PointEnv
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_tabq import TabularQ
from sb3_tabq.callbacks import TableHeatmapCallback
from sb3_tabq.schedules import linear_schedule


def frozen(n_envs=1, seed=0):
    kwargs = {"is_slippery": False}
    return make_vec_env("FrozenLake-v1", n_envs=n_envs, seed=seed, env_kwargs=kwargs)


def fl_model(n_envs=1, **kwargs):
    kw = dict(learning_rate=0.5, epsilon=1.0, gamma=0.95, seed=0)
    kw.update(kwargs)
    return TabularQ(env=frozen(n_envs), **kw)


class StopAt(BaseCallback):
    def __init__(self, n_calls):
        super().__init__()
        self.stop_at = n_calls

    def _on_step(self):
        return self.n_calls < self.stop_at


def test_default_policy_and_custom_stop():
    model = TabularQ(env=gym.make("FrozenLake-v1"))
    assert type(model.policy).__name__ == "TabularQPolicy"
    model = fl_model(n_envs=4)
    model.learn(10_000, callback=StopAt(7))
    assert model.num_timesteps == 7 * 4


def test_eval_checkpoint_stop_threshold_and_list(tmp_path):
    eval_env = Monitor(gym.make("FrozenLake-v1", is_slippery=False))
    stop = StopTrainingOnRewardThreshold(reward_threshold=1.0)
    eval_cb = EvalCallback(
        eval_env, callback_on_new_best=stop, eval_freq=500, n_eval_episodes=1, verbose=0
    )
    ckpt = CheckpointCallback(save_freq=1000, save_path=str(tmp_path), name_prefix="tq")
    model = fl_model()
    model.learn(100_000, callback=CallbackList([eval_cb, ckpt]))
    assert eval_cb.best_mean_reward == 1.0
    assert model.num_timesteps < 100_000  # stopped by the threshold
    files = sorted(glob.glob(str(tmp_path / "tq_*_steps.zip")))
    assert files and not glob.glob(str(tmp_path / "*.tmp"))
    TabularQ.load(files[0])  # a checkpoint is a loadable model


class _Bar:
    """Stands in for SB3's tqdm bar: records its total, its progress and its closing."""

    bars: ClassVar[list] = []

    def __init__(self, total):
        self.total, self.n, self.closed = total, 0, False
        _Bar.bars.append(self)

    def update(self, n):
        self.n += n

    def refresh(self):
        pass

    def close(self):
        self.closed = True


@pytest.mark.parametrize("n_envs", [1, 4])
def test_progress_bar_runs(n_envs, monkeypatch):
    import stable_baselines3.common.callbacks as sb3_callbacks

    model = fl_model(n_envs=n_envs)
    model.learn(300, progress_bar=True)  # the real (rich) bar draws without error
    assert model.num_timesteps == 300
    monkeypatch.setattr(sb3_callbacks, "tqdm", _Bar)
    _Bar.bars = []
    model.learn(300, progress_bar=True)
    model.learn(100, progress_bar=True, reset_num_timesteps=False)
    # each bar counts env steps from 0 to its run's total, then closes
    assert [(b.total, b.n, b.closed) for b in _Bar.bars] == [(300, 300, True), (100, 100, True)]


def test_tensorboard_and_csv_keys(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = fl_model(tensorboard_log=str(tmp_path / "tb"))
    model.learn(
        2_000, log_interval=5, tb_log_name="run", callback=TableHeatmapCallback(log_freq=1000)
    )
    run_dir = glob.glob(str(tmp_path / "tb" / "run_*"))[0]
    acc = EventAccumulator(run_dir)
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for key in (
        "rollout/ep_rew_mean",
        "rollout/exploration_rate",
        "train/learning_rate",
        "train/td_error",
        "train/table_coverage",
        "time/fps",
    ):
        assert key in tags, key
    assert {"tables/policy", "tables/value"} <= set(acc.Tags()["images"])

    model = fl_model()
    model.set_logger(configure(str(tmp_path / "csv"), ["csv"]))
    model.learn(2_000, log_interval=5)
    header = open(tmp_path / "csv" / "progress.csv").readline().strip().split(",")
    assert {"rollout/ep_rew_mean", "train/td_error", "train/table_coverage", "time/fps"} <= set(
        header
    )


def _dumped_rows(path):
    import csv

    with open(path / "progress.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize(
    "n_envs, log_interval, steps, episodes_at_dump",
    [
        (1, 3, 20, [3, 6, 9, 12, 15, 18]),
        # 4 one-step episodes per step: the first dump once 6 are done (at 8), then each
        # time the count passes a multiple of 6
        (4, 6, 32, [8, 12, 20, 24, 32]),
        (4, 4, 12, [4, 8, 12]),
    ],
)
def test_logs_are_dumped_every_log_interval_episodes(tmp_path, n_envs, log_interval, steps,
                                                     episodes_at_dump):
    from _tabq_envs import OneStepEnv

    env = DummyVecEnv([lambda: Monitor(OneStepEnv(1.0))] * n_envs)
    model = TabularQ(env=env, learning_rate=0.5, epsilon=0.0, seed=0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(steps, log_interval=log_interval)
    rows = _dumped_rows(tmp_path)
    assert [int(r["time/episodes"]) for r in rows] == episodes_at_dump
    assert [int(r["time/total_timesteps"]) for r in rows] == episodes_at_dump  # 1-step episodes
    assert all(float(r["rollout/ep_rew_mean"]) == 1.0 for r in rows)


def test_log_cadence_continues_across_learn_calls_and_none_never_dumps(tmp_path):
    from _tabq_envs import OneStepEnv

    model = TabularQ(env=DummyVecEnv([lambda: OneStepEnv(1.0)]), epsilon=0.0, seed=0)
    model.set_logger(configure(str(tmp_path / "a"), ["csv"]))
    model.learn(20, log_interval=3)
    model.learn(12, log_interval=3, reset_num_timesteps=False)
    episodes = [int(r["time/episodes"]) for r in _dumped_rows(tmp_path / "a")]
    assert episodes == [3, 6, 9, 12, 15, 18, 21, 24, 27, 30]
    model = TabularQ(env=DummyVecEnv([lambda: OneStepEnv(1.0)] * 2), epsilon=0.0, seed=0)
    model.set_logger(configure(str(tmp_path / "b"), ["csv"]))
    model.learn(40, log_interval=None)
    assert not (tmp_path / "b" / "progress.csv").stat().st_size  # nothing ever written


def test_table_coverage_and_td_error_values(tmp_path):
    model = fl_model()
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(3_000, log_interval=10)
    import csv

    rows = list(csv.DictReader(open(tmp_path / "progress.csv")))
    cov = [float(r["train/table_coverage"]) for r in rows]
    assert all(b >= a for a, b in zip(cov, cov[1:], strict=False)) and 0 < cov[-1] <= 1
    # 16 states x 4 actions, holes and goal are never left: at most 11 * 4 entries
    assert cov[-1] <= 44 / 64


def test_save_load_bit_identical(tmp_path):
    model = TabularQ(env=PointEnv(2), n_bins=[3, 4], n_action_levels=5, seed=0, epsilon=0.5)
    model.learn(3_000)
    model.save(tmp_path / "m.zip")
    assert not [f for f in os.listdir(tmp_path) if f != "m.zip"]  # no temp file left
    loaded = TabularQ.load(tmp_path / "m.zip", env=PointEnv(2))
    assert loaded.q_table.dtype == np.float64
    assert np.array_equal(loaded.q_table, model.q_table)
    assert np.shares_memory(loaded.q_table, loaded.policy.q_table.numpy())
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 2)).astype(np.float32)
    np.testing.assert_array_equal(
        loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )
    assert loaded.num_timesteps == model.num_timesteps


def test_resume_is_identical_to_one_run(tmp_path):
    sched = dict(learning_rate=linear_schedule(0.5, 0.1), epsilon=linear_schedule(0.9, 0.1))
    full = TabularQ(env=make_vec_env("CliffWalking-v1", seed=3), seed=3, **sched)
    full.learn(6_000)

    part = TabularQ(env=make_vec_env("CliffWalking-v1", seed=3), seed=3, **sched)
    part.learn(6_000, callback=StopAt(2_500))  # interrupted at 2,500 steps
    eps_at_stop = part.exploration_rate
    part.save(tmp_path / "ckpt")
    resumed = TabularQ.load(tmp_path / "ckpt.zip", env=part.get_env(), force_reset=False)
    assert resumed._total_timesteps == 6_000 and resumed.exploration_rate == eps_at_stop
    resumed.learn(6_000 - resumed.num_timesteps, reset_num_timesteps=False)
    assert resumed.num_timesteps == full.num_timesteps == 6_000
    assert resumed.exploration_rate == full.exploration_rate
    assert np.array_equal(resumed.q_table, full.q_table)


def test_predict_single_batched_and_exploring():
    model = TabularQ(env=gym.make("CliffWalking-v1"), seed=0)
    model.q_table[:, 2] = 1.0
    a, state = model.predict(5, deterministic=True)
    assert int(a) == 2 and np.ndim(a) == 0 and state is None
    np.testing.assert_array_equal(model.predict(np.arange(10), deterministic=True)[0], [2] * 10)
    model.exploration_rate = 1.0
    explored = {int(model.predict(5, deterministic=False)[0]) for _ in range(100)}
    assert len(explored) > 1

    box = TabularQ(env=PointEnv(2), n_bins=3, n_action_levels=5)
    single, _ = box.predict(np.zeros(2, np.float32), deterministic=True)
    batch, _ = box.predict(np.zeros((7, 2), np.float32), deterministic=True)
    assert single.shape == (1,) and batch.shape == (7, 1)


def test_dummy_vec_env_set_env_get_env_and_seeding():
    venv = DummyVecEnv([lambda: Monitor(gym.make("CliffWalking-v1")) for _ in range(3)])
    model = TabularQ(env=venv, seed=7)
    assert model.get_env() is venv and model.n_envs == 3
    model.learn(600)
    other = DummyVecEnv([lambda: Monitor(gym.make("CliffWalking-v1")) for _ in range(3)])
    model.set_env(other)
    model.learn(300, reset_num_timesteps=False)
    assert model.num_timesteps == 900
    a = TabularQ(env=make_vec_env("CliffWalking-v1", 2), seed=11).learn(1_000)
    b = TabularQ(env=make_vec_env("CliffWalking-v1", 2), seed=11).learn(1_000)
    assert np.array_equal(a.q_table, b.q_table)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(env=gym.make("CartPole-v1")), "finite bounds"),
        (dict(env=PointEnv(1), obs_edges=[[0, 1, 0.5]]), "strictly increasing"),
        (dict(env=PointEnv(1), obs_edges=[[0, np.nan]]), "finite"),
        (dict(env=PointEnv(1), obs_edges=[[0, 1], [0, 1]]), "2 dims"),
        (dict(env=PointEnv(1), action_levels=[-0.3, 0.0]), "outside the action space"),
        (dict(env=gym.make("FrozenLake-v1"), action_levels=[0.0]), "only for Box"),
        (dict(env=gym.make("FrozenLake-v1"), epsilon=linear_schedule(1.5, 0.1)), "epsilon"),
        (dict(env=gym.make("FrozenLake-v1"), learning_rate=-0.1), "learning_rate"),
        (dict(env=gym.make("FrozenLake-v1"), gamma=1.5), "gamma"),
        (dict(env=gym.make("FrozenLake-v1"), policy="MlpPolicy"), "unknown"),
    ],
)
def test_bad_input_raises_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TabularQ(**kwargs)


def test_unsupported_spaces():
    class Weird(gym.Env):
        def __init__(self, obs, act):
            self.observation_space, self.action_space = obs, act

    box = gym.spaces.Box(-1, 1, (1,))
    with pytest.raises(ValueError, match="observation space"):
        TabularQ(env=Weird(gym.spaces.Dict({"a": box}), gym.spaces.Discrete(2)))
    with pytest.raises(ValueError, match="action space"):
        TabularQ(env=Weird(box, gym.spaces.MultiBinary(2)))
    with pytest.raises(ValueError, match="unknown policy"):
        TabularQ.load("nowhere.zip", policy="Nope")
