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

Compiled: the step of all N aircraft is one numba call (:func:`envs.step_kernel.task_step`),
a loop over the batch calling the per-aircraft functions in which the physics is written
once (:mod:`envs.dynamics`, :mod:`envs.servo`, :mod:`envs.turbulence`, :mod:`envs.reward`).
Resets, the refill of the noise blocks and the reference table stay in Python. One aircraft
(:meth:`PitchTrackingTask.step_single`, the gymnasium env) takes the same call.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
from gymnasium import spaces

from . import step_kernel as kernel
from .aircraft import ELEVATOR_LIMIT_RAD, REFERENCE_AIRSPEED_MPS
from .dynamics import THETA, Q, make_flight_model
from .random_streams import NoiseBlocks, make_generators
from .references import Reference, make_reference
from .reward import COMPUTED_TERM_NAMES, TERM_NAMES, RewardConfig, get_reward_config
from .task_config import (
    ACTION_MODES,
    DEFAULT_SENSOR_NOISE,
    DEFAULT_TURBULENCE_SIGMA_MPS,
    ERROR_LIMIT_RAD,
    OBSERVATION_FIELD_UNITS,
    OBSERVATIONS,
    Q_LIMIT_RADPS,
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
    "OBSERVATION_FIELD_UNITS",
    "OBSERVATIONS",
    "PitchTrackingTask",
    "TRIM_REFERENCES",
    "TaskConfig",
    "given_trim_delta_e_rad",
    "inside_envelope",
    "make_task_config",
]

ALPHA_LIMIT_RAD = kernel.ALPHA_LIMIT_RAD
THETA_LIMIT_RAD = kernel.THETA_LIMIT_RAD
#: memory of one aircraft besides its noise blocks (bytes): its numpy Generator (~0.9 kB) and
#: its rows of the batch arrays and of a step's temporaries (~1.2 kB, VecEnv infos included);
#: a reference with random parameters adds its theta_des table (8 bytes a step of an episode)
GENERATOR_BYTES = 900
STATE_AND_STEP_BYTES = 1200


def given_trim_delta_e_rad(config: TaskConfig) -> float:
    """The trim elevator a controller flying ``config`` is given (rad): the trim of the flown
    condition, or with ``trim_reference="design"`` the trim of the phase's design point
    (160 m/s at the default altitude), which is all a controller flying off design may know.
    Trim-offset actions offset it and the elevator starts there at reset.

    :param config: the task's configuration.
    """
    if config.trim_reference == "design":
        return float(trim(config.phase, REFERENCE_AIRSPEED_MPS, None).delta_e_rad)
    return float(trim(config.phase, config.airspeed_mps, config.altitude_m).delta_e_rad)


def estimated_bytes(num_envs: int, config: TaskConfig, block_steps: int = 128) -> int:
    """Memory a batch of ``num_envs`` aircraft takes (within a factor 2; tests check it).

    :param num_envs: batch size N
    :param config: the task configuration (turbulence and sensor noise add noise blocks)
    :param block_steps: steps per white-noise block (see :class:`NoiseBlocks`)
    """
    channels = (2 if config.turbulence_sigma_mps > 0.0 else 0) + (2 if config.sensor_noise else 0)
    per_env = GENERATOR_BYTES + STATE_AND_STEP_BYTES + 8 * block_steps * channels
    if make_reference(config.reference).n_params:
        per_env += 8 * (config.episode_steps + 1)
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

    Floats give a bool, arrays an array of bools (the compiled
    :func:`envs.step_kernel.inside_envelope_one`). NaN is outside.
    """
    if all(np.ndim(v) == 0 for v in (u, w, q, theta, z)):
        return kernel.inside_envelope_one(float(u), float(w), float(q), float(theta), float(z))
    columns = [np.ascontiguousarray(c, dtype=np.float64).reshape(-1)
               for c in np.broadcast_arrays(u, w, q, theta, z)]
    out = np.empty(columns[0].shape, dtype=bool)
    kernel.inside_envelope_batch(*columns, out)
    return out.reshape(np.shape(np.broadcast_arrays(u, w, q, theta, z)[0]))


class PitchTrackingTask:
    """N aircraft tracking a pitch reference; see the module docstring.

    :param num_envs: batch size N.
    :param config: the task configuration.
    :param seed: seeds ``seed, seed + 1, ...`` for the N aircraft (``None``: fresh entropy).
    """

    def __init__(self, num_envs: int, config: TaskConfig | None = None,
                 seed: int | None = None):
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
        self._obs_fields = cfg.observed_fields
        self.observation_space, self.action_space = self._make_spaces()
        self._obs_low = self.observation_space.low.astype(np.float64)
        self._obs_high = self.observation_space.high.astype(np.float64)
        self._obs_codes = np.array([kernel.OBS_CODES[f] for f in self._obs_fields])
        self._action_limit = cfg.resolved_action_limit_rad
        self._thrust_n = float(self.trim_point.thrust_n)
        # the trim a controller is given (trim-offset actions, elevator at reset)
        self._trim_delta_e_rad = given_trim_delta_e_rad(cfg)
        self._check_trim_error_within_travel()
        self.gust = DrydenVerticalGust(n, cfg.dt_s, cfg.turbulence_sigma_mps,
                                       cfg.turbulence_length_m)
        # white-noise channels per step: (z1, z2) for the gust, then (theta, q) sensors
        noise_channels = (2 if self.gust.enabled else 0) + (2 if cfg.sensor_noise else 0)
        self.generators = make_generators(self._seed_list(seed))
        self.noise = NoiseBlocks(self.generators, noise_channels)
        self._kernel_params = self._pack_params()
        self._reward_arrays = self.reward_config.kernel_arrays
        self._alive = np.full(n, self.reward_config.alive_bonus)
        self._alive.flags.writeable = False  # the same every step: shared, read-only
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
        # theta_des of every env (one shared row for a deterministic reference) at every step
        self._table_stride = 1 if self.reference.n_params else 0
        self._theta_des_table = np.zeros((n if self._table_stride else 1, 0))
        self._set_table_columns(cfg.episode_steps + 1)
        self._max_step_bound = 0  # >= every env's step_count
        self._refill_due = False

    # ----------------------------------------------------------------- construction
    def _seed_list(self, seed: int | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        return [int(seed) + i for i in range(self.num_envs)]

    def _pack_params(self) -> np.ndarray:
        cfg, gust = self.config, self.gust
        rate = cfg.servo_rate_limit_dps
        return kernel.pack_params(
            cfg.dt_s, self._action_limit, cfg.action_mode, cfg.servo_enabled,
            float(cfg.servo_time_constant_s or 0.0),
            math.inf if rate is None else math.radians(rate), self._thrust_n, gust.enabled,
            gust.dt_s / gust.length_scale_m, gust.output_gains[0], gust.output_gains[1],
            cfg.sensor_noise, cfg.error_integral_limit_rads, cfg.episode_steps,
            float(self.trim_point.delta_e_rad))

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

    # ----------------------------------------------------------------- reference table
    def _reference_rows(self, ids: np.ndarray, columns: int) -> np.ndarray:
        """theta_des of the aircraft ``ids`` at steps ``0 .. columns - 1``, ``(len(ids), columns)``,
        in one call of the reference (``k * dt`` is the time the step gives it)."""
        t = np.arange(columns) * self.dt_s
        params = np.repeat(self.reference_params[ids], columns, axis=0)
        return self.reference.value(np.tile(t, len(ids)), params).reshape(len(ids), columns)

    def _set_table_columns(self, columns: int) -> None:
        """(Re)build the whole table with ``columns`` steps (at construction, or when an
        episode runs past the table: the faces reset at truncation, direct users may not)."""
        rows = np.arange(len(self._theta_des_table))
        self._theta_des_table = self._reference_rows(rows, columns)

    def _ensure_table_covers_next_step(self) -> None:
        columns = self._theta_des_table.shape[1]
        if self._max_step_bound + 1 < columns:
            return
        self._max_step_bound = int(self.step_count.max())
        if self._max_step_bound + 1 >= columns:
            self._set_table_columns(max(2 * columns, self._max_step_bound + 2))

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
        # each env's draws in the order of the module docstring, one kind at a time over the
        # reset envs (each generator still sees its own draws in the same order)
        gens = [self.generators[i] for i in ids.tolist()]
        theta0 = np.array([g.uniform(low, high) for g in gens])  # drawn even when fixed
        self.state[ids] = self.trim_point.state
        self.state[ids, THETA] = theta0 if fixed is None else fixed
        if self.reference.n_params and gens:
            self.reference_params[ids] = np.concatenate(
                [self.reference.sample(g, 1) for g in gens])
        gust_init = np.zeros((len(ids), 2))
        # with no trim error between them, the gust's start and the noise block are one draw
        one_draw = self.gust.enabled and not self.config.trim_error_deg
        if self.gust.enabled and not one_draw:
            for k, g in enumerate(gens):
                g.standard_normal(out=gust_init[k])
        if self.config.trim_error_deg:  # drawn only when on: other streams unchanged
            bound = math.radians(self.config.trim_error_deg)
            self.given_trim_rad[ids] = self._trim_delta_e_rad + np.array(
                [g.uniform(-bound, bound) for g in gens])
        self.noise.restart(ids, lead=gust_init if one_draw else None)
        self.gust.reset_from_noise(ids, gust_init)
        self.delta_e_rad[ids] = self.given_trim_rad[ids]
        self.delta_e_command_rad[ids] = self.given_trim_rad[ids]
        self.error_integral_rads[ids] = 0.0
        self.step_count[ids] = 0
        if mask is None:
            self._max_step_bound = 0
        if self._table_stride:
            self._theta_des_table[ids] = self._reference_rows(ids,
                                                              self._theta_des_table.shape[1])
        self.theta_des_rad[ids] = self._theta_des_table[ids * self._table_stride, 0]
        error = self.state[:, THETA] - self.theta_des_rad  # noise-free at reset
        return self._observe(error, self.state[:, Q])

    # ----------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                 np.ndarray, dict[str, np.ndarray]]:
        """Advance every aircraft by one ``dt`` (one call of the compiled step).

        :param action: ``(N, 1)`` or ``(N,)`` actions in the action space.
        :return: ``obs (N, d), reward (N,), terminated (N,), truncated (N,), info`` where
            info holds ``(N,)`` arrays (``(N, 6)`` for ``state``): ``state``,
            ``theta_des_rad``, ``error_rad``, ``delta_e_rad`` (surface position at the end
            of the step), ``delta_e_command_rad`` (the limited command), ``gust_w_mps``,
            ``action_clipped``, ``diverged`` and the reward terms.
        """
        actions = self._check_action(action)
        if self._refill_due:
            self.noise.refill_exhausted()
        if self._max_step_bound + 1 >= self._theta_des_table.shape[1]:
            self._ensure_table_covers_next_step()
        n = self.num_envs
        new_state = np.empty((n, 6))
        floats = np.empty((kernel.N_FLOAT_ROWS, n))
        flags = np.empty((3, n), dtype=bool)
        obs = np.empty((n, len(self._obs_fields)))
        reward_arrays = self._reward_arrays
        exhausted = kernel.task_step(
            actions, self.state, new_state, self.delta_e_rad, self.delta_e_command_rad,
            self.error_integral_rads, self.given_trim_rad, self.step_count, self.gust.x1,
            self.gust.x2, self.noise.blocks, self.noise.cursor, self._theta_des_table,
            self._table_stride, self.model.constants, reward_arrays[0], reward_arrays[1],
            reward_arrays[2], self._kernel_params, self._obs_codes, self._obs_low,
            self._obs_high, floats, flags, obs)
        self._refill_due = exhausted > 0
        self._max_step_bound += 1
        self.state = new_state
        self.theta_des_rad = floats[kernel.ROW_THETA_DES]
        self.delta_e_rad = surface = floats[kernel.ROW_SURFACE]
        self.delta_e_command_rad = command = floats[kernel.ROW_COMMAND]
        self.error_integral_rads = floats[kernel.ROW_INTEGRAL]
        diverged = flags[kernel.ROW_DIVERGED]
        info = {"state": new_state, "theta_des_rad": self.theta_des_rad,
                "error_rad": floats[kernel.ROW_ERROR], "delta_e_rad": surface,
                "delta_e_command_rad": command, "gust_w_mps": floats[kernel.ROW_GUST],
                "action_clipped": flags[kernel.ROW_CLIPPED], "diverged": diverged,
                **{name: floats[kernel.ROW_OF_TERM[name]] for name in COMPUTED_TERM_NAMES},
                "alive": self._alive}
        return (obs, floats[kernel.ROW_REWARD], diverged, flags[kernel.ROW_TRUNCATED], info)

    def step_single(self, action: Any) -> tuple[list[float], float, bool, bool, dict[str, Any]]:
        """:meth:`step` of a one-aircraft task, on Python numbers (the gymnasium face).

        :param action: one action (array of size 1 or a number).
        :return: ``obs`` (list of d floats), ``reward``, ``terminated``, ``truncated`` and
            ``info`` with the keys of :meth:`step` as floats / bools (``state`` a list).
        """
        if self.num_envs != 1:
            raise ValueError(f"step_single needs num_envs == 1, this task has {self.num_envs}")
        obs, reward, terminated, truncated, info = self.step(action)
        out = {key: value[0].tolist() for key, value in info.items()}
        return obs[0].tolist(), reward.item(), terminated.item(), truncated.item(), out

    # ----------------------------------------------------------------- helpers
    def _check_action(self, action: np.ndarray) -> np.ndarray:
        """The actions as an ``(N,)`` float array (float32 kept), after checking them."""
        a = action if type(action) is np.ndarray else np.asarray(action, dtype=np.float64)
        if a.dtype != np.float32 and a.dtype != np.float64:
            a = a.astype(np.float64)
        if a.size != self.num_envs:
            raise ValueError(f"expected {self.num_envs} actions (shape ({self.num_envs}, 1)), "
                             f"got shape {a.shape}")
        a = a.reshape(self.num_envs)
        if kernel.first_non_finite(a) >= 0:
            raise ValueError(f"action must be finite, got NaN or inf at env(s) "
                             f"{np.flatnonzero(~np.isfinite(a)).tolist()}")
        return a

    def _observe(self, m_err: np.ndarray, m_q: np.ndarray) -> np.ndarray:
        values = {"error": m_err, "q": m_q, "error_integral": self.error_integral_rads,
                  "previous_action": self.delta_e_command_rad}
        cols = [values[f] for f in self._obs_fields]
        return np.clip(np.stack(cols, axis=1), self._obs_low, self._obs_high)
