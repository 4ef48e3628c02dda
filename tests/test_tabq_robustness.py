"""TabularQ at its edges: copies, persistence, numerics, tie-breaking and bad input."""

from __future__ import annotations

import copy
import math
import os
import signal
import stat
import subprocess
import sys
import textwrap
import zipfile

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from _tabq_envs import PointEnv
from gymnasium import spaces
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_tabq import FAAPolicy, TabularQ, TabularQPolicy


def frozen(n_envs=1, seed=0):
    return make_vec_env("FrozenLake-v1", n_envs=n_envs, seed=seed,
                        env_kwargs={"is_slippery": False})


def trained_frozen(steps=3000, **kwargs):
    kw = dict(learning_rate=0.5, epsilon=1.0, gamma=0.95, seed=0)
    kw.update(kwargs)
    return TabularQ(env=frozen(), **kw).learn(steps)


def greedy_return(model, env_id="FrozenLake-v1", **env_kwargs):
    env = gym.make(env_id, **env_kwargs)
    obs, _ = env.reset(seed=0)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, r, term, trunc, _ = env.step(int(action))
        total += r
        done = term or trunc
    return total


# --- copies keep their table ---------------------------------------------------------------
@pytest.mark.parametrize("how", ["deepcopy", "cloudpickle"])
def test_a_copy_that_keeps_learning_saves_its_learned_table(tmp_path, how):
    model = trained_frozen(2000)
    before = model.q_table.copy()
    if how == "deepcopy":
        twin = copy.deepcopy(model)
    else:
        twin = cloudpickle.loads(cloudpickle.dumps(model))
    assert twin._faa_helper.q_table is twin.policy.q_table  # the FAA helper still shares it
    twin.learn(6000, reset_num_timesteps=False)
    assert not np.array_equal(twin.q_table, before), "the copy did not learn"
    saved = twin.get_parameters()["policy"]["q_table"].numpy()
    np.testing.assert_array_equal(saved, twin.q_table)
    twin.save(tmp_path / "twin")
    np.testing.assert_array_equal(TabularQ.load(tmp_path / "twin").q_table, twin.q_table)
    np.testing.assert_array_equal(model.q_table, before)  # the original is untouched
    assert twin.policy.visited_np.any()
    np.testing.assert_array_equal(
        twin.get_parameters()["policy"]["visited"].numpy(), twin.policy.visited_np
    )


@pytest.mark.parametrize("policy_class", [TabularQPolicy, FAAPolicy])
def test_policy_save_and_load_round_trip(tmp_path, policy_class):
    if policy_class is TabularQPolicy:
        model = trained_frozen(2000)
        obs = np.arange(16)
    else:
        model = TabularQ("FAAPolicy", PointEnv(), n_bins=5, n_action_levels=5, seed=0)
        model.learn(1000)
        obs = np.random.default_rng(0).uniform(-1, 1, (20, 2)).astype(np.float32)
    model.policy.save(tmp_path / "policy.pth")
    loaded = policy_class.load(tmp_path / "policy.pth")
    assert type(loaded) is policy_class
    np.testing.assert_array_equal(loaded.q_np, model.q_table)
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.policy.predict(obs)[0])


def test_saved_zip_has_the_umask_mode_of_sb3(tmp_path):
    model = TabularQ(env=frozen(), seed=0)
    old = os.umask(0o022)
    try:
        model.save(tmp_path / "m022")
        os.umask(0o077)
        model.save(tmp_path / "m077")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "m022.zip").st_mode) == 0o644
    assert stat.S_IMODE(os.stat(tmp_path / "m077.zip").st_mode) == 0o600


def test_a_failed_atomic_write_leaves_the_old_file_and_no_temp_file(tmp_path):
    from sb3_tabq.persistence import atomic_open, atomic_write_bytes, atomic_write_text

    target = tmp_path / "out" / "result.json"
    assert atomic_write_text(target, "old\n") == target  # the folder is created
    with pytest.raises(RuntimeError, match="mid-write"), atomic_open(target, "w") as fh:
        fh.write("half")
        raise RuntimeError("mid-write")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["result.json"]
    old = os.umask(0o077)
    try:
        atomic_write_bytes(target, b"new", file_mode=0o644)  # results are for everyone
        atomic_write_text(tmp_path / "default.txt", "x")
    finally:
        os.umask(old)
    assert target.read_bytes() == b"new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "default.txt").stat().st_mode) == 0o600


def _hidden_leftovers(folder, name):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(f".{name}"))


def test_a_save_killed_midway_leaves_no_temp_file_after_the_next_save(tmp_path):
    target = tmp_path / "model.zip"
    script = textwrap.dedent(
        """
        import sys, time
        from sb3_tabq.persistence import atomic_save

        def slow_save(fh, *args):
            fh.write(b"x" * 100_000)
            fh.flush()
            print("writing", flush=True)
            time.sleep(60)

        atomic_save(slow_save, sys.argv[1])
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script, str(target)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stdout.close()
    assert _hidden_leftovers(tmp_path, "model.zip"), "the killed save left no temp file?"
    assert not target.exists()
    TabularQ(env=frozen(), seed=0).save(target)
    assert target.exists()
    assert _hidden_leftovers(tmp_path, "model.zip") == [], "stale temp file never removed"


def test_a_zip_whose_table_holds_nan_is_refused_at_load(tmp_path):
    model = trained_frozen(500)
    model.policy.q_table[3, 1] = float("nan")  # as a corrupt file or a diverged run would
    model.save(tmp_path / "bad")
    with pytest.raises(ValueError, match=r"non-finite.*cell 3, action 1"):
        TabularQ.load(tmp_path / "bad")


@pytest.mark.parametrize("algo, name", [(DQN, "DQN"), (PPO, "PPO")])
def test_loading_another_algorithms_zip_says_so(tmp_path, algo, name):
    kwargs = {"buffer_size": 100} if algo is DQN else {"n_steps": 64}
    algo("MlpPolicy", "CartPole-v1", **kwargs).save(tmp_path / "other")
    with pytest.raises(ValueError, match=rf"not a TabularQ model.*{name}"):
        TabularQ.load(tmp_path / "other")


# --- numerics: nothing non-finite enters the table -------------------------------------------
class RewardAtStep(gym.Env):
    """Discrete chain; returns ``bad_reward`` at step ``at`` of the first episode (else 0)."""

    def __init__(self, bad_reward=float("nan"), at=3):
        self.observation_space = spaces.Discrete(4)
        self.action_space = spaces.Discrete(2)
        self.bad_reward, self.at, self.t = bad_reward, at, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        self.t += 1
        r = self.bad_reward if self.t == self.at else 0.0
        return self.t % 4, r, False, self.t % 10 == 0, {}


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_reward_raises_naming_step_and_env(n_envs, bad):
    env = DummyVecEnv([lambda: RewardAtStep(bad)] * n_envs)
    model = TabularQ(env=env, seed=0)
    with pytest.raises(ValueError, match=r"non-finite reward .* env 0 .* step 3"):
        model.learn(100)
    assert np.isfinite(model.q_table).all()


@pytest.mark.parametrize("n_envs", [1, 2])
def test_a_td_error_that_overflows_raises(n_envs):
    env = DummyVecEnv([lambda: RewardAtStep(0.0)] * n_envs)
    model = TabularQ(env=env, seed=0, gamma=1.0)
    model.q_table[0] = -1e308  # finite entries whose difference is not: 0 + 1e308 - (-1e308)
    model.q_table[1:] = 1e308
    with pytest.raises(ValueError, match="TD error"):
        model.learn(100)
    assert np.isfinite(model.q_table).all()


def _bad_between_probes(value, good):
    # construction probes progress 1.0, 0.9, ..., 0.0: this is bad only between 0.3 and 0.4
    return lambda p: value if 0.31 < p < 0.39 else good


@pytest.mark.parametrize("n_envs", [1, 2])
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"learning_rate": _bad_between_probes(float("nan"), 0.1)}, "learning_rate"),
        ({"learning_rate": _bad_between_probes(5.0, 0.1)}, "learning_rate"),
        ({"epsilon": _bad_between_probes(float("nan"), 0.1)}, "epsilon"),
        ({"epsilon": _bad_between_probes(-0.5, 0.1)}, "epsilon"),
    ],
)
def test_schedule_values_are_checked_at_every_use(n_envs, kwargs, match):
    model = TabularQ(env=frozen(n_envs), seed=0, **kwargs)  # passes the 11 probes
    with pytest.raises(ValueError, match=rf"{match}.*progress_remaining"):
        model.learn(2000)
    assert np.isfinite(model.q_table).all()


# --- random tie-breaking --------------------------------------------------------------------
class StopWhenOptimal(BaseCallback):
    """Stops training once the greedy policy reaches FrozenLake's goal (checked every 500 calls)."""

    def _on_step(self):
        return self.n_calls % 500 or greedy_return(self.model, is_slippery=False) < 1.0


@pytest.mark.parametrize("n_envs, seed", [(1, 0), (1, 1), (4, 0)])
def test_frozen_lake_with_default_hyperparameters_learns_the_optimal_policy(n_envs, seed):
    model = TabularQ(env=frozen(n_envs, seed), seed=seed)
    model.learn(30_000, callback=StopWhenOptimal())
    assert greedy_return(model, is_slippery=False) == 1.0, model.num_timesteps


def test_greedy_ties_are_broken_uniformly_at_random():
    model = TabularQ(env=frozen(1), seed=0)
    model.q_table[:] = 0.0
    model.q_table[5] = [0.0, 2.0, 1.0, 2.0]  # tie between actions 1 and 3
    model._action_table = model.policy.index_to_action(np.arange(4))
    cells = np.full(4000, 5)
    obs = np.full(4000, 5)
    _, idx = model._explore(obs, cells, 0.0)
    counts = np.bincount(idx, minlength=4)
    assert counts[0] == counts[2] == 0
    assert abs(counts[1] - 2000) < 150  # ~5 standard deviations
    cells = np.zeros(4000, dtype=np.int64)  # a row of four equal values
    _, idx = model._explore(obs, cells, 0.0)
    assert np.all(np.abs(np.bincount(idx, minlength=4) - 1000) < 150)


def test_tie_breaking_is_reproducible_and_the_one_env_loop_equals_the_batched_loop():
    def train(batched):
        model = TabularQ(env=frozen(1), seed=3)
        if batched:
            model._learn_one_env = model._learn_batched
        return model.learn(5000)

    fast, slow = train(False), train(True)
    np.testing.assert_array_equal(fast.q_table, slow.q_table)
    np.testing.assert_array_equal(fast.q_table, train(False).q_table)


# --- predict ---------------------------------------------------------------------------------
def point_model(policy="TabularQPolicy"):
    return TabularQ(policy, PointEnv(), n_bins=4, n_action_levels=3, seed=0)


@pytest.mark.parametrize("policy", ["TabularQPolicy", "FAAPolicy"])
@pytest.mark.parametrize(
    "obs, match",
    [
        (np.zeros(4, np.float32), "shape"),
        (np.zeros((2, 2, 2), np.float32), "shape"),
        ("ab", "numeric"),
        (np.array([np.nan, 0.0], np.float32), "finite"),
        (np.array([[0.0, 0.0], [np.inf, 0.0]], np.float32), "finite"),
    ],
)
def test_predict_rejects_bad_box_observations(policy, obs, match):
    model = point_model(policy)
    with pytest.raises(ValueError, match=match):
        model.predict(obs, deterministic=True)
    with pytest.raises(ValueError, match=match):
        model.policy.predict(obs)


@pytest.mark.parametrize("obs, match", [(16, "outside"), (-1, "outside"), (1.5, "integer"),
                                        (np.zeros((2, 2), np.int64), "shape"), ("3", "numeric")])
def test_predict_rejects_bad_discrete_observations(obs, match):
    model = TabularQ(env=frozen(), seed=0)
    with pytest.raises(ValueError, match=match):
        model.predict(obs, deterministic=True)


def test_predict_of_a_discrete_action_returns_an_array_like_dqn():
    env = gym.make("FrozenLake-v1")
    dqn = DQN("MlpPolicy", env, buffer_size=100)
    model = TabularQ(env=env, seed=0)
    for deterministic in (True, False):
        for obs in (3, np.int64(3), np.array([3, 4])):
            ours, _ = model.predict(obs, deterministic=deterministic)
            theirs, _ = dqn.predict(obs, deterministic=deterministic)
            assert isinstance(ours, np.ndarray) and isinstance(theirs, np.ndarray)
            assert ours.shape == theirs.shape and ours.dtype.kind == theirs.dtype.kind


def test_predict_on_reset_tuple_raises_sb3_message():
    env = gym.make("FrozenLake-v1")
    model = TabularQ(env=env, seed=0)
    with pytest.raises(ValueError, match="mixing Gym API with SB3 VecEnv API"):
        model.predict(env.reset())


# --- bad arguments ---------------------------------------------------------------------------
@pytest.mark.parametrize("steps", [-5, float("nan"), float("inf"), 2.5])
def test_learn_rejects_bad_total_timesteps(steps):
    model = TabularQ(env=frozen(), seed=0)
    with pytest.raises(ValueError, match="total_timesteps"):
        model.learn(steps)
    assert model.num_timesteps == 0


def test_learn_accepts_integral_floats_and_zero():
    model = TabularQ(env=frozen(), seed=0)
    model.learn(0)
    assert model.num_timesteps == 0
    model.learn(1e2)
    assert model.num_timesteps == 100


@pytest.mark.parametrize("kwargs", [{"n_bins": 2.7}, {"n_bins": [3, 2.5]}, {"n_bins": True},
                                    {"n_action_levels": 2.5}])
def test_bin_and_level_counts_must_be_integers(kwargs):
    with pytest.raises(ValueError, match="integer"):
        TabularQ(env=PointEnv(), **kwargs)


class HugeEnv(gym.Env):
    observation_space = spaces.MultiDiscrete([1_000_000, 1_000_000])
    action_space = spaces.Discrete(3)


def test_a_table_that_cannot_fit_in_memory_is_refused_with_its_size():
    with pytest.raises(ValueError, match=r"3,000,000,000,000 entries.*51,000,000,000,000 bytes"):
        TabularQ(env=HugeEnv())


@pytest.mark.parametrize("device", ["cuda", "cuda:0", "mps"])
def test_a_device_other_than_cpu_warns(device):
    with pytest.warns(UserWarning, match="CPU"):
        TabularQ(env=frozen(), device=device)


def test_cpu_and_auto_devices_do_not_warn(recwarn):
    TabularQ(env=frozen(), device="auto")
    TabularQ(env=frozen(), device="cpu")
    assert not [w for w in recwarn if "CPU" in str(w.message)]


def test_vec_normalize_with_observation_normalisation_is_refused():
    venv = VecNormalize(DummyVecEnv([PointEnv]), norm_obs=True)
    with pytest.raises(ValueError, match="VecNormalize"):
        TabularQ(env=venv)
    model = TabularQ(env=DummyVecEnv([PointEnv]), n_bins=3)
    with pytest.raises(ValueError, match="VecNormalize"):
        model.set_env(venv)
    reward_only = VecNormalize(DummyVecEnv([PointEnv]), norm_obs=False, norm_reward=True)
    TabularQ(env=reward_only, n_bins=3).learn(100)  # bins unchanged: allowed


def test_check_of_the_zip_does_not_need_an_extension(tmp_path):
    model = trained_frozen(200)
    model.save(tmp_path / "m.zip")
    with open(tmp_path / "m.zip", "rb") as fh:
        loaded = TabularQ.load(fh)
    np.testing.assert_array_equal(loaded.q_table, model.q_table)
    assert zipfile.is_zipfile(tmp_path / "m.zip")
    assert math.isfinite(float(loaded.q_table.sum()))
