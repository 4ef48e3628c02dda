"""Longitudinal rigid-body dynamics of the Chaka-50 and the fixed-step RK4 integrator.

State and axes
--------------
The state of one aircraft is ``(u, w, q, theta, x, z)`` (columns ``U, W, Q, THETA, X, Z``
of an ``(N, 6)`` float64 array): body-axis velocities u (forward) and w (down) in m/s,
pitch rate q in rad/s (positive nose up), pitch angle theta in rad, and the inertial
position x (north), z (down) in m. Altitude is h = -z. The paper's 6-DoF equations
(Eqs. 1-2, 4-6) with the lateral states at rest (v = p = r = phi = psi = 0) and no lateral
aerodynamics (the paper gives none) reduce exactly to::

    u_dot     = -q w + (X_aero + T) / m - g sin(theta)
    w_dot     =  q u +  Z_aero      / m + g cos(theta)
    q_dot     =  M_aero / Iyy                       (Ix = Iz terms vanish with p = r = 0)
    theta_dot =  q
    x_dot     =  u cos(theta) + w sin(theta)
    z_dot     = -u sin(theta) + w cos(theta)

Thrust T acts along the body x axis with no moment (the paper's assumption).

Aerodynamics (paper Eq. 3, corrected)
-------------------------------------
Each coefficient is linear in the regressor ``[1, alpha, alphadot c/(2 V1), (u - u1)/u1,
q c/(2 V1), delta_e]`` with Table 1's derivatives; the alpha-dot derivatives are not
given and are zero. Corrections to the printed Eq. 3:

* forces are ``qbar S C`` and the moment ``qbar S c Cm``; the printed ``qbar S c`` on all
  three rows is a typo (it would scale the forces by the 1.216 m chord);
* the speed term is the perturbation ``(u - u1)/u1`` (Roskam's form), not ``u/V1``, which
  would shift CL0 by CLu at trim;
* the drag uses ``|alpha|`` and ``|delta_e|`` (the paper says so in the text).

CL and CD act in wind axes, perpendicular and opposite to the relative wind; rotated by
alpha into body axes they give ``X = -D cos(alpha) + L sin(alpha)``,
``Z = -D sin(alpha) - L cos(alpha)``. Density is ISA at the current altitude,
``qbar = rho V^2 / 2``. Sign convention: positive delta_e is trailing edge down, and with
``Cmde < 0`` it pitches the nose down.

Vertical gust
-------------
A vertical gust ``w_gust`` (m/s, positive down like w) changes only the air-relative
velocity: ``alpha = atan2(w + w_gust, u)`` and ``V = sqrt(u^2 + (w + w_gust)^2)``, so the
gust changes both alpha and the dynamic pressure (the air-relative speed is what the wing
feels); the inertial w in the kinematics and in the ``q w``/``q u`` terms is unchanged.
The speed regressor ``(u - u1)/u1`` uses the body u, which a vertical gust does not change.

Since ``cos(alpha) = u/V`` and ``sin(alpha) = (w + w_gust)/V`` exactly, the body forces are
written as ``rho S V (-CD u + CL w_a)/2`` etc.: no division by V, so V = 0 is finite.

Integration
-----------
Classical fixed-step RK4 (dt = 0.01 s by default) with thrust, elevator and gust held
constant over the step (zero-order hold). The equations are written once, for one aircraft
on floats (:func:`derivative_one`, :func:`rk4_one`), and compiled by numba
(``@njit(cache=True)``: compiled on first use, cached on disk); the batched functions
(:func:`rk4_step`, :func:`state_derivative`, and the task's step in
:mod:`envs.step_kernel`) are compiled loops over the batch calling them. With
``NUMBA_DISABLE_JIT=1`` the same source runs as plain Python (the tests compare both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from .aircraft import (
    CHAKA50,
    CRUISE,
    REFERENCE_AIRSPEED_MPS,
    Airframe,
    Derivatives,
    get_derivatives,
)
from .atmosphere import STANDARD_GRAVITY_MPS2, isa_density_scalar

U, W, Q, THETA, X, Z = range(6)
N_STATES = 6
STATE_NAMES = ("u_mps", "w_mps", "q_radps", "theta_rad", "x_m", "z_m")

@dataclass(frozen=True)
class FlightModel:
    """Everything the equations of motion need.

    :param derivatives: Table 1 derivative set (``CRUISE`` or ``TAKEOFF``).
    :param airframe: Table 3 geometry, mass and inertia.
    :param reference_airspeed_mps: V1 = u1 of the derivatives' regressors.
    :param gravity_mps2: gravitational acceleration.
    """

    derivatives: Derivatives = CRUISE
    airframe: Airframe = CHAKA50
    reference_airspeed_mps: float = REFERENCE_AIRSPEED_MPS
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    # Constants folded once for the hot loop (not part of equality or hashing).
    state_constants: tuple = field(init=False, repr=False, compare=False)
    control_constants: tuple = field(init=False, repr=False, compare=False)
    #: ``state_constants + control_constants`` as one float64 array, for the compiled step
    constants: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.reference_airspeed_mps <= 0.0:
            raise ValueError(
                f"reference_airspeed_mps must be > 0, got {self.reference_airspeed_mps}"
            )
        d, a, u1 = self.derivatives, self.airframe, self.reference_airspeed_mps
        if d.CLadot or d.CDadot or d.Cmadot:
            # An alpha-dot term makes the equations implicit in w_dot; Table 1 has none.
            raise ValueError("alpha-dot derivatives (CLadot, CDadot, Cmadot) must be 0")
        q_scale = a.mac_m / (2.0 * u1)  # q c / (2 V1)
        # (u - u1)/u1 = u/u1 - 1: the "-1" part goes into the control (constant) terms.
        # fmt: off
        state = (
            d.CLa, d.CLu / u1, d.CLq * q_scale,
            d.CDa, d.CDu / u1, d.CDq * q_scale,
            d.Cma, d.Cmu / u1, d.Cmq * q_scale,
            0.5 * a.wing_area_m2 / a.mass_kg,  # force/m = (S/2m) rho V (...)
            0.5 * a.wing_area_m2 * a.mac_m / a.iyy_kgm2,  # q_dot = (S c/2 Iyy) rho V^2 Cm
            self.gravity_mps2,
        )
        control = (
            d.CL0 - d.CLu, d.CLde,
            d.CD0 - d.CDu, d.CDde,
            d.Cm0 - d.Cmu, d.Cmde,
            1.0 / a.mass_kg,
        )
        # fmt: on
        object.__setattr__(self, "state_constants", tuple(float(c) for c in state))
        object.__setattr__(self, "control_constants", tuple(float(c) for c in control))
        constants = np.array(self.state_constants + self.control_constants)
        constants.flags.writeable = False
        object.__setattr__(self, "constants", constants)

    def with_phase(self, phase: str) -> FlightModel:
        """The same model with another phase's derivatives (``"cruise"``/``"takeoff"``)."""
        return replace(self, derivatives=get_derivatives(phase))


def make_flight_model(phase: str = "cruise") -> FlightModel:
    """The Chaka-50 model with the derivatives of ``phase`` (ValueError if unknown)."""
    return FlightModel(derivatives=get_derivatives(phase))


@njit(cache=True)
def derivative_one(u: float, w: float, q: float, theta: float, z: float, delta_e_rad: float,
                   thrust_n: float, gust_w_mps: float, constants: np.ndarray
                   ) -> tuple[float, float, float, float, float, float]:
    """State derivative of one aircraft (see the module docstring), the equations written once.

    :param constants: :attr:`FlightModel.constants`
    :return: ``(u_dot, w_dot, q_dot, theta_dot, x_dot, z_dot)``
    """
    cla, clu, clq, cda, cdu, cdq, cma, cmu, cmq, k_force, k_moment, g = constants[:12]
    cl0, clde, cd0, cdde, cm0, cmde, inv_m = constants[12:19]
    # the control terms are constant over a step (zero-order hold)
    cl_c = cl0 + clde * delta_e_rad
    cd_c = cd0 + cdde * abs(delta_e_rad)
    cm_c = cm0 + cmde * delta_e_rad
    thrust_m = thrust_n * inv_m
    wa = w + gust_w_mps  # air-relative vertical velocity
    v2 = u * u + wa * wa
    v = math.sqrt(v2)
    alpha = math.atan2(wa, u)
    rho = isa_density_scalar(-z)
    cl = cl_c + cla * alpha + clu * u + clq * q
    cd = cd_c + cda * abs(alpha) + cdu * u + cdq * q
    cm = cm_c + cma * alpha + cmu * u + cmq * q
    f = k_force * rho * v  # qbar S / (m V)
    st = math.sin(theta)
    ct = math.cos(theta)
    u_dot = f * (cl * wa - cd * u) + thrust_m - q * w - g * st
    w_dot = q * u + g * ct - f * (cd * wa + cl * u)
    q_dot = k_moment * rho * v2 * cm
    return u_dot, w_dot, q_dot, q, u * ct + w * st, w * ct - u * st


@njit(cache=True)
def rk4_one(u: float, w: float, q: float, th: float, x: float, z: float, delta_e_rad: float,
            thrust_n: float, gust_w_mps: float, constants: np.ndarray, dt_s: float
            ) -> tuple[float, float, float, float, float, float]:
    """One classical RK4 step of one aircraft, controls and gust held over the step.

    :return: the new ``(u, w, q, theta, x, z)``
    """
    h = 0.5 * dt_s
    a0, a1, a2, a3, a4, a5 = derivative_one(u, w, q, th, z, delta_e_rad, thrust_n,
                                            gust_w_mps, constants)
    b0, b1, b2, b3, b4, b5 = derivative_one(u + h * a0, w + h * a1, q + h * a2, th + h * a3,
                                            z + h * a5, delta_e_rad, thrust_n, gust_w_mps,
                                            constants)
    c0, c1, c2, c3, c4, c5 = derivative_one(u + h * b0, w + h * b1, q + h * b2, th + h * b3,
                                            z + h * b5, delta_e_rad, thrust_n, gust_w_mps,
                                            constants)
    d0, d1, d2, d3, d4, d5 = derivative_one(u + dt_s * c0, w + dt_s * c1, q + dt_s * c2,
                                            th + dt_s * c3, z + dt_s * c5, delta_e_rad,
                                            thrust_n, gust_w_mps, constants)
    c = dt_s / 6.0
    return (
        u + c * (a0 + 2.0 * (b0 + c0) + d0),
        w + c * (a1 + 2.0 * (b1 + c1) + d1),
        q + c * (a2 + 2.0 * (b2 + c2) + d2),
        th + c * (a3 + 2.0 * (b3 + c3) + d3),
        x + c * (a4 + 2.0 * (b4 + c4) + d4),
        z + c * (a5 + 2.0 * (b5 + c5) + d5),
    )


@njit(cache=True)
def _derivative_batch(s, delta_e, thrust, gust, constants, out):
    for i in range(s.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = derivative_one(
            s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 5], delta_e[i], thrust[i], gust[i],
            constants)


@njit(cache=True)
def rk4_batch(s, delta_e, thrust, gust, constants, dt_s, out):
    """:func:`rk4_one` for every row of ``s`` ``(N, 6)`` into ``out``; controls ``(N,)`` each."""
    for i in range(s.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4], out[i, 5] = rk4_one(
            s[i, 0], s[i, 1], s[i, 2], s[i, 3], s[i, 4], s[i, 5], delta_e[i], thrust[i],
            gust[i], constants, dt_s)


def _check_state(state: ArrayLike) -> np.ndarray:
    s = np.asarray(state, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != N_STATES:
        raise ValueError(f"state must have shape (N, {N_STATES}), got {s.shape}")
    return s


def _per_aircraft(value: ArrayLike, n: int) -> np.ndarray:
    """``value`` (scalar or ``(N,)``) as a contiguous float64 ``(N,)`` array."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (n,)))


def state_derivative(
    state: ArrayLike,
    delta_e_rad: ArrayLike,
    thrust_n: ArrayLike,
    gust_w_mps: ArrayLike,
    model: FlightModel,
) -> np.ndarray:
    """Time derivative of a batch of states.

    :param state: ``(N, 6)`` states.
    :param delta_e_rad: elevator, rad, ``(N,)`` or scalar (positive trailing edge down).
    :param thrust_n: thrust along body x, N, ``(N,)`` or scalar.
    :param gust_w_mps: vertical gust, m/s positive down, ``(N,)`` or scalar.
    :param model: the flight model.
    :return: ``(N, 6)`` derivatives.
    """
    s = _check_state(state)
    n = len(s)
    out = np.empty_like(s)
    _derivative_batch(s, _per_aircraft(delta_e_rad, n), _per_aircraft(thrust_n, n),
                      _per_aircraft(gust_w_mps, n), model.constants, out)
    return out


def rk4_step(
    state: ArrayLike,
    delta_e_rad: ArrayLike,
    thrust_n: ArrayLike,
    gust_w_mps: ArrayLike,
    model: FlightModel,
    dt_s: float = 0.01,
) -> np.ndarray:
    """One classical RK4 step of a batch, controls and gust held over the step.

    Arguments as :func:`state_derivative`; returns the new ``(N, 6)`` state (a new array).
    """
    s = _check_state(state)
    n = len(s)
    out = np.empty_like(s)
    rk4_batch(s, _per_aircraft(delta_e_rad, n), _per_aircraft(thrust_n, n),
               _per_aircraft(gust_w_mps, n), model.constants, float(dt_s), out)
    return out


def rk4_step_scalar(
    state,
    delta_e_rad: float,
    thrust_n: float,
    gust_w_mps: float,
    model: FlightModel,
    dt_s: float = 0.01,
) -> tuple[float, float, float, float, float, float]:
    """One RK4 step of a single aircraft (:func:`rk4_one` on the model's constants).

    :param state: 6 floats ``(u, w, q, theta, x, z)``.
    :return: the new state as a tuple of 6 floats.
    """
    u, w, q, th, x, z = (float(v) for v in state)
    return rk4_one(u, w, q, th, x, z, float(delta_e_rad), float(thrust_n), float(gust_w_mps),
                   model.constants, float(dt_s))
