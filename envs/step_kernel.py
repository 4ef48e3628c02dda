"""The compiled step of the pitch-tracking task: one numba call advances the whole batch.

:func:`task_step` is a loop over the N aircraft; for each it runs, in the order of
:mod:`envs.task` (items 1-6 of its docstring), the per-aircraft functions that hold the
physics, each written once: the elevator command, :func:`envs.servo.servo_one`,
:func:`envs.turbulence.dryden_step_one`, :func:`envs.dynamics.rk4_one`,
:func:`inside_envelope_one`, the reference read from its table, the measurement,
:func:`envs.reward.reward_one` and the observation. Everything the loop needs comes in
as arrays (the task's configuration packed by :func:`pack_params`), everything it gives
out is written into arrays the caller allocates, so one step costs one call from Python
whatever N is.

What stays in Python (:class:`envs.task.PitchTrackingTask`): resets (rare; they draw the
initial state from each env's numpy ``Generator``), the refill of an env's white-noise
block (:class:`envs.random_streams.NoiseBlocks`, once every ``block_steps`` steps), and
the reference table (each env's theta_des at every step of its episode, filled at reset).
So the random numbers and their order are those of the numpy implementation, and a seed
gives the same episodes.

Compiled with ``@njit(cache=True)``: the first call in a fresh environment compiles (a few
seconds) and writes the machine code to numba's cache beside the sources; later processes
load it. ``NUMBA_DISABLE_JIT=1`` runs the same source as plain Python (slow; the tests use
it as the oracle of the compiled code).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .aircraft import ELEVATOR_LIMIT_RAD
from .dynamics import rk4_one
from .reward import COMPUTED_TERM_NAMES, N_REWARD_OUTPUTS, reward_one
from .servo import servo_one
from .task_config import (
    ACTION_MODES,
    AIRSPEED_RANGE_MPS,
    ALTITUDE_LIMIT_M,
    Q_LIMIT_RADPS,
    THETA_LIMIT_DEG,
)
from .turbulence import dryden_step_one

ALPHA_LIMIT_RAD = math.radians(30.0)
THETA_LIMIT_RAD = math.radians(THETA_LIMIT_DEG)
_TAN_ALPHA_LIMIT = math.tan(ALPHA_LIMIT_RAD)
_V_LOW2 = AIRSPEED_RANGE_MPS[0] ** 2
_V_HIGH2 = AIRSPEED_RANGE_MPS[1] ** 2

#: the observation's columns, as codes in ``obs_fields``
OBS_CODES = {"error": 0, "q": 1, "error_integral": 2, "previous_action": 3}
#: rows of the float output block of :func:`task_step`; after ``ROW_REWARD`` come the
#: computed reward terms, one row each in the order of ``COMPUTED_TERM_NAMES``
(ROW_THETA_DES, ROW_ERROR, ROW_SURFACE, ROW_COMMAND, ROW_GUST, ROW_INTEGRAL,
 ROW_REWARD) = range(7)
ROW_OF_TERM = {name: ROW_REWARD + 1 + j for j, name in enumerate(COMPUTED_TERM_NAMES)}
N_FLOAT_ROWS = ROW_REWARD + N_REWARD_OUTPUTS
#: rows of the bool output block
ROW_CLIPPED, ROW_DIVERGED, ROW_TRUNCATED = range(3)
#: entries of the parameter vector (:func:`pack_params`)
(P_DT, P_ACTION_LIMIT, P_MODE, P_SERVO_ON, P_TAU, P_RATE, P_THRUST, P_GUST_ON, P_H_PER_MPS,
 P_C1, P_C2, P_SENSOR_NOISE, P_INTEGRAL_LIMIT, P_EPISODE_STEPS, P_TRIM) = range(15)
N_PARAMS = 15


@njit(cache=True)
def inside_envelope_one(u: float, w: float, q: float, theta: float, z: float) -> bool:
    """True where one aircraft is inside the physical envelope (:mod:`envs.task`, item 6).

    NaN compares False, so a non-finite state is outside.
    """
    v2 = u * u + w * w
    # |atan2(w, u)| < 30 deg  <=>  u > 0 and |w| < u tan(30 deg), without the atan2
    return ((u > 0.0) and (abs(w) < u * _TAN_ALPHA_LIMIT) and (abs(theta) < THETA_LIMIT_RAD)
            and (abs(q) < Q_LIMIT_RADPS) and (v2 > _V_LOW2) and (v2 < _V_HIGH2)
            and (z < 0.0) and (z > -ALTITUDE_LIMIT_M))


@njit(cache=True)
def inside_envelope_batch(u, w, q, theta, z, out) -> None:
    """:func:`inside_envelope_one` for ``(N,)`` arrays, into ``out`` (bool)."""
    for i in range(u.shape[0]):
        out[i] = inside_envelope_one(u[i], w[i], q[i], theta[i], z[i])


def pack_params(dt_s: float, action_limit_rad: float, action_mode: str, servo_on: bool,
                servo_tau_s: float, servo_rate_radps: float, thrust_n: float, gust_on: bool,
                gust_h_per_mps: float, gust_c1: float, gust_c2: float, sensor_noise: float,
                error_integral_limit_rads: float, episode_steps: int,
                true_trim_delta_e_rad: float) -> np.ndarray:
    """The task's configuration as the float vector :func:`task_step` reads (``P_*``).

    :param true_trim_delta_e_rad: trim of the flown condition (the reward's elevator offset)
    """
    values = (dt_s, action_limit_rad, ACTION_MODES.index(action_mode), servo_on, servo_tau_s,
              servo_rate_radps, thrust_n, gust_on, gust_h_per_mps, gust_c1, gust_c2,
              sensor_noise, error_integral_limit_rads, episode_steps, true_trim_delta_e_rad)
    params = np.array([float(v) for v in values])
    params.flags.writeable = False
    return params


@njit(cache=True)
def first_non_finite(actions) -> int:
    """Index of the first NaN or infinite action, or -1."""
    for i in range(actions.shape[0]):
        if not math.isfinite(actions[i]):
            return i
    return -1


@njit(cache=True)
def task_step(actions, state, new_state, surface, command, integral, given_trim, step_count,
              gust_x1, gust_x2, noise_blocks, noise_cursor, theta_des_table, table_stride,
              constants, reward_params, err_bonuses, q_bonuses, params, obs_fields,
              obs_low, obs_high, floats, flags, obs) -> int:
    """Advance every aircraft by one step (see :mod:`envs.task` for the model).

    Reads ``state`` ``(N, 6)``, the surface positions, last commands and error integrals
    ``(N,)`` and writes the new ones to ``new_state``, ``floats[ROW_SURFACE]``,
    ``floats[ROW_COMMAND]``, ``floats[ROW_INTEGRAL]``; advances in place ``step_count``,
    the gust states and the noise cursors. ``obs`` ``(N, d)`` gets the observation
    (columns ``obs_fields``, limited to ``[obs_low, obs_high]``), ``floats`` ``(10, N)``
    and ``flags`` ``(3, N)`` the per-step values (``ROW_*``).

    :param actions: ``(N,)`` actions, finite (the caller checks with
        :func:`first_non_finite`)
    :param noise_blocks: ``(N, block_steps, channels)`` white noise: ``(z1, z2)`` of the
        gust when it is on, then ``(n_theta, n_q)`` of the sensors when they are noisy
    :param theta_des_table: ``theta_des`` of row ``i * table_stride`` at step ``k`` in
        column ``k`` (enough columns: the caller extends it)
    :return: how many envs used up their noise block (the caller refills them before the
        next step)
    """
    n = state.shape[0]
    dt = params[P_DT]
    limit = params[P_ACTION_LIMIT]
    mode = int(params[P_MODE])
    servo_on = params[P_SERVO_ON] != 0.0
    gust_on = params[P_GUST_ON] != 0.0
    sigma = params[P_SENSOR_NOISE]
    integral_limit = params[P_INTEGRAL_LIMIT]
    episode_steps = params[P_EPISODE_STEPS]
    n_channels = noise_blocks.shape[2]
    block_steps = noise_blocks.shape[1]
    exhausted = 0
    for i in range(n):
        # 1. the elevator command
        a = float(actions[i])
        clipped = a < -limit or a > limit
        prev = command[i]
        a = min(max(a, -limit), limit)
        if mode == 0:  # absolute
            cmd = a
        elif mode == 1:  # trim_offset
            cmd = given_trim[i] + a
        else:  # incremental
            cmd = prev + a
        delta_e = min(max(cmd, -ELEVATOR_LIMIT_RAD), ELEVATOR_LIMIT_RAD)
        clipped = clipped or delta_e != cmd
        # 2. servo, gust, rigid body
        if servo_on:
            end, mean = servo_one(surface[i], delta_e, dt, params[P_TAU], params[P_RATE])
        else:
            end = mean = delta_e
        c = noise_cursor[i]
        gust = 0.0
        if gust_on:
            u0, w0 = state[i, 0], state[i, 1]
            gust_x1[i], gust_x2[i], gust = dryden_step_one(
                gust_x1[i], gust_x2[i], math.sqrt(u0 * u0 + w0 * w0), noise_blocks[i, c, 0],
                noise_blocks[i, c, 1], params[P_H_PER_MPS], params[P_C1], params[P_C2])
        u, w, q, th, x, z = rk4_one(state[i, 0], state[i, 1], state[i, 2], state[i, 3],
                                    state[i, 4], state[i, 5], mean, params[P_THRUST], gust,
                                    constants, dt)
        diverged = not inside_envelope_one(u, w, q, th, z)
        if diverged:  # keep the last state inside the envelope
            u, w, q, th, x, z = (state[i, 0], state[i, 1], state[i, 2], state[i, 3],
                                 state[i, 4], state[i, 5])
        new_state[i, 0], new_state[i, 1], new_state[i, 2] = u, w, q
        new_state[i, 3], new_state[i, 4], new_state[i, 5] = th, x, z
        # 3. the reference
        k = step_count[i] + 1
        step_count[i] = k
        theta_des = theta_des_table[i * table_stride, k]
        # 5. the measurement (4. the reward below uses the true values)
        m_theta, m_q = th, q
        if sigma != 0.0:
            m_theta = th * (1.0 + sigma * noise_blocks[i, c, n_channels - 2])
            m_q = q * (1.0 + sigma * noise_blocks[i, c, n_channels - 1])
        if n_channels > 0:
            noise_cursor[i] = c + 1
            if c + 1 == block_steps:
                exhausted += 1
        m_err = m_theta - theta_des
        integ = min(max(integral[i] + m_err * dt, -integral_limit), integral_limit)
        error = th - theta_des
        rewards = reward_one(error, q, delta_e, prev, integ, params[P_TRIM], reward_params,
                             err_bonuses, q_bonuses)
        for j in range(obs_fields.shape[0]):
            f = obs_fields[j]
            if f == 0:
                v = m_err
            elif f == 1:
                v = m_q
            elif f == 2:
                v = integ
            else:
                v = delta_e
            obs[i, j] = min(max(v, obs_low[j]), obs_high[j])
        floats[ROW_THETA_DES, i] = theta_des
        floats[ROW_ERROR, i] = error
        floats[ROW_SURFACE, i] = end
        floats[ROW_COMMAND, i] = delta_e
        floats[ROW_GUST, i] = gust
        floats[ROW_INTEGRAL, i] = integ
        for j in range(N_REWARD_OUTPUTS):  # the reward, then its computed terms
            floats[ROW_REWARD + j, i] = rewards[j]
        flags[ROW_CLIPPED, i] = clipped
        flags[ROW_DIVERGED, i] = diverged
        flags[ROW_TRUNCATED, i] = k >= episode_steps and not diverged
    return exhausted
