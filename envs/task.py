"""The pitch-tracking task for a batch of N Chaka-50 aircraft, written once.

Both faces of the task, the gymnasium :class:`envs.pitch_env.ChakaPitchEnv` (N = 1) and the
SB3 :class:`envs.vec_env.ChakaPitchVecEnv` (N aircraft), are thin wrappers of
:class:`PitchTrackingTask`: the physics, reference, disturbances, reward and termination
live here, as array operations over the batch.

One step, for every aircraft at once
------------------------------------
1. The action is checked (a NaN or infinite action raises ``ValueError``), clipped to the
   action space (reported as ``action_clipped``) and turned into an absolute elevator
   angle by the action mode: ``"absolute"`` (the paper: the action *is* delta_e),
   ``"trim_offset"`` (delta_e = trim delta_e + action) or ``"incremental"``
   (delta_e = previous delta_e + action). delta_e is then limited to +-0.25 rad.
2. The Dryden vertical gust (if on) advances one step with the current airspeed; RK4
   integrates the rigid body over dt with elevator, thrust (fixed at trim) and gust held.
3. The reference theta_des(t) is evaluated; the tracking error is ``theta - theta_des``
   (the paper's "virtual desired pitch angle").
4. The reward (:mod:`envs.reward`) uses the true (noise-free) error and pitch rate.
5. The observation is the *measured* tracking error and pitch rate: each sensor reads
   ``true * (1 + sensor_noise * n)``, n ~ N(0, 1) (multiplicative noise, SPEC.md), and the
   error is formed from the measured theta. Observations are limited to the observation
   space (sensor saturation), so they are always finite and inside the space.
6. An aircraft leaves the physical envelope (|alpha| > 30 deg, |theta| > 60 deg,
   |q| > 5 rad/s, airspeed outside 40-400 m/s, altitude outside 0-20 km, or a non-finite
   state): the episode *terminates*, ``diverged`` is set, and the last finite state is
   kept so that nothing NaN is ever returned. Episodes are *truncated* at
   ``episode_seconds``.

Initial state: trimmed level flight at the configured airspeed and altitude, with the
pitch angle replaced by theta0 ~ U(theta0_range_deg) (the paper's "random theta0 in
[0, 2] deg"; body velocities and hence alpha stay at trim). Thrust stays at its trim value.

Randomness: each aircraft has its own generator (:mod:`envs.random_streams`); at reset it
draws, in this order, theta0, the reference's episode parameters, the gust's stationary
initial state, then a block of white noise for the gust and the sensors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from gymnasium import spaces

from envs.aircraft import ELEVATOR_LIMIT_RAD, REFERENCE_AIRSPEED_MPS
from envs.dynamics import Q, THETA, U, W, Z, make_flight_model, rk4_step, rk4_step_scalar
from envs.random_streams import NoiseBlocks, make_generators
from envs.references import Reference, make_reference
from envs.reward import TERM_NAMES, RewardConfig, compute_reward, get_reward_config
from envs.trim import trim
from envs.turbulence import DrydenVerticalGust

OBSERVATIONS = ("mdp", "pomdp")
ACTION_MODES = ("absolute", "trim_offset", "incremental")
DEFAULT_TURBULENCE_SIGMA_MPS = 10.0
DEFAULT_SENSOR_NOISE = 0.1
# Observation-space limits (sensor ranges); the envelope terminates well inside them.
_ERROR_LIMIT_RAD = math.pi
_Q_LIMIT_RADPS = 5.0


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines the task (see the module docstring).

    :param phase: derivative set, ``"cruise"`` or ``"takeoff"``.
    :param observation: ``"mdp"`` ([error, q]) or ``"pomdp"`` ([error]).
    :param observe_error_integral: append the integral of the measured error (rad s),
        limited to +-``error_integral_limit_rads``.
    :param observe_previous_action: append the elevator applied at the previous step (rad).
    :param action_mode: ``"absolute"``, ``"trim_offset"`` or ``"incremental"``.
    :param action_limit_rad: half-width of the action space; ``None`` is 0.25 rad for
        absolute and trim-offset actions and 0.01 rad (1 rad/s) for incremental ones.
    :param turbulence_sigma_mps: Dryden sigma_w (0 = off).
    :param turbulence_length_m: Dryden L_w.
    :param sensor_noise: relative sensor noise (0.1 = 10 %, 0 = off).
    :param reference: theta_des signal, anything :func:`envs.references.make_reference` takes.
    :param reward: reward preset name, :class:`RewardConfig` or dict of overrides.
    :param theta0_range_deg: initial pitch angle is drawn uniformly in this range.
    :param episode_seconds: truncation time.
    :param dt_s: integration and control step.
    :param airspeed_mps: trim airspeed.
    :param altitude_m: trim altitude (``None``: where trim alpha is 0.39 deg).
    :param error_integral_limit_rads: anti-windup limit of the observed error integral.
    """

    phase: str = "cruise"
    observation: str = "mdp"
    observe_error_integral: bool = False
    observe_previous_action: bool = False
    action_mode: str = "absolute"
    action_limit_rad: float | None = None
    turbulence_sigma_mps: float = 0.0
    turbulence_length_m: float = 100.0
    sensor_noise: float = 0.0
    reference: Any = "constant"
    reward: Any = "paper"
    theta0_range_deg: tuple[float, float] = (0.0, 2.0)
    episode_seconds: float = 5.0
    dt_s: float = 0.01
    airspeed_mps: float = REFERENCE_AIRSPEED_MPS
    altitude_m: float | None = None
    error_integral_limit_rads: float = 0.05

    def __post_init__(self) -> None:
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {self.observation!r}; valid: {OBSERVATIONS}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {self.action_mode!r}; valid: {ACTION_MODES}")
        for name in ("turbulence_sigma_mps", "sensor_noise"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {value}")
        for name in ("episode_seconds", "dt_s", "turbulence_length_m",
                     "error_integral_limit_rads"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value}")
        if self.action_limit_rad is not None and not (0.0 < self.action_limit_rad <= 1.0):
            raise ValueError(f"action_limit_rad must be in (0, 1] rad, got {self.action_limit_rad}")
        low, high = self.theta0_range_deg
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"theta0_range_deg must be finite with low <= high, got "
                             f"{self.theta0_range_deg}")

    @property
    def episode_steps(self) -> int:
        return int(round(self.episode_seconds / self.dt_s))

    @property
    def resolved_action_limit_rad(self) -> float:
        if self.action_limit_rad is not None:
            return float(self.action_limit_rad)
        return 0.01 if self.action_mode == "incremental" else ELEVATOR_LIMIT_RAD


def make_task_config(**kwargs: Any) -> TaskConfig:
    """A :class:`TaskConfig` from user-friendly keywords.

    ``turbulence`` (bool or sigma_w in m/s) and ``sensor_noise`` (bool or a fraction) are
    accepted beside the dataclass fields; ``True`` means the paper's 10 m/s and 10 %.
    ``config=TaskConfig(...)`` starts from an existing configuration.
    Unknown keywords raise ``ValueError`` listing the valid ones.
    """
    base = kwargs.pop("config", None) or TaskConfig()
    if "turbulence" in kwargs:
        turb = kwargs.pop("turbulence")
        kwargs["turbulence_sigma_mps"] = (
            DEFAULT_TURBULENCE_SIGMA_MPS if turb is True else float(turb or 0.0))
    if isinstance(kwargs.get("sensor_noise"), bool):
        kwargs["sensor_noise"] = DEFAULT_SENSOR_NOISE if kwargs["sensor_noise"] else 0.0
    valid = {f.name for f in fields(TaskConfig)}
    unknown = sorted(set(kwargs) - valid)
    if unknown:
        raise ValueError(f"unknown task option(s) {unknown}; valid: "
                         f"{sorted(valid | {'turbulence', 'config'})}")
    if "theta0_range_deg" in kwargs:
        kwargs["theta0_range_deg"] = tuple(float(v) for v in kwargs["theta0_range_deg"])
    return replace(base, **kwargs)


class PitchTrackingTask:
    """N aircraft tracking a pitch reference; see the module docstring.

    :param num_envs: batch size N.
    :param config: the task configuration.
    :param seed: seeds ``seed, seed + 1, ...`` for the N aircraft (``None``: fresh entropy).
    """

    def __init__(self, num_envs: int, config: TaskConfig | None = None,
                 seed: int | None = None):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = n = int(num_envs)
        self.config = cfg = config or TaskConfig()
        self.dt_s = cfg.dt_s
        self.model = make_flight_model(cfg.phase)
        self.trim_point = trim(cfg.phase, cfg.airspeed_mps, cfg.altitude_m)
        self.reward_config: RewardConfig = get_reward_config(cfg.reward)
        self.reward_term_names = TERM_NAMES
        self.reference: Reference = make_reference(cfg.reference)
        self.observation_space, self.action_space = self._make_spaces()
        self._obs_low = self.observation_space.low.astype(np.float64)
        self._obs_high = self.observation_space.high.astype(np.float64)
        self._action_limit = cfg.resolved_action_limit_rad
        self.gust = DrydenVerticalGust(n, cfg.dt_s, cfg.turbulence_sigma_mps,
                                       cfg.turbulence_length_m)
        noise_channels = (2 if self.gust.enabled else 0) + (2 if cfg.sensor_noise else 0)
        self.generators = make_generators(self._seed_list(seed))
        self.noise = NoiseBlocks(self.generators, noise_channels)
        # Batch state; filled by reset().
        self.state = np.tile(self.trim_point.state, (n, 1))
        self.delta_e_rad = np.full(n, self.trim_point.delta_e_rad)
        self.error_integral_rads = np.zeros(n)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.theta_des_rad = np.zeros(n)
        self.reference_params = self.reference.sample(self.generators[0], n)
        self._sensor_noise = np.zeros((n, 2))

    # ----------------------------------------------------------------- construction
    def _seed_list(self, seed: int | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        return [int(seed) + i for i in range(self.num_envs)]

    def _make_spaces(self) -> tuple[spaces.Box, spaces.Box]:
        cfg = self.config
        high = [_ERROR_LIMIT_RAD]
        if cfg.observation == "mdp":
            high.append(_Q_LIMIT_RADPS)
        if cfg.observe_error_integral:
            high.append(cfg.error_integral_limit_rads)
        if cfg.observe_previous_action:
            high.append(ELEVATOR_LIMIT_RAD)
        high_arr = np.array(high, dtype=np.float32)
        limit = np.float32(cfg.resolved_action_limit_rad)
        obs_space = spaces.Box(-high_arr, high_arr, dtype=np.float32)
        act_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float32)
        return obs_space, act_space

    @property
    def time_s(self) -> np.ndarray:
        """Time since each aircraft's reset, ``(N,)`` s."""
        return self.step_count * self.dt_s

    def seed(self, seeds: list[int | None]) -> None:
        """Reseed every aircraft (``None`` entries draw fresh entropy)."""
        if len(seeds) != self.num_envs:
            raise ValueError(f"need {self.num_envs} seeds, got {len(seeds)}")
        self.generators[:] = make_generators(list(seeds))

    # ----------------------------------------------------------------- reset
    def reset(self, mask: np.ndarray | None = None,
              theta0_rad: np.ndarray | float | None = None) -> np.ndarray:
        """Start new episodes for the aircraft in ``mask`` (all if None).

        :param mask: ``(N,)`` bool, the aircraft to reset.
        :param theta0_rad: initial pitch angles of the reset aircraft (one per reset aircraft,
            or a scalar); ``None`` draws them from ``theta0_range_deg``.
        :return: observations of all N aircraft, ``(N, d)``.
        """
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        fixed = None if theta0_rad is None else np.broadcast_to(
            np.asarray(theta0_rad, dtype=np.float64), ids.shape)
        if fixed is not None and not np.all(np.isfinite(fixed)):
            raise ValueError(f"theta0_rad must be finite, got {theta0_rad}")
        low, high = np.deg2rad(self.config.theta0_range_deg)
        gust_init = np.zeros((len(ids), 2))
        for k, i in enumerate(ids):
            rng = self.generators[i]
            theta0 = rng.uniform(low, high)  # drawn even when fixed: streams stay aligned
            self.state[i] = self.trim_point.state
            self.state[i, THETA] = theta0 if fixed is None else fixed[k]
            self.reference_params[i] = self.reference.sample(rng, 1)[0]
            if self.gust.enabled:
                gust_init[k] = rng.standard_normal(2)
        self.gust.reset_from_noise(ids, gust_init)
        self.noise.restart(ids)
        self.delta_e_rad[ids] = self.trim_point.delta_e_rad
        self.error_integral_rads[ids] = 0.0
        self.step_count[ids] = 0
        self.theta_des_rad[ids] = self.reference.value(
            np.zeros(len(ids)), self.reference_params[ids])
        return self._observe(self._measured(np.zeros((self.num_envs, 2))))

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, np.ndarray]]:
        """Advance every aircraft by one ``dt``.

        :param action: ``(N, 1)`` or ``(N,)`` actions in the action space.
        :return: ``obs (N, d), reward (N,), terminated (N,), truncated (N,), info`` where
            info holds ``(N,)`` arrays (``(N, 6)`` for ``state``).
        """
        action = self._check_action(action)
        limit = self._action_limit
        clipped = (action < -limit) | (action > limit)
        action = np.clip(action, -limit, limit)
        prev = self.delta_e_rad
        delta_e = np.clip(self._elevator_command(action, prev), -ELEVATOR_LIMIT_RAD,
                          ELEVATOR_LIMIT_RAD)
        white = self.noise.draw()
        gust = self._advance_gust(white)
        new_state = self._integrate(delta_e, gust)
        diverged = ~self._inside_envelope(new_state)
        if diverged.any():
            new_state[diverged] = self.state[diverged]  # keep the last finite state
        self.state = new_state
        self.step_count += 1
        time_s = self.step_count * self.dt_s
        self.theta_des_rad = self.reference.value(time_s, self.reference_params)
        error = new_state[:, THETA] - self.theta_des_rad
        q = new_state[:, Q]
        measured = self._measured(white)
        self.error_integral_rads = np.clip(
            self.error_integral_rads + measured[:, 0] * self.dt_s,
            -self.config.error_integral_limit_rads, self.config.error_integral_limit_rads)
        reward, terms = compute_reward(self.reward_config, error, q, delta_e, prev,
                                       self.error_integral_rads)
        self.delta_e_rad = delta_e
        terminated = diverged
        truncated = (self.step_count >= self.config.episode_steps) & ~terminated
        info = {"state": new_state, "theta_des_rad": self.theta_des_rad,
                "error_rad": error, "delta_e_rad": delta_e, "gust_w_mps": gust,
                "action_clipped": clipped, "diverged": diverged, **terms}
        return self._observe(measured), reward, terminated, truncated, info

    def _check_action(self, action: np.ndarray) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.size != self.num_envs:
            raise ValueError(f"expected {self.num_envs} actions (shape ({self.num_envs}, 1)), "
                             f"got shape {a.shape}")
        a = a.reshape(self.num_envs)
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got NaN or inf at env(s) "
                             f"{np.flatnonzero(~np.isfinite(a)).tolist()}")
        return a

    def _elevator_command(self, action: np.ndarray, prev: np.ndarray) -> np.ndarray:
        mode = self.config.action_mode
        if mode == "absolute":
            return action
        if mode == "trim_offset":
            return self.trim_point.delta_e_rad + action
        return prev + action

    def _advance_gust(self, white: np.ndarray) -> np.ndarray | float:
        if not self.gust.enabled:
            return 0.0
        s = self.state
        airspeed = np.sqrt(s[:, U] ** 2 + s[:, W] ** 2)
        return self.gust.step_from_noise(airspeed, white[:, 0], white[:, 1])

    def _integrate(self, delta_e: np.ndarray, gust: np.ndarray | float) -> np.ndarray:
        thrust = self.trim_point.thrust_n
        if self.num_envs == 1:
            g = float(gust) if np.ndim(gust) == 0 else float(gust[0])
            row = rk4_step_scalar(self.state[0].tolist(), float(delta_e[0]), thrust, g,
                                  self.model, self.dt_s)
            return np.array([row])
        return rk4_step(self.state, delta_e, thrust, gust, self.model, self.dt_s)

    @staticmethod
    def _inside_envelope(state: np.ndarray) -> np.ndarray:
        u, w, q, theta, z = state[:, U], state[:, W], state[:, Q], state[:, THETA], state[:, Z]
        alpha = np.arctan2(w, u)
        airspeed2 = u * u + w * w
        # NaN compares False everywhere, so a non-finite state fails every test below.
        return ((np.abs(alpha) < math.radians(30.0)) & (np.abs(theta) < math.radians(60.0))
                & (np.abs(q) < _Q_LIMIT_RADPS) & (airspeed2 > 40.0**2) & (airspeed2 < 400.0**2)
                & (z < 0.0) & (z > -20000.0))

    def _measured(self, white: np.ndarray) -> np.ndarray:
        """Measured (theta, q), ``(N, 2)``; sensor noise uses the last two noise channels."""
        theta = self.state[:, THETA]
        q = self.state[:, Q]
        sigma = self.config.sensor_noise
        if sigma:
            theta = theta * (1.0 + sigma * white[:, -2])
            q = q * (1.0 + sigma * white[:, -1])
        return np.stack((theta - self.theta_des_rad, q), axis=1)

    def _observe(self, measured: np.ndarray) -> np.ndarray:
        cfg = self.config
        cols = [measured[:, 0]]
        if cfg.observation == "mdp":
            cols.append(measured[:, 1])
        if cfg.observe_error_integral:
            cols.append(self.error_integral_rads)
        if cfg.observe_previous_action:
            cols.append(self.delta_e_rad)
        obs = np.stack(cols, axis=1)
        return np.clip(obs, self._obs_low, self._obs_high)
