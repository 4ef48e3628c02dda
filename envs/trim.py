"""Trim (steady, wings-level, level flight) and linear longitudinal modes of the Chaka-50.

Trim
----
At airspeed V and altitude h the unknowns are the angle of attack alpha, the elevator
delta_e and the thrust T. Level flight (flight-path angle gamma = 0) fixes
``theta = alpha``, ``u = V cos(alpha)``, ``w = V sin(alpha)``, ``q = 0``; the three
equations ``u_dot = w_dot = q_dot = 0`` of :mod:`envs.dynamics` (the very function the
simulation integrates, no gust) are solved with ``scipy.optimize.fsolve`` and checked to a
residual below 1e-8 (m/s^2, m/s^2, rad/s^2). In wind axes the same balance reads
``T cos(alpha) = D`` and ``T sin(alpha) + L = m g``.

Default altitude
----------------
The paper states no altitude. :func:`default_altitude_m` returns the ISA altitude where
the model's own trim alpha equals Table 2's 0.39 deg (``brentq`` on 0-20 km; about
4.1 km for cruise at 160 m/s). The take-off derivative set uses the same rule (about
3.4 km at 160 m/s): it gives a regular trim (alpha 0.39 deg, small negative elevator), and
keeping alpha fixed means a comparison of the two sets changes the aerodynamics, not the
flight condition. 160 m/s is not a real take-off speed either way; the take-off column is
used as a model-variation test case.

What differs from Table 2 (reported, not fudged): Table 2's delta_e = -2.28 deg leaves
``Cm = +0.097`` at alpha = 0.39 deg, so it is no equilibrium of Table 1; the model's own trim
elevator is about -1.35 deg. Table 2's thrust, 21,433 "lbs", is in newtons: it matches the
drag at Table 2's alpha and delta_e near 3.8 km.

Linear modes
------------
:func:`linearize` differentiates the state derivative at trim by central differences
(controls fixed at trim, no gust). :func:`longitudinal_modes` takes the 4x4 block over
``(u, w, q, theta)`` (the classical longitudinal model, altitude frozen), and splits its
eigenvalues by magnitude: the larger pair is the short period, the smaller the phugoid.
Including z adds the slow height mode through the density gradient and shifts the phugoid
a little; ``linearize(trim_point, (U, W, Q, THETA, Z))`` gives that 5x5 matrix.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq, fsolve

from .aircraft import PAPER_TRIM, REFERENCE_AIRSPEED_MPS, get_derivatives
from .atmosphere import isa_density_scalar
from .dynamics import N_STATES, THETA, FlightModel, Q, U, W, state_derivative

TRIM_TOLERANCE = 1e-8
_THRUST_SCALE_N = 1.0e4  # unknowns are (alpha, delta_e, T / 1e4): similar magnitudes
_ALTITUDE_BRACKET_M = (0.0, 20000.0)
# Central-difference steps per state (u, w, q, theta, x, z) and control (delta_e, thrust).
_STATE_STEPS = (1e-4, 1e-4, 1e-6, 1e-6, 1e-2, 1e-2)
_CONTROL_STEPS = (1e-6, 1.0)


@dataclass(frozen=True, eq=False)
class TrimPoint:
    """A solved trim condition (SI units; ``state`` and ``residual`` are read-only)."""

    phase: str
    airspeed_mps: float
    altitude_m: float
    alpha_rad: float
    delta_e_rad: float
    thrust_n: float
    state: np.ndarray  # (6,) u, w, q, theta, x, z
    residual: np.ndarray  # (3,) u_dot, w_dot, q_dot at the solution

    @property
    def alpha_deg(self) -> float:
        return math.degrees(self.alpha_rad)

    @property
    def delta_e_deg(self) -> float:
        return math.degrees(self.delta_e_rad)

    @property
    def model(self) -> FlightModel:
        return FlightModel(derivatives=get_derivatives(self.phase))


def _level_state(alpha: float, airspeed: float, altitude: float) -> np.ndarray:
    return np.array(
        [airspeed * math.cos(alpha), airspeed * math.sin(alpha), 0.0, alpha, 0.0, -altitude]
    )


def _residual(x: np.ndarray, model: FlightModel, airspeed: float, altitude: float) -> np.ndarray:
    alpha, delta_e, thrust = x[0], x[1], x[2] * _THRUST_SCALE_N
    state = _level_state(alpha, airspeed, altitude)[None, :]
    return state_derivative(state, delta_e, thrust, 0.0, model)[0, :3]


def _initial_guess(model: FlightModel, airspeed: float, altitude: float) -> np.ndarray:
    """Small-angle linear solution of the lift and moment balances, drag for thrust."""
    d, a = model.derivatives, model.airframe
    qbar_s = 0.5 * isa_density_scalar(altitude) * airspeed**2 * a.wing_area_m2
    cl_needed = a.mass_kg * model.gravity_mps2 / qbar_s
    u_term = (airspeed - model.reference_airspeed_mps) / model.reference_airspeed_mps
    lhs = np.array([[d.CLa, d.CLde], [d.Cma, d.Cmde]])
    rhs = np.array([cl_needed - d.CL0 - d.CLu * u_term, -d.Cm0 - d.Cmu * u_term])
    alpha, delta_e = np.linalg.solve(lhs, rhs)
    drag = qbar_s * (d.CD0 + d.CDa * abs(alpha) + d.CDde * abs(delta_e) + d.CDu * u_term)
    return np.array([alpha, delta_e, drag / _THRUST_SCALE_N])


def _solve(phase: str, airspeed: float, altitude: float) -> TrimPoint:
    if not airspeed > 0.0:
        raise ValueError(f"airspeed must be > 0 m/s, got {airspeed}")
    model = FlightModel(derivatives=get_derivatives(phase))
    x0 = _initial_guess(model, airspeed, altitude)
    x, _, ier, msg = fsolve(
        _residual, x0, args=(model, airspeed, altitude), xtol=1e-14, full_output=True
    )
    res = _residual(x, model, airspeed, altitude)
    if not np.all(np.abs(res) < TRIM_TOLERANCE):
        raise RuntimeError(
            f"no trim for phase={phase!r}, V={airspeed} m/s, h={altitude} m: "
            f"residual {res} ({msg.strip()})"
        )
    state = _level_state(x[0], airspeed, altitude)
    state.setflags(write=False)
    res.setflags(write=False)
    return TrimPoint(
        phase,
        float(airspeed),
        float(altitude),
        float(x[0]),
        float(x[1]),
        float(x[2] * _THRUST_SCALE_N),
        state,
        res,
    )


@lru_cache(maxsize=64)
def default_altitude_m(phase: str = "cruise", airspeed: float = REFERENCE_AIRSPEED_MPS) -> float:
    """ISA altitude where the model's trim alpha equals Table 2's 0.39 deg.

    :raises ValueError: for an unknown phase, or when no altitude in 0-20 km gives it.
    """
    get_derivatives(phase)
    target = math.radians(PAPER_TRIM["alpha_deg"])

    def excess(h: float) -> float:
        return _solve(phase, airspeed, h).alpha_rad - target

    lo, hi = _ALTITUDE_BRACKET_M
    if excess(lo) * excess(hi) > 0.0:
        raise ValueError(
            f"trim alpha never equals {PAPER_TRIM['alpha_deg']} deg between {lo:.0f} and "
            f"{hi:.0f} m at {airspeed} m/s ({phase}); pass the altitude explicitly"
        )
    return float(brentq(excess, lo, hi, xtol=1e-7, rtol=1e-14))


@lru_cache(maxsize=64)
def trim(
    phase: str = "cruise", airspeed: float = REFERENCE_AIRSPEED_MPS, altitude: float | None = None
) -> TrimPoint:
    """Trim the aircraft in level flight.

    :param phase: derivative set, ``"cruise"`` or ``"takeoff"``.
    :param airspeed: true airspeed, m/s.
    :param altitude: ISA altitude, m; ``None`` uses :func:`default_altitude_m`.
    :return: the trim point (cached: treat it as read-only).
    """
    if altitude is None:
        altitude = default_altitude_m(phase, airspeed)
    return _solve(phase, float(airspeed), float(altitude))


def cruise_trim_delta_e_rad() -> float:
    """Elevator deflection that trims the cruise flight condition (rad)."""
    return float(trim(phase="cruise").delta_e_rad)


def linearize(
    point: TrimPoint, states: Sequence[int] = (U, W, Q, THETA)
) -> tuple[np.ndarray, np.ndarray]:
    """Central-difference Jacobians of the state derivative at a trim point.

    :param point: the trim point.
    :param states: state indices kept (rows and columns), default ``(u, w, q, theta)``.
    :return: ``A`` (k, k) and ``B`` (k, 2) with columns ``(delta_e, thrust)``.
    """
    model = point.model
    idx = list(states)
    base = np.asarray(point.state, dtype=np.float64)

    def f(state: np.ndarray, delta_e: float, thrust: float) -> np.ndarray:
        return state_derivative(state[None, :], delta_e, thrust, 0.0, model)[0, idx]

    a = np.empty((len(idx), len(idx)))
    for col, i in enumerate(idx):
        step = np.zeros(N_STATES)
        step[i] = _STATE_STEPS[i]
        plus = f(base + step, point.delta_e_rad, point.thrust_n)
        minus = f(base - step, point.delta_e_rad, point.thrust_n)
        a[:, col] = (plus - minus) / (2.0 * _STATE_STEPS[i])
    b = np.empty((len(idx), 2))
    for col, (de, dt) in enumerate(((_CONTROL_STEPS[0], 0.0), (0.0, _CONTROL_STEPS[1]))):
        plus = f(base, point.delta_e_rad + de, point.thrust_n + dt)
        minus = f(base, point.delta_e_rad - de, point.thrust_n - dt)
        b[:, col] = (plus - minus) / (2.0 * _CONTROL_STEPS[col])
    return a, b


def mode_properties(root: complex) -> tuple[float, float]:
    """Natural frequency (rad/s) and damping ratio of ``-zeta wn +/- i wn sqrt(1 - zeta^2)``."""
    wn = abs(root)
    return wn, (-root.real / wn if wn > 0.0 else 0.0)


@dataclass(frozen=True, eq=False)
class LongitudinalModes:
    """Short-period and phugoid roots (1/s, upper root first) of the 4x4 model at trim."""

    short_period: tuple[complex, complex]
    phugoid: tuple[complex, complex]
    a_matrix: np.ndarray  # (4, 4) over (u, w, q, theta)
    b_matrix: np.ndarray  # (4, 2) columns (delta_e, thrust)
    trim: TrimPoint


def _pair(roots: np.ndarray) -> tuple[complex, complex]:
    ordered = sorted((complex(r) for r in roots), key=lambda r: (-r.imag, -r.real))
    return ordered[0], ordered[1]


@lru_cache(maxsize=64)
def longitudinal_modes(
    phase: str = "cruise", airspeed: float = REFERENCE_AIRSPEED_MPS, altitude: float | None = None
) -> LongitudinalModes:
    """Linear longitudinal modes at trim (arguments as :func:`trim`)."""
    point = trim(phase, airspeed, altitude)
    a, b = linearize(point)
    roots = np.linalg.eigvals(a)
    roots = roots[np.argsort(-np.abs(roots), kind="stable")]
    for m in (a, b):
        m.setflags(write=False)
    return LongitudinalModes(_pair(roots[:2]), _pair(roots[2:]), a, b, point)
