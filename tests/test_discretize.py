"""Discretizers, action grids, presets and the DiscretizeObservation wrapper."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from experiments.presets import (
    PAPER_ELEVATOR_LEVELS_RAD,
    PAPER_Q_EDGES_RADPS,
    PAPER_THETA_EDGES_RAD,
    get_preset,
)
from sb3_tabq import ActionGrid, BoxDiscretizer, DiscretizeObservation
from sb3_tabq.discretize import MultiDiscreteIndexer, make_indexer


def test_index_half_open_cells_and_outer_catch_all():
    d = BoxDiscretizer([[0.0, 1.0, 2.0, 3.0]])
    x = np.array([[-5.0], [0.0], [0.999], [1.0], [2.5], [3.0], [99.0]])
    np.testing.assert_array_equal(d.index(x), [0, 0, 0, 1, 2, 2, 2])


def test_flat_index_is_c_order():
    d = BoxDiscretizer([[0, 1, 2], [0, 1, 2, 3]])  # shape (2, 3)
    assert d.shape == (2, 3) and d.n_cells == 6
    obs = np.array([[0.5, 0.5], [0.5, 2.5], [1.5, 0.5], [1.5, 2.5]])
    np.testing.assert_array_equal(d.index(obs), [0, 2, 3, 5])
    assert d.index(np.array([1.5, 1.5]))[0] == 4  # one unbatched observation


def test_uniform_matches_linspace():
    d = BoxDiscretizer.uniform([-1, 0], [1, 10], [4, 5])
    np.testing.assert_allclose(d.edges[0], [-1, -0.5, 0, 0.5, 1])
    np.testing.assert_allclose(d.edges[1], [0, 2, 4, 6, 8, 10])
    np.testing.assert_allclose(d.centers[1], [1, 3, 5, 7, 9])
    np.testing.assert_allclose(d.widths[0], 0.5)


def test_multidiscrete_index():
    idx = MultiDiscreteIndexer([3, 4])
    np.testing.assert_array_equal(idx.index(np.array([[0, 0], [1, 2], [2, 3]])), [0, 6, 11])


def test_membership_params_clamp_outer_cells():
    c, w = BoxDiscretizer([PAPER_THETA_EDGES_RAD]).membership_params()
    # outer cell [0.024, 10] takes its neighbour's width 0.002 -> centre 0.025
    assert w[0][-1] == pytest.approx(0.002) and c[0][-1] == pytest.approx(0.025)
    assert w[0][0] == pytest.approx(0.002) and c[0][0] == pytest.approx(-0.025)
    # an inner cell keeps its geometry
    assert c[0][13] == pytest.approx(-0.0005) and w[0][13] == pytest.approx(0.001)
    # uniform bins are unchanged
    u = BoxDiscretizer.uniform([0], [4], 4)
    cu, wu = u.membership_params()
    np.testing.assert_allclose(cu[0], u.centers[0])
    np.testing.assert_allclose(wu[0], u.widths[0])


@pytest.mark.parametrize(
    "edges, match",
    [
        ([[0.0, 1.0, 1.0]], "strictly increasing"),
        ([[0.0, 2.0, 1.0]], "strictly increasing"),
        ([[0.0, np.inf]], "finite"),
        ([[0.0, np.nan, 1.0]], "finite"),
        ([[0.0]], "at least 2"),
    ],
)
def test_bad_edges_raise(edges, match):
    with pytest.raises(ValueError, match=match):
        BoxDiscretizer(edges)


def test_uniform_needs_finite_bounds():
    with pytest.raises(ValueError, match="finite bounds"):
        make_indexer(spaces.Box(-np.inf, np.inf, (2,)))


def test_none_edges_entry_means_uniform_for_that_dim():
    space = spaces.Box(np.array([-1.0, -np.inf]), np.array([1.0, np.inf]))
    d = make_indexer(space, [None, [-5.0, 0.0, 5.0]], n_bins=4)
    assert d.shape == (4, 2)
    np.testing.assert_allclose(d.edges[0], [-1, -0.5, 0, 0.5, 1])
    with pytest.raises(ValueError, match="unbounded"):
        make_indexer(space, [[-1, 1], None])


def test_action_grid_uniform_nearest_and_bounds():
    g = ActionGrid.uniform([-1.0], [1.0], 5)
    np.testing.assert_allclose(g.levels[:, 0], [-1, -0.5, 0, 0.5, 1])
    np.testing.assert_array_equal(g.nearest(np.array([[-0.9], [0.2], [0.3], [7.0]])), [0, 2, 3, 4])
    with pytest.raises(ValueError, match="outside the action space"):
        ActionGrid([-2.0, 0.0]).check_within(spaces.Box(-1, 1, (1,)))
    assert ActionGrid.uniform([-1, -1], [1, 1], 3).n_actions == 9


def test_paper_presets():
    assert len(PAPER_THETA_EDGES_RAD) == 29 and PAPER_THETA_EDGES_RAD[14] == 0.0
    np.testing.assert_allclose(PAPER_THETA_EDGES_RAD[12:17], [-0.002, -0.001, 0, 0.001, 0.002])
    np.testing.assert_allclose(PAPER_THETA_EDGES_RAD[-3:], [0.022, 0.024, 10])
    np.testing.assert_allclose(PAPER_THETA_EDGES_RAD, -PAPER_THETA_EDGES_RAD[::-1])
    assert 0.0 not in PAPER_Q_EDGES_RADPS and len(PAPER_Q_EDGES_RADPS) == 8
    assert len(PAPER_ELEVATOR_LEVELS_RAD) == 21
    np.testing.assert_allclose(np.diff(PAPER_ELEVATOR_LEVELS_RAD), 0.025)
    mdp = get_preset("paper_mdp")
    assert len(mdp["obs_edges"]) == 2 and mdp["gamma"] == 0.99
    assert mdp["epsilon"](1.0) == pytest.approx(0.1) and mdp["epsilon"](0.0) == pytest.approx(0.04)
    assert mdp["learning_rate"](1.0) == pytest.approx(0.02)
    assert mdp["learning_rate"](0.0) == pytest.approx(0.002)
    assert len(get_preset("paper_pomdp")["obs_edges"]) == 1


def test_unknown_preset_lists_names():
    with pytest.raises(ValueError, match="paper_mdp"):
        get_preset("nope")


def test_discretize_observation_wrapper():
    env = DiscretizeObservation(gym.make("MountainCar-v0"), n_bins=[6, 5])
    assert env.observation_space == spaces.Discrete(30)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    raw = env.unwrapped.state
    assert obs == env.discretizer.index(np.asarray(raw))[0]
    env2 = DiscretizeObservation(gym.make("CartPole-v1"), [[-5, 5]] * 4)
    assert env2.observation_space.n == 1
    with pytest.raises(ValueError, match="1-D Box"):
        DiscretizeObservation(gym.make("FrozenLake-v1"))
