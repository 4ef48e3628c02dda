"""Schedules for the exploration rate and learning rate, built on SB3's ``LinearSchedule``.

A schedule is any callable of ``progress_remaining`` (1 at the start of training, 0 at the
end), exactly as in SB3. ``TabularQ`` accepts a float (constant) or such a callable for both
``epsilon`` and ``learning_rate`` and checks them at construction with :func:`check_schedule`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

Schedule = Callable[[float], float]

# Progress values at which a schedule is probed to reject bad values at construction.
_PROBES = np.linspace(1.0, 0.0, 11)


def linear_schedule(start: float, end: float, end_fraction: float = 1.0) -> LinearSchedule:
    """Linear interpolation from ``start`` to ``end`` over the first ``end_fraction`` of training.

    :param start: value at the start of training
    :param end: value from ``end_fraction`` of training on
    :param end_fraction: fraction of training over which the value moves (1.0 = all of it)
    """
    if not 0.0 < end_fraction <= 1.0:
        raise ValueError(f"end_fraction must be in (0, 1], got {end_fraction}")
    return LinearSchedule(float(start), float(end), float(end_fraction))


def constant_schedule(value: float) -> ConstantSchedule:
    """:param value: the constant value"""
    return ConstantSchedule(float(value))


def check_schedule(
    value: float | Schedule, name: str, low: float, high: float = np.inf
) -> FloatSchedule:
    """Wrap ``value`` as an SB3 ``FloatSchedule`` after checking it stays in ``[low, high]``.

    The schedule is probed at 11 progress values from 1 to 0.

    :param value: a constant or a callable of ``progress_remaining``
    :param name: the parameter name used in the error message
    :param low: smallest allowed value
    :param high: largest allowed value
    :raises ValueError: if a probed value is non-finite or outside ``[low, high]``
    """
    if not (callable(value) or isinstance(value, (int, float, np.floating, np.integer))):
        raise ValueError(f"{name} must be a float or a schedule callable, got {value!r}")
    sched = FloatSchedule(value)
    for p in _PROBES:
        try:
            v = sched(float(p))
        except Exception as exc:  # a broken user callable: say which parameter
            raise ValueError(f"{name} schedule failed at progress_remaining={p}: {exc}") from exc
        if not np.isfinite(v) or v < low or v > high:
            raise ValueError(
                f"{name} must stay in [{low}, {high}], but the schedule gives {v} at "
                f"progress_remaining={p:.1f}"
            )
    return sched
