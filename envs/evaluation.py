"""Fixed, seeded evaluation sets; rollouts of any controller; step-response metrics.

A controller is anything with SB3's ``predict(obs, state=None, episode_start=None,
deterministic=True) -> (actions, state)``: a PID, a TabularQ model, SAC. :func:`rollout`
drives it like SB3's ``evaluate_policy`` does (``episode_start`` True on the first step,
the returned ``state`` passed back), over one batched :class:`~envs.task.PitchTrackingTask`
holding every initial condition of a set, for exactly one episode (no auto-reset). The
actions must be what the task expects under its ``action_mode`` (absolute elevator in rad
by default).

Each set fixes task conditions, initial pitch angles and a seed; ``task_overrides`` add
what the controller needs (``observation``, ``action_mode``, ``observe_*``) on top.
Metric definitions are in :mod:`envs.metrics`.

Servo sets (``servo*``) fly the nominal, disturbed and variable-reference conditions through
the regional-jet elevator actuator of :mod:`envs.servo` (tau 0.05 s, 40 deg/s). Off-design
sets (``offdesign_*``: altitude 3 km and 6 km at 160 m/s, airspeed 145 and 175 m/s at the
design altitude, 10 s so that integral action can settle) use ``trim_reference="design"``:
every controller is given only the design point's trim elevator
(:func:`given_trim_delta_e_rad`), never the trim of the condition it flies.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .aircraft import REFERENCE_AIRSPEED_MPS
from .metrics import step_metrics
from .servo import REGIONAL_JET_RATE_LIMIT_DPS, REGIONAL_JET_TIME_CONSTANT_S
from .task_config import check_theta0_deg
from .trim import cruise_trim_delta_e_rad, default_altitude_m

__all__ = [
    "CONTROLLER_KEYS",
    "action_rows",
    "TERMINATED_PENALTY",
    "controller_interface",
    "EVALUATION_SETS",
    "SERVO",
    "given_trim_delta_e_rad",
    "EvaluationSet",
    "NoControl",
    "OFF_DESIGN_SETS",
    "SERVO_SETS",
    "StackedControllers",
    "Trajectories",
    "batch_metrics",
    "evaluate",
    "evaluation_score",
    "get_evaluation_set",
    "rollout",
    "step_metrics",
]

_NOMINAL_THETA0_DEG = tuple(float(v) for v in np.linspace(0.0, 2.0, 20))
_TRACKING_THETA0_DEG = tuple(float(v) for v in np.linspace(0.0, 2.0, 5))

#: Task keywords that describe a controller's interface rather than the flight condition:
#: a controller trained with them is flown with them (every other condition, ``dt_s``
#: included, comes from the evaluation set, so every controller is flown at 100 Hz).
CONTROLLER_KEYS = (
    "observation",
    "observe_error_integral",
    "observe_previous_action",
    "action_mode",
    "action_limit_rad",
    "error_integral_limit_rads",
)


def controller_interface(task_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The :data:`CONTROLLER_KEYS` part of a training env's task keywords (``task_overrides``)."""
    return {k: v for k, v in task_kwargs.items() if k in CONTROLLER_KEYS}


@dataclass(frozen=True)
class EvaluationSet:
    """One fixed evaluation condition.

    :param name: set name.
    :param task_kwargs: keyword arguments of ``make_task_config`` (conditions).
    :param theta0_deg: initial absolute pitch angles, one env each.
    :param seed: task seed (turbulence, noise, random references).
    :param description: one line for reports.
    """

    name: str
    task_kwargs: Mapping[str, Any]
    theta0_deg: tuple[float, ...]
    seed: int
    description: str = ""

    def __post_init__(self) -> None:
        where = f"EvaluationSet {self.name!r}"
        theta0 = self.theta0_deg
        if isinstance(theta0, (str, bytes)) or not isinstance(theta0, (Sequence, np.ndarray)) \
                or not all(isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))
                           for v in theta0):
            raise ValueError(f"{where}: theta0_deg must be a sequence of numbers (deg), got "
                             f"{theta0!r}")
        if len(theta0) == 0:
            raise ValueError(f"{where}: theta0_deg needs at least one initial pitch angle")
        check_theta0_deg(theta0, f"{where}: theta0_deg")  # a start outside terminates at once
        object.__setattr__(self, "theta0_deg", tuple(float(v) for v in theta0))
        if isinstance(self.seed, (bool, np.bool_)) or not isinstance(self.seed, numbers.Integral) \
                or self.seed < 0:
            raise ValueError(f"{where}: seed must be an integer >= 0, got {self.seed!r}")


#: Task keywords of the regional-jet elevator actuator flown by the servo sets.
SERVO: dict[str, float] = {"servo_time_constant_s": REGIONAL_JET_TIME_CONSTANT_S,
                           "servo_rate_limit_dps": REGIONAL_JET_RATE_LIMIT_DPS}
_DESIGN_ALTITUDE_M = default_altitude_m("cruise", REFERENCE_AIRSPEED_MPS)
_OFF_DESIGN = {"trim_reference": "design", "episode_seconds": 10.0}


def _set(
    name: str, seed: int, description: str, theta0=_NOMINAL_THETA0_DEG, **kwargs
) -> EvaluationSet:
    base = {"phase": "cruise", "reference": "constant", "episode_seconds": 5.0}
    return EvaluationSet(name, {**base, **kwargs}, tuple(theta0), seed, description)


EVALUATION_SETS: dict[str, EvaluationSet] = {
    s.name: s
    for s in (
        _set("nominal", 100_000, "cruise, theta_des 1 deg, 20 theta0 in [0, 2] deg, 5 s"),
        _set(
            "turbulence", 200_000, "nominal + Dryden vertical gust sigma_w 10 m/s", turbulence=True
        ),
        _set("noise", 300_000, "nominal + 10 % multiplicative sensor noise", sensor_noise=True),
        _set(
            "turbulence_noise",
            400_000,
            "nominal + turbulence + sensor noise",
            turbulence=True,
            sensor_noise=True,
        ),
        _set("takeoff", 500_000, "nominal with the take-off derivative set", phase="takeoff"),
        _set(
            "tracking",
            600_000,
            "variable reference 'tracking', 20 s, 5 theta0",
            theta0=_TRACKING_THETA0_DEG,
            reference="tracking",
            episode_seconds=20.0,
        ),
        _set(
            "tracking_disturbed",
            700_000,
            "tracking + turbulence + sensor noise",
            theta0=_TRACKING_THETA0_DEG,
            reference="tracking",
            episode_seconds=20.0,
            turbulence=True,
            sensor_noise=True,
        ),
        _set("servo", 800_000, "nominal through the elevator servo (tau 0.05 s, 40 deg/s)",
             **SERVO),
        _set(
            "servo_turbulence_noise",
            810_000,
            "servo + turbulence + sensor noise",
            turbulence=True,
            sensor_noise=True,
            **SERVO,
        ),
        _set(
            "servo_tracking_disturbed",
            820_000,
            "servo + tracking + turbulence + sensor noise",
            theta0=_TRACKING_THETA0_DEG,
            reference="tracking",
            episode_seconds=20.0,
            turbulence=True,
            sensor_noise=True,
            **SERVO,
        ),
        _set("offdesign_altitude_3km", 900_000,
             "cruise at 3 km, 160 m/s, design-point trim only, 10 s",
             altitude_m=3000.0, **_OFF_DESIGN),
        _set("offdesign_altitude_6km", 910_000,
             "cruise at 6 km, 160 m/s, design-point trim only, 10 s",
             altitude_m=6000.0, **_OFF_DESIGN),
        _set("offdesign_airspeed_145", 920_000,
             "cruise at 145 m/s, design altitude, design-point trim only, 10 s",
             airspeed_mps=145.0, altitude_m=_DESIGN_ALTITUDE_M, **_OFF_DESIGN),
        _set("offdesign_airspeed_175", 930_000,
             "cruise at 175 m/s, design altitude, design-point trim only, 10 s",
             airspeed_mps=175.0, altitude_m=_DESIGN_ALTITUDE_M, **_OFF_DESIGN),
    )
}
#: The off-design sets, where every controller gets only the design-point trim.
OFF_DESIGN_SETS = tuple(n for n in EVALUATION_SETS if n.startswith("offdesign_"))
#: The sets flown through the elevator servo.
SERVO_SETS = tuple(n for n in EVALUATION_SETS if n.startswith("servo"))


def get_evaluation_set(spec: str | EvaluationSet) -> EvaluationSet:
    """Look a set up by name (ValueError lists the names) or pass one through."""
    if isinstance(spec, EvaluationSet):
        return spec
    if spec not in EVALUATION_SETS:
        raise ValueError(f"unknown evaluation set {spec!r}; valid: {sorted(EVALUATION_SETS)}")
    return EVALUATION_SETS[spec]


def given_trim_delta_e_rad(set_spec: str | EvaluationSet) -> float:
    """The trim elevator a controller flying a set may use (rad).

    The trim of the set's flight condition, or with ``trim_reference="design"`` (the
    off-design sets) the trim of the phase's design point, as the task's trim-offset actions
    use it. Give it to absolute-action controllers (the PID, no control) so that every
    controller knows the same trim.
    """
    from .task import make_task_config
    from .trim import trim

    cfg = make_task_config(**get_evaluation_set(set_spec).task_kwargs)
    if cfg.trim_reference == "design":
        return float(trim(cfg.phase, REFERENCE_AIRSPEED_MPS, None).delta_e_rad)
    return float(trim(cfg.phase, cfg.airspeed_mps, cfg.altitude_m).delta_e_rad)


@dataclass
class Trajectories:
    """Recorded rollout of N envs over T steps; every array is ``(N, T + 1)``.

    Sample 0 is the reset instant (the task's state, reference and starting (trim) elevator,
    reward 0); sample k >= 1 is the true state after step k, with the elevator actually
    applied (the surface position, after clipping and the servo if any), the limited
    command (``delta_e_command_rad``; the same without the servo) and the reward of that
    step. Samples after an env
    terminated are NaN and ``valid`` False. ``alpha_rad`` is the inertial angle of attack
    ``atan2(w, u)`` (without the gust).
    """

    time_s: np.ndarray
    theta_rad: np.ndarray
    theta_des_rad: np.ndarray
    q_radps: np.ndarray
    alpha_rad: np.ndarray
    delta_e_rad: np.ndarray
    delta_e_command_rad: np.ndarray
    reward: np.ndarray
    error_rad: np.ndarray
    action_clipped: np.ndarray
    valid: np.ndarray
    terminated: np.ndarray  # (N,) left the envelope before the end
    diverged: np.ndarray  # (N,) the task reported divergence
    theta0_deg: np.ndarray  # (N,)
    set_name: str = ""
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def num_envs(self) -> int:
        return self.time_s.shape[0]


def rollout(
    controller: Any,
    set_spec: str | EvaluationSet,
    task_overrides: Mapping[str, Any] | None = None,
    repeats: int = 1,
    same_streams: bool = False,
) -> Trajectories:
    """Run one episode of every initial condition of a set, in one batched task.

    :param controller: object with SB3's ``predict``.
    :param set_spec: set name or :class:`EvaluationSet`.
    :param task_overrides: ``make_task_config`` kwargs merged over the set's conditions.
    :param repeats: tile the initial conditions this many times (env = r * n_ic + ic);
        used to roll out many controllers (e.g. a PID per env) in one task.
    :param same_streams: every repeat gets the set's own random streams (env
        ``r * n_ic + ic`` seeded as env ``ic``), so each repeat flies exactly the
        turbulence and noise of a rollout of its own (False: env ``i`` is seeded
        ``seed + i``, every repeat other streams).
    :return: the recorded :class:`Trajectories`.
    """
    from .task import PitchTrackingTask, make_task_config

    eval_set = get_evaluation_set(set_spec)
    if isinstance(repeats, (bool, np.bool_)) or not isinstance(repeats, numbers.Integral) \
            or repeats < 1:
        raise ValueError(f"repeats must be an integer >= 1, got {repeats!r}")
    kwargs = {**eval_set.task_kwargs, **(task_overrides or {})}
    config = make_task_config(**kwargs)
    theta0_deg = np.tile(np.asarray(eval_set.theta0_deg, dtype=np.float64), repeats)
    n = theta0_deg.shape[0]
    task = PitchTrackingTask(num_envs=n, config=config, seed=eval_set.seed)
    if same_streams and repeats > 1:
        n_ic = len(eval_set.theta0_deg)
        task.seed([eval_set.seed + i % n_ic for i in range(n)])
    obs = task.reset(theta0_rad=np.deg2rad(theta0_deg))
    n_steps = int(round(config.episode_seconds / config.dt_s))
    rec = _Recorder(task, n_steps, theta0_deg)
    episode_start = np.ones(n, dtype=bool)
    state = None
    for k in range(1, n_steps + 1):
        actions, state = controller.predict(
            obs, state=state, episode_start=episode_start, deterministic=True
        )
        obs, reward, terminated, _truncated, info = task.step(action_rows(actions, n, controller))
        rec.record(k, k * config.dt_s, reward, info, np.asarray(terminated, dtype=bool))
        episode_start = np.zeros(n, dtype=bool)
        if not rec.alive.any():
            break
    return rec.finish(eval_set.name, kwargs)


class StackedControllers:
    """Several controllers flown in one batched rollout: controller ``k`` gets the ``k``-th
    block of ``N / len(controllers)`` consecutive rows (``rollout(..., repeats=k)``, where
    each block holds one copy of the set's initial conditions), with its own ``state``.

    :param controllers: objects with SB3's ``predict``
    """

    def __init__(self, controllers: Sequence[Any]) -> None:
        if not controllers:
            raise ValueError("StackedControllers needs at least one controller")
        self.controllers = list(controllers)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, list[Any]]:
        """SB3-style: ``(actions (N, 1), states)``, one state per controller."""
        obs = np.asarray(observation)
        k = len(self.controllers)
        if obs.ndim != 2 or obs.shape[0] % k:
            raise ValueError(f"{k} controllers need observations (N, d) with N a multiple "
                             f"of {k}, got shape {obs.shape}")
        rows = obs.shape[0] // k
        states = [None] * k if state is None else list(state)
        out = np.empty((obs.shape[0], 1))
        for i, controller in enumerate(self.controllers):
            block = slice(i * rows, (i + 1) * rows)
            start = None if episode_start is None else np.asarray(episode_start)[block]
            actions, states[i] = controller.predict(obs[block], state=states[i],
                                                    episode_start=start,
                                                    deterministic=deterministic)
            out[block] = action_rows(actions, rows, controller)
        return out, states


def action_rows(actions: Any, n: int, controller: Any) -> np.ndarray:
    """A controller's ``predict`` output for ``n`` observation rows as ``(n, 1)`` floats.

    :raises ValueError: naming the controller, for ``None``, non-numbers or another number
        of actions (numpy's reshape error names nothing)
    """
    arr = None if actions is None else np.asarray(actions)
    if arr is None or arr.dtype.kind not in "biuf" or arr.size != n:
        got = "None" if arr is None else f"shape {arr.shape}, dtype {arr.dtype}"
        raise ValueError(f"{type(controller).__name__}.predict must return one action per "
                         f"observation row, ({n}, 1) numbers; got {got}")
    return arr.astype(np.float64).reshape(n, 1)


class _Recorder:
    """Fills the ``(N, T + 1)`` arrays of :class:`Trajectories` step by step.

    Each step copies what the task returns into time-major buffers (one contiguous row per
    step, nothing derived); the angle of attack, the error, the times and the NaN of the
    samples after an env terminated are computed once, in :meth:`finish`.
    """

    def __init__(self, task: Any, n_steps: int, theta0_deg: np.ndarray):
        n = task.num_envs
        rows = n_steps + 1
        self.state = np.full((rows, n, 6), np.nan)
        self.theta_des = np.full((rows, n), np.nan)
        self.delta_e = np.full((rows, n), np.nan)
        self.command = np.full((rows, n), np.nan)
        self.reward = np.full((rows, n), np.nan)
        self.clipped = np.zeros((rows, n), dtype=bool)
        self.time_s = np.full(rows, np.nan)
        self.valid = np.zeros((rows, n), dtype=bool)
        self.alive = np.ones(n, dtype=bool)
        self.terminated = np.zeros(n, dtype=bool)
        self.diverged = np.zeros(n, dtype=bool)
        self.theta0_deg = theta0_deg
        self._write(0, 0.0, 0.0, task.state, task.theta_des_rad, task.delta_e_rad,
                    task.delta_e_command_rad, False)
        self.valid[0] = True

    def _write(self, k: int, time_s: float, reward, state, theta_des, delta_e, command,
               clipped) -> None:
        self.time_s[k] = time_s
        self.state[k] = state
        self.theta_des[k] = theta_des
        self.delta_e[k] = np.reshape(delta_e, -1)
        self.command[k] = np.reshape(command, -1)
        self.reward[k] = reward
        self.clipped[k] = clipped

    def record(self, k: int, time_s, reward, info: Mapping[str, Any], terminated) -> None:
        live = self.alive
        self._write(
            k,
            time_s,
            reward,
            info["state"],
            info["theta_des_rad"],
            info["delta_e_rad"],
            info.get("delta_e_command_rad", info["delta_e_rad"]),
            info["action_clipped"],
        )
        self.valid[k] = live
        diverged = info.get("diverged")
        if diverged is not None:
            self.diverged |= live & np.asarray(diverged, dtype=bool)
        self.terminated |= live & terminated
        self.alive = live & ~terminated

    def finish(self, set_name: str, config: dict[str, Any]) -> Trajectories:
        valid = self.valid.T.copy()
        st = self.state
        theta = st[:, :, 3]
        arrays = {
            "time_s": np.broadcast_to(self.time_s[:, None], valid.T.shape),
            "theta_rad": theta,
            "theta_des_rad": self.theta_des,
            "q_radps": st[:, :, 2],
            "alpha_rad": np.arctan2(st[:, :, 1], st[:, :, 0]),
            "delta_e_rad": self.delta_e,
            "delta_e_command_rad": self.command,
            "reward": self.reward,
            "error_rad": theta - self.theta_des,
        }
        out = {}
        for name, a in arrays.items():
            # always a copy, (N, T + 1): for N = 1 the transpose is already contiguous, and
            # ascontiguousarray would hand back a view (read-only for the broadcast time)
            a = np.array(a.T, dtype=np.float64, order="C")
            a[~valid] = np.nan
            out[name] = a
        return Trajectories(
            **out,
            action_clipped=self.clipped.T & valid,
            valid=valid,
            terminated=self.terminated,
            diverged=self.diverged,
            theta0_deg=self.theta0_deg,
            set_name=set_name,
            config=dict(config),
        )


def trajectory_metrics(trajs: Trajectories, i: int) -> dict[str, Any]:
    """All metrics of env ``i`` over its valid samples (see :mod:`envs.metrics`).

    A terminated env's metrics cover only the time before termination, and its settling
    time is ``None``: read them together with its ``terminated`` flag.
    """
    v = trajs.valid[i]
    out: dict[str, Any] = step_metrics(
        trajs.time_s[i, v],
        np.rad2deg(trajs.theta_rad[i, v]),
        np.rad2deg(trajs.theta_des_rad[i, v]),
        trajs.delta_e_rad[i, v],
        theta0_deg=float(trajs.theta0_deg[i]),
    )
    if trajs.terminated[i]:
        out["settling_time_s"] = None
    # the command's travel: what the controller asks of the actuator (the surface's travel,
    # control_effort_rad, is smaller behind the servo's lag and rate limit)
    out["command_effort_rad"] = float(np.sum(np.abs(np.diff(trajs.delta_e_command_rad[i, v]))))
    out["episode_reward"] = float(np.sum(trajs.reward[i, v]))
    out["clipped_fraction"] = float(np.mean(trajs.action_clipped[i, v][1:]))
    out["terminated"] = bool(trajs.terminated[i])
    out["diverged"] = bool(trajs.diverged[i])
    out["theta0_deg"] = float(trajs.theta0_deg[i])
    return out


def batch_metrics(trajs: Trajectories) -> dict[str, np.ndarray]:
    """Vectorised ITAE (deg s^2), IAE (deg s) and control effort (rad), ``(N,)`` each.

    Same definitions as :func:`envs.metrics.step_metrics`, over each env's valid samples,
    for many envs at once (tuning).
    """
    v = trajs.valid
    pair = v[:, 1:] & v[:, :-1]
    # time since each trajectory's first sample (always valid), as step_metrics measures it
    t = np.where(v, trajs.time_s - trajs.time_s[:, :1], 0.0)
    abs_e = np.where(v, np.abs(np.rad2deg(trajs.theta_rad - trajs.theta_des_rad)), 0.0)
    dt = np.diff(t, axis=1)

    def trapz(f: np.ndarray) -> np.ndarray:
        return np.sum(np.where(pair, 0.5 * (f[:, 1:] + f[:, :-1]) * dt, 0.0), axis=1)

    d_de = np.where(pair, np.abs(np.diff(np.nan_to_num(trajs.delta_e_rad), axis=1)), 0.0)
    return {
        "iae_deg_s": trapz(abs_e),
        "itae_deg_s2": trapz(t * abs_e),
        "control_effort_rad": d_de.sum(axis=1),
    }


#: score added per unit fraction of episodes that left the envelope
TERMINATED_PENALTY = 1.0e3


def evaluation_score(
    trajs: Trajectories,
    effort_weight: float,
    terminated_penalty: float = TERMINATED_PENALTY,
    group_size: int | None = None,
) -> dict[str, np.ndarray]:
    """The reward-independent score of a rollout: what the PID tuning and the TabularQ tuning
    minimise, lower is better::

        score = mean ITAE (deg s^2) + effort_weight * mean sum|d dE| (rad)
                + terminated_penalty * fraction of episodes that left the envelope

    Means run over consecutive groups of ``group_size`` envs (one controller's initial
    conditions when many controllers share one batched rollout). A non-finite score (a
    diverged rollout) becomes ``10 * terminated_penalty``.

    :param trajs: a rollout (:func:`rollout`).
    :param effort_weight: weight of the control effort against ITAE (deg s^2 per rad).
    :param terminated_penalty: score per unit fraction of terminated episodes.
    :param group_size: envs per group (``None``: all envs are one group).
    :return: ``itae_deg_s2``, ``control_effort_rad``, ``terminated_fraction`` and ``score``,
        ``(num_envs // group_size,)`` each.
    """
    for name, value in (("effort_weight", effort_weight),
                        ("terminated_penalty", terminated_penalty)):
        # NaN would turn every score into the divergence penalty; < 0 would reward effort
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real) \
                or not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    n = trajs.num_envs if group_size is None else int(group_size)
    if n < 1 or trajs.num_envs % n:
        raise ValueError(f"group_size {group_size} must divide the {trajs.num_envs} envs")
    m = batch_metrics(trajs)
    itae = m["itae_deg_s2"].reshape(-1, n).mean(axis=1)
    effort = m["control_effort_rad"].reshape(-1, n).mean(axis=1)
    terminated = np.asarray(trajs.terminated, dtype=np.float64).reshape(-1, n).mean(axis=1)
    score = itae + effort_weight * effort + terminated_penalty * terminated
    score = np.where(np.isfinite(score), score, 10.0 * terminated_penalty)
    return {"itae_deg_s2": itae, "control_effort_rad": effort,
            "terminated_fraction": terminated, "score": score}


def _aggregate(values: Sequence[Any]) -> dict[str, float | int | None]:
    finite = [float(x) for x in values if x is not None and np.isfinite(float(x))]
    if not finite:
        return {"mean": None, "max": None, "min": None, "n_finite": 0}
    return {
        "mean": float(np.mean(finite)),
        "max": float(np.max(finite)),
        "min": float(np.min(finite)),
        "n_finite": len(finite),
    }


def summarize(trajs: Trajectories) -> dict[str, Any]:
    """JSON-serialisable per-IC metric lists and their aggregates for one rollout."""
    per_env = [trajectory_metrics(trajs, i) for i in range(trajs.num_envs)]
    per_ic = {key: [m[key] for m in per_env] for key in per_env[0]}
    aggregate = {
        key: _aggregate(vals)
        for key, vals in per_ic.items()
        if key not in ("terminated", "diverged", "theta0_deg")
    }
    return {
        "conditions": trajs.config,
        "n_envs": trajs.num_envs,
        "n_terminated": int(np.sum(trajs.terminated)),
        "per_ic": per_ic,
        "aggregate": aggregate,
    }


def evaluate(
    controller: Any,
    sets: Sequence[str | EvaluationSet] = tuple(EVALUATION_SETS),
    task_overrides: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Roll a controller out on each set and summarise; the result dumps to JSON as is.

    :param controller: object with SB3's ``predict``.
    :param sets: set names (or sets); all of :data:`EVALUATION_SETS` by default.
    :param task_overrides: ``make_task_config`` kwargs the controller needs.
    :return: ``{set_name: {"description", "seed", "conditions", "n_envs",
        "n_terminated", "per_ic": {metric: [...]}, "aggregate": {metric: {mean, max,
        min, n_finite}}}}``.
    """
    results: dict[str, Any] = {}
    for spec in sets:
        eval_set = get_evaluation_set(spec)
        summary = summarize(rollout(controller, eval_set, task_overrides))
        results[eval_set.name] = {
            "description": eval_set.description,
            "seed": eval_set.seed,
            **summary,
        }
    return results


class NoControl:
    """Holds the trim elevator: the "trimmed flight with no control" baseline.

    :param trim_delta_e_rad: elevator to hold; ``None`` uses the cruise trim.
    :param action_mode: the task's action mode; ``"absolute"`` returns the trim
        deflection, ``"trim_offset"`` and ``"incremental"`` return 0.
    """

    def __init__(self, trim_delta_e_rad: float | None = None, action_mode: str = "absolute"):
        if action_mode not in ("absolute", "trim_offset", "incremental"):
            raise ValueError(f"unknown action_mode {action_mode!r}")
        if trim_delta_e_rad is None:
            trim_delta_e_rad = cruise_trim_delta_e_rad()
        self.action_value = float(trim_delta_e_rad) if action_mode == "absolute" else 0.0

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        """SB3-style: the constant action for every observation row."""
        obs = np.asarray(observation)
        if obs.ndim == 1:
            return np.array([self.action_value]), state
        return np.full((obs.shape[0], 1), self.action_value), state
