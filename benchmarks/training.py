"""Training a registered formulation for the studies, and reading its learning curve.

:func:`train_formulation` trains ``TabularQ`` on ``ChakaPitchVecEnv`` from a named
formulation (:mod:`experiments.formulations`) with an exact episode count
(:func:`episode_plan`), recording every finished episode's return in episode order
(:class:`EpisodeReturnCallback`), optionally with a progress bar, Q-table heatmaps
(:func:`table_axes`) and the evaluation ITAE and effort beside the PID's in TensorBoard
(:class:`PoliciesBesidePID`, evaluated periodically). The result is a :class:`TrainingRun`;
:func:`greedy_controller` and :func:`faa_controller` fly it, :func:`moving_mean` and
:func:`first_positive_episode` read its returns.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from benchmarks.controllers import Controller, controller_overrides, pid_controller
from benchmarks.periodic_evaluation import PeriodicEvaluation
from benchmarks.results_io import jsonable, machine_load
from experiments.formulations import Formulation, resolve_tabularq_kwargs


def episode_plan(episodes: int, n_envs: int, episode_steps: int) -> dict[str, int]:
    """Envs and rounds that train for exactly ``episodes`` episodes.

    All envs start together and run ``episode_steps`` steps per episode, so ``n_envs`` envs
    finish ``n_envs`` episodes every round. The envs used are the largest divisor of
    ``episodes`` not above ``n_envs`` (e.g. 20,000 with 200 envs is 100 rounds), so the
    count is exact; ``n_envs_requested`` records what was asked.

    :raises ValueError: for a non-positive count.
    """
    if episodes < 1 or n_envs < 1 or episode_steps < 1:
        raise ValueError(
            f"episodes, n_envs and episode_steps must be >= 1, got {episodes}, {n_envs}, "
            f"{episode_steps}"
        )
    used = max(d for d in range(1, min(n_envs, episodes) + 1) if episodes % d == 0)
    rounds = episodes // used
    return {
        "episodes": episodes,
        "n_envs_requested": n_envs,
        "n_envs": used,
        "rounds": rounds,
        "episode_steps": episode_steps,
        "total_timesteps": episodes * episode_steps,
    }


class EpisodeReturnCallback(BaseCallback):
    """Collect every finished episode's return and length, in the order episodes end.

    Episodes that end on the same vectorised step are ordered by env index.
    """

    def __init__(self) -> None:
        super().__init__()
        self.returns: list[float] = []
        self.lengths: list[int] = []

    def _on_step(self) -> bool:
        dones = self.locals["dones"]
        if not dones.any():
            return True
        infos = self.locals["infos"]
        for i in np.flatnonzero(dones).tolist():  # only the done envs: N dicts cost N reads
            info = infos[i]
            if "episode" in info:
                self.returns.append(float(info["episode"]["r"]))
                self.lengths.append(int(info["episode"]["l"]))
        return True


class PoliciesBesidePID:
    """TabularQ's greedy and FAA policies flown on one evaluation set, beside the tuned PID:
    the probe of a :class:`~benchmarks.periodic_evaluation.PeriodicEvaluation` that
    :func:`train_formulation` logs for TensorBoard.

    Each point flies every initial condition of ``set_name``; the mean ITAE (deg s^2) and
    control effort Σ|ΔδE| (rad) go to the logger as ``eval/<set>/itae_deg_s2_greedy``,
    ``..._faa`` and ``..._pid`` (the tuned PID on the same set, flown once at the start, the
    same numbers at every step), and ``eval/<set>/control_effort_rad_*`` likewise; the point
    is ``{"env_steps", "<metric>_<policy>": mean}``. A TensorBoard run also gets a custom-
    scalars layout that draws each metric's three curves in one chart ("CUSTOM SCALARS").

    :param task_kwargs: the training task's keywords (the controller interface is taken
        from them, :func:`envs.evaluation.controller_interface`).
    :param set_name: the evaluation set (``envs.evaluation.EVALUATION_SETS``).
    """

    METRICS = ("itae_deg_s2", "control_effort_rad")

    def __init__(self, task_kwargs: Mapping[str, Any], set_name: str = "nominal") -> None:
        from envs.evaluation import controller_interface, get_evaluation_set

        self.eval_set = get_evaluation_set(set_name)  # ValueError lists the valid names
        self.overrides = controller_interface(task_kwargs)
        self._pid: dict[str, float] = {}

    def _means(self, controller: Any, overrides: Mapping[str, Any] | None = None
               ) -> dict[str, float]:
        from envs.evaluation import batch_metrics, rollout

        overrides = self.overrides if overrides is None else overrides
        m = batch_metrics(rollout(controller, self.eval_set, overrides))
        return {k: float(np.mean(m[k])) for k in self.METRICS}

    def start(self, callback: PeriodicEvaluation) -> None:
        """Fly the PID once and add the TensorBoard layout."""
        pid = pid_controller().for_phase(self.eval_set.task_kwargs.get("phase", "cruise"))
        self._pid = self._means(pid, {})
        self._add_layout(callback)

    def _add_layout(self, callback: PeriodicEvaluation) -> None:
        """One chart per metric with the greedy, FAA and PID curves, on TensorBoard outputs."""
        from stable_baselines3.common.logger import TensorBoardOutputFormat

        name = self.eval_set.name
        layout = {f"eval {name} vs PID": {
            metric: ["Multiline", [f"eval/{name}/{metric}_{p}" for p in ("greedy", "faa", "pid")]]
            for metric in self.METRICS}}
        for fmt in callback.logger.output_formats:
            if isinstance(fmt, TensorBoardOutputFormat):
                fmt.writer.add_custom_scalars(layout)

    def point(self, callback: PeriodicEvaluation) -> dict[str, float]:
        """Fly the set now, log and return ``{"env_steps", "<metric>_<policy>": mean}``."""
        model = callback.model
        row = {"env_steps": float(callback.num_timesteps)}
        for label, controller in (("greedy", model), ("faa", model.faa_policy())):
            row.update({f"{k}_{label}": v for k, v in self._means(controller).items()})
        row.update({f"{k}_pid": v for k, v in self._pid.items()})
        for key, value in row.items():
            if key != "env_steps":
                callback.logger.record(f"eval/{self.eval_set.name}/{key}", value)
        callback.logger.dump(step=callback.num_timesteps)
        return row


def table_axes(task_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``TableHeatmapCallback`` keywords for the pitch task: what each observation, the
    action and the value are, in degrees (the env works in radians).

    :param task_kwargs: the training task's keywords (``envs.make_task_config``)
    """
    import envs
    from sb3_tabq.callbacks import TableAxis

    cfg = envs.make_task_config(**task_kwargs)
    deg = 180.0 / math.pi
    axes = {"error": TableAxis("θ − θ_des", "deg", deg), "q": TableAxis("q", "deg/s", deg),
            "error_integral": TableAxis("∫(θ − θ_des) dt", "deg s", deg),
            "previous_action": TableAxis("previous δE", "deg", deg)}
    obs = [axes[f] for f in cfg.observed_fields]
    action = {"trim_offset": "δE − δE_trim", "incremental": "δE step"}.get(cfg.action_mode, "δE")
    return {"obs_axes": obs, "action_axis": TableAxis(action, "deg", deg),
            "value_axis": TableAxis("max_a Q", "discounted return")}


@dataclass
class TrainingRun:
    """A trained model and what it took."""

    name: str
    model: Any
    task_kwargs: dict[str, Any]
    tabularq_kwargs: dict[str, Any]
    plan: dict[str, int]
    seed: int
    wall_time_s: float
    env_steps: int
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    load_before: dict[str, Any] = field(default_factory=dict)
    evaluation_history: list[dict[str, float]] = field(default_factory=list)
    evaluation_wall_time_s: float = 0.0
    flight: dict[str, Any] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        """JSON-able summary (no model, no per-episode arrays)."""
        r = self.episode_returns
        extra = {} if not self.evaluation_history else {
            "evaluation_wall_time_s": round(self.evaluation_wall_time_s, 3),
            "evaluation_history": self.evaluation_history,
        }
        return {
            "formulation": self.name,
            "task_kwargs": self.task_kwargs,
            "tabularq_kwargs": self.tabularq_kwargs,
            "flight": self.flight,
            **self.plan,
            "seed": self.seed,
            "wall_time_s": round(self.wall_time_s, 3),
            "env_steps": self.env_steps,
            "env_steps_per_s": round(self.env_steps / max(self.wall_time_s, 1e-9)),
            "episodes_finished": int(r.size),
            "episodes_terminated_early": int(
                np.sum(self.episode_lengths < self.plan["episode_steps"])
            ),
            "load_before": self.load_before,
            "load_after": machine_load(),
            **extra,
        }


def train_formulation(
    name: str,
    formulation: Formulation,
    episodes: int | None = None,
    n_envs: int = 200,
    seed: int = 0,
    task_overrides: Mapping[str, Any] | None = None,
    tensorboard_log: str | Path | None = None,
    verbose: int = 0,
    progress_bar: bool = False,
    n_evals: int = 0,
    heatmaps: bool = False,
) -> TrainingRun:
    """Train ``TabularQ`` on ``ChakaPitchVecEnv`` for an exact number of episodes.

    The wall time recorded is the training's: the time of the evaluations during training
    (``n_evals``) is recorded apart.

    :param name: formulation name (TensorBoard run name, records).
    :param formulation: ``(task_kwargs, tabularq_kwargs, episodes)``.
    :param episodes: training episodes (``None``: the formulation's budget).
    :param n_envs: envs requested (see :func:`episode_plan`).
    :param seed: seed of the env (env i gets ``seed + i``) and of the exploration RNG.
    :param task_overrides: task keywords over the formulation's (e.g. ``phase``).
    :param tensorboard_log: TensorBoard folder (``None``: no TensorBoard).
    :param verbose: TabularQ verbosity.
    :param progress_bar: show SB3's progress bar.
    :param n_evals: evaluations during training logged beside the PID's
        (:class:`PoliciesBesidePID`, on the ``nominal`` set, ``takeoff`` for take-off
        training); 0: none.
    :param heatmaps: log the greedy-policy and value tables as TensorBoard images, as often
        as the evaluations (or 10 times when there are none).
    """
    import envs
    from sb3_tabq import TabularQ
    from sb3_tabq.callbacks import RunConfigCallback, TableHeatmapCallback

    task_kwargs = {**formulation.task_kwargs, **(task_overrides or {})}
    tabq_kwargs = dict(formulation.tabularq_kwargs)
    episodes = int(formulation.episodes if episodes is None else episodes)
    steps = envs.make_task_config(**task_kwargs).episode_steps
    plan = episode_plan(episodes, n_envs, steps)
    load = machine_load()
    t0 = time.perf_counter()
    env = envs.ChakaPitchVecEnv(plan["n_envs"], seed=seed, **task_kwargs)
    model = TabularQ(
        env=env,
        seed=seed,
        verbose=verbose,
        tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
        **resolve_tabularq_kwargs(tabq_kwargs),
    )
    callback = EpisodeReturnCallback()
    callbacks: list[BaseCallback] = [callback]
    every = max(plan["n_envs"], plan["total_timesteps"] // (n_evals if n_evals > 0 else 10))
    evaluation = beside_pid = None
    if n_evals > 0:
        set_name = "takeoff" if task_kwargs.get("phase") == "takeoff" else "nominal"
        beside_pid = PoliciesBesidePID(task_kwargs, set_name)
        evaluation = PeriodicEvaluation(beside_pid, every)
        callbacks.append(evaluation)
    if heatmaps:
        callbacks.append(TableHeatmapCallback(log_freq=every, **table_axes(task_kwargs)))
    if tensorboard_log is not None:
        metrics = ("rollout/ep_rew_mean",) if beside_pid is None else tuple(
            f"eval/{beside_pid.eval_set.name}/{m}_{p}"
            for m in PoliciesBesidePID.METRICS for p in ("faa", "greedy"))
        callbacks.append(RunConfigCallback(jsonable({
            "formulation": name, "seed": seed, "task": task_kwargs, "tabularq": tabq_kwargs,
            "flight": dict(formulation.flight), **plan}), metrics))
    model.learn(
        plan["total_timesteps"], callback=callbacks, log_interval=plan["n_envs"],
        tb_log_name=name, progress_bar=progress_bar,
    )
    eval_wall = 0.0 if evaluation is None else evaluation.eval_wall_time_s
    wall = time.perf_counter() - t0 - eval_wall
    return TrainingRun(
        name=name,
        model=model,
        task_kwargs=task_kwargs,
        tabularq_kwargs=tabq_kwargs,
        plan=plan,
        seed=seed,
        wall_time_s=wall,
        env_steps=int(model.num_timesteps),
        episode_returns=np.asarray(callback.returns),
        episode_lengths=np.asarray(callback.lengths, dtype=np.int64),
        load_before=load,
        evaluation_history=[] if evaluation is None else evaluation.history,
        evaluation_wall_time_s=eval_wall,
        flight=dict(formulation.flight),
    )


def moving_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` values; entry k covers values ``k - window + 1 .. k``
    (``len(values) - window + 1`` entries; empty when there are fewer values)."""
    values = np.asarray(values, dtype=np.float64)
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if values.size < window:
        return np.empty(0)
    c = np.cumsum(np.r_[0.0, values])
    return (c[window:] - c[:-window]) / window


def first_positive_episode(returns: np.ndarray, window: int = 100) -> int | None:
    """First episode (1-based) at which the mean return of the last ``window`` episodes
    (that episode included) is above 0; ``None`` if it never is."""
    m = moving_mean(returns, window)
    hits = np.flatnonzero(m > 0.0)
    return None if hits.size == 0 else int(hits[0]) + window


def greedy_controller(label: str, run: TrainingRun) -> Controller:
    """The greedy table policy of a trained model."""
    return Controller(label, run.model, controller_overrides(run.task_kwargs))


def faa_controller(label: str, run: TrainingRun) -> Controller:
    """The fuzzy-action-assignment policy on a trained model's table (Eqs. 15-16), with the
    model's own FAA settings (the formulation's ``faa``, an ``FAAConfig``), flown with the
    formulation's flight-time settings (:func:`envs.flight_policy.flown_with`)."""
    from envs.flight_policy import flown_with

    return Controller(label, flown_with(run.model.faa_policy(), run.flight),
                      controller_overrides(run.task_kwargs))
