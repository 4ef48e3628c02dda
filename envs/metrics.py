"""Step-response and tracking metrics of pitch trajectories (the shared evaluation).

Every function works on one trajectory of uniformly or non-uniformly spaced samples
``time_s`` (s) starting at the step instant, angles in degrees, elevator in radians.
Definitions (``s = theta_des - theta0`` is the commanded step, ``e = theta - theta_des``):

* rise time: time from the first 10 % to the first 90 % crossing of the normalised
  response ``y = (theta - theta0) / s``, crossings linearly interpolated between samples;
* overshoot: ``max(0, max(y) - 1) * 100`` (% of the step), and the same in degrees
  (``overshoot_deg``), which stays readable when small steps meet disturbances;
* settling time: the last time ``|e|`` leaves the band ``max(2 % * |s|, floor)``
  (interpolated), measured from the first sample; ``None`` if the final sample is
  outside the band. The floor (:data:`SETTLING_BAND_FLOOR_DEG`, 0.005 deg, a quarter of
  the paper's tightest error bonus of 0.02 deg) keeps the band meaningful for small steps;
  it binds for steps under 0.25 deg;
* steady-state error: mean ``|e|`` over the last second (deg);
* IAE ``= int |e| dt`` (deg s), ITAE ``= int (t - t0) |e| dt`` (deg s^2), trapezoidal;
* RMS error (deg) over the samples;
* control effort ``sum |d dE|`` (rad), including the first move away from the initial
  (trim) elevator, and elevator reversals per second: sign changes of ``d dE`` between
  consecutive changes larger than :data:`REVERSAL_TOLERANCE_RAD`.

Rise time, overshoot and settling time are ``None`` (undefined) when the reference is not
constant over the trajectory (tracking) or when ``|s|`` is below
:data:`MIN_STEP_DEG` (0.05 deg), where the 10/90 % crossings and the band drown in
sensor noise and round-off; a step whose 10 % or 90 % level is never reached has
``rise_time_s=None`` as well.
"""

from __future__ import annotations

import numpy as np

#: Steps smaller than this (deg) make rise time, overshoot and settling ill-defined.
MIN_STEP_DEG = 0.05
#: Settling band is +-max(SETTLING_FRACTION * |step|, SETTLING_BAND_FLOOR_DEG).
SETTLING_FRACTION = 0.02
SETTLING_BAND_FLOOR_DEG = 0.005
#: Elevator changes below this (rad, about 6e-4 deg) do not count as reversals.
REVERSAL_TOLERANCE_RAD = 1e-5
#: Width of the window over which the steady-state error is averaged (s).
STEADY_STATE_WINDOW_S = 1.0
#: Reference variation (deg) above which a trajectory counts as tracking, not a step.
CONSTANT_REFERENCE_TOL_DEG = 1e-9


def _as_1d(name: str, values: np.ndarray, n: int | None = None) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} samples, expected {n}")
    return arr


def _first_crossing(time_s: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """Interpolated first time ``y`` reaches ``level`` from below; ``None`` if never."""
    above = np.flatnonzero(y >= level)
    if above.size == 0:
        return None
    i = int(above[0])
    if i == 0:
        return float(time_s[0])
    frac = (level - y[i - 1]) / (y[i] - y[i - 1])
    return float(time_s[i - 1] + frac * (time_s[i] - time_s[i - 1]))


def rise_time_s(
    time_s: np.ndarray, y: np.ndarray, low: float = 0.1, high: float = 0.9
) -> float | None:
    """10-90 % rise time of a normalised response ``y`` (0 at the start, 1 at the target).

    :param time_s: sample times (s), increasing.
    :param y: normalised response.
    :param low: lower fraction of the step.
    :param high: upper fraction of the step.
    :return: seconds, or ``None`` if either level is never reached.
    """
    t_low = _first_crossing(time_s, y, low)
    t_high = _first_crossing(time_s, y, high)
    if t_low is None or t_high is None:
        return None
    return t_high - t_low


def overshoot_pct(y: np.ndarray) -> float:
    """Overshoot of a normalised response, in % of the step (0 if it never passes 1)."""
    return float(max(0.0, np.max(y) - 1.0) * 100.0)


def settling_time_s(time_s: np.ndarray, abs_error: np.ndarray, band: float) -> float | None:
    """Time after which ``abs_error`` stays within ``band``, from the first sample.

    :param time_s: sample times (s).
    :param abs_error: ``|theta - theta_des|`` in the band's unit.
    :param band: half-width of the settling band.
    :return: seconds, or ``None`` if the last sample is outside the band.
    """
    outside = np.flatnonzero(abs_error > band)
    if outside.size == 0:
        return 0.0
    j = int(outside[-1])
    if j == abs_error.shape[0] - 1:
        return None
    frac = (abs_error[j] - band) / (abs_error[j] - abs_error[j + 1])
    return float(time_s[j] + frac * (time_s[j + 1] - time_s[j]) - time_s[0])


def integral_errors(time_s: np.ndarray, error_deg: np.ndarray) -> dict[str, float]:
    """IAE (deg s), ITAE (deg s^2) and RMS (deg) of a pitch error, trapezoidal in time."""
    t = time_s - time_s[0]
    abs_e = np.abs(error_deg)
    return {
        "iae_deg_s": float(np.trapezoid(abs_e, t)),
        "itae_deg_s2": float(np.trapezoid(t * abs_e, t)),
        "rms_error_deg": float(np.sqrt(np.mean(error_deg**2))),
    }


def steady_state_error_deg(
    time_s: np.ndarray, error_deg: np.ndarray, window_s: float = STEADY_STATE_WINDOW_S
) -> float:
    """Mean ``|error|`` over the last ``window_s`` seconds (deg)."""
    last = time_s >= time_s[-1] - window_s - 1e-12
    return float(np.mean(np.abs(error_deg[last])))


def control_effort_rad(delta_e_rad: np.ndarray) -> float:
    """Total elevator travel ``sum |d dE|`` (rad); the first sample is the starting elevator."""
    return float(np.sum(np.abs(np.diff(delta_e_rad))))


def reversals_per_s(
    time_s: np.ndarray, delta_e_rad: np.ndarray, tol_rad: float = REVERSAL_TOLERANCE_RAD
) -> float:
    """Elevator direction reversals per second: sign changes of successive ``d dE``.

    Changes with ``|d dE| <= tol_rad`` are skipped, so a settled, constant elevator (or
    round-off jitter on it) does not count.
    """
    d = np.diff(delta_e_rad)
    d = d[np.abs(d) > tol_rad]
    n_rev = int(np.count_nonzero(np.sign(d[1:]) != np.sign(d[:-1])))
    duration = float(time_s[-1] - time_s[0])
    return n_rev / duration if duration > 0 else 0.0


def step_metrics(
    time_s: np.ndarray,
    theta_deg: np.ndarray,
    theta_des_deg: np.ndarray,
    delta_e_rad: np.ndarray | None = None,
    theta0_deg: float | None = None,
) -> dict[str, float | None]:
    """All metrics of one trajectory (see the module docstring for the definitions).

    :param time_s: ``(T,)`` sample times (s), the first at the step instant.
    :param theta_deg: ``(T,)`` true pitch angle (deg).
    :param theta_des_deg: ``(T,)`` reference (deg).
    :param delta_e_rad: ``(T,)`` elevator, first sample the starting elevator; ``None``
        skips the effort metrics.
    :param theta0_deg: start of the step; defaults to ``theta_deg[0]``.
    :return: dict of floats, ``None`` where undefined.
    """
    t = _as_1d("time_s", time_s)
    n = t.shape[0]
    if n < 2:
        raise ValueError(f"need at least 2 samples, got {n}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("time_s must be strictly increasing")
    theta = _as_1d("theta_deg", theta_deg, n)
    theta_des = _as_1d("theta_des_deg", theta_des_deg, n)
    error = theta - theta_des
    out: dict[str, float | None] = {}
    out.update(_step_shape(t, theta, theta_des, theta0_deg))
    out["steady_state_error_deg"] = steady_state_error_deg(t, error)
    out.update(integral_errors(t, error))
    out["max_abs_error_deg"] = float(np.max(np.abs(error)))
    if delta_e_rad is not None:
        de = _as_1d("delta_e_rad", delta_e_rad, n)
        out["control_effort_rad"] = control_effort_rad(de)
        out["reversals_per_s"] = reversals_per_s(t, de)
    return out


def _step_shape(
    t: np.ndarray, theta: np.ndarray, theta_des: np.ndarray, theta0_deg: float | None
) -> dict[str, float | None]:
    """Rise time, overshoot, settling time; ``None`` for tracking or tiny steps."""
    undefined: dict[str, float | None] = {
        "step_deg": None,
        "rise_time_s": None,
        "overshoot_pct": None,
        "overshoot_deg": None,
        "settling_time_s": None,
    }
    if np.ptp(theta_des) > CONSTANT_REFERENCE_TOL_DEG:
        return undefined
    target = float(theta_des[-1])
    theta0 = float(theta[0] if theta0_deg is None else theta0_deg)
    step = target - theta0
    if abs(step) < MIN_STEP_DEG:
        return {**undefined, "step_deg": step}
    y = (theta - theta0) / step
    band = max(SETTLING_FRACTION * abs(step), SETTLING_BAND_FLOOR_DEG)
    overshoot = overshoot_pct(y)
    return {
        "step_deg": step,
        "rise_time_s": rise_time_s(t, y),
        "overshoot_pct": overshoot,
        "overshoot_deg": overshoot / 100.0 * abs(step),
        "settling_time_s": settling_time_s(t, np.abs(theta - target), band),
    }
