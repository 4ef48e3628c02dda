"""The SAC baseline's own callback: :class:`WallClockBudget` stops training after a
wall-clock budget. (Its learning curve is the studies' periodic evaluation,
:class:`benchmarks.periodic_evaluation.PeriodicEvaluation` with a
:class:`~benchmarks.periodic_evaluation.SetsCurve`; its checkpoints are
:mod:`benchmarks.sac.sac_checkpoint`'s.)
"""

from __future__ import annotations

import time

from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["WallClockBudget"]


class WallClockBudget(BaseCallback):
    """Stop ``learn`` once ``seconds`` of wall-clock time have passed.

    :param seconds: the budget, counted from the start of training.
    """

    def __init__(self, seconds: float, verbose: int = 0):
        super().__init__(verbose)
        if not seconds > 0:
            raise ValueError(f"seconds must be > 0, got {seconds}")
        self.seconds = float(seconds)
        self._t0 = 0.0
        self.stopped = False

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        if time.perf_counter() - self._t0 < self.seconds:
            return True
        self.stopped = True
        return False
