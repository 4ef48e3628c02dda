"""Desired-pitch signals theta_des(t), batched over N envs, in rad.

Every reference is a small frozen dataclass with

* ``n_params``: how many per-episode random numbers it needs (0 for deterministic ones);
* ``sample(rng, n) -> (n, n_params)`` float array, drawn at each episode start (the
  task stores an (N, n_params) array and overwrites the rows of the envs it resets);
* ``value(t_s, params=None) -> theta_des_rad``: ``t_s`` is the time since each env's
  episode start, (N,) [s]; ``params`` the (N, n_params) draws (ignored if n_params = 0).

Constructors take degrees and seconds; values come out in radians. ``make_reference``
builds one from a Reference, a number (constant, deg), a name, or a dict
``{"kind": name, **params}``.

The named ``"tracking"`` sequence (``TRACKING_REFERENCE``) is this project's stand-in for
the paper's Fig. 7 variable-theta tracking, whose exact signal the paper does not give.
Over ``TRACKING_EPISODE_SECONDS = 20`` s: 1 deg for 0-3 s (the paper's constant target,
so theta0 in [0, 2] deg starts nearby), 2 deg for 3-6 s, 0 deg for 6-9 s, -1 deg for
9-12 s, then from 12 s a sine of amplitude 1 deg and period 8 s about 0 deg, one full
cycle up to 20 s. Steps of 1-2 deg up and down, a negative attitude, and a smooth
signal of frequency below the short-period mode (0.79 rad/s against about 1 rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "REFERENCE_KINDS",
    "TRACKING_EPISODE_SECONDS",
    "TRACKING_REFERENCE",
    "ConstantReference",
    "RampReference",
    "RandomStepsReference",
    "Reference",
    "SineReference",
    "StepsReference",
    "SumReference",
    "make_reference",
]


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _positive(name: str, value: float) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return value


def _floats(name: str, values) -> tuple[float, ...]:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}")
    return tuple(_finite(name, v) for v in values)


class Reference:
    """Base class: a deterministic reference needs no per-episode parameters."""

    n_params: int = 0

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.empty((int(n), 0))

    def value(self, t_s, params: np.ndarray | None = None) -> np.ndarray:
        raise NotImplementedError


@dataclass(frozen=True)
class ConstantReference(Reference):
    """theta_des = theta_deg, always (the paper's 1 deg by default)."""

    theta_deg: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "theta_deg", _finite("theta_deg", self.theta_deg))

    def value(self, t_s, params=None):
        return np.full(np.shape(t_s), math.radians(self.theta_deg))


@dataclass(frozen=True)
class StepsReference(Reference):
    """Piecewise constant: values_deg[i] for times_s[i] <= t < times_s[i+1].

    ``times_s`` strictly increasing; before ``times_s[0]`` the first value holds.
    """

    times_s: tuple[float, ...] = (0.0, 2.5)
    values_deg: tuple[float, ...] = (1.0, 2.0)

    def __post_init__(self):
        times, values = _floats("times_s", self.times_s), _floats("values_deg", self.values_deg)
        if not times or len(times) != len(values):
            raise ValueError("times_s and values_deg must be non-empty and of equal length")
        if any(b <= a for a, b in zip(times, times[1:], strict=False)):
            raise ValueError(f"times_s must be strictly increasing, got {times}")
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "values_deg", values)

    def value(self, t_s, params=None):
        idx = np.searchsorted(np.asarray(self.times_s), t_s, side="right") - 1
        return np.radians(np.asarray(self.values_deg))[np.maximum(idx, 0)]


@dataclass(frozen=True)
class RampReference(Reference):
    """start_deg until t_start_s, then rising at rate_degps until t_end_s (None: never
    stops), then held."""

    start_deg: float = 0.0
    rate_degps: float = 0.5
    t_start_s: float = 0.0
    t_end_s: float | None = None

    def __post_init__(self):
        for name in ("start_deg", "rate_degps", "t_start_s"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if self.t_end_s is not None:
            object.__setattr__(self, "t_end_s", _finite("t_end_s", self.t_end_s))
            if self.t_end_s < self.t_start_s:
                raise ValueError("t_end_s must be >= t_start_s")

    def value(self, t_s, params=None):
        span = np.inf if self.t_end_s is None else self.t_end_s - self.t_start_s
        dt = np.clip(np.asarray(t_s, dtype=float) - self.t_start_s, 0.0, span)
        return np.radians(self.start_deg + self.rate_degps * dt)


@dataclass(frozen=True)
class SineReference(Reference):
    """offset + amplitude sin(2 pi (t - t_start) / period + phase) for t >= t_start_s,
    ``offset_deg`` before. ``random_phase`` draws the phase uniformly per episode."""

    offset_deg: float = 1.0
    amplitude_deg: float = 1.0
    period_s: float = 4.0
    phase_deg: float = 0.0
    t_start_s: float = 0.0
    random_phase: bool = False

    def __post_init__(self):
        for name in ("offset_deg", "amplitude_deg", "phase_deg", "t_start_s"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        object.__setattr__(self, "period_s", _positive("period_s", self.period_s))
        object.__setattr__(self, "n_params", 1 if self.random_phase else 0)

    def sample(self, rng, n):
        if not self.random_phase:
            return np.empty((int(n), 0))
        return rng.uniform(0.0, 2.0 * np.pi, size=(int(n), 1))

    def value(self, t_s, params=None):
        dt = np.asarray(t_s, dtype=float) - self.t_start_s
        phase = math.radians(self.phase_deg)
        if self.random_phase:
            if params is None:
                raise ValueError("SineReference(random_phase=True) needs its sampled params")
            phase = phase + np.asarray(params)[:, 0]
        wave = np.sin(2.0 * np.pi * dt / self.period_s + phase)
        out = self.offset_deg + self.amplitude_deg * np.where(dt >= 0, wave, 0.0)
        return np.radians(out)


@dataclass(frozen=True)
class RandomStepsReference(Reference):
    """A new level every ``hold_s``, uniform in [low_deg, high_deg], drawn per episode.

    ``first_deg`` fixes the first level (None: random too). Levels are drawn for
    ``max_time_s``; after that the last level holds.
    """

    low_deg: float = -2.0
    high_deg: float = 2.0
    hold_s: float = 2.0
    first_deg: float | None = None
    max_time_s: float = 20.0

    def __post_init__(self):
        object.__setattr__(self, "low_deg", _finite("low_deg", self.low_deg))
        object.__setattr__(self, "high_deg", _finite("high_deg", self.high_deg))
        if self.high_deg < self.low_deg:
            raise ValueError("high_deg must be >= low_deg")
        object.__setattr__(self, "hold_s", _positive("hold_s", self.hold_s))
        object.__setattr__(self, "max_time_s", _positive("max_time_s", self.max_time_s))
        if self.first_deg is not None:
            object.__setattr__(self, "first_deg", _finite("first_deg", self.first_deg))
        object.__setattr__(self, "n_params", int(math.ceil(self.max_time_s / self.hold_s)))

    def sample(self, rng, n):
        levels = rng.uniform(self.low_deg, self.high_deg, size=(int(n), self.n_params))
        if self.first_deg is not None:
            levels[:, 0] = self.first_deg
        return np.radians(levels)

    def value(self, t_s, params=None):
        if params is None:
            raise ValueError("RandomStepsReference needs its sampled params")
        params = np.asarray(params)
        idx = np.floor(np.asarray(t_s, dtype=float) / self.hold_s).astype(np.int64)
        idx = np.clip(idx, 0, self.n_params - 1)
        return params[np.arange(params.shape[0]), idx]


@dataclass(frozen=True)
class SumReference(Reference):
    """The sum of several references; their params are concatenated in order."""

    parts: tuple[Reference, ...] = ()

    def __post_init__(self):
        parts = tuple(make_reference(p) for p in self.parts)
        if not parts:
            raise ValueError("SumReference needs at least one part")
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "n_params", sum(p.n_params for p in parts))

    def sample(self, rng, n):
        return np.concatenate([p.sample(rng, n) for p in self.parts], axis=1)

    def value(self, t_s, params=None):
        total, start = 0.0, 0
        for p in self.parts:
            sub = None if params is None else np.asarray(params)[:, start:start + p.n_params]
            total = total + p.value(t_s, sub)
            start += p.n_params
        return total


REFERENCE_KINDS: dict[str, type[Reference]] = {
    "constant": ConstantReference,
    "steps": StepsReference,
    "ramp": RampReference,
    "sine": SineReference,
    "random_steps": RandomStepsReference,
    "sum": SumReference,
}


def _valid_names() -> list[str]:
    return sorted(REFERENCE_KINDS) + sorted(_NAMED)


def make_reference(spec: Reference | str | float | dict[str, Any]) -> Reference:
    """A Reference from itself, a constant in deg, a name, or {"kind": name, **params}."""
    if isinstance(spec, Reference):
        return spec
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return ConstantReference(theta_deg=spec)
    if isinstance(spec, str):
        if spec in _NAMED:
            return _NAMED[spec]
        if spec in REFERENCE_KINDS and spec != "sum":
            return REFERENCE_KINDS[spec]()
        raise ValueError(f"unknown reference {spec!r}; valid: {_valid_names()}")
    if isinstance(spec, dict):
        params = dict(spec)
        kind = params.pop("kind", None)
        if kind in _NAMED:
            if params:
                raise ValueError(f"named reference {kind!r} takes no parameters: {sorted(params)}")
            return _NAMED[kind]
        if kind not in REFERENCE_KINDS:
            raise ValueError(f"unknown reference kind {kind!r}; valid: {_valid_names()}")
        cls = REFERENCE_KINDS[kind]
        valid = set(cls.__dataclass_fields__)
        unknown = sorted(set(params) - valid)
        if unknown:
            raise ValueError(f"unknown {kind} reference parameter(s) {unknown}; "
                             f"valid: {sorted(valid)}")
        params = {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}
        return cls(**params)
    raise ValueError(f"reference spec must be a Reference, number, name or dict, got {spec!r}")


TRACKING_EPISODE_SECONDS = 20.0
TRACKING_REFERENCE = SumReference((
    StepsReference(times_s=(0.0, 3.0, 6.0, 9.0, 12.0), values_deg=(1.0, 2.0, 0.0, -1.0, 0.0)),
    SineReference(offset_deg=0.0, amplitude_deg=1.0, period_s=8.0, t_start_s=12.0),
))

_NAMED: dict[str, Reference] = {"tracking": TRACKING_REFERENCE}
