"""Schedules for the exploration rate and learning rate, built on SB3's ``LinearSchedule``.

A schedule is any callable of ``progress_remaining`` (1 at the start of training, 0 at the
end), exactly as in SB3. ``TabularQ`` accepts a float (constant) or such a callable for both
``epsilon`` and ``learning_rate`` and checks them at construction with :func:`check_schedule`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule

Schedule = Callable[[float], float]

# Progress values at which a schedule is probed to reject bad values at construction.
_PROBES = np.linspace(1.0, 0.0, 11)
#: ``(schedule keyword, DQN-style initial, final, fraction keywords)`` of TabularQ
EXPLORATION_KEYWORDS = (
    "epsilon", "exploration_initial_eps", "exploration_final_eps", "exploration_fraction"
)
LEARNING_RATE_KEYWORDS = (
    "learning_rate", "learning_rate_initial", "learning_rate_final", "learning_rate_fraction"
)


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


def schedule_from_keywords(
    value: float | Schedule | None,
    initial: float | None,
    final: float | None,
    fraction: float | None,
    names: tuple[str, str, str, str],
    default: float,
    high: float = 1.0,
) -> float | Schedule:
    """One schedule from either ``value`` or DQN-style ``initial``/``final``/``fraction``.

    As in SB3's DQN (``exploration_initial_eps``, ``exploration_final_eps``,
    ``exploration_fraction``), the three keywords describe a linear move from ``initial`` to
    ``final`` over the first ``fraction`` of training, then ``final``; ``fraction`` defaults
    to 1.0 (the whole training). They exist so that a schedule can be written in a YAML file.

    :param value: the explicit constant or schedule (``None``: not given)
    :param initial: the value at the start of training (``None``: not given)
    :param final: the value from ``fraction`` of training on (``None``: not given)
    :param fraction: the fraction of training in (0, 1] over which the value moves
    :param names: the parameter names ``(value, initial, final, fraction)`` for the messages
    :param default: the constant used when nothing is given
    :param high: the largest allowed ``initial``/``final``
    :raises ValueError: if ``value`` and a keyword are both given, ``initial`` or ``final``
        is missing, or a keyword is non-finite or out of range
    """
    keywords = {names[1]: initial, names[2]: final, names[3]: fraction}
    given = [k for k, v in keywords.items() if v is not None]
    if not given:
        return default if value is None else value
    if value is not None:
        raise ValueError(
            f"give either {names[0]} or {'/'.join(names[1:])}, not both "
            f"(got {names[0]}={value!r} and {', '.join(given)})"
        )
    missing = [k for k in names[1:3] if keywords[k] is None]
    if missing:
        raise ValueError(f"{' and '.join(missing)} must be given with {', '.join(given)}")
    checked = {}
    for key, val in keywords.items():
        if val is None:
            continue
        if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
            raise ValueError(f"{key} must be a number, got {val!r}")
        checked[key] = float(val)
        if not np.isfinite(checked[key]):
            raise ValueError(f"{key} must be finite, got {val}")
    for key in names[1:3]:
        if not 0.0 <= checked[key] <= high:
            raise ValueError(f"{key} must be in [0, {high}], got {checked[key]}")
    end_fraction = checked.get(names[3], 1.0)
    if not 0.0 < end_fraction <= 1.0:
        raise ValueError(f"{names[3]} must be in (0, 1], got {end_fraction}")
    return linear_schedule(checked[names[1]], checked[names[2]], end_fraction)


def resolve_schedule_keywords(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with any DQN-style schedule keywords replaced by the ``learning_rate`` /
    ``epsilon`` schedule they describe (for ``TabularQ.load(..., **kwargs)``, which sets
    attributes rather than calling ``__init__``).

    :param kwargs: keyword arguments, possibly with ``exploration_*``/``learning_rate_*``
    :raises ValueError: as :func:`schedule_from_keywords`
    """
    out = dict(kwargs)
    for names in (LEARNING_RATE_KEYWORDS, EXPLORATION_KEYWORDS):
        if any(out.get(k) is not None for k in names[1:]):
            value = out.pop(names[0], None)
            initial, final, fraction = (out.pop(k, None) for k in names[1:])
            out[names[0]] = schedule_from_keywords(value, initial, final, fraction, names, 0.1)
        else:  # nothing given (None is "not given", as in __init__): keep the saved one
            for k in names:
                if out.get(k, 0) is None:
                    del out[k]
    return out
