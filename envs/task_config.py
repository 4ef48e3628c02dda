"""Configuration of the pitch-tracking task (:class:`TaskConfig`) and its keyword front end.

Split from :mod:`envs.task` so that the task module holds only the dynamics of a step;
``envs.task`` re-exports everything here.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np

from .aircraft import ELEVATOR_LIMIT_RAD, REFERENCE_AIRSPEED_MPS

OBSERVATIONS = ("mdp", "pomdp")
ACTION_MODES = ("absolute", "trim_offset", "incremental")
#: Where the trim elevator of ``action_mode="trim_offset"`` (and the elevator at reset) comes
#: from: the flown condition, or the design point (cruise or take-off at 160 m/s and the
#: default altitude), which is all a controller flying off design may know.
TRIM_REFERENCES = ("flown", "design")
DEFAULT_TURBULENCE_SIGMA_MPS = 10.0
DEFAULT_SENSOR_NOISE = 0.1
#: Every observation column the task can have, in the order it puts them, with its unit;
#: which of them a configuration observes is :attr:`TaskConfig.observed_fields`.
OBSERVATION_FIELD_UNITS = {"error": "rad (theta - theta_des)", "q": "rad/s (q)",
                           "error_integral": "rad s (error integral)",
                           "previous_action": "rad (previous elevator)"}
# Observation-space limits (sensor ranges); the envelope terminates well inside them.
ERROR_LIMIT_RAD = math.pi
Q_LIMIT_RADPS = 5.0
# The physical envelope (see envs.task): an aircraft outside it terminates its episode, so a
# start or a trim condition outside it is refused.
THETA_LIMIT_DEG = 60.0
AIRSPEED_RANGE_MPS = (40.0, 400.0)
ALTITUDE_LIMIT_M = 20000.0
RESET_OPTIONS = ("theta0_deg",)


def check_theta0_deg(theta0_deg: Any, name: str = "theta0_deg") -> None:
    """Raise ``ValueError`` unless every initial pitch angle lies inside the envelope.

    :param theta0_deg: one angle or several (deg)
    :param name: the option or field named in the message
    """
    values = np.asarray(theta0_deg, dtype=np.float64)
    inside = np.isfinite(values) & (np.abs(values) < THETA_LIMIT_DEG)
    if not inside.all():
        bad = values[~inside] if values.ndim else values
        raise ValueError(
            f"{name} must lie inside the envelope, (-{THETA_LIMIT_DEG:g}, {THETA_LIMIT_DEG:g}) "
            f"deg (an aircraft starting outside terminates at once), got {bad.tolist()}"
        )


def check_reset_options(options: Mapping[str, Any] | None) -> None:
    """Raise ``ValueError`` for unknown reset options or a ``theta0_deg`` outside the envelope.

    :param options: the options of one env's next reset (``None``: none)
    """
    if not options:
        return
    unknown = sorted(set(options) - set(RESET_OPTIONS))
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid: {RESET_OPTIONS}")
    theta0 = options.get("theta0_deg")
    if theta0 is not None:
        if isinstance(theta0, (bool, np.bool_)) or not isinstance(theta0, numbers.Real):
            raise ValueError(f"reset option theta0_deg must be one number (deg) per env, got "
                             f"{theta0!r}")
        check_theta0_deg(theta0)


@dataclass(frozen=True)
class TaskConfig:
    """Everything that defines the task (see :mod:`envs.task`).

    :param phase: derivative set, ``"cruise"`` or ``"takeoff"``.
    :param observation: ``"mdp"`` ([error, q]) or ``"pomdp"`` ([error]).
    :param observe_error_integral: append the integral of the measured error (rad s),
        limited to +-``error_integral_limit_rads``.
    :param observe_previous_action: append the elevator commanded at the previous step (rad;
        the applied one unless the servo is on).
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
    :param servo_time_constant_s: time constant of the elevator actuator (s); ``None`` or 0:
        no lag (see :mod:`envs.servo`; 0.05 s for a regional jet).
    :param servo_rate_limit_dps: surface rate limit of the actuator (deg/s); ``None``: no
        limit (40 deg/s for a regional jet). With both ``None`` the elevator moves instantly,
        as in the paper.
    :param trim_reference: ``"flown"`` (the trim of this condition) or ``"design"`` (the trim
        of the phase's design point, 160 m/s at the default altitude): the elevator that
        ``action_mode="trim_offset"`` offsets, and the elevator at reset. ``"design"`` is how
        a controller flies off design: it is never told the true trim.
    :param trim_error_deg: half-width (deg) of a uniform random error added, per episode, to
        the trim a controller is given (trim-offset actions and the elevator at reset); 0:
        none. Trains a controller to find the trim itself.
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
    servo_time_constant_s: float | None = None
    servo_rate_limit_dps: float | None = None
    trim_reference: str = "flown"
    trim_error_deg: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.phase, str):
            raise ValueError(f"phase must be a name, got {self.phase!r}")
        for name in ("turbulence_sigma_mps", "turbulence_length_m", "sensor_noise",
                     "episode_seconds", "dt_s", "airspeed_mps", "error_integral_limit_rads",
                     "trim_error_deg"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name} must be a number, got {value!r}")
        for name in ("observe_error_integral", "observe_previous_action"):
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{name} must be True or False, got {value!r}")
        self._check_trim_condition()
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"unknown observation {self.observation!r}; valid: {OBSERVATIONS}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {self.action_mode!r}; valid: {ACTION_MODES}")
        for name in ("turbulence_sigma_mps", "sensor_noise", "trim_error_deg"):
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
        self._check_servo()
        if self.trim_reference not in TRIM_REFERENCES:
            raise ValueError(f"unknown trim_reference {self.trim_reference!r}; valid: "
                             f"{TRIM_REFERENCES}")
        low, high = self.theta0_range_deg
        if not (math.isfinite(low) and math.isfinite(high) and low <= high):
            raise ValueError(f"theta0_range_deg must be finite with low <= high, got "
                             f"{self.theta0_range_deg}")
        check_theta0_deg(self.theta0_range_deg, "theta0_range_deg")

    def _check_trim_condition(self) -> None:
        """The trim airspeed and altitude must lie inside the envelope (open intervals)."""
        v_low, v_high = AIRSPEED_RANGE_MPS
        if not v_low < self.airspeed_mps < v_high:
            raise ValueError(f"airspeed_mps must lie in ({v_low:g}, {v_high:g}) m/s (the "
                             f"envelope), got {self.airspeed_mps}")
        altitude = self.altitude_m
        if altitude is None:
            return
        if isinstance(altitude, bool) or not isinstance(altitude, numbers.Real) or not (
                0.0 < altitude < ALTITUDE_LIMIT_M):
            raise ValueError(f"altitude_m must be None or lie in (0, {ALTITUDE_LIMIT_M:g}) m "
                             f"(the envelope), got {altitude!r}")

    def _check_servo(self) -> None:
        for name, low_ok in (("servo_time_constant_s", 0.0), ("servo_rate_limit_dps", None)):
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise ValueError(f"{name} must be a number or None, got {value!r}")
            if not math.isfinite(value) or value < 0.0 or (low_ok is None and value == 0.0):
                need = ">= 0 (0: no lag)" if low_ok is not None else "> 0 (None: no limit)"
                raise ValueError(f"{name} must be finite and {need}, got {value}")
        rate = self.servo_rate_limit_dps
        # the servo divides by the rate in rad/s: 5e-324 deg/s passes "> 0" but is 0 there
        if rate is not None and (math.radians(rate) == 0.0
                                 or not math.isfinite(1.0 / math.radians(rate))):
            raise ValueError(f"servo_rate_limit_dps={rate} is too small to compute with (its "
                             f"inverse in s/rad overflows); None: no limit")

    @property
    def servo_enabled(self) -> bool:
        """True when the elevator goes through the actuator model (a lag or a rate limit)."""
        return bool(self.servo_time_constant_s) or self.servo_rate_limit_dps is not None

    @property
    def observed_fields(self) -> tuple[str, ...]:
        """The observation's columns, in order (the one place that decides them): the error
        theta - theta_des, then q (``"mdp"``), the error integral and the previous elevator
        when observed (units: :data:`OBSERVATION_FIELD_UNITS`)."""
        observed = {"error": True, "q": self.observation == "mdp",
                    "error_integral": self.observe_error_integral,
                    "previous_action": self.observe_previous_action}
        return tuple(f for f in OBSERVATION_FIELD_UNITS if observed[f])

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
