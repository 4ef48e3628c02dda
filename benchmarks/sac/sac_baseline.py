"""Continuous-action baseline: Stable-Baselines3 SAC on ``ChakaPitch-v0``.

Trains SB3 ``SAC`` on the MDP pitch task (observation [theta - theta_des, q], absolute
elevator in +-0.25 rad) with the same reward preset as the reproduction (``--reward``,
default ``"paper"``; that reward pays for sitting still, so
``--reward tracking`` is offered too), evaluates the trained policy with the shared
evaluation code (:func:`envs.evaluation.evaluate`, the fixed evaluation sets)
and writes ``benchmarks/results/sac.json`` (``sac_<reward>.json`` for other rewards)
and the learning curve ``sac_learning_curve.png``::

    .venv/bin/python benchmarks/sac/sac_baseline.py [--reward paper] [--timesteps N]
        [--minutes 15] [--n-envs 4] [--seed 0]

Scaling. SB3 expects actions in [-1, 1]; SAC squashes its Gaussian with tanh. The model
sees ``obs / obs_scales`` (fixed physical scales, default 0.02 rad of error and
0.05 rad/s of pitch rate: deterministic, unlike ``VecNormalize``, so training and
evaluation see the same numbers) and acts in [-1, 1], mapped linearly onto
[-0.25, 0.25] rad (the affine map of ``gymnasium.wrappers.RescaleAction``). The reward is
multiplied by a fixed ``reward_scale`` (1e-3 for the paper preset, whose per-step rewards
reach 1,800 and -10,000; 1 for the O(1) tracking preset): a positive constant factor does
not change the optimal policy, it keeps the critic targets O(1-100). Logged episode
rewards (``rollout/ep_rew_mean``, the EvalCallback, the evaluation JSON) are unscaled.

:class:`SACController` wraps a trained model with the scaling, so it takes the env's raw
observation and returns the raw elevator, like every other controller of the shared
section 3. :func:`load_sac_controller` loads the saved one (``None`` if absent), so that
the reproduction can include SAC without retraining.

Cost. With torch on one CPU thread and [64, 64] networks SAC does roughly 70-190
gradient steps per second on this machine (measured at the time of writing, under load
from other jobs); with 4 envs per vectorised step and one gradient step each, that is
roughly 290-760 env steps per second, depending on the load. The default budget is
360,000 env steps or 15 minutes of wall-clock time, whichever comes first (the result
JSON records what was done).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import RESULTS_DIR
from benchmarks.sac.sac_report import (
    plot_responses,
    replot,
    sac_table_markdown,
)
from benchmarks.sac.sac_scaling import (
    DEFAULT_REWARD_SCALES,
    EVAL_TASK_OVERRIDES,
    PitchScaling,
    SACController,
    ScaledVecEnv,
)
from benchmarks.tables import refresh_pages

MODELS_DIR = RESULTS_DIR / "models"
TB_DIR = RESULTS_DIR / "tb"
DEFAULT_MODEL_PATH = MODELS_DIR / "sac_chaka.zip"
DEFAULT_TIMESTEPS = 360_000  # about 15 min at ~400 env steps/s (see the module docstring)
DEFAULT_MINUTES = 15.0  # wall-clock cap: the machine is shared, its speed varies with load

__all__ = [
    "DEFAULT_MODEL_PATH",
    "PitchScaling",
    "SACConfig",
    "SACController",
    "evaluate_controller",
    "load_sac_controller",
    "sac_table_markdown",
    "train_sac",
]


@dataclass
class SACConfig:
    """Everything one training run depends on.

    :param reward: reward preset of the training task.
    :param reward_scale: factor on the training reward; ``None`` = preset default.
    :param timesteps: env-step budget (summed over the envs).
    :param minutes: wall-clock budget; training stops at whichever comes first.
    :param n_envs: aircraft per vectorised step (``ChakaPitchVecEnv``).
    :param seed: seed of the training envs and of SAC.
    :param net_arch: hidden layers of the actor and of each critic.
    :param learning_rate: Adam step size.
    :param buffer_size: replay buffer length (transitions).
    :param learning_starts: env steps of random actions before training.
    :param batch_size: minibatch size.
    :param gamma: discount.
    :param train_freq: vectorised steps between training phases.
    :param gradient_steps: gradient steps per training phase.
    :param eval_every_steps: env steps between EvalCallback evaluations.
    :param checkpoint_every_steps: env steps between checkpoints.
    :param n_eval_episodes: episodes per EvalCallback evaluation (run in parallel).
    :param theta0_range_deg: initial pitch range of the training task.
    """

    reward: str = "paper"
    reward_scale: float | None = None
    timesteps: int = DEFAULT_TIMESTEPS
    minutes: float | None = None
    n_envs: int = 4
    seed: int = 0
    net_arch: tuple[int, ...] = (64, 64)
    learning_rate: float = 3e-4
    buffer_size: int = 300_000
    learning_starts: int = 5_000
    batch_size: int = 256
    gamma: float = 0.99
    train_freq: int = 1
    gradient_steps: int = 1
    eval_every_steps: int = 20_000
    checkpoint_every_steps: int = 100_000
    n_eval_episodes: int = 10
    theta0_range_deg: tuple[float, float] = (0.0, 2.0)

    def __post_init__(self) -> None:
        if self.reward_scale is None:
            self.reward_scale = DEFAULT_REWARD_SCALES.get(self.reward, 1.0)
        for name in ("timesteps", "n_envs", "batch_size", "n_eval_episodes"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.minutes is not None and not self.minutes > 0:
            raise ValueError(f"minutes must be > 0, got {self.minutes}")
        if not self.reward_scale > 0:
            raise ValueError(f"reward_scale must be > 0, got {self.reward_scale}")


def _task_kwargs(cfg: SACConfig) -> dict[str, Any]:
    return {
        "observation": "mdp",
        "action_mode": "absolute",
        "reward": cfg.reward,
        "theta0_range_deg": tuple(cfg.theta0_range_deg),
    }


def make_training_env(
    cfg: SACConfig, scaling: PitchScaling, seed: int, n_envs: int, reward_scale: float
):
    """``ChakaPitchVecEnv`` under ``VecMonitor`` (raw episode returns) and the scaling."""
    from stable_baselines3.common.vec_env import VecMonitor

    from envs import ChakaPitchVecEnv

    raw = ChakaPitchVecEnv(n_envs, seed=seed, **_task_kwargs(cfg))
    return ScaledVecEnv(VecMonitor(raw), scaling, reward_scale=reward_scale)


def _model_paths(model_path: Path) -> tuple[Path, Path]:
    return model_path, model_path.with_suffix(".scaling.json")


def train_sac(
    cfg: SACConfig,
    model_path: Path = DEFAULT_MODEL_PATH,
    tensorboard: bool = True,
    verbose: int = 0,
) -> tuple[Any, dict[str, Any]]:
    """Train SAC; save the model and its scaling; return the model and a training record.

    :param cfg: the run configuration.
    :param model_path: where the final model goes (``.zip``; the scaling JSON beside it).
    :param tensorboard: log to ``benchmarks/results/tb``.
    :param verbose: SB3 verbosity.
    :return: ``(model, record)`` with env steps, gradient steps, wall time and the
        learning curve.
    """
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import (
        CallbackList,
        CheckpointCallback,
        EvalCallback,
    )

    from benchmarks.sac.sac_callbacks import NominalMetricsCallback, WallClockBudget

    torch.set_num_threads(1)  # the machine is shared; one thread is also the fastest here
    scaling = PitchScaling()
    model_path = Path(model_path)
    run_dir = model_path.parent / model_path.stem
    env = make_training_env(cfg, scaling, cfg.seed, cfg.n_envs, cfg.reward_scale)
    eval_env = make_training_env(
        cfg, scaling, cfg.seed + 10_000, cfg.n_eval_episodes, cfg.reward_scale
    )
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=cfg.learning_rate,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size,
        gamma=cfg.gamma,
        train_freq=cfg.train_freq,
        gradient_steps=cfg.gradient_steps,
        policy_kwargs={"net_arch": list(cfg.net_arch)},
        seed=cfg.seed,
        device="cpu",
        tensorboard_log=str(TB_DIR) if tensorboard else None,
        verbose=verbose,
    )
    per_vec_step = max(1, cfg.n_envs)
    metrics_cb = NominalMetricsCallback(SACController(model, scaling))
    eval_cb = EvalCallback(
        eval_env,
        n_eval_episodes=cfg.n_eval_episodes,
        eval_freq=max(1, cfg.eval_every_steps // per_vec_step),
        log_path=str(run_dir),
        best_model_save_path=str(run_dir / "best"),
        deterministic=True,
        callback_after_eval=metrics_cb,
        verbose=verbose,
    )
    ckpt_cb = CheckpointCallback(
        save_freq=max(1, cfg.checkpoint_every_steps // per_vec_step),
        save_path=str(run_dir / "checkpoints"),
        name_prefix="sac",
    )
    callbacks = [eval_cb, ckpt_cb]
    if cfg.minutes is not None:
        callbacks.append(WallClockBudget(cfg.minutes * 60.0))
    t0 = time.perf_counter()
    model.learn(
        total_timesteps=int(cfg.timesteps),
        callback=CallbackList(callbacks),
        tb_log_name=f"sac_{cfg.reward}",
        progress_bar=False,
    )
    wall_s = time.perf_counter() - t0
    save_sac(model, scaling, model_path, meta={"config": _jsonable(asdict(cfg))})
    record = {
        "env_steps": int(model.num_timesteps),
        "gradient_steps": int(model._n_updates),
        "wall_time_s": wall_s,
        "env_steps_per_s": model.num_timesteps / wall_s,
        "gradient_steps_per_s": model._n_updates / wall_s,
        "episodes": int(model.num_timesteps // _task_steps(cfg)),
        "torch_threads": int(torch.get_num_threads()),
        "learning_curve": _learning_curve(eval_cb, metrics_cb),
    }
    return model, record


def _task_steps(cfg: SACConfig) -> int:
    from envs.task import make_task_config

    return make_task_config(**_task_kwargs(cfg)).episode_steps


def _learning_curve(eval_cb: Any, metrics_cb: Any) -> dict[str, list[float]]:
    rewards = np.asarray(eval_cb.evaluations_results, dtype=np.float64).reshape(
        len(eval_cb.evaluations_timesteps), -1
    )
    return {
        "timesteps": [int(t) for t in eval_cb.evaluations_timesteps],
        "eval_reward_mean": [float(v) for v in rewards.mean(axis=1)] if rewards.size else [],
        "eval_reward_std": [float(v) for v in rewards.std(axis=1)] if rewards.size else [],
        "nominal_iae_deg_s": list(metrics_cb.iae_deg_s),
        "nominal_itae_deg_s2": list(metrics_cb.itae_deg_s2),
        "nominal_control_effort_rad": list(metrics_cb.control_effort_rad),
    }


def save_sac(
    model: Any, scaling: PitchScaling, model_path: Path, meta: dict[str, Any] | None = None
) -> Path:
    """Save the model and, beside it, its scaling (``<stem>.scaling.json``)."""
    zip_path, scaling_path = _model_paths(Path(model_path))
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(zip_path))
    scaling_path.write_text(json.dumps({"scaling": scaling.to_dict(), **(meta or {})}, indent=2))
    return zip_path


def load_sac_controller(path: str | Path | None = None) -> SACController | None:
    """The saved SAC policy as a raw-observation controller, or ``None`` if not trained yet.

    :param path: the model ``.zip``; ``None`` = :data:`DEFAULT_MODEL_PATH`.
    """
    zip_path, scaling_path = _model_paths(Path(path) if path is not None else DEFAULT_MODEL_PATH)
    if not zip_path.exists():
        return None
    import torch
    from stable_baselines3 import SAC

    torch.set_num_threads(1)
    scaling = PitchScaling()
    if scaling_path.exists():
        scaling = PitchScaling.from_dict(json.loads(scaling_path.read_text())["scaling"])
    return SACController(SAC.load(str(zip_path), device="cpu"), scaling)


def evaluate_controller(controller: Any, sets: tuple[str, ...] | None = None) -> dict[str, Any]:
    """The shared evaluation of a raw-observation controller."""
    from envs.evaluation import EVALUATION_SETS, evaluate

    return evaluate(
        controller, sets=tuple(sets or EVALUATION_SETS), task_overrides=EVAL_TASK_OVERRIDES
    )


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def run(
    cfg: SACConfig,
    out_json: Path,
    model_path: Path,
    sets: tuple[str, ...] | None = None,
    tensorboard: bool = True,
    plot: bool = True,
    verbose: int = 0,
    response_sets: tuple[Any, ...] = ("nominal", "tracking"),
) -> dict[str, Any]:
    """Train, save, evaluate and write the result JSON and its PNGs.

    :param cfg: the run configuration.
    :param out_json: the result JSON.
    :param model_path: the model ``.zip``.
    :param sets: evaluation sets (all by default).
    :param tensorboard: log to ``benchmarks/results/tb``.
    :param plot: draw the learning curve and the responses on ``response_sets``.
    :param verbose: SB3 verbosity.
    :param response_sets: sets of the SAC / PID / no-control response plots.
    """

    model, record = train_sac(cfg, model_path, tensorboard=tensorboard, verbose=verbose)
    controller = SACController(model, PitchScaling())
    t0 = time.perf_counter()
    evaluation = evaluate_controller(controller, sets)
    import stable_baselines3

    result = {
        "name": "sac",
        "algorithm": f"SAC (stable-baselines3 {stable_baselines3.__version__})",
        "reward": cfg.reward,
        "evaluation_reward": "paper (the evaluation sets' default)",
        "config": _jsonable(asdict(cfg)),
        "scaling": controller.scaling.to_dict(),
        "model_path": str(Path(model_path).resolve().relative_to(RESULTS_DIR.parent.parent))
        if Path(model_path).resolve().is_relative_to(RESULTS_DIR.parent.parent)
        else str(model_path),
        "training": {**record, "machine": f"{platform.machine()} {platform.processor()}".strip()},
        "evaluation_wall_time_s": time.perf_counter() - t0,
        "evaluation": evaluation,
    }
    out_json = Path(out_json)
    out_json.parent.mkdir(parents=True, exist_ok=True)
    if plot:
        replot(result, out_json)
        result["response_pngs"] = plot_responses(controller, out_json, response_sets)
    out_json.write_text(json.dumps(result, indent=2))
    return result


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--reward", default="paper", help="reward preset (paper, tracking, ...)")
    p.add_argument("--reward-scale", type=float, default=None)
    p.add_argument("--timesteps", type=int, default=DEFAULT_TIMESTEPS)
    p.add_argument(
        "--minutes", type=float, default=DEFAULT_MINUTES, help="wall-clock cap (0 = none)"
    )
    p.add_argument("--n-envs", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--gamma", type=float, default=0.99)
    p.add_argument("--learning-starts", type=int, default=5_000)
    p.add_argument("--eval-every", type=int, default=20_000, help="env steps")
    p.add_argument("--out", default=None, help="result JSON (default results/sac[_REWARD].json)")
    p.add_argument("--model", default=None, help="model zip (default models/sac_chaka[_R].zip)")
    p.add_argument("--verbose", type=int, default=1)
    p.add_argument(
        "--readme-only",
        action="store_true",
        help="only re-render the README's tables from the results JSON",
    )
    p.add_argument(
        "--replot", action="store_true", help="only redraw the learning curve from the JSON"
    )
    a = p.parse_args(argv)
    suffix = "" if a.reward == "paper" else f"_{a.reward}"
    out = Path(a.out) if a.out else RESULTS_DIR / f"sac{suffix}.json"
    model_path = Path(a.model) if a.model else MODELS_DIR / f"sac_chaka{suffix}.zip"
    if a.readme_only:
        refresh_pages()
        return
    if a.replot:
        result = json.loads(out.read_text())
        print(replot(result, out))
        controller = load_sac_controller(model_path)
        if controller is not None:
            result["response_pngs"] = plot_responses(controller, out)
        out.write_text(json.dumps(result, indent=2))
        return
    cfg = SACConfig(
        reward=a.reward,
        reward_scale=a.reward_scale,
        timesteps=a.timesteps,
        minutes=a.minutes or None,
        n_envs=a.n_envs,
        seed=a.seed,
        gamma=a.gamma,
        learning_starts=a.learning_starts,
        eval_every_steps=a.eval_every,
    )
    run(cfg, out, model_path, verbose=a.verbose)
    if a.out is None:
        refresh_pages()
    print(out)


if __name__ == "__main__":
    main()
