"""The pitch-tracking task for a batch of N Chaka-50 aircraft, written once.

Both faces of the task, the gymnasium :class:`envs.pitch_env.ChakaPitchEnv` (N = 1) and the
SB3 :class:`envs.vec_env.ChakaPitchVecEnv` (N aircraft), are thin wrappers of
:class:`PitchTrackingTask`: the physics, reference, disturbances, reward and termination
live here, as array operations over the batch.

One step, for every aircraft at once
------------------------------------
1. The action is checked (a NaN or infinite action raises ``ValueError``), clipped to the
   action space and turned into an absolute elevator angle by the action mode:
   ``"absolute"`` (the paper: the action *is* delta_e), ``"trim_offset"``
   (delta_e = trim delta_e + action) or ``"incremental"`` (delta_e = previous delta_e +
   action; with the servo, the previous *command*). The trim is that of the flown condition,
   or of the design point with ``trim_reference="design"``. The command is then limited to
   +-0.25 rad. ``action_clipped`` is True when the limited command differs from the one
   the action asked for (action outside its space, or the command beyond the elevator's
   travel); the servo's lag does not count as clipping.
2. The elevator servo (if on, :mod:`envs.servo`) moves the surface toward the command,
   solved exactly over dt; without it the surface is at the command at once. The Dryden
   vertical gust (if on) advances one step with the current airspeed; RK4 integrates the
   rigid body over dt with the elevator (the surface's mean position over the step),
   thrust (fixed at trim) and gust held.
3. The reference theta_des(t) is evaluated; the tracking error is ``theta - theta_des``
   (the paper's "virtual desired pitch angle").
4. The reward (:mod:`envs.reward`) uses the true (noise-free) error and pitch rate, and
   the elevator *command* and its change (the servo's position lags it; without the servo
   they are the same).
5. The observation is the *measured* tracking error and pitch rate: each sensor reads
   ``true * (1 + sensor_noise * n)``, n ~ N(0, 1) (multiplicative noise), and the
   error is formed from the measured theta. The observed error integral integrates the
   measured error. Observations are limited to the observation space (sensor saturation),
   so they are always finite and inside the space. The first observation of an episode
   (at reset, from the known trimmed state) is noise-free.
6. An aircraft that leaves the physical envelope (|alpha| > 30 deg, |theta| > 60 deg,
   |q| > 5 rad/s, airspeed outside 40-400 m/s, altitude outside 0-20 km, or a non-finite
   state) *terminates* its episode, ``diverged`` is set, and the last state inside the
   envelope is kept so that nothing NaN is ever returned. Episodes are *truncated* at
   ``episode_seconds``. The task never resets by itself (the faces do).

Initial state: trimmed level flight at the configured airspeed and altitude, with the
pitch angle replaced by theta0 ~ U(theta0_range_deg) (the paper's "random theta0 in
[0, 2] deg"; body velocities and hence alpha stay at trim). Thrust stays at its trim value.
The elevator (surface and last command) starts at the reference trim: the flown
condition's, or with ``trim_reference="design"`` the design point's, so that off design
the controller takes over a mistrimmed aircraft and must find the trim itself. With
``trim_error_deg`` > 0 that given trim is also off by an error drawn per episode, uniform in
+-``trim_error_deg`` (training for off-design flight without flying off design).

Randomness: each aircraft has its own generator (:mod:`envs.random_streams`); at reset it
draws, in this order, theta0, the reference's episode parameters, the gust's stationary
initial state, the trim error (only when ``trim_error_deg`` is set), then a block of white
noise for the gust and the sensors.

One aircraft: for N = 1 the step runs on Python floats (:meth:`PitchTrackingTask.step_single`,
about 4x faster than numpy on length-1 arrays). It calls the same functions as the batched
step (:func:`envs.dynamics.rk4_step_scalar`, :func:`inside_envelope`, the reward's float
core) and the tests check both paths against each other; they agree to rounding
(numpy's vectorised sin/cos/atan2 and libm's may differ in the last bit).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from gymnasium import spaces

from .aircraft import ELEVATOR_LIMIT_RAD, REFERENCE_AIRSPEED_MPS
from .dynamics import THETA, Q, U, W, Z, make_flight_model, rk4_step, rk4_step_scalar
from .random_streams import NoiseBlocks, make_generators
from .references import Reference, make_reference
from .reward import (
    TERM_NAMES,
    RewardConfig,
    compute_reward,
    get_reward_config,
    reward_single,
)
from .servo import servo_step, servo_step_scalar
from .task_config import (
    ACTION_MODES,
    AIRSPEED_RANGE_MPS,
    ALTITUDE_LIMIT_M,
    DEFAULT_SENSOR_NOISE,
    DEFAULT_TURBULENCE_SIGMA_MPS,
    ERROR_LIMIT_RAD,
    OBSERVATIONS,
    Q_LIMIT_RADPS,
    THETA_LIMIT_DEG,
    TRIM_REFERENCES,
    TaskConfig,
    make_task_config,
)
from .trim import trim
from .turbulence import DrydenVerticalGust

__all__ = [
    "ACTION_MODES",
    "DEFAULT_SENSOR_NOISE",
    "DEFAULT_TURBULENCE_SIGMA_MPS",
    "OBSERVATIONS",
    "PitchTrackingTask",
    "TRIM_REFERENCES",
    "TaskConfig",
    "inside_envelope",
    "make_task_config",
]

ALPHA_LIMIT_RAD = math.radians(30.0)
_TAN_ALPHA_LIMIT = math.tan(ALPHA_LIMIT_RAD)
THETA_LIMIT_RAD = math.radians(THETA_LIMIT_DEG)
#: memory of one aircraft besides its noise blocks (bytes): its numpy Generator (~0.9 kB) and
#: its rows of the batch arrays and of a step's temporaries (~1.2 kB, VecEnv infos included)
GENERATOR_BYTES = 900
STATE_AND_STEP_BYTES = 1200


def estimated_bytes(num_envs: int, config: TaskConfig, block_steps: int = 128) -> int:
    """Memory a batch of ``num_envs`` aircraft takes (within a factor 2; tests check it).

    :param num_envs: batch size N
    :param config: the task configuration (turbulence and sensor noise add noise blocks)
    :param block_steps: steps per white-noise block (see :class:`NoiseBlocks`)
    """
    channels = (2 if config.turbulence_sigma_mps > 0.0 else 0) + (2 if config.sensor_noise else 0)
    per_env = GENERATOR_BYTES + STATE_AND_STEP_BYTES + 8 * block_steps * channels
    return int(num_envs) * per_env


def available_memory_bytes() -> int | None:
    """Memory the system can give this process now (Linux ``MemAvailable``; else the free
    physical pages; ``None`` if unknown). Also in ``sb3_tabq``, which must not import envs."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def check_batch_fits(num_envs: int, config: TaskConfig) -> None:
    """Refuse, before allocating anything, a batch the available memory cannot hold."""
    needed = estimated_bytes(num_envs, config)
    available = available_memory_bytes()
    if available is not None and needed > available:
        raise ValueError(
            f"{num_envs:,} envs need about {needed / 1e9:.1f} GB ({needed // num_envs:,} bytes "
            f"each), but only {available / 1e9:.1f} GB are available: use fewer envs"
        )


def inside_envelope(u, w, q, theta, z):
    """True where an aircraft is inside the physical envelope (module docstring, item 6).

    Written once for numpy arrays and Python floats (``abs``, ``<`` and ``&`` serve both).
    NaN compares False, so a non-finite state is outside.
    """
    v2 = u * u + w * w
    v_low, v_high = AIRSPEED_RANGE_MPS
    # |atan2(w, u)| < 30 deg  <=>  u > 0 and |w| < u tan(30 deg), without the atan2
    return ((u > 0.0) & (abs(w) < u * _TAN_ALPHA_LIMIT) & (abs(theta) < THETA_LIMIT_RAD)
            & (abs(q) < Q_LIMIT_RADPS) & (v2 > v_low * v_low) & (v2 < v_high * v_high)
            & (z < 0.0) & (z > -ALTITUDE_LIMIT_M))


def measure(theta_rad, q_radps, theta_des_rad, sensor_noise: float, n_theta, n_q):
    """Measured (error, q) from the true values and standard normals (arrays or floats)."""
    if sensor_noise:
        theta_rad = theta_rad * (1.0 + sensor_noise * n_theta)
        q_radps = q_radps * (1.0 + sensor_noise * n_q)
    return theta_rad - theta_des_rad, q_radps


class PitchTrackingTask:
    """N aircraft tracking a pitch reference; see the module docstring.

    :param num_envs: batch size N.
    :param config: the task configuration.
    :param seed: seeds ``seed, seed + 1, ...`` for the N aircraft (``None``: fresh entropy).
    :param scalar_path: step with Python floats (``None``: when N = 1). Only the tests that
        compare the two paths set it.
    """

    def __init__(self, num_envs: int, config: TaskConfig | None = None,
                 seed: int | None = None, scalar_path: bool | None = None):
        if isinstance(num_envs, bool) or int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = n = int(num_envs)
        self.config = cfg = config or TaskConfig()
        check_batch_fits(n, cfg)
        self.dt_s = cfg.dt_s
        self.model = make_flight_model(cfg.phase)
        self.trim_point = trim(cfg.phase, cfg.airspeed_mps, cfg.altitude_m)
        self.reward_config: RewardConfig = get_reward_config(cfg.reward)
        self.reward_term_names = TERM_NAMES
        self.reference: Reference = make_reference(cfg.reference)
        self._obs_fields = self._observed_fields()
        self.observation_space, self.action_space = self._make_spaces()
        self._obs_low = self.observation_space.low.astype(np.float64)
        self._obs_high = self.observation_space.high.astype(np.float64)
        self._obs_bounds = list(zip(self._obs_low.tolist(), self._obs_high.tolist(),
                                    strict=True))
        self._action_limit = cfg.resolved_action_limit_rad
        self._thrust_n = float(self.trim_point.thrust_n)
        # the trim a controller is given (trim-offset actions, elevator at reset)
        self._trim_delta_e_rad = self._reference_trim_delta_e_rad()
        self._check_trim_error_within_travel()
        self._servo_on = cfg.servo_enabled
        self._servo_tau_s = float(cfg.servo_time_constant_s or 0.0)
        rate = cfg.servo_rate_limit_dps
        self._servo_rate_radps = math.inf if rate is None else math.radians(rate)
        if scalar_path and n != 1:
            raise ValueError("scalar_path needs num_envs == 1")
        self.scalar_path = (n == 1) if scalar_path is None else bool(scalar_path)
        self.gust = DrydenVerticalGust(n, cfg.dt_s, cfg.turbulence_sigma_mps,
                                       cfg.turbulence_length_m)
        # white-noise channels per step: (z1, z2) for the gust, then (theta, q) sensors
        noise_channels = (2 if self.gust.enabled else 0) + (2 if cfg.sensor_noise else 0)
        self.generators = make_generators(self._seed_list(seed))
        self.noise = NoiseBlocks(self.generators, noise_channels)
        # Batch state; filled by reset().
        self.state = np.tile(self.trim_point.state, (n, 1))
        # the trim each aircraft's controller is given: the reference trim, plus a random
        # error per episode when trim_error_deg is set
        self.given_trim_rad = np.full(n, self._trim_delta_e_rad)
        self.delta_e_rad = np.full(n, self._trim_delta_e_rad)  # surface position
        self.delta_e_command_rad = self.delta_e_rad.copy()  # last (limited) command
        self.error_integral_rads = np.zeros(n)
        self.step_count = np.zeros(n, dtype=np.int64)
        self.theta_des_rad = np.zeros(n)
        self.reference_params = np.zeros((n, self.reference.n_params))
        self._theta_des_table: list[float] = []

    # ----------------------------------------------------------------- construction
    def _seed_list(self, seed: int | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        return [int(seed) + i for i in range(self.num_envs)]

    def _reference_trim_delta_e_rad(self) -> float:
        """Trim elevator of the flown condition, or of the design point (``trim_reference``)."""
        cfg = self.config
        if cfg.trim_reference == "design":
            return float(trim(cfg.phase, REFERENCE_AIRSPEED_MPS, None).delta_e_rad)
        return float(self.trim_point.delta_e_rad)

    def _check_trim_error_within_travel(self) -> None:
        """The elevator at reset (the given trim plus up to ``trim_error_deg``) must lie
        within the elevator's +-0.25 rad travel: beyond it the first step would clip a
        surface that was never there."""
        error_rad = math.radians(self.config.trim_error_deg)
        worst = abs(self._trim_delta_e_rad) + error_rad
        if worst > ELEVATOR_LIMIT_RAD:
            allowed_deg = math.degrees(ELEVATOR_LIMIT_RAD - abs(self._trim_delta_e_rad))
            raise ValueError(
                f"trim_error_deg={self.config.trim_error_deg:g} can start the elevator at "
                f"{math.copysign(worst, self._trim_delta_e_rad):+.3f} rad (trim "
                f"{self._trim_delta_e_rad:+.4f} rad), beyond its +-{ELEVATOR_LIMIT_RAD:g} rad "
                f"travel; at this trim it must be <= {allowed_deg:.2f} deg")

    @property
    def trim_delta_e_rad(self) -> float:
        """The trim elevator the controller is given (rad): see ``trim_reference``."""
        return self._trim_delta_e_rad

    def _observed_fields(self) -> tuple[str, ...]:
        """The observation's columns, in order (the one place that decides them)."""
        cfg = self.config
        fields = ["error"]
        if cfg.observation == "mdp":
            fields.append("q")
        if cfg.observe_error_integral:
            fields.append("error_integral")
        if cfg.observe_previous_action:
            fields.append("previous_action")
        return tuple(fields)

    def _make_spaces(self) -> tuple[spaces.Box, spaces.Box]:
        cfg = self.config
        limits = {"error": ERROR_LIMIT_RAD, "q": Q_LIMIT_RADPS,
                  "error_integral": cfg.error_integral_limit_rads,
                  "previous_action": ELEVATOR_LIMIT_RAD}
        high_arr = np.array([limits[f] for f in self._obs_fields], dtype=np.float32)
        limit = np.float32(cfg.resolved_action_limit_rad)
        obs_space = spaces.Box(-high_arr, high_arr, dtype=np.float32)
        act_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float32)
        return obs_space, act_space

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
        :return: observations of all N aircraft, ``(N, d)``; rows of aircraft not reset
            are their current state measured without noise (use only the reset rows).
        """
        ids = np.arange(self.num_envs) if mask is None else np.flatnonzero(mask)
        fixed = None if theta0_rad is None else np.broadcast_to(
            np.asarray(theta0_rad, dtype=np.float64), ids.shape)
        # only finite here: the faces refuse starts outside the envelope (check_theta0_deg),
        # while tests of the diverged path may start the task outside on purpose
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
            if self.config.trim_error_deg:  # drawn only when on: other streams unchanged
                bound = math.radians(self.config.trim_error_deg)
                self.given_trim_rad[i] = self._trim_delta_e_rad + rng.uniform(-bound, bound)
        self.gust.reset_from_noise(ids, gust_init)
        self.noise.restart(ids)
        self.delta_e_rad[ids] = self.given_trim_rad[ids]
        self.delta_e_command_rad[ids] = self.given_trim_rad[ids]
        self.error_integral_rads[ids] = 0.0
        self.step_count[ids] = 0
        self.theta_des_rad[ids] = self.reference.value(
            np.zeros(len(ids)), self.reference_params[ids])
        if self.scalar_path:
            self._tabulate_reference()
        err, q = measure(self.state[:, THETA], self.state[:, Q], self.theta_des_rad, 0.0,
                         None, None)
        return self._observe(err, q)

    def _tabulate_reference(self) -> None:
        """theta_des of env 0 at every step of the episode, in one call of the reference
        (each time a row of the batch), so that the scalar step reads a list."""
        k = np.arange(self.config.episode_steps + 1)
        params = np.repeat(self.reference_params[:1], len(k), axis=0)
        self._theta_des_table = self.reference.value(k * self.dt_s, params).tolist()

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, np.ndarray]]:
        """Advance every aircraft by one ``dt``.

        :param action: ``(N, 1)`` or ``(N,)`` actions in the action space.
        :return: ``obs (N, d), reward (N,), terminated (N,), truncated (N,), info`` where
            info holds ``(N,)`` arrays (``(N, 6)`` for ``state``): ``state``,
            ``theta_des_rad``, ``error_rad``, ``delta_e_rad`` (surface position at the end
            of the step), ``delta_e_command_rad`` (the limited command), ``gust_w_mps``,
            ``action_clipped``, ``diverged`` and the reward terms.
        """
        if self.scalar_path:
            obs, reward, terminated, truncated, info = self.step_single(action)
            return (np.array([obs]), np.array([reward]), np.array([terminated]),
                    np.array([truncated]), {k: np.array([v]) for k, v in info.items()})
        action = self._check_action(action)
        limit = self._action_limit
        clipped = (action < -limit) | (action > limit)
        prev = self.delta_e_command_rad
        command = self._elevator_command(np.clip(action, -limit, limit), prev,
                                         self.given_trim_rad)
        delta_e = np.clip(command, -ELEVATOR_LIMIT_RAD, ELEVATOR_LIMIT_RAD)
        clipped |= delta_e != command
        if self._servo_on:
            surface, surface_mean = servo_step(self.delta_e_rad, delta_e, self.dt_s,
                                               self._servo_tau_s, self._servo_rate_radps)
        else:
            surface = surface_mean = delta_e
        white = self.noise.draw()
        gust = self._advance_gust(white)
        new_state = rk4_step(self.state, surface_mean, self._thrust_n, gust, self.model,
                             self.dt_s)
        diverged = ~inside_envelope(new_state[:, U], new_state[:, W], new_state[:, Q],
                                    new_state[:, THETA], new_state[:, Z])
        if diverged.any():
            new_state[diverged] = self.state[diverged]  # keep the last state inside
        self.state = new_state
        self.step_count += 1
        self.theta_des_rad = self.reference.value(self.step_count * self.dt_s,
                                                  self.reference_params)
        error = new_state[:, THETA] - self.theta_des_rad
        q = new_state[:, Q]
        sigma = self.config.sensor_noise
        m_err, m_q = measure(new_state[:, THETA], q, self.theta_des_rad, sigma,
                             white[:, -2] if sigma else None, white[:, -1] if sigma else None)
        limit = self.config.error_integral_limit_rads
        self.error_integral_rads = np.clip(self.error_integral_rads + m_err * self.dt_s,
                                           -limit, limit)
        reward, terms = compute_reward(self.reward_config, error, q, delta_e, prev,
                                       self.error_integral_rads, self.trim_point.delta_e_rad)
        self.delta_e_rad = surface
        self.delta_e_command_rad = delta_e
        truncated = (self.step_count >= self.config.episode_steps) & ~diverged
        info = {"state": new_state, "theta_des_rad": self.theta_des_rad,
                "error_rad": error, "delta_e_rad": surface, "delta_e_command_rad": delta_e,
                "gust_w_mps": gust, "action_clipped": clipped, "diverged": diverged, **terms}
        return self._observe(m_err, m_q), reward, diverged, truncated, info

    def step_single(self, action: Any) -> tuple[list[float], float, bool, bool, dict[str, Any]]:
        """:meth:`step` for one aircraft on Python floats (the N = 1 fast path).

        :param action: one action (array of size 1 or a number).
        :return: ``obs`` (list of d floats), ``reward``, ``terminated``, ``truncated`` and
            ``info`` with the keys of :meth:`step` as floats / bools (``state`` a 6-tuple).
        """
        if self.num_envs != 1:
            raise ValueError(f"step_single needs num_envs == 1, this task has {self.num_envs}")
        a = self._check_action_single(action)
        limit = self._action_limit
        clipped = a < -limit or a > limit
        prev = self.delta_e_command_rad.item()
        command = self._elevator_command(min(max(a, -limit), limit), prev,
                                         self.given_trim_rad.item())
        delta_e = min(max(command, -ELEVATOR_LIMIT_RAD), ELEVATOR_LIMIT_RAD)
        clipped = clipped or delta_e != command
        if self._servo_on:
            surface, surface_mean = servo_step_scalar(self.delta_e_rad.item(), delta_e,
                                                      self.dt_s, self._servo_tau_s,
                                                      self._servo_rate_radps)
        else:
            surface = surface_mean = delta_e
        white = self.noise.draw_env(0) if self.noise.n_channels else None
        old = self.state[0].tolist()
        gust = 0.0
        if self.gust.enabled:
            airspeed = math.sqrt(old[U] * old[U] + old[W] * old[W])
            gust = self.gust.step_from_noise(airspeed, white[0], white[1]).item()
        new = rk4_step_scalar(old, surface_mean, self._thrust_n, gust, self.model, self.dt_s)
        diverged = not inside_envelope(new[U], new[W], new[Q], new[THETA], new[Z])
        if diverged:
            new = tuple(old)
        self.state[0] = new
        k = self.step_count.item() + 1
        self.step_count[0] = k
        table = self._theta_des_table
        theta_des = table[k] if k < len(table) else self.reference.value(
            np.array((k * self.dt_s,)), self.reference_params).item()
        self.theta_des_rad[0] = theta_des
        theta, q = new[THETA], new[Q]
        sigma = self.config.sensor_noise
        m_err, m_q = measure(theta, q, theta_des, sigma, white[-2] if sigma else None,
                             white[-1] if sigma else None)
        limit = self.config.error_integral_limit_rads
        integral = min(max(self.error_integral_rads.item() + m_err * self.dt_s, -limit), limit)
        self.error_integral_rads[0] = integral
        cfg = self.reward_config
        reward, rate_term, bonus, quadratic = reward_single(
            cfg, theta - theta_des, q, delta_e, prev, integral, self.trim_point.delta_e_rad)
        self.delta_e_rad[0] = surface
        self.delta_e_command_rad[0] = delta_e
        truncated = k >= self.config.episode_steps and not diverged
        info = {"state": new, "theta_des_rad": theta_des, "error_rad": theta - theta_des,
                "delta_e_rad": surface, "delta_e_command_rad": delta_e,
                "gust_w_mps": gust, "action_clipped": clipped,
                "diverged": diverged, "rate_penalty": float(rate_term), "bonus": float(bonus),
                "quadratic": float(quadratic), "alive": cfg.alive_bonus}
        return (self._observe_single(m_err, m_q, integral, delta_e), float(reward), diverged,
                truncated, info)

    # ----------------------------------------------------------------- helpers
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

    @staticmethod
    def _check_action_single(action: Any) -> float:
        if type(action) is not np.ndarray:
            action = np.asarray(action, dtype=np.float64)
        if action.size != 1:
            raise ValueError(f"expected 1 action (shape (1,)), got shape {action.shape}")
        a = float(action.item())
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {a} (NaN or inf)")
        return a

    def _elevator_command(self, action, prev, given_trim):
        """Absolute elevator command of the action mode (arrays or floats)."""
        mode = self.config.action_mode
        if mode == "absolute":
            return action
        if mode == "trim_offset":
            return given_trim + action
        return prev + action

    def _advance_gust(self, white: np.ndarray) -> np.ndarray:
        if not self.gust.enabled:
            return np.zeros(self.num_envs)
        u, w = self.state[:, U], self.state[:, W]
        return self.gust.step_from_noise(np.sqrt(u * u + w * w), white[:, 0], white[:, 1])

    def _observe(self, m_err: np.ndarray, m_q: np.ndarray) -> np.ndarray:
        values = {"error": m_err, "q": m_q, "error_integral": self.error_integral_rads,
                  "previous_action": self.delta_e_command_rad}
        cols = [values[f] for f in self._obs_fields]
        return np.clip(np.stack(cols, axis=1), self._obs_low, self._obs_high)

    def _observe_single(self, m_err: float, m_q: float, integral: float,
                        delta_e: float) -> list[float]:
        by_field = {"error": m_err, "q": m_q, "error_integral": integral,
                    "previous_action": delta_e}
        values = [by_field[f] for f in self._obs_fields]
        return [min(max(v, lo), hi) for v, (lo, hi) in zip(values, self._obs_bounds,
                                                             strict=True)]
