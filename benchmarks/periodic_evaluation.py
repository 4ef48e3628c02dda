"""Evaluation during training, on a schedule: the one SB3 callback the studies use for it.

:class:`PeriodicEvaluation` asks a *probe* for one point of a curve every ``every_steps``
env steps and once at the end of training; it keeps the curve, and keeps the probe's time
apart from the training's, so that the wall time a study reports is the training's own. A
run resumed from a checkpoint goes on with the checkpoint's curve and wall times
(:meth:`PeriodicEvaluation.resume`).

The probe decides what is flown and what a point holds (:class:`EvaluationProbe`):

- :class:`SetsCurve` flies one controller made from the model on several evaluation sets
  and records reward-independent numbers (ITAE, control effort, RMS error, envelope exits)
  per set against env steps, gradient steps and training wall time (the SAC learning curve);
- ``benchmarks.training.PoliciesBesidePID`` flies TabularQ's greedy and FAA policies on one
  set and logs them beside the tuned PID's for TensorBoard.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["CURVE_METRICS", "EvaluationProbe", "PeriodicEvaluation", "SetsCurve"]

#: aggregate metrics :class:`SetsCurve` records (means over the set's initial conditions)
CURVE_METRICS = ("itae_deg_s2", "control_effort_rad", "rms_error_deg")


class EvaluationProbe(Protocol):
    """What :class:`PeriodicEvaluation` flies and records."""

    def start(self, callback: PeriodicEvaluation) -> None:
        """Once at the start of each ``learn`` (its time counts as evaluation time)."""

    def point(self, callback: PeriodicEvaluation) -> dict[str, Any]:
        """Fly the model of ``callback`` now; the JSON-able point of the curve."""


class PeriodicEvaluation(BaseCallback):
    """Ask ``probe`` for a point every ``every_steps`` env steps and at the end of training.

    :param probe: what is flown and recorded (:class:`EvaluationProbe`).
    :param every_steps: env steps (summed over the envs) between evaluations.
    :param verbose: 1: the probe may print each point.
    """

    def __init__(self, probe: EvaluationProbe, every_steps: int, verbose: int = 0):
        super().__init__(verbose)
        if int(every_steps) < 1:
            raise ValueError(f"every_steps must be >= 1, got {every_steps}")
        self.probe = probe
        self.every_steps = int(every_steps)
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

    @property
    def eval_wall_time_s(self) -> float:
        """Wall time of these evaluations (earlier sessions of a resumed run included)."""
        return self.earlier_eval_s + self._session_eval_s

    def training_wall_time_s(self) -> float:
        """Training wall time without the time of these evaluations (earlier sessions of a
        resumed run included)."""
        return (self.earlier_training_s + time.perf_counter() - self._t0
                - self._session_eval_s)

    def _timed(self, action: Callable[[], Any]) -> Any:
        t0 = time.perf_counter()
        try:
            return action()
        finally:
            self._session_eval_s += time.perf_counter() - t0

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()
        self._session_eval_s = 0.0
        self._next = (self.num_timesteps // self.every_steps + 1) * self.every_steps
        self._timed(lambda: self.probe.start(self))

    def evaluate(self) -> dict[str, Any]:
        """One point of the curve, now (appended to :attr:`history`)."""
        point = self._timed(lambda: self.probe.point(self))
        self.history.append(point)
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


class SetsCurve:
    """One controller made from the model, flown on fixed sets: the learning curve.

    A point is ``{"env_steps", "gradient_steps", "training_wall_time_s", <set>: {<metric>:
    mean, "n_terminated": exits}}`` (:data:`CURVE_METRICS`), each number also logged as
    ``curve/<set>_<metric>``.

    :param make_controller: ``model -> controller`` (raw observation in, raw action out, as
        flown); called at every evaluation so that no filter state carries over.
    :param sets: evaluation set names (or sets).
    :param task_overrides: the controller-interface task keywords of the evaluation.
    """

    def __init__(self, make_controller: Callable[[Any], Any], sets: Sequence[Any],
                 task_overrides: Mapping[str, Any] | None = None):
        self.make_controller = make_controller
        self.sets = tuple(sets)
        self.task_overrides = dict(task_overrides or {})

    def start(self, callback: PeriodicEvaluation) -> None:
        """Nothing to prepare."""

    def point(self, callback: PeriodicEvaluation) -> dict[str, Any]:
        """Fly the sets; the point (printed when the callback is verbose)."""
        from envs.evaluation import evaluate

        point: dict[str, Any] = {
            "env_steps": int(callback.num_timesteps),
            "gradient_steps": int(getattr(callback.model, "_n_updates", 0)),
            "training_wall_time_s": round(callback.training_wall_time_s(), 3),
        }
        result = evaluate(self.make_controller(callback.model), self.sets, self.task_overrides)
        for name, res in result.items():
            entry = {m: res["aggregate"][m]["mean"] for m in CURVE_METRICS}
            entry["n_terminated"] = int(res["n_terminated"])
            point[name] = entry
            for m, value in entry.items():
                if value is not None and np.isfinite(value):
                    callback.logger.record(f"curve/{name}_{m}", float(value))
        if callback.verbose:
            parts = [f"{name} ITAE {res['itae_deg_s2']:.3g} effort "
                     f"{res['control_effort_rad']:.3g} exits {res['n_terminated']}"
                     for name, res in point.items() if isinstance(res, dict)]
            print(f"[curve] {point['env_steps']:,} env steps, "
                  f"{point['training_wall_time_s']:.0f} s: " + "; ".join(parts), flush=True)
        return point
