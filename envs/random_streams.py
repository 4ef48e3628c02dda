"""Per-environment random streams that a batch can read in one array operation.

Each aircraft of a batch owns a ``numpy.random.Generator`` seeded exactly as a single
gymnasium env with the same seed would be (``gymnasium.utils.seeding.np_random``), so
``ChakaPitchVecEnv(num_envs, seed=s)`` reproduces ``num_envs`` separate
``ChakaPitch-v0`` envs seeded ``s, s+1, ...`` bit for bit.

Drawing from N generators every step would cost a Python call per env. Instead each env
fills a block of ``block_steps`` white-noise vectors at once, and the batch reads row
``cursor[i]`` of every env's block in one array operation. A block is refilled when an env
has used it up, and restarted at every reset, so the numbers an env sees depend only on
its own seed and its own history (never on the batch size or the other envs). The task's
compiled step reads the blocks directly (:attr:`NoiseBlocks.blocks`, :attr:`NoiseBlocks.cursor`)
and the task refills used-up blocks before the next step (:meth:`NoiseBlocks.refill_exhausted`),
exactly where :meth:`NoiseBlocks.draw` would.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding


def make_generators(seeds: list[int | None]) -> list[np.random.Generator]:
    """One generator per env, as gymnasium's ``Env.reset(seed=...)`` would make it."""
    return [seeding.np_random(seed)[0] for seed in seeds]


class NoiseBlocks:
    """Blocks of standard normal white noise, one block per env.

    :param generators: the envs' generators (the list is shared with the caller, who may
        replace an entry when an env is reseeded).
    :param n_channels: white-noise numbers per env per step (0 disables the object).
    :param block_steps: steps per block; the trade-off is memory against refill calls.
    """

    def __init__(
        self, generators: list[np.random.Generator], n_channels: int, block_steps: int = 128
    ):
        if n_channels < 0 or block_steps < 1:
            raise ValueError(
                f"n_channels must be >= 0 and block_steps >= 1, got {n_channels}, {block_steps}"
            )
        self.generators = generators
        self.n_channels = int(n_channels)
        self.block_steps = int(block_steps)
        n = len(generators)
        self._blocks = np.zeros((n, self.block_steps, self.n_channels))
        self._cursor = np.zeros(n, dtype=np.int64)
        self._rows = np.arange(n)

    def restart(self, env_ids: np.ndarray, lead: np.ndarray | None = None) -> None:
        """Refill the blocks of ``env_ids`` from their generators (called at reset).

        :param lead: ``(len(env_ids), m)``: also draw, just before each env's block, ``m``
            normals into row k of ``lead`` (in one call of the generator with the block: the
            same numbers as a separate ``standard_normal(m)`` before it)
        """
        if self.n_channels == 0:
            return
        if lead is None:
            for i in env_ids:
                self._fill(int(i))
            return
        m = lead.shape[1]
        scratch = np.empty(m + self.block_steps * self.n_channels)
        for k, i in enumerate(env_ids.tolist()):
            self.generators[i].standard_normal(out=scratch)
            lead[k] = scratch[:m]
            self._blocks[i] = scratch[m:].reshape(self.block_steps, self.n_channels)
            self._cursor[i] = 0

    def _fill(self, i: int) -> None:
        self.generators[i].standard_normal(out=self._blocks[i])  # (block_steps, n_channels)
        self._cursor[i] = 0

    @property
    def blocks(self) -> np.ndarray:
        """``(N, block_steps, n_channels)``: the blocks (the task's compiled step reads row
        ``cursor[i]`` of env ``i`` and advances the cursor)."""
        return self._blocks

    @property
    def cursor(self) -> np.ndarray:
        """``(N,)`` int64: the next unread row of each env's block."""
        return self._cursor

    def refill_exhausted(self) -> None:
        """Refill the blocks that are used up (before the next read, as :meth:`draw` does)."""
        for i in np.flatnonzero(self._cursor == self.block_steps):
            self._fill(int(i))

    def draw(self) -> np.ndarray:
        """The next white-noise vector of every env, ``(N, n_channels)``."""
        if self.n_channels == 0:
            return self._blocks[:, 0]  # (N, 0): nothing to draw or refill
        self.refill_exhausted()
        out = self._blocks[self._rows, self._cursor]
        self._cursor += 1
        return out
