"""Fuzzy action assignment (paper Eqs. 15-16)."""

import gymnasium as gym
import numpy as np
import pytest
from _tabq_envs import PointEnv

from sb3_tabq import FAAConfig, FAAPolicy, TabularQ


def model_with_table(obs_dim=1, n_bins=4, n_levels=11, seed=0, **kwargs):
    model = TabularQ(env=PointEnv(obs_dim), n_bins=n_bins, n_action_levels=n_levels, **kwargs)
    model.q_table[:] = np.random.default_rng(seed).normal(size=model.q_table.shape)
    return model


def test_hand_computed_two_cells():
    # cells [-1, 0) and [0, 1]: centres -0.5, 0.5, sigma 0.5; greedy levels -0.25 and +0.25
    model = TabularQ(env=PointEnv(1), n_bins=2, n_action_levels=3)
    model.q_table[:] = [[1, 0, 0], [0, 0, 1]]
    faa = model.faa_policy()
    assert faa.predict(np.array([0.0]))[0][0] == pytest.approx(0.0, abs=1e-7)
    m = np.exp(-0.5 * (1.0 / 0.5) ** 2)  # membership of the other cell at a centre
    expected = (-0.25 + 0.25 * m) / (1 + m)
    assert faa.predict(np.array([-0.5]))[0][0] == pytest.approx(expected, rel=1e-6)
    assert faa.predict(np.array([0.5]))[0][0] == pytest.approx(-expected, rel=1e-6)


def test_one_cell_equals_greedy():
    model = model_with_table(obs_dim=2, n_bins=1)
    obs = np.random.default_rng(1).uniform(-1, 1, (50, 2)).astype(np.float32)
    greedy, _ = model.predict(obs, deterministic=True)
    faa, _ = model.faa_policy().predict(obs)
    np.testing.assert_allclose(faa, greedy, atol=1e-7)


def test_continuous_in_observation_and_greedy_is_not():
    model = model_with_table(obs_dim=1, n_bins=8)
    model.q_table[:] = 0.0
    model.q_table[np.arange(8), np.arange(8) % 11] = 1.0  # greedy level changes in every cell
    xs = np.linspace(-1, 1, 4001)[:, None].astype(np.float64)
    faa = model.faa_policy().predict(xs)[0][:, 0]
    greedy = model.policy.predict(xs)[0][:, 0]
    step = 0.05  # grid spacing of 11 levels on [-0.25, 0.25]
    assert np.max(np.abs(np.diff(greedy))) >= step - 1e-6  # the greedy policy jumps
    assert np.max(np.abs(np.diff(faa))) < 0.1 * step  # FAA moves smoothly


def test_inside_action_bounds_even_far_outside_grid():
    model = model_with_table(obs_dim=2, n_bins=5, seed=3)
    obs = np.random.default_rng(2).uniform(-50, 50, (500, 2))
    acts, _ = model.faa_policy().predict(obs)
    assert np.all(np.isfinite(acts))
    assert np.all(acts >= -0.25) and np.all(acts <= 0.25)
    # far outside the grid, the nearest (outer) cell dominates: FAA -> its greedy action
    far = np.array([[1e3, -1e3]])
    np.testing.assert_allclose(model.faa_policy().predict(far)[0], model.policy.predict(far)[0])


def test_equals_greedy_at_centre_when_neighbours_agree():
    model = model_with_table(obs_dim=2, n_bins=6, seed=4)
    centre_cell = (2, 3)
    flat = np.ravel_multi_index(centre_cell, (6, 6))
    # the 3x3 block around the cell agrees on level 7; the rest stays random
    for i in range(1, 4):
        for j in range(2, 5):
            row = np.ravel_multi_index((i, j), (6, 6))
            model.q_table[row] = 0.0
            model.q_table[row, 7] = 5.0
    disc = model.policy.indexer
    x = np.array([[disc.centers[0][centre_cell[0]], disc.centers[1][centre_cell[1]]]])
    greedy = model.policy.predict(x)[0][0, 0]
    assert greedy == pytest.approx(model.policy.action_grid.levels[7, 0])
    assert model.q_table[flat].argmax() == 7
    # window of one neighbouring cell: exactly greedy; all cells: within exp(-8) weights
    windowed = model_with_table(obs_dim=2, n_bins=6, faa=FAAConfig(window=1))
    windowed.q_table[:] = model.q_table
    assert windowed.faa_policy().predict(x)[0][0, 0] == pytest.approx(greedy, abs=1e-7)
    assert model.faa_policy().predict(x)[0][0, 0] == pytest.approx(greedy, abs=5e-3)


def test_discrete_observations_degenerate_to_greedy():
    model = TabularQ(env=gym.make("FrozenLake-v1"), policy="FAAPolicy")
    model.q_table[:] = np.random.default_rng(0).normal(size=model.q_table.shape)
    obs = np.arange(16)
    greedy = model.q_table.argmax(axis=1)
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], greedy)


def test_greedy_trained_model_evaluates_with_faa(tmp_path):
    model = TabularQ(env=PointEnv(2), n_bins=5, n_action_levels=5, seed=0, epsilon=0.3)
    model.learn(2_000)
    obs = np.random.default_rng(5).uniform(-1, 1, (20, 2)).astype(np.float32)
    via_helper = model.faa_policy().predict(obs)[0]
    model.save(tmp_path / "m")
    loaded = TabularQ.load(tmp_path / "m", policy="FAAPolicy")
    assert isinstance(loaded.policy, FAAPolicy)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], via_helper)
    model.set_policy("FAAPolicy")
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], via_helper)
    np.testing.assert_array_equal(model.q_table, loaded.q_table)


def test_train_with_faa_sends_continuous_actions():
    env = PointEnv(1)
    model = TabularQ(env=env, n_bins=6, n_action_levels=5, train_with_faa=True, epsilon=0.0,
                     seed=0)  # unseeded, the last obs could land where all neighbours agree
    model.q_table[:] = np.random.default_rng(0).normal(size=model.q_table.shape)
    model.learn(30)
    levels = model.policy.action_grid.levels[:, 0]
    assert np.min(np.abs(levels - env.last_action[0])) > 1e-6  # a blend, not a grid level
    assert model.policy.visited_np.any()


def test_sigma_scale_widens_the_blend():
    # two cells, greedy levels -0.25 and +0.25; at the centre x = -0.5 the other cell's
    # membership is exp(-0.5 (1 / (k w))^2) for sigma = k * width, width 1
    model = TabularQ(env=PointEnv(1), n_bins=2, n_action_levels=3)
    model.q_table[:] = [[1, 0, 0], [0, 0, 1]]
    x = np.array([-0.5])
    for k in (0.5, 1.0, 2.0):
        m = np.exp(-0.5 * (1.0 / k) ** 2)
        expected = (-0.25 + 0.25 * m) / (1 + m)
        assert model.faa_policy(sigma_scale=k).predict(x)[0][0] == pytest.approx(expected, rel=1e-6)
    # the model's own setting is the default, and the paper's 0.5 is the default of that
    assert model.faa_policy().predict(x)[0][0] == pytest.approx(
        model.faa_policy(sigma_scale=0.5).predict(x)[0][0])
    wide = TabularQ(env=PointEnv(1), n_bins=2, n_action_levels=3, faa={"sigma_scale": 2.0})
    wide.q_table[:] = model.q_table
    assert wide.faa_policy().predict(x)[0][0] == pytest.approx(
        model.faa_policy(sigma_scale=2.0).predict(x)[0][0])


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_sigma_scale_rejected(bad):
    with pytest.raises(ValueError, match="FAAConfig.sigma_scale"):
        TabularQ(env=PointEnv(1), n_bins=2, faa={"sigma_scale": bad})
    model = TabularQ(env=PointEnv(1), n_bins=2)
    with pytest.raises(ValueError, match="FAAConfig.sigma_scale"):
        model.faa_policy(sigma_scale=bad)  # a flight-time choice is checked the same way


# 5 uniform cells on [-1, 1]: centres -0.8 ... 0.8, width 0.4; with sigma_scale 1 the
# membership sigma is 0.4, wide enough that every cell a window keeps or drops matters.
# The greedy level of each cell, all different and not monotone in the cell:
WINDOW_LEVELS = [0.25, -0.25, 0.0, 0.125, -0.125]


def _window_model(window):
    model = TabularQ(env=PointEnv(1), n_bins=5, n_action_levels=5,
                     faa=FAAConfig(sigma_scale=1.0, window=window))
    levels = model.policy.action_grid.levels[:, 0]
    model.q_table[:] = 0.0
    for cell, level in enumerate(WINDOW_LEVELS):
        model.q_table[cell, np.flatnonzero(levels == level)[0]] = 1.0 + 0.1 * cell
    return model


@pytest.mark.parametrize("x, window, cells", [
    (0.1, 1, [1, 2, 3]),  # cell 2, one neighbour each side
    (0.1, 0, [2]),  # the cell alone: its greedy level
    (0.1, 2, [0, 1, 2, 3, 4]),
    (-0.85, 1, [0, 1]),  # outer cell: the window is cut at the grid's edge
    (-0.85, 2, [0, 1, 2]),
    (0.5, 1, [2, 3, 4]),
    (0.75, 3, [1, 2, 3, 4]),
    (0.1, None, [0, 1, 2, 3, 4]),
])
def test_window_blends_exactly_the_cells_within_it(x, window, cells):
    model = _window_model(window)
    centres = np.array([-0.8, -0.4, 0.0, 0.4, 0.8])
    np.testing.assert_allclose(model.policy.indexer.membership_params()[0][0], centres,
                               atol=1e-12)
    mf = np.exp(-0.5 * ((x - centres[cells]) / 0.4) ** 2)
    expected = np.sum(mf * np.array(WINDOW_LEVELS)[cells]) / np.sum(mf)
    assert model.faa_policy().predict(np.array([x]))[0][0] == pytest.approx(expected, rel=1e-6)


def test_window_is_a_box_of_cells_per_dimension():
    # 4 x 4 cells on [-1, 1]^2 (centres -0.75 ... 0.75, width 0.5), sigma = the width;
    # observation in cell (0, 2): the window keeps rows 0..1 and columns 1..3
    model = TabularQ(env=PointEnv(2), n_bins=4, n_action_levels=9,
                     faa=FAAConfig(sigma_scale=1.0, window=1))
    n_levels = 9
    greedy = np.random.default_rng(7).permutation(16) % n_levels  # a level per cell
    model.q_table[:] = 0.0
    model.q_table[np.arange(16), greedy] = 1.0 + 0.01 * np.arange(16)
    x = np.array([-0.9, 0.3])
    centres = np.array([-0.75, -0.25, 0.25, 0.75])
    levels = model.policy.action_grid.levels[greedy, 0].reshape(4, 4)
    num = den = 0.0
    for i in (0, 1):
        for j in (1, 2, 3):
            m = np.exp(-0.5 * (((x[0] - centres[i]) / 0.5) ** 2 + ((x[1] - centres[j]) / 0.5) ** 2))
            num, den = num + m * levels[i, j], den + m
    assert model.faa_policy().predict(x)[0][0] == pytest.approx(num / den, rel=1e-6)


def _numpy_blend(faa, obs, table):
    """The membership-weighted mean written with numpy from ``memberships`` (the reference
    the compiled blend must reproduce)."""
    mfs = faa.memberships(obs)
    shape = faa.indexer.shape
    weights = mfs[0]
    for m in mfs[1:]:  # the full product over cells, C order
        weights = (weights[:, :, None] * m[:, None, :]).reshape(len(obs), -1)
    return weights @ table.reshape(int(np.prod(shape)), -1) / weights.sum(axis=1)[:, None]


@pytest.mark.parametrize("window", [None, 0, 1, 3])
def test_compiled_blend_equals_the_membership_formula(window):
    model = model_with_table(obs_dim=3, n_bins=[5, 4, 6], seed=4,
                             faa=FAAConfig(sigma_scale=0.7, window=window))
    faa = model.faa_policy()
    rng = np.random.default_rng(5)
    obs = rng.uniform(-1.3, 1.3, (300, 3))
    tables = rng.normal(size=(2, faa.indexer.n_cells, 2))
    for table in tables:
        np.testing.assert_allclose(faa.blend(obs, table), _numpy_blend(faa, obs, table),
                                   rtol=0, atol=1e-12)
    # several tables at once: the first half of the rows on table 0, the second on table 1
    both = faa.blend(obs, tables)
    np.testing.assert_array_equal(both[:150], faa.blend(obs[:150], tables[0]))
    np.testing.assert_array_equal(both[150:], faa.blend(obs[150:], tables[1]))
    with pytest.raises(ValueError, match="do not split"):
        faa.blend(obs[:299], tables)
