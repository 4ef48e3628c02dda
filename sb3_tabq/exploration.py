"""Epsilon-greedy action choice with random tie-breaking, compiled (numba).

One uniform ``u`` per env, drawn by ``TabularQ`` from its numpy generator, decides all:

* ``u < epsilon`` explores, and ``u / epsilon`` is itself uniform on [0, 1), so the random
  action is ``min(floor(u * k / epsilon), k - 1)``;
* otherwise ``v = (u - epsilon) / (1 - epsilon)`` is uniform on [0, 1) and breaks a tie among
  the row's maximal actions: the ``j``-th of them in index order, ``j = min(floor(v * n), n - 1)``
  for ``n`` maximal entries (a row without a tie gives its argmax).

No random number is drawn here, so runs are reproducible from the seed and a resumed run
continues bit for bit. ``@njit(cache=True)``: compiled on first use, cached on disk;
``NUMBA_DISABLE_JIT=1`` runs the same source as Python.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["epsilon_greedy", "epsilon_greedy_actions", "epsilon_greedy_one",
           "greedy_tie_broken", "row_max"]


@njit(cache=True)
def row_max(q: np.ndarray, cell: int) -> float:
    """``max_a Q(cell, a)``.

    :param q: the ``(n_cells, n_actions)`` table
    :param cell: the row
    """
    best = q[cell, 0]
    for a in range(1, q.shape[1]):
        if q[cell, a] > best:
            best = q[cell, a]
    return best


@njit(cache=True)
def greedy_tie_broken(q: np.ndarray, cell: int, v: float) -> int:
    """The ``j``-th maximal action of row ``cell``, ``j = min(floor(v * n), n - 1)``.

    :param q: the ``(n_cells, n_actions)`` table
    :param cell: the row
    :param v: uniform on [0, 1)
    """
    k = q.shape[1]
    best = q[cell, 0]
    first = 0
    n_ties = 1
    for a in range(1, k):  # the maximum, its first index and how often it occurs, one pass
        x = q[cell, a]
        if x > best:
            best, first, n_ties = x, a, 1
        elif x == best:
            n_ties += 1
    if n_ties == 1:
        return first
    j = min(int(v * n_ties), n_ties - 1)
    for a in range(k):
        if q[cell, a] == best:
            if j == 0:
                return a
            j -= 1
    return first  # not reached (NaN rows are refused before they get here)


@njit(cache=True)
def epsilon_greedy_one(q: np.ndarray, cell: int, u: float, eps: float) -> int:
    """The action index of one env (module docstring).

    :param q: the ``(n_cells, n_actions)`` table
    :param cell: the env's row
    :param u: its uniform on [0, 1)
    :param eps: epsilon in [0, 1]
    """
    k = q.shape[1]
    if u < eps:
        return min(int(u * (k / eps)), k - 1)
    return greedy_tie_broken(q, cell, (u - eps) / (1.0 - eps))


@njit(cache=True)
def epsilon_greedy(q: np.ndarray, cells: np.ndarray, u: np.ndarray, eps: float,
                   out: np.ndarray) -> None:
    """:func:`epsilon_greedy_one` for every env of a batch, into ``out`` ``(N,)`` int64."""
    for i in range(cells.shape[0]):
        out[i] = epsilon_greedy_one(q, cells[i], u[i], eps)


@njit(cache=True)
def epsilon_greedy_actions(q: np.ndarray, cells: np.ndarray, u: np.ndarray, eps: float,
                           action_table: np.ndarray, out: np.ndarray,
                           actions: np.ndarray) -> None:
    """:func:`epsilon_greedy` into ``out``, and the env actions ``action_table[out]`` into
    ``actions`` (one call per vectorised step).

    :param action_table: ``(n_actions, m)`` env action of every index (rows flattened)
    :param actions: ``(N, m)`` of the same dtype
    """
    for i in range(cells.shape[0]):
        a = epsilon_greedy_one(q, cells[i], u[i], eps)
        out[i] = a
        for j in range(actions.shape[1]):
            actions[i, j] = action_table[a, j]
