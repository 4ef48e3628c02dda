"""DQN-style schedule keywords of TabularQ (exploration_* and learning_rate_*)."""

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_tabq import TabularQ
from sb3_tabq.schedules import linear_schedule


def frozen_lake(n_envs=1):
    return make_vec_env("FrozenLake-v1", n_envs=n_envs, seed=0, env_kwargs={"is_slippery": False})


def test_paper_schedules_written_as_keywords():
    # epsilon 0.1 -> 0.04 and alpha 0.02 -> 0.002, linear over the whole training
    model = TabularQ(
        env=frozen_lake(),
        exploration_initial_eps=0.1,
        exploration_final_eps=0.04,
        learning_rate_initial=0.02,
        learning_rate_final=0.002,
    )
    # a quarter of the way: 0.1 - 0.25 * 0.06 = 0.085; 0.02 - 0.25 * 0.018 = 0.0155
    assert model.exploration_schedule(0.75) == pytest.approx(0.085)
    assert model.lr_schedule(0.75) == pytest.approx(0.0155)
    assert model.exploration_schedule(0.0) == pytest.approx(0.04)
    assert model.lr_schedule(0.0) == pytest.approx(0.002)
    assert model.exploration_rate == pytest.approx(0.1)


def test_fraction_ends_the_move_early():
    model = TabularQ(
        env=frozen_lake(),
        exploration_initial_eps=1.0,
        exploration_final_eps=0.05,
        exploration_fraction=0.1,
        learning_rate_initial=0.5,
        learning_rate_final=0.1,
        learning_rate_fraction=0.5,
    )
    # 5 % done: 1 - 0.05 / 0.1 * 0.95 = 0.525; 20 % done: 0.5 - 0.2 / 0.5 * 0.4 = 0.34
    assert model.exploration_schedule(0.95) == pytest.approx(0.525)
    assert model.lr_schedule(0.8) == pytest.approx(0.34)
    # after the fraction: the final value
    assert model.exploration_schedule(0.5) == pytest.approx(0.05)
    assert model.lr_schedule(0.4) == pytest.approx(0.1)


def test_keywords_train_exactly_like_the_explicit_schedules():
    kw = dict(exploration_initial_eps=1.0, exploration_final_eps=0.9, exploration_fraction=0.5,
              learning_rate_initial=0.5, learning_rate_final=0.05)
    a = TabularQ(env=frozen_lake(), seed=3, **kw).learn(3_000)
    b = TabularQ(env=frozen_lake(), seed=3, epsilon=linear_schedule(1.0, 0.9, 0.5),
                 learning_rate=linear_schedule(0.5, 0.05)).learn(3_000)
    assert a.q_table.any()
    np.testing.assert_array_equal(a.q_table, b.q_table)
    # training ended past the fraction: the last exploration rate used is the final one
    assert a.exploration_rate == pytest.approx(0.9)


def test_schedule_survives_save_and_load(tmp_path):
    model = TabularQ(env=frozen_lake(), exploration_initial_eps=0.3, exploration_final_eps=0.1,
                     learning_rate_initial=0.2, learning_rate_final=0.02)
    model.save(tmp_path / "m")
    loaded = TabularQ.load(tmp_path / "m")
    assert loaded.exploration_schedule(0.5) == pytest.approx(0.2)
    assert loaded.lr_schedule(0.5) == pytest.approx(0.11)


def test_load_keywords_replace_the_saved_schedules(tmp_path):
    # rl-zoo3 continues training (-i model.zip) by loading with the file's keywords
    TabularQ(env=frozen_lake(), epsilon=0.3, learning_rate=0.2).save(tmp_path / "m")
    loaded = TabularQ.load(tmp_path / "m", exploration_initial_eps=0.5, exploration_final_eps=0.1,
                           learning_rate_initial=0.4, learning_rate_final=0.2,
                           learning_rate_fraction=0.5)
    assert loaded.exploration_schedule(0.5) == pytest.approx(0.3)
    assert loaded.exploration_rate == pytest.approx(0.5)
    assert loaded.lr_schedule(0.75) == pytest.approx(0.3)
    assert not hasattr(loaded, "exploration_initial_eps")
    with pytest.raises(ValueError, match="either epsilon or"):
        TabularQ.load(tmp_path / "m", epsilon=0.2, exploration_fraction=0.5)


def test_defaults_unchanged_without_keywords():
    model = TabularQ(env=frozen_lake())
    assert model.exploration_schedule(0.3) == 0.1 and model.lr_schedule(0.3) == 0.1


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(epsilon=0.2, exploration_fraction=0.5), "either epsilon or"),
        (dict(learning_rate=0.1, learning_rate_initial=0.1, learning_rate_final=0.01),
         "either learning_rate or"),
        (dict(exploration_initial_eps=0.5), "exploration_final_eps must be given"),
        (dict(learning_rate_fraction=0.5), "learning_rate_initial and learning_rate_final"),
        (dict(exploration_initial_eps=1.5, exploration_final_eps=0.1),
         r"exploration_initial_eps must be in \[0, 1"),
        (dict(learning_rate_initial=0.1, learning_rate_final=-0.01),
         r"learning_rate_final must be in \[0, 1"),
        (dict(exploration_initial_eps=0.5, exploration_final_eps=0.1, exploration_fraction=0.0),
         r"exploration_fraction must be in \(0, 1\]"),
        (dict(learning_rate_initial=0.1, learning_rate_final=0.01, learning_rate_fraction=1.5),
         r"learning_rate_fraction must be in \(0, 1\]"),
        (dict(learning_rate_initial=float("nan"), learning_rate_final=0.01),
         "learning_rate_initial must be finite"),
        (dict(exploration_initial_eps="0.1", exploration_final_eps=0.01),
         "exploration_initial_eps must be a number"),
    ],
)
def test_bad_keywords_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TabularQ(env=frozen_lake(), **kwargs)
