"""Checkpoints of a long SAC run, so that a crash costs at most one checkpoint interval.

A checkpoint is a folder ``<dir>/step_<env steps>/`` with the model (``model.zip``), its
replay buffer (``replay_buffer.pkl``) and the run's own state (``state.json``: the
configuration, the learning curve so far, the training and evaluation wall time so far).
It is written completely first; only then does ``<dir>/latest.json`` (an atomic write)
point at it, and the older folders are removed. A crash while writing leaves the previous
checkpoint the latest one; a half-written folder is removed by the next save.

Resuming (``sac_baseline.py --resume``) loads the latest checkpoint, checks that it was
made with the same configuration (the wall-clock cap and the device may differ), and
continues ``learn`` with ``reset_num_timesteps=False``, so that the learning-rate schedule
and the learning curve go on where they were. The training envs start fresh episodes
(seeded from the seed and the step reached): a resumed run is not bit-identical to an
uninterrupted one, and its record says where it was resumed.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.results_io import write_json

__all__ = ["RESUMABLE_KEYS", "CheckpointCallback", "config_mismatch", "latest_checkpoint",
           "save_checkpoint"]

#: configuration keys a resumed run may change
RESUMABLE_KEYS = ("minutes", "device")
LATEST = "latest.json"


def save_checkpoint(directory: str | Path, model: Any, state: Mapping[str, Any]) -> Path:
    """Write one checkpoint of ``model`` at ``model.num_timesteps``, then point at it.

    :param directory: the run's checkpoint folder.
    :param model: the SAC being trained (either backend).
    :param state: the run's own JSON state (configuration, curve, wall times).
    :return: the checkpoint's folder.
    """
    directory = Path(directory)
    folder = directory / f"step_{int(model.num_timesteps):09d}"
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    model.save(str(folder / "model.zip"))
    model.save_replay_buffer(str(folder / "replay_buffer.pkl"))
    write_json(folder / "state.json", {**state, "env_steps": int(model.num_timesteps)})
    write_json(directory / LATEST, {"folder": folder.name,
                                    "env_steps": int(model.num_timesteps)})
    for old in directory.glob("step_*"):
        if old != folder:
            shutil.rmtree(old, ignore_errors=True)
    return folder


def latest_checkpoint(directory: str | Path) -> tuple[Path, dict[str, Any]] | None:
    """``(folder, state)`` of the latest complete checkpoint, or ``None`` if there is none.

    :raises ValueError: if ``latest.json`` points at a folder that is not there.
    """
    directory = Path(directory)
    pointer = directory / LATEST
    if not pointer.exists():
        return None
    folder = directory / json.loads(pointer.read_text())["folder"]
    if not (folder / "state.json").exists():
        raise ValueError(f"{pointer} points at {folder}, which has no state.json")
    return folder, json.loads((folder / "state.json").read_text())


def config_mismatch(saved: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """The configuration keys (beyond :data:`RESUMABLE_KEYS`) whose values differ."""
    keys = (set(saved) | set(current)) - set(RESUMABLE_KEYS)
    return sorted(k for k in keys if saved.get(k) != current.get(k))


class CheckpointCallback(BaseCallback):
    """Save a checkpoint every ``every_steps`` env steps (see :func:`save_checkpoint`).

    :param directory: the run's checkpoint folder.
    :param every_steps: env steps (summed over the envs) between checkpoints.
    :param state: ``() -> dict``: the run's JSON state at the time of the save.
    """

    def __init__(self, directory: str | Path, every_steps: int,
                 state: Callable[[], Mapping[str, Any]], verbose: int = 0):
        super().__init__(verbose)
        if int(every_steps) < 1:
            raise ValueError(f"every_steps must be >= 1, got {every_steps}")
        self.directory = Path(directory)
        self.every_steps = int(every_steps)
        self.state = state
        self.saved: list[int] = []
        self._next = self.every_steps

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every_steps + 1) * self.every_steps

    def _on_rollout_start(self) -> None:
        # here, not in _on_step: the gradient steps of the last rollout are done, so the
        # checkpoint's model and its step count agree
        if self.num_timesteps >= self._next:
            save_checkpoint(self.directory, self.model, self.state())
            self.saved.append(int(self.num_timesteps))
            while self._next <= self.num_timesteps:
                self._next += self.every_steps

    def _on_step(self) -> bool:
        return True
