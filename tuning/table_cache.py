"""Train once, fly many: trained Q-tables cached by the content of what trained them.

A trial that changes only how a table is flown (the ``faa`` group: FAA width and window,
the output low-pass) trains exactly what an earlier trial trained. :func:`training_key`
hashes what decides the training (the task keywords, the ``TabularQ`` keywords without the
flight-only ones, the seed, the budget and the envs); :class:`TableCache` keeps, per key,
the table and its visited flags at every evaluation point of that training, so a later
trial with the same key re-flies the snapshots instead of training.

Entries are written atomically (:func:`sb3_tabq.persistence.atomic_open`) once a seed's
training has run to its end (a pruned training leaves nothing), with the same file mode as
every other output. A per-key lock file (``fcntl.flock``) makes the processes of one machine
that need the same table wait for the one training it, so no table is trained twice.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import pathlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from experiments.params import TrialSpec, encode_tabularq_kwargs
from sb3_tabq.persistence import atomic_open

#: ``TabularQ`` keywords that only change how the learned table is flown (FAA), unless the
#: FAA also chooses the exploiting action in training (``train_with_faa``)
FLIGHT_ONLY_TABULARQ_KEYS = ("faa",)
#: bumped when the trainer changes what a key trains
KEY_VERSION = 1

__all__ = ["FLIGHT_ONLY_TABULARQ_KEYS", "TableCache", "training_key"]


def training_key(spec: TrialSpec, seed: int, total_timesteps: int, n_envs: int) -> str:
    """The content hash of what trains a table (hex, 24 characters).

    :param spec: the trial's parameters (its ``flight`` never enters the key)
    :param seed: training seed
    :param total_timesteps: training budget (env steps summed over envs)
    :param n_envs: envs of the training VecEnv
    """
    tabq = encode_tabularq_kwargs(spec.tabularq_kwargs)
    if not tabq.get("train_with_faa"):
        tabq = {k: v for k, v in tabq.items() if k not in FLIGHT_ONLY_TABULARQ_KEYS}
    content = {"version": KEY_VERSION, "task_kwargs": spec.task_kwargs, "tabularq_kwargs": tabq,
               "seed": int(seed), "total_timesteps": int(total_timesteps),
               "n_envs": int(n_envs)}
    text = json.dumps(content, sort_keys=True, default=_json_default)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"cannot hash {value!r} into a training key")


class TableCache:
    """The final Q-table and visited flags per training key, in ``root/<key>.npz``.

    :param root: the cache folder (created on first write)
    """

    def __init__(self, root: str | os.PathLike[str]):
        self.root = pathlib.Path(root)

    def path(self, key: str) -> pathlib.Path:
        return self.root / f"{key}.npz"

    def get(self, key: str) -> tuple[np.ndarray, np.ndarray] | None:
        """``(q_table, visited)`` of the training ``key``, or None."""
        path = self.path(key)
        if not path.is_file():
            return None
        with np.load(path) as data:
            return data["q_table"], data["visited"]

    def put(self, key: str, table: tuple[np.ndarray, np.ndarray]) -> None:
        """Store the table of one completed training (atomic; compressed, since most cells
        of a large table are never visited)."""
        self.root.mkdir(parents=True, exist_ok=True)
        q, visited = table
        with atomic_open(self.path(key)) as fh:
            np.savez_compressed(fh, q_table=np.asarray(q), visited=np.asarray(visited))

    @contextlib.contextmanager
    def lock(self, key: str) -> Iterator[None]:
        """Hold the key's lock: one process of this machine trains it, the others wait."""
        self.root.mkdir(parents=True, exist_ok=True)
        try:
            import fcntl
        except ImportError:  # not POSIX: no cross-process lock, duplicates stay possible
            yield
            return
        with open(self.root / f".{key}.lock", "w") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
