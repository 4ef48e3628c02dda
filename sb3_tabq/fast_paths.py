"""Hot paths of ``TabularQ.learn``: per-row greedy tables, the batched TD update, one-env loop.

Each computes exactly what the plain numpy expression in its docstring does (up to float
summation order in :func:`batched_update`), only cheaper where ``TabularQ`` spends its time:

* :func:`row_greedy`: with many envs and a small table, ``argmax``/``max`` over the table's
  rows once per step, then one gather per env, instead of reducing a gathered
  ``(n_envs, n_actions)`` block (numpy reduces short rows slowly: ~0.2 us per row);
* :func:`batched_update`: ``np.bincount`` over the table instead of ``np.add.at`` when the
  batch is about as large as the table;
* :func:`learn_one_env`: the one-env loop on Python scalars (``bisect`` for the cell, no
  length-1 arrays), where numpy's per-call overhead, not arithmetic, is the cost.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tabq.discretize import BoxDiscretizer

if TYPE_CHECKING:
    from sb3_tabq.tabular_q import TabularQ

#: dense (bincount over the whole table) update when ``table size <= DENSE_RATIO * batch``
DENSE_RATIO = 4


def use_row_tables(n_cells: int, n_envs: int) -> bool:
    """Whether reducing all table rows beats reducing one gathered row per env."""
    return n_cells <= n_envs


def row_greedy(q: np.ndarray, row_offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(q.argmax(axis=1), q.max(axis=1))``, the max read at the argmax (ties: lowest index).

    :param q: the ``(n_cells, n_actions)`` table
    :param row_offsets: ``np.arange(n_cells) * n_actions``
    """
    greedy = q.argmax(axis=1)
    return greedy, q.reshape(-1).take(row_offsets + greedy)


def batched_update(
    q_flat: np.ndarray,
    visited: np.ndarray,
    flat: np.ndarray,
    td: np.ndarray,
    lr: float,
    compound: bool,
    counts: np.ndarray,
) -> None:
    """Per distinct entry ``e`` hit ``n_e`` times: ``Q_e += rate(n_e) * mean(td over e)``, with
    ``rate = 1 - (1 - lr)^n`` (compound) or ``lr`` (mean); see ``sb3_tabq.tabular_q``.

    :param q_flat: the flat table (updated in place)
    :param visited: flat bool array of updated entries (updated in place)
    :param flat: ``(N,)`` flat entry per env
    :param td: ``(N,)`` TD errors, all from the table before this update
    :param lr: the learning rate alpha
    :param compound: the compound rule (else the mean rule)
    :param counts: zeroed int64 scratch of ``q_flat``'s size (left zeroed)
    """
    if len(flat) == 1:
        q_flat[flat] += lr * td
        visited[flat] = True
        return
    if q_flat.size <= DENSE_RATIO * len(flat):
        n_all = np.bincount(flat, minlength=q_flat.size)
        hit = np.flatnonzero(n_all)
        n = n_all.take(hit)
        sums = np.bincount(flat, weights=td, minlength=q_flat.size).take(hit)
        rate = 1.0 - (1.0 - lr) ** n if compound else lr
        q_flat[hit] += rate * sums / n  # hit is unique: plain fancy += is safe
        visited[hit] = True
        return
    np.add.at(counts, flat, 1)
    n = counts[flat]
    rate = 1.0 - (1.0 - lr) ** n if compound else lr
    np.add.at(q_flat, flat, rate * td / n)
    counts[flat] = 0
    visited[flat] = True


def row_max(q: np.ndarray, cell: int) -> float:
    """``q[cell].max()`` as a Python float, read at the argmax (a third of ``max``'s cost)."""
    row = q[cell]
    return row.item(row.argmax())


def scalar_cell_function(indexer: Any) -> Any:
    """``obs -> int`` flat cell of one observation (``indexer.index`` on one row)."""
    if isinstance(indexer, BoxDiscretizer):
        return indexer.index_one
    return lambda obs: int(indexer.index(np.asarray(obs))[0])


def learn_one_env(
    model: TabularQ, total_timesteps: int, callback: BaseCallback, log_interval: int | None
) -> None:
    """The ``learn`` loop for one env and the greedy behaviour policy, on Python scalars.

    Same draws, same arithmetic (float64) and same order as the batched loop with
    ``n_envs=1``, so the same seed gives the same table bit for bit; about 10x cheaper.

    :param model: the model (its env has ``num_envs == 1``)
    :param total_timesteps: stop once ``model.num_timesteps`` reaches this
    :param callback: called after every step (``False`` stops)
    :param log_interval: dump the logs every this many episodes (None: never)
    """
    pol = model.policy
    env, gamma, k = model.env, model.gamma, pol.n_actions
    q = pol.q_np
    q_flat, visited = q.reshape(-1), pol.visited_np
    cell_of = scalar_cell_function(pol.indexer)
    action_table = pol.index_to_action(np.arange(k))
    rng, eps_schedule, lr_schedule = model._rng, model.exploration_schedule, model.lr_schedule
    obs = model._last_obs
    cell = cell_of(obs[0])
    while model.num_timesteps < total_timesteps:
        progress = 1.0 - model.num_timesteps / total_timesteps
        model._current_progress_remaining = progress
        eps = model.exploration_rate = eps_schedule(progress)
        lr = lr_schedule(progress)
        u = rng.random()  # one draw decides explore and, scaled, the random action
        a_idx = min(int(u * (k / eps)), k - 1) if u < eps else int(q[cell].argmax())
        actions = action_table[a_idx : a_idx + 1].copy()
        new_obs, rewards, dones, infos = env.step(actions)
        next_cell = cell_of(new_obs[0])
        if dones[0]:
            next_v = 0.0
            if infos[0].get("TimeLimit.truncated", False):
                next_v = row_max(q, cell_of(infos[0]["terminal_observation"]))
            model._episode_num += 1
            model._update_info_buffer(infos, dones)
        else:
            next_v = row_max(q, next_cell)
        flat = cell * k + a_idx
        q_sa = q_flat.item(flat)
        # Python floats are IEEE doubles: the same float64 arithmetic as the batched update
        td = float(rewards[0]) + gamma * next_v - q_sa
        q_flat[flat] = q_sa + lr * td
        visited[flat] = True
        model._td_abs_sum += abs(td)
        model._td_count += 1
        model._n_updates += 1
        obs, cell = new_obs, next_cell
        model._last_obs, model._last_episode_starts = new_obs, dones
        model.num_timesteps += 1
        callback.update_locals(locals())
        if not model._end_step(callback, log_interval):
            break
