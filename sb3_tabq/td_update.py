"""The TD errors of one vectorised step and the duplicate-averaging table update, compiled.

``td = r + gamma * max_a Q(s', a) - Q(s, a)`` for every env, all from the table as it is
before the step's update; a terminated env bootstraps from nothing, a truncated one from the
cell of its last observation (the caller gives the cell to bootstrap from, or -1). Then the
``n`` envs that hit the same entry ``e`` give it one update of their mean TD error::

    Q_e += rate(n) * sum(td over e) / n,   rate = 1 - (1 - alpha)^n (compound) or alpha (mean)

(see :mod:`sb3_tabq.tabular_q`); the power is libm's ``pow`` on a float exponent, as numpy
computes it (numba's integer power multiplies, which differs in the last bit). Two branches
with the arithmetic of the numpy code they
replace, so that tables stay bit for bit what they were: a dense one (sums per entry over the
table, in env order) when the table is at most :data:`DENSE_RATIO` times the batch, else a
sparse one (each env adds ``rate * td / n`` to its entry, in env order). One env: plain
``Q += alpha * td``.

``@njit(cache=True)``: compiled on first use, cached on disk; ``NUMBA_DISABLE_JIT=1`` runs the
same source as Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sb3_tabq.exploration import row_max

__all__ = ["DENSE_RATIO", "batched_update", "td_errors", "td_step"]

#: dense update (sums over the whole table) when ``table size <= DENSE_RATIO * batch``
DENSE_RATIO = 4


@njit(cache=True)
def td_errors(q: np.ndarray, cells: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
              bootstrap_cells: np.ndarray, gamma: float, td: np.ndarray) -> int:
    """TD errors into ``td`` ``(N,)``; the index of the first non-finite one, or -1.

    :param q: the ``(n_cells, n_actions)`` table
    :param cells: ``(N,)`` cells of the observations acted on
    :param actions: ``(N,)`` action indices taken
    :param rewards: ``(N,)`` rewards (any float dtype; used as float64)
    :param bootstrap_cells: ``(N,)`` cell of ``s'`` to bootstrap from, -1 for none
    :param gamma: the discount
    """
    bad = -1
    for i in range(cells.shape[0]):
        nxt = bootstrap_cells[i]
        next_v = row_max(q, nxt) if nxt >= 0 else 0.0
        td[i] = (float(rewards[i]) + gamma * next_v) - q[cells[i], actions[i]]
        if bad < 0 and not math.isfinite(td[i]):
            bad = i
    return bad


@njit(cache=True)
def batched_update(q_flat: np.ndarray, visited: np.ndarray, flat: np.ndarray, td: np.ndarray,
                   lr: float, compound: bool, counts: np.ndarray) -> None:
    """Per distinct entry ``e`` hit ``n_e`` times: ``Q_e += rate(n_e) * mean(td over e)``.

    :param q_flat: the flat table (updated in place)
    :param visited: flat bool array of updated entries (updated in place)
    :param flat: ``(N,)`` flat entry per env
    :param td: ``(N,)`` TD errors, all from the table before this update
    :param lr: the learning rate alpha
    :param compound: the compound rule (else the mean rule)
    :param counts: zeroed int64 scratch of ``q_flat``'s size (left zeroed)
    """
    n_envs = flat.shape[0]
    if n_envs == 1:
        q_flat[flat[0]] += lr * td[0]
        visited[flat[0]] = True
        return
    for i in range(n_envs):
        counts[flat[i]] += 1
    if q_flat.shape[0] <= DENSE_RATIO * n_envs:
        sums = np.zeros(q_flat.shape[0])
        for i in range(n_envs):
            sums[flat[i]] += td[i]
        for e in range(q_flat.shape[0]):
            n = counts[e]
            if n:
                rate = 1.0 - math.pow(1.0 - lr, float(n)) if compound else lr
                q_flat[e] += rate * sums[e] / n
                visited[e] = True
                counts[e] = 0
        return
    for i in range(n_envs):
        e = flat[i]
        n = counts[e]
        rate = 1.0 - math.pow(1.0 - lr, float(n)) if compound else lr
        q_flat[e] += rate * td[i] / n
        visited[e] = True
    for i in range(n_envs):
        counts[flat[i]] = 0


@njit(cache=True)
def td_step(q: np.ndarray, visited: np.ndarray, counts: np.ndarray, cells: np.ndarray,
            actions: np.ndarray, rewards: np.ndarray, bootstrap_cells: np.ndarray,
            gamma: float, lr: float, compound: bool, td: np.ndarray, flat: np.ndarray,
            td_abs: np.ndarray) -> int:
    """:func:`td_errors`, then (when all are finite) :func:`batched_update`.

    Writes the TD errors to ``td``, the flat entries to ``flat`` and ``|td|`` to ``td_abs``
    (all ``(N,)``). Returns the index of the first non-finite TD error (the table is then
    left untouched), or -1.
    """
    bad = td_errors(q, cells, actions, rewards, bootstrap_cells, gamma, td)
    k = q.shape[1]
    for i in range(cells.shape[0]):
        flat[i] = cells[i] * k + actions[i]
        td_abs[i] = abs(td[i])
    if bad >= 0:
        return bad
    batched_update(q.reshape(-1), visited.reshape(-1), flat, td, lr, compound, counts)
    return -1
