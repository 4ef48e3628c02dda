"""Continuous-action baseline: Stable-Baselines3 SAC on the task the tabular controller learns.

SAC trains on a registered formulation (``--formulation``, default
:data:`experiments.formulations.DEFAULT_FORMULATION`): its task keywords are read from the
registry, never copied, so SAC gets every lever the tabular default gets (decision step,
trim-offset actions, reward, start range, training turbulence, elevator servo), and it is
flown as the tabular FAA policy is (every evaluation set at 100 Hz, through the
formulation's flight-time settings, e.g. the output low-pass). ``--formulation paper_mdp``
trains on the paper's raw task (100 Hz, absolute elevator, theta0 in [0, 2] deg, the
paper's reward). One seed per process; every set of the shared evaluation
(:func:`envs.evaluation.evaluate`) is flown at the end::

    python benchmarks/sac/sac_baseline.py --seed 0 [--timesteps 300000] [--device auto]
        [--backend auto|sb3|sbx] [--checkpoint-every 50000] [--resume]
    python benchmarks/sac/sac_report.py              # the seeds together, curves, tables

``--backend`` picks the SAC implementation (:mod:`benchmarks.sac.sac_backends`):
Stable-Baselines3's (``sb3``, the reference) or SBX's JAX one (``sbx``, ``pip install -e
".[sbx]"``); ``auto`` is ``sbx`` where installed. Both train through this module's code
(same env, scaling, hyper-parameters, callbacks, evaluation). A long run writes a
checkpoint every ``--checkpoint-every`` env steps (:mod:`benchmarks.sac.sac_checkpoint`);
the same command with ``--resume`` goes on from the latest one after a crash.

writes ``benchmarks/results/sac_<formulation>_seed<k>.json`` (training record, learning
curve, evaluation) and the model ``benchmarks/results/models/sac_<formulation>_seed<k>.zip``
(not in git) with its scaling and formulation beside it (``.scaling.json``).

Hyper-parameters start from rl-zoo3's SAC entry for ``LunarLanderContinuous`` (batch 256,
learning rate 7.3e-4 decayed linearly to 0, ``ent_coef="auto"``, tau 0.01, buffer 1e6,
``train_freq=1``, ``gradient_steps=1``, 10,000 learning starts, [400, 300], gamma 0.99);
what is changed, and why, is in :class:`SACConfig` and on the docs' SAC page.

Scaling: the model sees ``obs / obs_scales`` (fixed physical scales per observed field,
:data:`benchmarks.sac.sac_scaling.FIELD_SCALES`; deterministic, unlike ``VecNormalize``,
so training and evaluation see the same numbers) and acts in [-1, 1], mapped linearly onto
the task's action range (``--action-limit``, +-0.1 rad of trim offset by default).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.results_io import RESULTS_DIR, jsonable, machine_load, repo_relative, write_json
from benchmarks.sac.sac_backends import (
    DEVICES,
    check_backend_options,
    device_record,
    load_model,
    make_model,
    resolve_backend,
    resolve_device,
    use_device,
)
from benchmarks.sac.sac_checkpoint import (
    CheckpointCallback,
    config_mismatch,
    latest_checkpoint,
    save_checkpoint,
)
from benchmarks.sac.sac_scaling import (
    DEFAULT_REWARD_SCALES,
    EVAL_TASK_OVERRIDES,
    PitchScaling,
    SACController,
    ScaledVecEnv,
    scaling_for_task,
)
from envs.flight_policy import flown_with
from experiments.formulations import DEFAULT_FORMULATION, get_formulation
from sb3_tabq.persistence import atomic_open

MODELS_DIR = RESULTS_DIR / "models"
TB_DIR = RESULTS_DIR / "tb"
#: the model the reproduction flies beside its controllers, when it exists
DEFAULT_MODEL_PATH = MODELS_DIR / f"sac_{DEFAULT_FORMULATION}_seed0.zip"
DEFAULT_TIMESTEPS = 300_000
#: env steps between checkpoints of a command-line run
DEFAULT_CHECKPOINT_EVERY = 50_000
#: sets on the learning curve: the nominal step, and turbulence + sensor noise
CURVE_SETS = ("nominal", "turbulence_noise")
#: SAC's action half-width for trim-offset actions (rad), unless told otherwise
TRIM_OFFSET_LIMIT_RAD = 0.1
LR_SCHEDULES = ("linear", "constant")

__all__ = [
    "DEFAULT_MODEL_PATH",
    "PitchScaling",
    "SACConfig",
    "SACController",
    "load_sac",
    "load_sac_controller",
    "result_path",
    "run",
    "train_sac",
]


@dataclass
class SACConfig:
    """Everything one training run depends on (checked at construction).

    Starting point: rl-zoo3 ``LunarLanderContinuous`` SAC. Changed:

    - ``gamma``: from the horizon, ``1 - dt_s / horizon_s`` (2 s, the time the pitch
      response takes): 0.95 at the 10 Hz decisions of the tracking formulations, 0.995 on
      the paper's 100 Hz task; zoo's 0.99 looks 10 s ahead at 10 Hz, 1 s at 100 Hz.
    - ``net_arch`` [64, 64] (zoo [400, 300]): a 2-entry observation and a smooth control
      law; a gradient step on one CPU thread costs several times less.
    - none for the replay ratio: one aircraft (``n_envs`` 1) and one gradient step per env
      step, as zoo. (4 aircraft with one gradient step per vectorised step, a quarter of the
      gradient steps, stalled at a nominal ITAE of 2.4-3.0 deg s^2 after 150,000 env steps;
      ``n_envs`` and ``gradient_steps`` set the ratio.)
    - no gSDE (zoo uses it only for some envs): each action is held for 0.1 s at 10 Hz, so
      white exploration noise does not average out as it does at 100 Hz.
    - ``action_limit_rad`` 0.1 rad for trim-offset actions (the task's default is 0.25 rad):
      tanh squashing spends much of the exploration near the limits otherwise.
    - fixed observation scaling (not ``VecNormalize``).

    :param formulation: registered formulation whose task keywords SAC trains on.
    :param task_overrides: task keywords on top of the formulation's (e.g.
        ``{"observe_error_integral": True}``: a lever beyond the formulation's; empty: none).
    :param action_limit_rad: half-width of the action range (rad); ``None``: the
        formulation's when it sets one, else :data:`TRIM_OFFSET_LIMIT_RAD` for trim-offset
        actions and the task's default (0.25 rad absolute) otherwise.
    :param timesteps: env-step budget (summed over the envs).
    :param minutes: wall-clock budget of this process (a resumed run counts afresh);
        training stops at whichever comes first.
    :param n_envs: aircraft per vectorised step (``ChakaPitchVecEnv``).
    :param seed: seed of the training envs and of SAC.
    :param backend: ``sb3`` (Stable-Baselines3's SAC, the reference), ``sbx`` (SBX's JAX
        SAC) or ``auto`` (``sbx`` where installed, else ``sb3``); resolved at construction.
    :param device: ``auto`` (the backend's GPU when it sees one), ``cpu``, ``cuda`` or
        ``cuda:N``.
    :param torch_threads: torch CPU threads for SB3 and XLA's CPU threads for SBX
        (:func:`~benchmarks.sac.sac_backends.configure_jax_cpu`; SBX uses torch only for
        its replay buffer).
    :param net_arch: hidden layers of the actor and of each critic.
    :param learning_rate: Adam step size at the start.
    :param lr_schedule: ``linear`` (to 0 at the end of the budget, rl-zoo3's ``lin_``) or
        ``constant``.
    :param buffer_size: replay buffer length (transitions).
    :param learning_starts: env steps of random actions before training.
    :param batch_size: minibatch size.
    :param horizon_s: look-ahead that sets ``gamma`` when ``gamma`` is ``None``.
    :param gamma: discount; ``None``: ``1 - dt_s / horizon_s``.
    :param tau: target-network soft-update rate.
    :param train_freq: vectorised steps between training phases.
    :param gradient_steps: gradient steps per training phase.
    :param use_sde: generalised state-dependent exploration.
    :param ent_coef: entropy coefficient (``"auto"`` or a number as text).
    :param reward_scale: factor on the training reward; ``None``: 1e-3 for the paper
        rewards (per-step values up to 1,800), 1 otherwise.
    :param obs_scales: one physical scale per observed field; ``None``: the defaults.
    :param eval_every_steps: env steps between learning-curve evaluations.
    :param curve_sets: evaluation sets on the learning curve.
    """

    formulation: str = DEFAULT_FORMULATION
    task_overrides: dict[str, Any] = field(default_factory=dict)
    action_limit_rad: float | None = None
    timesteps: int = DEFAULT_TIMESTEPS
    minutes: float | None = None
    n_envs: int = 1
    seed: int = 0
    backend: str = "auto"
    device: str = "auto"
    torch_threads: int = 1
    net_arch: tuple[int, ...] = (64, 64)
    learning_rate: float = 7.3e-4
    lr_schedule: str = "linear"
    buffer_size: int = 1_000_000
    learning_starts: int = 10_000
    batch_size: int = 256
    horizon_s: float = 2.0
    gamma: float | None = None
    tau: float = 0.01
    train_freq: int = 1
    gradient_steps: int = 1
    use_sde: bool = False
    ent_coef: str = "auto"
    reward_scale: float | None = None
    obs_scales: tuple[float, ...] | None = None
    eval_every_steps: int = 10_000
    curve_sets: tuple[str, ...] = CURVE_SETS

    def __post_init__(self) -> None:
        from envs.evaluation import get_evaluation_set
        from envs.task import make_task_config

        get_formulation(self.formulation)  # ValueError names the registered ones
        self.backend = resolve_backend(self.backend)
        check_backend_options(self.backend, bool(self.use_sde))
        if not isinstance(self.task_overrides, dict):
            raise ValueError(f"task_overrides must be a dict, got {self.task_overrides!r}")
        self.task_overrides = dict(self.task_overrides)
        for name in ("timesteps", "n_envs", "batch_size", "buffer_size", "train_freq",
                     "gradient_steps", "eval_every_steps", "torch_threads"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if isinstance(self.learning_starts, bool) or self.learning_starts < 0:
            raise ValueError(f"learning_starts must be >= 0, got {self.learning_starts!r}")
        self.net_arch = tuple(self.net_arch)
        if not self.net_arch or any(int(n) != n or n < 1 for n in self.net_arch):
            raise ValueError(f"net_arch must be positive layer widths, got {self.net_arch}")
        self._positive("learning_rate", self.learning_rate)
        self._positive("horizon_s", self.horizon_s)
        if self.minutes is not None:
            self._positive("minutes", self.minutes)
        if not (math.isfinite(self.tau) and 0.0 < self.tau <= 1.0):
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if not (self.device in DEVICES or str(self.device).startswith("cuda:")):
            raise ValueError(f"device must be one of {DEVICES} or cuda:N, got {self.device!r}")
        if self.ent_coef != "auto":
            try:
                self._positive("ent_coef", float(self.ent_coef))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"ent_coef must be 'auto' or a number > 0, got "
                                 f"{self.ent_coef!r}") from exc
        task = make_task_config(**self.task_kwargs())  # ValueError names a bad task option
        if self.gamma is None:
            self.gamma = 1.0 - task.dt_s / self.horizon_s
        if not (math.isfinite(self.gamma) and 0.0 < self.gamma < 1.0):
            raise ValueError(f"gamma must be in (0, 1), got {self.gamma} (horizon_s "
                             f"{self.horizon_s} at dt_s {task.dt_s})")
        if self.reward_scale is None:
            reward = task.reward if isinstance(task.reward, str) else ""
            self.reward_scale = DEFAULT_REWARD_SCALES.get(reward, 1.0)
        self._positive("reward_scale", self.reward_scale)
        self.curve_sets = tuple(self.curve_sets)
        for name in self.curve_sets:
            get_evaluation_set(name)
        scaling_for_task(task, None if self.obs_scales is None else tuple(self.obs_scales))

    @staticmethod
    def _positive(name: str, value: float) -> None:
        if isinstance(value, bool) or not (math.isfinite(float(value)) and value > 0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")

    def task_kwargs(self) -> dict[str, Any]:
        """The training task: the formulation's keywords, and SAC's action range."""
        kwargs = {**get_formulation(self.formulation).task_kwargs, **self.task_overrides}
        if self.action_limit_rad is not None:
            kwargs["action_limit_rad"] = float(self.action_limit_rad)
        elif (kwargs.get("action_limit_rad") is None
              and kwargs.get("action_mode") == "trim_offset"):
            kwargs["action_limit_rad"] = TRIM_OFFSET_LIMIT_RAD
        return kwargs

    def flight(self) -> dict[str, Any]:
        """The formulation's flight-time settings (``HeldFilteredPolicy`` keywords)."""
        return dict(get_formulation(self.formulation).flight)

    def task_config(self) -> Any:
        from envs.task import make_task_config

        return make_task_config(**self.task_kwargs())

    def scaling(self) -> PitchScaling:
        return scaling_for_task(self.task_config(),
                                None if self.obs_scales is None else tuple(self.obs_scales))

    def to_dict(self) -> dict[str, Any]:
        return jsonable(asdict(self))


def result_path(formulation: str, seed: int, results_dir: Path = RESULTS_DIR) -> Path:
    """``<results>/sac_<formulation>_seed<k>.json``."""
    return Path(results_dir) / f"sac_{formulation}_seed{seed}.json"


def model_path(formulation: str, seed: int, models_dir: Path = MODELS_DIR) -> Path:
    """``<models>/sac_<formulation>_seed<k>.zip``."""
    return Path(models_dir) / f"sac_{formulation}_seed{seed}.zip"


def make_training_env(cfg: SACConfig, scaling: PitchScaling, seed: int, n_envs: int) -> Any:
    """``ChakaPitchVecEnv`` on the formulation's task, under ``VecMonitor`` (raw episode
    returns) and the scaling."""
    from stable_baselines3.common.vec_env import VecMonitor

    from envs import ChakaPitchVecEnv

    raw = ChakaPitchVecEnv(n_envs, seed=seed, **cfg.task_kwargs())
    return ScaledVecEnv(VecMonitor(raw), scaling, reward_scale=float(cfg.reward_scale))


def checkpoint_path(model_file: Path) -> Path:
    """A run's checkpoint folder: ``<models>/checkpoints/<model stem>/``."""
    return Path(model_file).parent / "checkpoints" / Path(model_file).stem


def train_sac(
    cfg: SACConfig,
    model_file: Path | None = None,
    tensorboard: bool = True,
    verbose: int = 0,
    progress: bool = False,
    checkpoint_dir: Path | None = None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    extra_callbacks: tuple[Any, ...] = (),
) -> tuple[Any, dict[str, Any]]:
    """Train SAC (either backend); save the model and its side file; return the model and a
    training record.

    :param cfg: the run configuration.
    :param model_file: where the final model goes (``.zip``; ``None``: not saved).
    :param tensorboard: log to ``benchmarks/results/tb``.
    :param verbose: SB3 verbosity.
    :param progress: print a line per learning-curve point.
    :param checkpoint_dir: the run's checkpoint folder (``None``: no checkpoints).
    :param checkpoint_every: env steps between checkpoints (``None``: only the last one,
        at the end of training, when ``checkpoint_dir`` is given).
    :param resume: go on from the latest checkpoint in ``checkpoint_dir`` when there is
        one (made with the same configuration), else start afresh.
    :param extra_callbacks: more SB3 callbacks, after the run's own.
    :return: ``(model, record)``: env and gradient steps, the training wall time (without
        the learning-curve evaluations, whose time is recorded apart; earlier sessions of a
        resumed run included), the device and the learning curve.
    :raises ValueError: when the checkpoint to resume was made with another configuration.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from benchmarks.periodic_evaluation import PeriodicEvaluation, SetsCurve
    from benchmarks.sac.sac_callbacks import WallClockBudget
    from envs.evaluation import controller_interface

    torch.set_num_threads(int(cfg.torch_threads))
    device = use_device(cfg.device, cfg.backend, cfg.torch_threads)
    scaling = cfg.scaling()
    flight = cfg.flight()
    curve = PeriodicEvaluation(
        SetsCurve(lambda m: flown_with(SACController(m, scaling), flight), cfg.curve_sets,
                  controller_interface(cfg.task_kwargs())),
        cfg.eval_every_steps, verbose=int(progress))
    start = latest_checkpoint(checkpoint_dir) if resume and checkpoint_dir else None
    tb = str(TB_DIR) if tensorboard else None
    if start is None:
        model = make_model(cfg, make_training_env(cfg, scaling, cfg.seed, cfg.n_envs), device,
                           tensorboard_log=tb, verbose=verbose)
        resumed_at: list[int] = []
    else:
        model, resumed_at = _resume(cfg, scaling, device, *start, curve)
        model.tensorboard_log, model.verbose = tb, verbose
    load_before = machine_load()
    budget = WallClockBudget(cfg.minutes * 60.0) if cfg.minutes is not None else None

    def state() -> dict[str, Any]:
        return {"config": cfg.to_dict(), "learning_curve": curve.history,
                "training_wall_time_s": curve.training_wall_time_s(),
                "learning_curve_eval_wall_time_s": curve.eval_wall_time_s,
                "resumed_at_env_steps": resumed_at}

    callbacks: list[Any] = [curve]  # the curve first: a checkpoint holds its latest point
    if checkpoint_dir is not None and checkpoint_every:
        callbacks.append(CheckpointCallback(checkpoint_dir, checkpoint_every, state))
    callbacks += [*([budget] if budget is not None else []), *extra_callbacks]
    remaining = int(cfg.timesteps) - int(model.num_timesteps)
    if remaining > 0:
        # reset_num_timesteps=False: the schedule's progress is num_timesteps / cfg.timesteps
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks),
                    tb_log_name=f"sac_{cfg.formulation}_seed{cfg.seed}",
                    reset_num_timesteps=start is None, progress_bar=False)
        if checkpoint_dir is not None:  # the last one: a crash in the evaluation costs none
            save_checkpoint(checkpoint_dir, model, state())
    wall_s = curve.training_wall_time_s() if remaining > 0 else curve.earlier_training_s
    if model_file is not None:
        save_sac(model, cfg, scaling, Path(model_file))
    record = {
        "env_steps": int(model.num_timesteps),
        "gradient_steps": int(model._n_updates),
        "wall_time_s": round(wall_s, 3),
        "learning_curve_eval_wall_time_s": round(curve.eval_wall_time_s, 3),
        "total_wall_time_s": round(wall_s + curve.eval_wall_time_s, 3),
        "env_steps_per_s": round(model.num_timesteps / wall_s, 1),
        "gradient_steps_per_s": round(model._n_updates / wall_s, 1),
        "episodes": int(model.num_timesteps // cfg.task_config().episode_steps),
        "stopped_by_wall_clock": bool(budget is not None and budget.stopped),
        "resumed_at_env_steps": resumed_at,
        **device_record(model, cfg.backend),
        "load_before": load_before,
        "load_after": machine_load(),
        "learning_curve": curve.history,
    }
    return model, record


def _resume(cfg: SACConfig, scaling: PitchScaling, device: str, folder: Path,
            state: dict[str, Any], curve: Any) -> tuple[Any, list[int]]:
    """The model of a checkpoint on fresh training envs, its replay buffer and curve."""
    mismatch = config_mismatch(state["config"], cfg.to_dict())
    if mismatch:
        diffs = ", ".join(f"{k}: {state['config'].get(k)!r} there, {cfg.to_dict().get(k)!r} "
                          f"here" for k in mismatch)
        raise ValueError(f"checkpoint {folder} was made with another configuration ({diffs}); "
                         "resume with the same options, or start afresh without --resume")
    steps = int(state["env_steps"])
    # fresh episodes, seeded from the seed and the step reached, not a replay of the first
    env = make_training_env(cfg, scaling, cfg.seed + steps, cfg.n_envs)
    model = load_model(folder / "model.zip", cfg.backend, env, device)
    model.load_replay_buffer(str(folder / "replay_buffer.pkl"))
    model.set_random_seed(cfg.seed + steps)
    model._last_obs = None  # learn() resets the new envs
    curve.resume(state["learning_curve"], state["training_wall_time_s"],
                 state["learning_curve_eval_wall_time_s"])
    print(f"resumed from {folder} at {steps:,} env steps", flush=True)
    return model, [*state.get("resumed_at_env_steps", []), steps]


def save_sac(model: Any, cfg: SACConfig, scaling: PitchScaling, model_file: Path) -> Path:
    """Save the model and, beside it (``<stem>.scaling.json``), its scaling, formulation,
    task keywords and flight-time settings; both writes are atomic."""
    model_file = Path(model_file)
    with atomic_open(model_file) as fh:
        model.save(fh)
    write_json(_side_file(model_file), {
        "scaling": scaling.to_dict(), "formulation": cfg.formulation,
        "task_kwargs": cfg.task_kwargs(), "flight": cfg.flight(), "config": cfg.to_dict()})
    return model_file


def _side_file(model_file: Path) -> Path:
    return Path(model_file).with_suffix(".scaling.json")


def load_sac(path: str | Path | None = None) -> tuple[Any, dict[str, Any], dict[str, Any]] | None:
    """A saved SAC policy as it is flown, with the task keywords to evaluate it with.

    :param path: the model ``.zip``; ``None``: :data:`DEFAULT_MODEL_PATH`.
    :return: ``(controller, task_overrides, record)``, or ``None`` if there is no model.
        ``record`` is the side file (formulation, task keywords, flight settings); a model
        of the earlier paper-task runs (no formulation recorded) flies with absolute actions.
    """
    from envs.evaluation import controller_interface

    zip_path = Path(path) if path is not None else DEFAULT_MODEL_PATH
    if not zip_path.exists():
        return None
    side = _side_file(zip_path)
    record = json.loads(side.read_text()) if side.exists() else {}
    controller = load_sac_controller(zip_path)
    if "task_kwargs" not in record:
        return controller, dict(EVAL_TASK_OVERRIDES), record
    flight = record.get("flight") or {}
    return (flown_with(controller, flight), controller_interface(record["task_kwargs"]),
            record)


def load_sac_controller(path: str | Path | None = None) -> SACController | None:
    """The saved SAC policy as a raw-observation controller (no flight-time settings), or
    ``None`` if not trained yet.

    :param path: the model ``.zip``; ``None`` = :data:`DEFAULT_MODEL_PATH`.
    """
    zip_path = Path(path) if path is not None else DEFAULT_MODEL_PATH
    if not zip_path.exists():
        return None
    import torch

    torch.set_num_threads(1)
    side = _side_file(zip_path)
    record = json.loads(side.read_text()) if side.exists() else {}
    scaling = PitchScaling.from_dict(record["scaling"]) if record else PitchScaling()
    backend = record.get("config", {}).get("backend", "sb3")  # earlier runs: SB3's SAC
    return SACController(load_model(zip_path, backend), scaling)


def evaluate_sac(model: Any, cfg: SACConfig, sets: tuple[Any, ...] | None = None) -> dict:
    """The shared evaluation of the trained policy, flown as the formulation flies.

    :param model: the trained SAC.
    :param cfg: its configuration.
    :param sets: evaluation sets (names or sets); ``None``: every set.
    """
    from envs.evaluation import EVALUATION_SETS, controller_interface, evaluate

    controller = flown_with(SACController(model, cfg.scaling()), cfg.flight())
    return evaluate(controller, tuple(sets or EVALUATION_SETS),
                    controller_interface(cfg.task_kwargs()))


def run(
    cfg: SACConfig,
    out_json: Path | None = None,
    model_file: Path | None = None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    sets: tuple[Any, ...] | None = None,
    tensorboard: bool = True,
    verbose: int = 0,
    command: str | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Train one seed, save it, evaluate it on every set and write its result JSON.

    :param cfg: the run configuration.
    :param out_json: the result JSON (``None``: :func:`result_path`).
    :param model_file: the model ``.zip`` (``None``: :func:`model_path`).
    :param checkpoint_every: env steps between checkpoints, in
        :func:`checkpoint_path` of the model (``None``: no checkpoints).
    :param resume: go on from the latest checkpoint when there is one.
    :param sets: evaluation sets (``None``: all).
    :param tensorboard: log to ``benchmarks/results/tb``.
    :param verbose: SB3 verbosity.
    :param command: the command line recorded in the JSON.
    :param progress: print a line per learning-curve point.
    :return: the result written.
    """
    from envs.evaluation import controller_interface

    out_json = Path(out_json) if out_json is not None else result_path(cfg.formulation, cfg.seed)
    model_file = (Path(model_file) if model_file is not None
                  else model_path(cfg.formulation, cfg.seed))
    checkpoints = checkpoint_path(model_file) if checkpoint_every or resume else None
    model, record = train_sac(cfg, model_file, tensorboard=tensorboard, verbose=verbose,
                              progress=progress, checkpoint_dir=checkpoints,
                              checkpoint_every=checkpoint_every, resume=resume)
    t0 = time.perf_counter()
    evaluation = evaluate_sac(model, cfg, sets)
    form = get_formulation(cfg.formulation)
    result = {
        "name": "SAC",
        "algorithm": (f"SAC (sbx {record['sbx']}, JAX {record['jax']})"
                      if cfg.backend == "sbx"
                      else f"SAC (stable-baselines3 {record['stable_baselines3']})"),
        "backend": cfg.backend,
        "formulation": cfg.formulation,
        "formulation_label": form.label or cfg.formulation,
        "seed": cfg.seed,
        "reward": cfg.task_config().reward,
        "task_kwargs": cfg.task_kwargs(),
        "flight": cfg.flight(),
        "evaluation_task_overrides": controller_interface(cfg.task_kwargs()),
        "flown_at_dt_s": 0.01,
        "config": cfg.to_dict(),
        "hyperparameters_from": "rl-zoo3 hyperparams/sac.yml, LunarLanderContinuous "
                                "(changes: see SACConfig and the docs' SAC page)",
        "scaling": cfg.scaling().to_dict(),
        "model_path": repo_relative(model_file),
        "command": command,
        "training": record,
        "evaluation_wall_time_s": round(time.perf_counter() - t0, 3),
        "evaluation": evaluation,
    }
    write_json(out_json, result)
    return result


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, SACConfig]:
    """The command line and the configuration it makes; bad values stop here (exit 2)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--formulation", default=DEFAULT_FORMULATION,
                   help=f"registered formulation to train on (default {DEFAULT_FORMULATION}; "
                        "paper_mdp: the paper's raw task)")
    p.add_argument("--task", default="{}",
                   help="JSON task keywords on top of the formulation's, e.g. "
                        "'{\"observe_error_integral\": true}' (record it with --out)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--timesteps", type=int, default=DEFAULT_TIMESTEPS)
    p.add_argument("--minutes", type=float, default=0.0, help="wall-clock cap (0 = none)")
    p.add_argument("--backend", default="auto", help="sb3 (Stable-Baselines3's SAC), sbx "
                   "(SBX's JAX SAC, pip install -e '.[sbx]') or auto (sbx where installed)")
    p.add_argument("--device", default="auto", help="auto (the backend's GPU when present), "
                   "cpu, cuda[:N]")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--n-envs", type=int, default=1)
    p.add_argument("--action-limit", type=float, default=None,
                   help=f"action half-width (rad); default {TRIM_OFFSET_LIMIT_RAD} for "
                        "trim-offset actions, the formulation's otherwise")
    p.add_argument("--gamma", type=float, default=None,
                   help="discount (default 1 - dt / horizon)")
    p.add_argument("--horizon-s", type=float, default=2.0)
    p.add_argument("--net-arch", type=int, nargs="+", default=[64, 64])
    p.add_argument("--learning-rate", type=float, default=7.3e-4)
    p.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="linear")
    p.add_argument("--learning-starts", type=int, default=10_000)
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--train-freq", type=int, default=1)
    p.add_argument("--gradient-steps", type=int, default=1)
    p.add_argument("--use-sde", action="store_true")
    p.add_argument("--eval-every", type=int, default=10_000, help="env steps between "
                   "learning-curve points")
    p.add_argument("--out", type=Path, default=None,
                   help="result JSON (default results/sac_<formulation>_seed<k>.json)")
    p.add_argument("--model", type=Path, default=None,
                   help="model zip (default results/models/sac_<formulation>_seed<k>.zip)")
    p.add_argument("--checkpoint-every", type=int, default=DEFAULT_CHECKPOINT_EVERY,
                   help="env steps between checkpoints (model, replay buffer, curve) in "
                        "models/checkpoints/<model stem>/ (0 = none)")
    p.add_argument("--resume", action="store_true",
                   help="go on from the run's latest checkpoint when there is one (the same "
                        "options; --minutes and --device may differ)")
    p.add_argument("--no-tensorboard", action="store_true")
    p.add_argument("--verbose", type=int, default=0)
    a = p.parse_args(argv)
    if a.minutes < 0:
        p.error(f"--minutes must be >= 0, got {a.minutes}")
    if a.checkpoint_every < 0:
        p.error(f"--checkpoint-every must be >= 0, got {a.checkpoint_every}")
    try:
        task = json.loads(a.task)
    except json.JSONDecodeError as exc:
        p.error(f"--task is not JSON ({exc}): {a.task!r}")
    if not isinstance(task, dict):
        p.error(f"--task must be a JSON object, got {a.task!r}")
    try:
        cfg = SACConfig(
            formulation=a.formulation, task_overrides=task, action_limit_rad=a.action_limit,
            timesteps=a.timesteps,
            minutes=a.minutes or None, n_envs=a.n_envs, seed=a.seed, backend=a.backend,
            device=a.device,
            torch_threads=a.torch_threads, net_arch=tuple(a.net_arch),
            learning_rate=a.learning_rate, lr_schedule=a.lr_schedule,
            learning_starts=a.learning_starts, batch_size=a.batch_size, horizon_s=a.horizon_s,
            gamma=a.gamma, train_freq=a.train_freq, gradient_steps=a.gradient_steps,
            use_sde=a.use_sde, eval_every_steps=a.eval_every)
        use_device(cfg.device, cfg.backend, cfg.torch_threads)  # before JAX's first step
    except ValueError as exc:
        p.error(str(exc))
    return a, cfg


def main(argv: list[str] | None = None) -> dict[str, Any]:
    a, cfg = parse_args(argv)
    command = " ".join(["python", "benchmarks/sac/sac_baseline.py",
                        *(sys.argv[1:] if argv is None else argv)])
    print(f"SAC backend {cfg.backend} on {resolve_device(cfg.device, cfg.backend)}", flush=True)
    return run(cfg, a.out, a.model, checkpoint_every=a.checkpoint_every or None,
               resume=a.resume, tensorboard=not a.no_tensorboard, verbose=a.verbose,
               command=command, progress=True)


if __name__ == "__main__":
    main()
