"""TabularQ's keywords are checked where they enter, by the same rules at construction and
at load: a string for a number, a negative seed, edges for observations that have no bins,
an out-of-range override at load all stop with a message naming the keyword."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_tabq import FAAConfig, TabularQ
from tests._tabq_envs import OneStepEnv, PointEnv


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"obs_edges": "abc"}, "obs_edges"),
    ({"obs_edges": [["a", "b"], None]}, "bin edges of observation dim 0"),
    ({"action_levels": "0.1"}, "action_levels"),
    ({"action_levels": ["a", "b"]}, "action_levels"),
    ({"faa": {"sigma_scale": "0.5"}}, "FAAConfig.sigma_scale must be a number"),
    ({"faa": {"window": "2"}}, "FAAConfig.window"),
    ({"faa": {"window": -1}}, "FAAConfig.window"),
    ({"faa": {"width": 1.0}}, r"unknown FAA setting\(s\) \['width'\]; valid: \['sigma_scale'"),
    ({"faa": 0.5}, "faa must be an FAAConfig"),
    ({"policy_kwargs": {"faa": {"window": 1}}}, r"give the FAA settings as TabularQ\(faa=...\)"),
    # the keywords of earlier versions: refused, naming where they went
    ({"faa_sigma_scale": 0.5}, r"no longer takes \['faa_sigma_scale'\].*FAAConfig\(sigma_scale"),
    ({"faa_window": 2}, r"faa=FAAConfig\(window=...\)"),
    ({"gamma": "0.9"}, "gamma"),
    ({"gamma": 5.0}, "gamma"),
    ({"q_init": "0"}, "q_init"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
    ({"duplicate_update": "sum"}, "duplicate_update"),
])
def test_a_bad_keyword_is_refused_by_name(kwargs, named):
    with pytest.raises(ValueError, match=named):
        TabularQ(env=PointEnv(2), **kwargs)


def test_numpy_numbers_are_numbers():
    model = TabularQ(env=PointEnv(2), gamma=np.float32(0.5), seed=np.int64(3),
                     faa={"window": np.int64(1)}, q_init=np.float64(0.0))
    assert model.gamma == 0.5 and model.seed == 3
    assert model.faa.window == 1 and type(model.faa.window) is int


def test_edges_for_a_discrete_observation_space_are_refused():
    """A Discrete observation is its own cell: edges there were silently ignored."""
    with pytest.raises(ValueError, match="obs_edges is only for Box"):
        TabularQ(env=OneStepEnv(n_states=3), obs_edges=[[0.0, 1.0, 2.0]])


@pytest.fixture
def saved(tmp_path):
    TabularQ(env=PointEnv(2), seed=0).save(tmp_path / "m")
    return tmp_path / "m.zip"


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"gamma": 5.0}, "gamma"),
    ({"gamma": "0.9"}, "gamma"),
    ({"duplicate_update": "sum"}, "duplicate_update"),
    ({"q_init": float("nan")}, "q_init"),
    ({"faa": {"sigma_scale": -1.0}}, "FAAConfig.sigma_scale"),
    ({"faa_sigma_scale": 1.0}, r"TabularQ.load no longer takes.*faa=FAAConfig"),
    ({"learning_rate": 2.0}, "learning_rate"),
    ({"epsilon": -0.1}, "epsilon"),
    ({"seed": -1}, "seed"),
    ({"gama": 0.5}, "gama"),  # misspelt: an attribute nothing would read
    ({"obs_edges": [[-1.0, 0.0, 1.0], None]}, "obs_edges"),
    ({"n_action_levels": 5}, "n_action_levels"),
])
def test_load_overrides_are_checked_as_the_constructor_checks_them(saved, kwargs, named):
    with pytest.raises(ValueError, match=named):
        TabularQ.load(saved, env=PointEnv(2), **kwargs)


def test_valid_load_overrides_still_apply(saved):
    model = TabularQ.load(saved, env=PointEnv(2), gamma=0.5, duplicate_update="mean",
                          learning_rate=0.2, seed=4, faa={"window": 2})
    assert model.gamma == 0.5 and model.duplicate_update == "mean"
    assert model.faa == FAAConfig(window=2) and model.faa_policy().faa.window == 2
    assert model.lr_schedule(1.0) == 0.2
    model.learn(64)
    assert np.isfinite(model.q_table).all()
