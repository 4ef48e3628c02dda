"""Elevator actuator: a rate-limited first-order servo, solved exactly over a step.

Model (optional, off by default; :class:`envs.task.TaskConfig` fields
``servo_time_constant_s`` = tau and ``servo_rate_limit_dps`` = R)::

    d(delta)/dt = sat_R((c - delta) / tau)

with ``c`` the commanded elevator (already limited to the +-0.25 rad travel) and ``delta``
the surface position. Without a rate limit it is the first-order lag
``delta += (c - delta) (1 - exp(-dt / tau))``; with ``tau = 0`` it is a pure rate limiter.

dt-independence: the command is held over a control step, and for a held command the ODE
above has a closed-form solution (a ramp at R while ``|c - delta| > R tau``, then the
exponential), which :func:`servo_one` evaluates (compiled by numba, per elevator).
Solving it exactly, rather than applying the lag and clipping the change to ``R dt`` per
step, makes the servo a semigroup: ten steps of 0.01 s with the same command land on exactly
the position of one step of 0.1 s, so a table trained at 10 Hz and flown at 100 Hz holding
its decisions sees the same actuator.
The rigid body is integrated (RK4) with the elevator held at the *mean* surface position
over the step (also in closed form), which gives the step's pitching-moment impulse exactly
(Cm is linear in delta_e).

Values for a regional jet (:data:`REGIONAL_JET_TIME_CONSTANT_S`,
:data:`REGIONAL_JET_RATE_LIMIT_DPS`): hydraulic elevator actuators are usually modelled as a
first-order lag of about 0.05 s (a 20 rad/s bandwidth, well above the Chaka-50's short
period of about 1.2 rad/s) with a surface rate limit of 30-60 deg/s. We take tau = 0.05 s,
the usual textbook figure (Stevens & Lewis model the F-16's elevator actuator as
20.2/(s + 20.2), tau = 0.0495 s, with a 60 deg/s limit), and 40 deg/s: a regional jet's
surfaces move slower than a fighter's, and the lower limit is the honest one for a
controller that asks for a lot of elevator rate (at 40 deg/s the elevator needs 0.7 s to
cross its +-14 deg travel).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "REGIONAL_JET_RATE_LIMIT_DPS",
    "REGIONAL_JET_TIME_CONSTANT_S",
    "servo_one",
    "servo_step",
    "servo_step_scalar",
]

#: Time constant of the regional-jet elevator actuator used by the servo evaluation sets (s).
REGIONAL_JET_TIME_CONSTANT_S = 0.05
#: Surface rate limit of that actuator (deg/s).
REGIONAL_JET_RATE_LIMIT_DPS = 40.0


@njit(cache=True)
def servo_one(delta_rad: float, command_rad: float, dt_s: float, tau_s: float,
              rate_radps: float) -> tuple[float, float]:
    """Surface position of one elevator after ``dt_s`` with the command held, and its mean
    over the step: the closed form of the module docstring, written once.

    :param delta_rad: surface position at the start of the step (rad).
    :param command_rad: held command (rad).
    :param dt_s: step (s), > 0.
    :param tau_s: time constant (s), >= 0 (0: no lag).
    :param rate_radps: rate limit (rad/s), > 0 (``math.inf``: none). ``tau_s = 0`` and no
        rate limit is no servo at all (position = command).
    :return: ``(position at the end, mean position over the step)``.
    """
    err = command_rad - delta_rad
    if err == 0.0:
        return command_rad, command_rad
    a = abs(err)
    sign = 1.0 if err > 0.0 else -1.0
    if math.isinf(rate_radps):
        if tau_s == 0.0:
            return command_rad, command_rad
        k = math.exp(-dt_s / tau_s)
        return command_rad - err * k, command_rad - err * (tau_s * (1.0 - k) / dt_s)
    r = rate_radps
    t_ramp = max(a - r * tau_s, 0.0) / r  # time spent on the rate limit
    t1 = min(t_ramp, dt_s)
    ramp_area = a * t1 - 0.5 * r * t1 * t1  # integral of |error| over the ramp
    a1 = a - r * t1  # |error| when the ramp ends (or at dt)
    if dt_s <= t_ramp:
        a_end, lag_area = a1, 0.0
    elif tau_s > 0.0:
        k = math.exp(-(dt_s - t1) / tau_s)
        a_end, lag_area = a1 * k, a1 * tau_s * (1.0 - k)
    else:
        a_end, lag_area = 0.0, 0.0
    return command_rad - sign * a_end, command_rad - sign * ((ramp_area + lag_area) / dt_s)


@njit(cache=True)
def _servo_batch(delta, command, dt_s, tau_s, rate_radps, end, mean):
    for i in range(delta.shape[0]):
        end[i], mean[i] = servo_one(delta[i], command[i], dt_s, tau_s, rate_radps)


def servo_step(delta_rad: np.ndarray, command_rad: np.ndarray, dt_s: float,
               tau_s: float, rate_radps: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`servo_one` for a batch: ``(N,)`` positions and commands, arguments as there.

    :return: ``(position at the end, mean position over the step)``, both ``(N,)``.
    """
    delta = np.ascontiguousarray(delta_rad, dtype=np.float64).reshape(-1)
    command = np.ascontiguousarray(np.broadcast_to(np.asarray(command_rad, dtype=np.float64),
                                                   delta.shape))
    end, mean = np.empty_like(delta), np.empty_like(delta)
    _servo_batch(delta, command, float(dt_s), float(tau_s), float(rate_radps), end, mean)
    return end, mean


def servo_step_scalar(delta_rad: float, command_rad: float, dt_s: float, tau_s: float,
                      rate_radps: float) -> tuple[float, float]:
    """:func:`servo_one` on Python numbers (kept for callers of the earlier name)."""
    return servo_one(float(delta_rad), float(command_rad), float(dt_s), float(tau_s),
                     float(rate_radps))
