"""The FAA blend of Box observations as one compiled loop over the batch.

:func:`blend_box` is the maths of :meth:`sb3_tabq.policies.FAAPolicy.blend` (paper Eqs.
15-16): per dimension the Gaussian memberships of the observation in every bin, normalised
by their maximum in log space before ``exp`` (the factor cancels in the ratio, and far from
every centre the nearest bin keeps weight 1), bins farther than ``window`` from the
observation's own bin set to weight 0, then the membership-weighted mean of a per-cell table,
contracted one dimension at a time (``N * n_cells * m`` flops). The numpy version it replaces
built a dozen temporary arrays per call; an evaluation rollout calls it thousands of times on
a few dozen rows, where those calls, not the flops, were the cost.

``tables`` holds one table per group of ``rows_per_table`` consecutive rows (row ``n`` uses
``tables[n // rows_per_table]``), so several tables of the same layout (the training seeds
of one trial) are blended in one call.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

__all__ = ["MembershipLayout", "blend_box"]


class MembershipLayout:
    """Centres, sigmas and inner edges of every dimension, flattened for :func:`blend_box`.

    :param centres: per dimension, the membership centres (one per bin)
    :param sigmas: per dimension, the membership sigmas (one per bin, > 0)
    :param inner_edges: per dimension, the inner bin edges (one fewer than the bins): the
        observation's own bin is ``searchsorted(inner, x, side="right")``
    """

    def __init__(self, centres: Sequence[np.ndarray], sigmas: Sequence[np.ndarray],
                 inner_edges: Sequence[np.ndarray]) -> None:
        counts = [len(c) for c in centres]
        if [len(s) for s in sigmas] != counts or [len(e) + 1 for e in inner_edges] != counts:
            raise ValueError(f"centres, sigmas and inner edges disagree on the bins per "
                             f"dimension: {counts}, {[len(s) for s in sigmas]}, "
                             f"{[len(e) + 1 for e in inner_edges]}")
        self.shape = np.asarray(counts, dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.centres = np.ascontiguousarray(np.concatenate(centres), dtype=np.float64)
        self.sigmas = np.ascontiguousarray(np.concatenate(sigmas), dtype=np.float64)
        self.inner_edges = [np.ascontiguousarray(e, dtype=np.float64) for e in inner_edges]
        # inner edges padded to one per bin (the last is never read) so they share offsets
        self.padded_edges = np.ascontiguousarray(
            np.concatenate([np.append(e, np.inf) for e in self.inner_edges]), dtype=np.float64)

    def blend(self, obs: np.ndarray, tables: np.ndarray, window: int | None,
              rows_per_table: int | None = None) -> np.ndarray:
        """Membership-weighted mean over cells of per-cell tables (see the module docstring).

        :param obs: ``(N, d)`` Box observations
        :param tables: ``(n_cells, m)`` (one table) or ``(k, n_cells, m)``
        :param window: bins farther than this from the observation's bin get weight 0
            (None: every bin counts)
        :param rows_per_table: consecutive rows per table (None: all rows, one table)
        :return: ``(N, m)``
        """
        obs = np.ascontiguousarray(obs, dtype=np.float64).reshape(-1, len(self.shape))
        tables = np.asarray(tables, dtype=np.float64)
        if tables.ndim == 2:
            tables = tables[None]
        if obs.shape[0] == 0:
            return np.empty((0, tables.shape[-1]))
        rows = obs.shape[0] if rows_per_table is None else int(rows_per_table)
        if rows < 1 or obs.shape[0] != rows * tables.shape[0]:
            raise ValueError(f"{obs.shape[0]} observation rows do not split into "
                             f"{tables.shape[0]} tables of {rows} rows")
        return blend_box(obs, np.ascontiguousarray(tables), rows, self.centres,
                         self.sigmas, self.padded_edges, self.offsets, self.shape,
                         -1 if window is None else int(window))


@njit(cache=True)
def blend_box(obs, tables, rows_per_table, centres, sigmas, padded_edges, offsets, shape,
              window):  # pragma: no cover - compiled
    """``(N, m)`` blended values; see :meth:`MembershipLayout.blend` (``window`` -1: none)."""
    n_rows, n_dims = obs.shape
    n_tables, n_cells, m = tables.shape
    out = np.empty((n_rows, m))
    weights = np.empty(offsets[n_dims])
    work = np.empty(n_cells * m)
    nxt = np.empty(n_cells * m)
    for n in range(n_rows):
        norm = 1.0
        for d in range(n_dims):
            lo, hi = offsets[d], offsets[d + 1]
            x = obs[n, d]
            near = 0
            if window >= 0:  # searchsorted(inner, x, side="right")
                while near < hi - lo - 1 and padded_edges[lo + near] <= x:
                    near += 1
            top = -np.inf
            for j in range(hi - lo):
                r = (x - centres[lo + j]) / sigmas[lo + j]
                v = -0.5 * (r * r)
                if window >= 0 and abs(j - near) > window:
                    v = -np.inf
                weights[lo + j] = v
                if v > top:
                    top = v
            total = 0.0
            for j in range(lo, hi):
                w = np.exp(weights[j] - top)
                weights[j] = w
                total += w
            norm *= total
        table = tables[min(n // rows_per_table, n_tables - 1)].reshape(-1)
        # contract dimension 0 with the table, then each further dimension with the result
        rest = n_cells * m // shape[0]
        for r in range(rest):
            acc = 0.0
            for j in range(shape[0]):
                acc += weights[j] * table[j * rest + r]
            work[r] = acc
        for d in range(1, n_dims):
            lo = offsets[d]
            rest = rest // shape[d]
            for r in range(rest):
                acc = 0.0
                for j in range(shape[d]):
                    acc += weights[lo + j] * work[j * rest + r]
                nxt[r] = acc
            for r in range(rest):
                work[r] = nxt[r]
        for k in range(m):
            out[n, k] = work[k] / norm
    return out
