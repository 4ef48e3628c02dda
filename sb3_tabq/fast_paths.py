"""Hot paths of ``TabularQ.learn``: per-row greedy tables, random tie-breaking, the batched update.

Each computes exactly what the plain numpy expression in its docstring does (up to float
summation order in :func:`batched_update`), only cheaper where ``TabularQ`` spends its time:

* :func:`row_greedy`: with many envs and a small table, ``argmax``/``max`` over the table's
  rows once per step, then one gather per env, instead of reducing a gathered
  ``(n_envs, n_actions)`` block (numpy reduces short rows slowly: ~0.2 us per row);
* :func:`batched_update`: ``np.bincount`` over the table instead of ``np.add.at`` when the
  batch is about as large as the table;
* :class:`TieTable`: uniform random tie-breaking among a row's maximal entries, with work
  only where a row does have a tie;
* :func:`greedy_one` and :func:`row_max`: the same on one Python-list row, for the one-env
  loop (``TabularQ._learn_one_env``), where numpy's per-call overhead is the cost.

Tie-breaking draws nothing of its own: the caller passes ``v``, uniform on [0, 1), and the
tie is resolved to the ``j``-th maximal entry (in index order) with
``j = min(floor(v * n_ties), n_ties - 1)``, the same float64 arithmetic in :class:`TieTable`
and :func:`greedy_one`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_tabq.discretize import BoxDiscretizer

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


class TieTable:
    """Where the maximal entries of each row of a ``(M, k)`` block are, for tie-breaking.

    ``pos`` lists the flat positions of all maximal entries (grouped by row, in index order),
    ``n[r]`` how many row ``r`` has and ``start[r]`` where its run begins in ``pos``.
    :meth:`of` returns None when no row is tied (one comparison and one ``count_nonzero``:
    the common case once the values differ); per-row counts come from ``bincount``, not from a
    reduction over short rows (slow in numpy).
    """

    def __init__(self, k: int, pos: np.ndarray, n: np.ndarray) -> None:
        self.k, self.pos, self.n = k, pos, n
        self.start = np.cumsum(n) - n
        self.tied = n > 1

    @classmethod
    def of(cls, block: np.ndarray, vmax: np.ndarray) -> TieTable | None:
        """:param block: ``(M, k)`` values
        :param vmax: ``(M,)`` maximum of each row"""
        is_max = block == vmax[:, None]
        if np.count_nonzero(is_max) == len(vmax):
            return None
        pos = np.flatnonzero(is_max)
        k = block.shape[1]
        return cls(k, pos, np.bincount(pos // k, minlength=len(vmax)))

    def pick(self, rows: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Column of the ``j``-th maximal entry of each of ``rows``,
        ``j = min(floor(v * n), n - 1)`` (a row without a tie: its argmax).

        :param rows: ``(m,)`` row indices into the block
        :param v: ``(m,)`` uniforms on [0, 1)
        """
        n = self.n.take(rows)
        j = np.minimum((v * n).astype(np.int64), n - 1)
        return self.pos.take(self.start.take(rows) + j) - rows * self.k


def greedy_one(row: list[float], v: float) -> int:
    """:func:`break_ties` for one row given as a Python list (``v`` uniform on [0, 1))."""
    vmax = max(row)
    n = row.count(vmax)
    if n == 1:
        return row.index(vmax)
    j = min(int(v * n), n - 1)
    return [i for i, x in enumerate(row) if x == vmax][j]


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
