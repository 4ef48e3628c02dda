"""The FAA settings are one definition, :class:`sb3_tabq.FAAConfig`: the constructor, the
saved zip, the parameter file, the rl-zoo3 file, the table cache and the tuning's search
space all take its fields from it; and models, policy files and training runs made before
it existed (``faa_sigma_scale`` / ``faa_window`` keywords) load, train and fly the same.

The files in ``tests/data/before_faa_config/`` were written by the code before
``FAAConfig`` (commit 9ae9f76) with this script, run from the repository root::

    import numpy as np
    from tests._tabq_envs import PointEnv
    from sb3_tabq import TabularQ

    out = "tests/data/before_faa_config"
    obs = np.random.default_rng(11).uniform(-1, 1, (40, 2)).astype(np.float32)
    greedy = TabularQ(env=PointEnv(2), n_bins=6, n_action_levels=7, seed=0, epsilon=0.3,
                      faa_sigma_scale=0.7, faa_window=2)
    greedy.learn(3000)
    faa_trained = TabularQ("FAAPolicy", PointEnv(2), n_bins=6, n_action_levels=7, seed=1,
                           epsilon=0.3, train_with_faa=True, faa_sigma_scale=1.0,
                           faa_window=1)
    faa_trained.learn(3000)
    greedy.save(f"{out}/greedy.zip")
    faa_trained.save(f"{out}/faa_trained.zip")
    faa_trained.policy.save(f"{out}/faa_policy.pth")
    np.savez(f"{out}/expected.npz", obs=obs,
             greedy_q=greedy.q_table, greedy_faa=greedy.faa_policy().predict(obs)[0],
             greedy_faa_wide=greedy.faa_policy(sigma_scale=1.5).predict(obs)[0],
             faa_trained_q=faa_trained.q_table,
             faa_trained_predict=faa_trained.predict(obs, deterministic=True)[0])
"""

from __future__ import annotations

import dataclasses
import json
import pathlib

import numpy as np
import optuna
import pytest
import yaml

from sb3_tabq import FAAConfig, FAAPolicy, TabularQ
from tests._tabq_envs import PointEnv

BEFORE = pathlib.Path(__file__).parent / "data" / "before_faa_config"


@pytest.fixture(scope="module")
def expected():
    return dict(np.load(BEFORE / "expected.npz"))


# ------------------------------------------------------------------ the same, bit for bit
def test_training_and_flight_are_those_of_the_code_before(expected):
    """The same seeds train the same tables and fly the same FAA actions as the keywords
    ``faa_sigma_scale=0.7, faa_window=2`` (and ``1.0, 1`` with ``train_with_faa``) did."""
    obs = expected["obs"]
    greedy = TabularQ(env=PointEnv(2), n_bins=6, n_action_levels=7, seed=0, epsilon=0.3,
                      faa=FAAConfig(sigma_scale=0.7, window=2))
    greedy.learn(3000)
    np.testing.assert_array_equal(greedy.q_table, expected["greedy_q"])
    np.testing.assert_array_equal(greedy.faa_policy().predict(obs)[0], expected["greedy_faa"])
    np.testing.assert_array_equal(greedy.faa_policy(sigma_scale=1.5).predict(obs)[0],
                                  expected["greedy_faa_wide"])
    faa_trained = TabularQ("FAAPolicy", PointEnv(2), n_bins=6, n_action_levels=7, seed=1,
                           epsilon=0.3, train_with_faa=True,
                           faa={"sigma_scale": 1.0, "window": 1})
    faa_trained.learn(3000)
    np.testing.assert_array_equal(faa_trained.q_table, expected["faa_trained_q"])
    np.testing.assert_array_equal(faa_trained.predict(obs, deterministic=True)[0],
                                  expected["faa_trained_predict"])


def test_a_zip_saved_before_loads_and_flies_the_same(expected, tmp_path):
    obs = expected["obs"]
    greedy = TabularQ.load(BEFORE / "greedy.zip")
    assert greedy.faa == FAAConfig(sigma_scale=0.7, window=2)
    assert not hasattr(greedy, "faa_sigma_scale") and not hasattr(greedy, "faa_window")
    np.testing.assert_array_equal(greedy.q_table, expected["greedy_q"])
    np.testing.assert_array_equal(greedy.faa_policy().predict(obs)[0], expected["greedy_faa"])
    np.testing.assert_array_equal(greedy.faa_policy(sigma_scale=1.5).predict(obs)[0],
                                  expected["greedy_faa_wide"])
    as_faa = TabularQ.load(BEFORE / "greedy.zip", policy="FAAPolicy")
    np.testing.assert_array_equal(as_faa.predict(obs, deterministic=True)[0],
                                  expected["greedy_faa"])
    # settings given to load replace the saved ones, as any keyword does
    wide = TabularQ.load(BEFORE / "greedy.zip", faa={"sigma_scale": 1.5, "window": 2})
    np.testing.assert_array_equal(wide.faa_policy().predict(obs)[0], expected["greedy_faa_wide"])
    faa_trained = TabularQ.load(BEFORE / "faa_trained.zip", env=PointEnv(2))
    assert isinstance(faa_trained.policy, FAAPolicy) and faa_trained.train_with_faa
    assert faa_trained.policy.faa == faa_trained.faa == FAAConfig(sigma_scale=1.0, window=1)
    np.testing.assert_array_equal(faa_trained.predict(obs, deterministic=True)[0],
                                  expected["faa_trained_predict"])
    faa_trained.learn(64, reset_num_timesteps=False)  # the FAA helper of training is rebuilt
    # saved again, it keeps its settings in the new form
    greedy.save(tmp_path / "again")
    assert TabularQ.load(tmp_path / "again").faa == FAAConfig(sigma_scale=0.7, window=2)


def test_a_policy_file_saved_before_loads_and_flies_the_same(expected):
    policy = FAAPolicy.load(BEFORE / "faa_policy.pth")
    assert policy.faa == FAAConfig(sigma_scale=1.0, window=1)
    np.testing.assert_array_equal(policy.predict(expected["obs"])[0],
                                  expected["faa_trained_predict"])
    from sb3_tabq import TabularQPolicy

    greedy = TabularQPolicy.load(BEFORE / "faa_policy.pth")  # the table, flown greedy
    np.testing.assert_array_equal(greedy.q_np, expected["faa_trained_q"])
    assert not hasattr(greedy, "faa")


# ------------------------------------------------------------------ one definition
def test_the_config_is_frozen_and_checked():
    config = FAAConfig()
    assert (config.sigma_scale, config.window) == (0.5, None)  # the paper's
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.window = 3
    assert config.replace(window=3) == FAAConfig(window=3) and config.window is None
    with pytest.raises(ValueError, match=r"unknown FAA setting\(s\) \['windw'\]; valid: "
                                         r"\['sigma_scale', 'window'\]"):
        config.replace(windw=3)
    with pytest.raises(ValueError, match=r"FAAConfig.window \(cells, or None: all\) must be >= 0"):
        FAAConfig(window=-1)
    with pytest.raises(ValueError, match="FAAConfig.sigma_scale must be a number"):
        FAAConfig(sigma_scale=True)
    assert FAAConfig.from_value(config.to_dict()) == config
    assert FAAConfig.from_value(None) == config


def _every_field_set() -> FAAConfig:
    """A config whose every field differs from its default (so a dropped field shows)."""
    values = {"sigma_scale": 0.7, "window": 2}
    assert set(values) == set(FAAConfig.field_names()), (
        "a new FAAConfig field: give it a non-default value here")
    config = FAAConfig(**values)
    assert all(getattr(config, f) != getattr(FAAConfig(), f) for f in FAAConfig.field_names())
    return config


def test_every_field_travels_through_every_file(tmp_path):
    """The model zip, the parameter file, the rl-zoo3 file, a study's result record and the
    table cache's key carry every field, because each writes the config's own fields."""
    from benchmarks.results_io import jsonable
    from experiments.params import TrialSpec, load_params, save_params
    from experiments.zoo_hyperparams import _plain
    from tuning.table_cache import training_key

    config = _every_field_set()
    model = TabularQ(env=PointEnv(2), n_bins=3, faa=config)
    model.save(tmp_path / "m")
    assert TabularQ.load(tmp_path / "m").faa == config
    assert model.faa_policy().faa == config
    path = save_params(tmp_path / "p.json", {}, {"faa": config})
    assert json.loads(path.read_text())["tabularq_kwargs"]["faa"] == config.to_dict()
    assert load_params(path)[1]["faa"] == config
    entry = yaml.safe_load(yaml.safe_dump({"faa": _plain(config, "faa")}))
    assert TabularQ(env=PointEnv(2), n_bins=3, **entry).faa == config  # as rl-zoo3 builds it
    assert jsonable({"tabularq_kwargs": {"faa": config}}) == {
        "tabularq_kwargs": {"faa": config.to_dict()}}
    # flight-only: no field enters the training key, unless FAA also trains
    plain, flown = TrialSpec({}, {}), TrialSpec({}, {"faa": config})
    assert training_key(plain, 0, 64, 1) == training_key(flown, 0, 64, 1)
    assert (training_key(TrialSpec({}, {"train_with_faa": True}), 0, 64, 1)
            != training_key(TrialSpec({}, {"train_with_faa": True, "faa": config}), 0, 64, 1))


def test_the_search_space_draws_config_fields_and_reproduces_the_base():
    from experiments.params import TrialSpec
    from tuning.search_space import FAA_SEARCH, base_params, suggest

    assert set(FAA_SEARCH) <= set(FAAConfig.field_names())  # no stale name
    base = TrialSpec({"reward": "paper"}, {"faa": FAAConfig(sigma_scale=0.7, window=2)})
    point = base_params(base, ("faa",))
    assert {point[name] for name, _ in FAA_SEARCH.values()} == {0.7, 2}
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.enqueue_trial(point)
    first = suggest(study.ask(), base, ("faa",)).tabularq_kwargs["faa"]
    assert first == base.tabularq_kwargs["faa"]
    drawn = suggest(study.ask(), base, ("faa",)).tabularq_kwargs["faa"]
    assert isinstance(drawn, FAAConfig) and drawn != base.tabularq_kwargs["faa"]


def test_tabular_q_takes_the_faa_settings_as_one_keyword():
    """``faa`` is TabularQ's one FAA-settings keyword (``tests/test_architecture.py`` checks
    no module threads an ``faa_*`` keyword instead)."""
    import inspect

    keywords = [k for k in inspect.signature(TabularQ.__init__).parameters if "faa" in k]
    assert keywords == ["train_with_faa", "faa"]
    assert list(inspect.signature(FAAPolicy.__init__).parameters).count("faa") == 1
