"""PID pitch-attitude controller with a Stable-Baselines3 ``predict`` face, and its tuned gains.

Control law, per aircraft, every step of ``dt_s``::

    err   = theta - theta_des                       (observation column 0, rad)
    I    += err * dt_s                              (unless anti-windup holds it)
    dE    = trim + kp * err + ki * I + kd * q       (rad, clipped to +-limit_rad)

Signs: the Chaka-50's Cm_delta_e is negative, so a positive (trailing-edge-down) elevator
pitches the nose *down*. ``err > 0`` means the nose is too high, so every gain is positive
and pushes ``dE`` positive. The derivative acts on the measured pitch rate ``q`` (column 1
of the MDP observation), not on the error, so a reference step does not kick the elevator
("derivative on measurement"); with ``derivative="error"`` the controller differences the
observed error instead, which works on the POMDP observation ``[err]``.

Anti-windup is conditional integration (clamping): when the unclipped command lies beyond
the elevator limit and the error would drive it further out, the integral is held.

The gains (:data:`TUNED_GAINS`) come from the PID study (:mod:`benchmarks.pid.gain_tuning`,
run by ``benchmarks/pid/tune_pid.py``), which minimises the evaluation score with
:data:`DEFAULT_EFFORT_WEIGHT`; the tuning lives there, with the studies, not in the
environment package.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .trim import cruise_trim_delta_e_rad

#: Gains found by ``benchmarks/pid/tune_pid.py`` (written to ``benchmarks/results/pid.json``).
TUNED_GAINS: dict[str, float] = {
    "kp": 4.290313996588853,
    "ki": 0.001001419789739749,
    "kd": 2.7461511949031094,
}

#: Weight of the control-effort term of the tuning objective, deg s^2 per rad of total
#: elevator travel sum|d dE|: the weight benchmarks/pid/tune_pid.py's rule picked (the smallest
#: whose optimum keeps every elevator step under the paper's 0.1 rad rate limit / 1.3).
DEFAULT_EFFORT_WEIGHT = 3.0


class PIDController:
    """Batched PID pitch controller usable wherever an SB3 model's ``predict`` is.

    :param kp: proportional gain (rad of elevator per rad of pitch error); scalar or one
        value per env.
    :param ki: integral gain (1/s); scalar or per env.
    :param kd: derivative gain on the pitch rate (s); scalar or per env.
    :param dt_s: control period, must equal the task's step (s).
    :param trim_delta_e_rad: elevator offset added to the PID output; ``None`` uses the
        cruise trim.
    :param limit_rad: elevator saturation (rad), the task's limit.
    :param derivative: ``"measurement"`` (use q, observation column 1) or ``"error"``
        (finite difference of the observed error; zero on the first step).
    """

    def __init__(
        self,
        kp: float | np.ndarray,
        ki: float | np.ndarray,
        kd: float | np.ndarray,
        dt_s: float = 0.01,
        trim_delta_e_rad: float | None = None,
        limit_rad: float = 0.25,
        derivative: str = "measurement",
    ) -> None:
        self.kp, self.ki, self.kd = (
            self._check_gain(name, g) for name, g in (("kp", kp), ("ki", ki), ("kd", kd))
        )
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be a positive finite number, got {dt_s}")
        if not (np.isfinite(limit_rad) and limit_rad > 0):
            raise ValueError(f"limit_rad must be a positive finite number, got {limit_rad}")
        if derivative not in ("measurement", "error"):
            raise ValueError(f"derivative must be 'measurement' or 'error', got {derivative!r}")
        self.dt_s = float(dt_s)
        self.limit_rad = float(limit_rad)
        self.derivative = derivative
        if trim_delta_e_rad is None:
            trim_delta_e_rad = cruise_trim_delta_e_rad()
        self.trim_delta_e_rad = float(trim_delta_e_rad)
        self.integral: np.ndarray | None = None  # (N,) integral of the error, rad s
        self.prev_error: np.ndarray | None = None  # (N,) for derivative="error"

    @staticmethod
    def _check_gain(name: str, gain: float | np.ndarray) -> np.ndarray:
        arr = np.asarray(gain, dtype=np.float64)
        if arr.ndim > 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise ValueError(
                f"{name} must be a finite non-negative scalar or 1-D array, got {gain}"
            )
        return arr

    @classmethod
    def tuned(cls, **kwargs: Any) -> PIDController:
        """The default controller: :data:`TUNED_GAINS` (kwargs override the other options)."""
        return cls(**TUNED_GAINS, **kwargs)

    def reset(self) -> None:
        """Forget the integral and the previous error of every env."""
        self.integral = None
        self.prev_error = None

    def _reset_envs(self, n_envs: int, episode_start: np.ndarray | None) -> None:
        if self.integral is None or self.integral.shape[0] != n_envs:
            self.integral = np.zeros(n_envs)
            self.prev_error = None
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            if start.shape[0] != n_envs:
                raise ValueError(
                    f"episode_start has {start.shape[0]} entries for {n_envs} observations"
                )
            self.integral[start] = 0.0
            if self.prev_error is not None:
                self.prev_error = np.where(start, np.nan, self.prev_error)

    def _rate(self, obs: np.ndarray) -> np.ndarray:
        err = obs[:, 0]
        if self.derivative == "measurement":
            if obs.shape[1] < 2:
                raise ValueError(
                    "derivative='measurement' needs the pitch rate in observation column 1 "
                    f"(MDP observation); got {obs.shape[1]} column(s): use derivative='error'"
                )
            return obs[:, 1]
        prev = self.prev_error if self.prev_error is not None else np.full_like(err, np.nan)
        rate = np.where(np.isnan(prev), 0.0, (err - prev) / self.dt_s)
        self.prev_error = err.copy()
        return rate

    def compute(self, obs: np.ndarray, episode_start: np.ndarray | None = None) -> np.ndarray:
        """One control step on a batch of observations ``(N, d)``; returns ``(N,)`` dE (rad).

        :param obs: rows ``[theta - theta_des, q, ...]`` (rad, rad/s).
        :param episode_start: ``(N,)`` bools; True zeroes that env's integral first.
        """
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] < 1:
            raise ValueError(f"observations must have shape (N, d>=1), got {obs.shape}")
        if not np.all(np.isfinite(obs)):
            raise ValueError("observations contain NaN or inf")
        n_envs = obs.shape[0]
        self._reset_envs(n_envs, episode_start)
        err = obs[:, 0]
        rate = self._rate(obs)
        integral_next = self.integral + err * self.dt_s
        unclipped = self.trim_delta_e_rad + self.kp * err + self.ki * integral_next + self.kd * rate
        # Conditional integration: hold the integral while saturated and winding further out.
        winding = ((unclipped > self.limit_rad) & (err > 0)) | (
            (unclipped < -self.limit_rad) & (err < 0)
        )
        self.integral = np.where(winding, self.integral, integral_next)
        command = self.trim_delta_e_rad + self.kp * err + self.ki * self.integral + self.kd * rate
        return np.clip(command, -self.limit_rad, self.limit_rad)

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3-style prediction.

        :param observation: ``(N, d)`` batch or one ``(d,)`` observation.
        :param state: unused (the integral lives in the controller); returned unchanged.
        :param episode_start: ``(N,)`` bools marking the first step of an episode.
        :param deterministic: ignored (the controller is deterministic).
        :return: actions ``(N, 1)`` (``(1,)`` for a single observation) and ``state``.
        """
        obs = np.asarray(observation, dtype=np.float64)
        single = obs.ndim == 1
        if single:
            obs = obs[None, :]
            if episode_start is not None:
                episode_start = np.asarray(episode_start, dtype=bool).reshape(1)
        actions = self.compute(obs, episode_start)[:, None]
        return (actions[0] if single else actions), state

    def __repr__(self) -> str:
        return (
            f"PIDController(kp={self.kp}, ki={self.ki}, kd={self.kd}, dt_s={self.dt_s}, "
            f"trim_delta_e_rad={self.trim_delta_e_rad:.6f}, limit_rad={self.limit_rad})"
        )
