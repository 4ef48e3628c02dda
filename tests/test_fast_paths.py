"""The compiled training kernels compute what the plain numpy expressions do: binning,
epsilon-greedy with random tie-breaking, and the duplicate-averaging update."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

import envs
from experiments.presets import (
    PAPER_Q_EDGES_RADPS,
    PAPER_THETA_EDGES_RAD,
    TRACKING_THETA_EDGES_RAD,
    get_preset,
)
from sb3_tabq import BoxDiscretizer, TabularQ, td_update
from sb3_tabq.exploration import epsilon_greedy, greedy_tie_broken, row_max
from sb3_tabq.td_update import batched_update


def _searchsorted_index(disc: BoxDiscretizer, obs: np.ndarray) -> np.ndarray:
    flat = np.zeros(len(obs), dtype=np.int64)
    for d, inner in enumerate(disc._inner):
        flat = flat * disc.shape[d] + inner.searchsorted(obs[:, d], side="right")
    return flat


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize(
    "edges",
    [
        [PAPER_THETA_EDGES_RAD, PAPER_Q_EDGES_RADPS],
        [TRACKING_THETA_EDGES_RAD, np.array([-3.0, -0.5, 0.5, 3.0])],
        [np.array([0.0, 1.0, 1.0 + 1e-7, 5.0]), np.array([-1.0, 1.0])],  # tiny gap; one cell
    ],
)
def test_compiled_binning_equals_searchsorted_at_and_around_every_edge(edges, dtype):
    disc = BoxDiscretizer(edges)
    rng = np.random.default_rng(0)
    cols = []
    for e in edges:
        span = e[-1] - e[0]
        c = np.concatenate([
            rng.uniform(e[0] - span, e[-1] + span, 3000),
            rng.uniform(min(e[1], e[-2]) - 1e-3, max(e[1], e[-2]) + 1e-3, 3000),
            np.repeat(e, 3), np.nextafter(e, np.inf), np.nextafter(e, -np.inf),
            np.nextafter(e.astype(dtype), dtype(np.inf)).astype(np.float64),
            [np.nan, np.inf, -np.inf, 1e30, -1e30],
        ])
        cols.append(rng.permutation(c))
    n = min(map(len, cols))
    obs = np.stack([c[:n] for c in cols], axis=1).astype(dtype)
    np.testing.assert_array_equal(disc.index(obs), _searchsorted_index(disc, obs))
    one = [disc.index_one(row) for row in obs[:500]]
    np.testing.assert_array_equal(one, _searchsorted_index(disc, obs[:500]))


def test_row_max_is_the_max_of_the_row():
    q = np.random.default_rng(1).normal(size=(50, 7))
    assert all(row_max(q, c) == q[c].max() for c in range(50))


@pytest.mark.parametrize("eps", [0.0, 0.3, 1.0])
def test_epsilon_greedy_picks_as_the_numpy_reference(eps):
    rng = np.random.default_rng(5)
    q = rng.integers(0, 3, size=(40, 6)).astype(float)  # many ties, some rows all equal
    q[7] = 1.0
    q[8] = np.arange(6.0)  # no tie
    cells = rng.integers(0, 40, 2000)
    u = rng.random(2000)
    got = np.empty(2000, dtype=np.int64)
    epsilon_greedy(q, cells, u, eps, got)
    for i, c in enumerate(cells):
        if u[i] < eps:  # explore: u / eps is uniform, it picks the action
            want = min(int(u[i] * (6 / eps)), 5)
        else:  # the j-th maximal action, j from (u - eps) / (1 - eps)
            maximal = np.flatnonzero(q[c] == q[c].max())
            v = (u[i] - eps) / (1.0 - eps)
            want = maximal[min(int(v * len(maximal)), len(maximal) - 1)]
            assert greedy_tie_broken(q, c, v) == want
        assert got[i] == want
    if eps == 0.0:  # every maximal action of a tied row is taken
        for c in (7, 0):
            taken = set(got[cells == c].tolist())
            assert taken == set(np.flatnonzero(q[c] == q[c].max()).tolist())


@pytest.mark.parametrize("compound", [True, False])
@pytest.mark.parametrize("size", [60, 4 * 400 + 1])  # dense (bincount) and sparse (add.at)
def test_both_update_branches_average_duplicates_like_the_reference(compound, size):
    rng = np.random.default_rng(2)
    n = 400
    assert (size <= td_update.DENSE_RATIO * n) == (size == 60)  # each branch is run
    flat = rng.integers(0, 30, n)  # many duplicates, half of the first 60 entries never hit
    td = rng.normal(size=n)
    q, q_ref = np.linspace(-1.0, 1.0, size), np.linspace(-1.0, 1.0, size)
    visited, v_ref = np.zeros(size, bool), np.zeros(size, bool)
    counts = np.zeros(size, np.int64)
    batched_update(q, visited, flat, td, 0.1, compound, counts)
    # the reference: per entry, the mean TD error at rate 1-(1-lr)^n (or lr)
    for e in np.unique(flat):
        hits = td[flat == e]
        rate = 1 - 0.9 ** len(hits) if compound else 0.1
        q_ref[e] += rate * hits.mean()
        v_ref[e] = True
    np.testing.assert_allclose(q, q_ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(visited, v_ref)
    assert not counts.any()  # the scratch is left zeroed for the next step


@pytest.mark.parametrize("compound", [True, False])
def test_sparse_update_hand_computed(compound):
    # a table of 100 entries against a batch of 6: the add.at branch
    q = np.arange(100, dtype=np.float64)
    visited = np.zeros(100, bool)
    counts = np.zeros(100, np.int64)
    flat = np.array([3, 50, 3, 7, 3, 50])
    td = np.array([1.0, -2.0, 2.0, 4.0, 6.0, 6.0])
    assert q.size > td_update.DENSE_RATIO * len(flat)
    batched_update(q, visited, flat, td, 0.5, compound, counts)
    rate3, rate2 = (1 - 0.5**3, 1 - 0.5**2) if compound else (0.5, 0.5)
    expected = np.arange(100, dtype=np.float64)
    expected[3] += rate3 * (1.0 + 2.0 + 6.0) / 3  # mean 3, not the sum 9
    expected[50] += rate2 * (-2.0 + 6.0) / 2
    expected[7] += 0.5 * 4.0
    np.testing.assert_allclose(q, expected, rtol=1e-15)
    np.testing.assert_array_equal(np.flatnonzero(visited), [3, 7, 50])
    assert not counts.any()
    # a second step reuses the scratch: the counts of the first must not leak into it
    batched_update(q, visited, np.array([3, 9]), np.array([2.0, 1.0]), 0.5, compound, counts)
    assert q[3] == pytest.approx(expected[3] + 0.5 * 2.0) and q[9] == pytest.approx(9.5)


def test_one_env_scalar_loop_equals_the_batched_loop_bit_for_bit(monkeypatch):
    def train(env, steps):
        model = TabularQ(env=env, seed=4, **get_preset("paper_mdp"))
        model.learn(steps)
        return model

    fast = train(envs.ChakaPitchEnv(), 1200)  # 2 episodes and a bit: truncation bootstraps
    monkeypatch.setattr(TabularQ, "_learn_one_env", TabularQ._learn_batched)
    slow = train(envs.ChakaPitchEnv(), 1200)
    np.testing.assert_array_equal(fast.q_table, slow.q_table)
    np.testing.assert_array_equal(fast.policy.visited_np, slow.policy.visited_np)
    assert fast._episode_num == slow._episode_num == 2
    assert fast._td_abs_sum == pytest.approx(slow._td_abs_sum, rel=1e-12)


def test_one_env_scalar_loop_handles_discrete_observations(monkeypatch):
    def train():
        env = make_vec_env("CliffWalking-v1", n_envs=1, seed=0)
        model = TabularQ(env=env, learning_rate=0.5, epsilon=0.2, gamma=1.0, seed=0)
        return model.learn(3000).q_table.copy()

    fast = train()
    monkeypatch.setattr(TabularQ, "_learn_one_env", TabularQ._learn_batched)
    np.testing.assert_array_equal(fast, train())


@pytest.mark.parametrize("size", [60, 4 * 400 + 1])  # dense and sparse branch
def test_compound_update_is_bit_for_bit_the_numpy_arithmetic(size):
    # the compiled update must round exactly as the numpy code it replaced, so that seeds
    # reproduce tables bit for bit: rate = 1 - (1 - lr)**n with libm's pow on a float n
    # (an integer power by repeated multiplication differs in the last bit)
    rng = np.random.default_rng(7)
    n_envs, lr = 400, 0.123
    flat = rng.integers(0, 30, n_envs)
    td = rng.normal(size=n_envs)
    q = np.linspace(-1.0, 1.0, size)
    expected = q.copy()
    if size <= td_update.DENSE_RATIO * n_envs:  # numpy's dense branch: bincount sums
        n_all = np.bincount(flat, minlength=size)
        hit = np.flatnonzero(n_all)
        sums = np.bincount(flat, weights=td, minlength=size)[hit]
        expected[hit] += (1.0 - (1.0 - lr) ** n_all[hit]) * sums / n_all[hit]
    else:  # numpy's sparse branch: np.add.at of rate * td / n
        n = np.bincount(flat, minlength=size)[flat]
        np.add.at(expected, flat, (1.0 - (1.0 - lr) ** n) * td / n)
    batched_update(q, np.zeros(size, bool), flat, td, lr, True, np.zeros(size, np.int64))
    np.testing.assert_array_equal(q, expected)
