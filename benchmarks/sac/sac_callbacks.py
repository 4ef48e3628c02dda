"""Callbacks of the SAC baseline: the learning curve and a wall-clock budget.

- :class:`LearningCurveCallback` flies the policy being trained, every ``every_steps`` env
  steps, on some of the shared evaluation sets (:func:`envs.evaluation.evaluate`, flown as the
  final policy will be: at 100 Hz, with the formulation's flight-time settings) and records
  reward-independent numbers (ITAE, control effort, RMS error, envelope exits) against env
  steps, gradient steps and training wall time. The time its evaluations take is kept apart,
  so that the wall time on the curve is the training's own; a run resumed from a checkpoint
  goes on with the checkpoint's curve and wall time (:meth:`LearningCurveCallback.resume`).
- :class:`WallClockBudget` stops training after a wall-clock budget.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["CURVE_METRICS", "LearningCurveCallback", "WallClockBudget"]

#: aggregate metrics recorded on the learning curve (means over the set's initial conditions)
CURVE_METRICS = ("itae_deg_s2", "control_effort_rad", "rms_error_deg")


class LearningCurveCallback(BaseCallback):
    """Evaluate the current policy on fixed sets every ``every_steps`` env steps.

    :param make_controller: ``model -> controller`` (raw observation in, raw action out, as
        flown); called at every evaluation so that no filter state carries over.
    :param sets: evaluation set names (or sets).
    :param every_steps: env steps (summed over the envs) between evaluations.
    :param task_overrides: the controller-interface task keywords of the evaluation.
    """

    def __init__(
        self,
        make_controller: Callable[[Any], Any],
        sets: Sequence[Any],
        every_steps: int,
        task_overrides: Mapping[str, Any] | None = None,
        verbose: int = 0,
    ):
        super().__init__(verbose)
        if int(every_steps) < 1:
            raise ValueError(f"every_steps must be >= 1, got {every_steps}")
        self.make_controller = make_controller
        self.sets = tuple(sets)
        self.every_steps = int(every_steps)
        self.task_overrides = dict(task_overrides or {})
        self.history: list[dict[str, Any]] = []
        self.earlier_training_s = 0.0
        self.earlier_eval_s = 0.0
        self._session_eval_s = 0.0
        self._t0 = 0.0
        self._next = self.every_steps

    def resume(self, history: Sequence[Mapping[str, Any]], training_wall_time_s: float,
               eval_wall_time_s: float) -> None:
        """Go on from a checkpoint: its curve, and its training and evaluation wall time."""
        self.history = [dict(p) for p in history]
        self.earlier_training_s = float(training_wall_time_s)
        self.earlier_eval_s = float(eval_wall_time_s)

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        self._session_eval_s = 0.0
        self._next = (self.num_timesteps // self.every_steps + 1) * self.every_steps

    @property
    def eval_wall_time_s(self) -> float:
        """Wall time of these evaluations (earlier sessions of a resumed run included)."""
        return self.earlier_eval_s + self._session_eval_s

    def training_wall_time_s(self) -> float:
        """Training wall time without the time of these evaluations (earlier sessions of a
        resumed run included)."""
        return (self.earlier_training_s + time.perf_counter() - self._t0
                - self._session_eval_s)

    def evaluate(self) -> dict[str, Any]:
        """One point of the curve (also logged as ``curve/<set>_<metric>``)."""
        from envs.evaluation import evaluate

        t0 = time.perf_counter()
        point: dict[str, Any] = {
            "env_steps": int(self.num_timesteps),
            "gradient_steps": int(getattr(self.model, "_n_updates", 0)),
            "training_wall_time_s": round(self.training_wall_time_s(), 3),
        }
        result = evaluate(self.make_controller(self.model), self.sets, self.task_overrides)
        for name, res in result.items():
            entry = {m: res["aggregate"][m]["mean"] for m in CURVE_METRICS}
            entry["n_terminated"] = int(res["n_terminated"])
            point[name] = entry
            for m, value in entry.items():
                if value is not None and np.isfinite(value):
                    self.logger.record(f"curve/{name}_{m}", float(value))
        self.history.append(point)
        self._session_eval_s += time.perf_counter() - t0
        if self.verbose:
            parts = [f"{name} ITAE {res['itae_deg_s2']:.3g} effort "
                     f"{res['control_effort_rad']:.3g} exits {res['n_terminated']}"
                     for name, res in point.items() if isinstance(res, dict)]
            print(f"[curve] {point['env_steps']:,} env steps, "
                  f"{point['training_wall_time_s']:.0f} s: " + "; ".join(parts), flush=True)
        return point

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.evaluate()
            while self._next <= self.num_timesteps:
                self._next += self.every_steps
        return True

    def _on_training_end(self) -> None:
        if not self.history or self.history[-1]["env_steps"] != self.num_timesteps:
            self.evaluate()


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
