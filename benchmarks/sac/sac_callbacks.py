"""Callbacks and the learning-curve plot of the SAC baseline.

- :class:`NominalMetricsCallback` runs after each EvalCallback evaluation: it rolls the
  current policy out on the shared ``nominal`` evaluation set and logs reward-independent
  numbers (IAE, ITAE, control effort), because the paper reward pays for sitting still
  (it pays for sitting still) and its value alone says little about tracking.
- :class:`WallClockBudget` stops training after a wall-clock budget.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback


class NominalMetricsCallback(BaseCallback):
    """Evaluate on the shared ``nominal`` set; log ``eval/nominal_*`` to TensorBoard.

    :param controller: raw-observation controller wrapping the model being trained.
    :param set_name: evaluation set to roll out.
    """

    def __init__(self, controller: Any, set_name: str = "nominal", verbose: int = 0):
        super().__init__(verbose)
        self.controller = controller
        self.set_name = set_name
        self.iae_deg_s: list[float] = []
        self.itae_deg_s2: list[float] = []
        self.control_effort_rad: list[float] = []

    def _on_step(self) -> bool:
        from benchmarks.sac.sac_scaling import EVAL_TASK_OVERRIDES
        from envs.evaluation import batch_metrics, rollout

        m = batch_metrics(rollout(self.controller, self.set_name, EVAL_TASK_OVERRIDES))
        for key, store in (
            ("iae_deg_s", self.iae_deg_s),
            ("itae_deg_s2", self.itae_deg_s2),
            ("control_effort_rad", self.control_effort_rad),
        ):
            value = float(np.mean(m[key]))
            store.append(value)
            self.logger.record(f"eval/{self.set_name}_{key}", value)
        return True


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

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def _on_step(self) -> bool:
        return time.perf_counter() - self._t0 < self.seconds


def reference_iae_deg_s(set_name: str = "nominal") -> dict[str, float]:
    """Mean IAE of the no-control (trim) baseline and the tuned PID on one set."""
    from envs.evaluation import NoControl, batch_metrics, rollout
    from envs.pid import PIDController

    out = {}
    for label, controller in (
        ("no control (trim)", NoControl()),
        ("tuned PID", PIDController.tuned()),
    ):
        out[label] = float(np.mean(batch_metrics(rollout(controller, set_name))["iae_deg_s"]))
    return out


def plot_learning_curve(
    curve: dict[str, list[float]],
    path: str | Path,
    title: str = "",
    reference_iae: dict[str, float] | None = None,
) -> Path:
    """Plot the EvalCallback reward and the nominal IAE against env steps.

    :param curve: ``timesteps``, ``eval_reward_mean``, ``eval_reward_std``,
        ``nominal_iae_deg_s`` lists (the ``learning_curve`` of the result JSON).
    :param path: PNG to write.
    :param title: figure title.
    :param reference_iae: label -> IAE, drawn as horizontal lines (e.g. no control, PID).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(curve["timesteps"], dtype=np.float64)
    fig, (ax_r, ax_e) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    if t.size:
        mean = np.asarray(curve["eval_reward_mean"])
        std = np.asarray(curve["eval_reward_std"])
        ax_r.plot(t, mean, "o-", ms=3)
        ax_r.fill_between(t, mean - std, mean + std, alpha=0.25)
        iae = np.asarray(curve["nominal_iae_deg_s"], dtype=np.float64)
        ax_e.semilogy(t[: iae.size], iae, "o-", ms=3, color="C1", label="SAC")
    for k, (label, value) in enumerate((reference_iae or {}).items()):
        ax_e.axhline(value, ls="--", lw=1, color=f"C{k + 2}", label=label)
    if reference_iae:
        ax_e.legend(loc="best", fontsize=8)
    ax_r.set_ylabel("eval episode reward\n(mean +- std, 10 episodes)")
    ax_e.set_ylabel("nominal set IAE (deg s)\n(mean over 20 ICs)")
    ax_e.set_xlabel("env steps")
    for ax in (ax_r, ax_e):
        ax.grid(True, alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
