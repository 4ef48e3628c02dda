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
constant over the step (zero-order hold). The derivative is written once, on the state
components with the math functions passed in (:func:`_derivative_components`): the batched
path calls it with numpy columns and ``np.sin``..., the one-aircraft path
(:func:`rk4_step_scalar`) with Python floats and ``math.sin``...; a test checks that both
agree to 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from .aircraft import (
    CHAKA50,
    CRUISE,
    REFERENCE_AIRSPEED_MPS,
    Airframe,
    Derivatives,
    get_derivatives,
)
from .atmosphere import STANDARD_GRAVITY_MPS2, density_components

U, W, Q, THETA, X, Z = range(6)
N_STATES = 6
STATE_NAMES = ("u_mps", "w_mps", "q_radps", "theta_rad", "x_m", "z_m")

# (sin, cos, sqrt, atan2, exp, minimum, maximum, abs) for each path.
_NUMPY_OPS = (np.sin, np.cos, np.sqrt, np.arctan2, np.exp, np.minimum, np.maximum, np.abs)
_MATH_OPS = (math.sin, math.cos, math.sqrt, math.atan2, math.exp, min, max, abs)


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

    def with_phase(self, phase: str) -> FlightModel:
        """The same model with another phase's derivatives (``"cruise"``/``"takeoff"``)."""
        return replace(self, derivatives=get_derivatives(phase))


def make_flight_model(phase: str = "cruise") -> FlightModel:
    """The Chaka-50 model with the derivatives of ``phase`` (ValueError if unknown)."""
    return FlightModel(derivatives=get_derivatives(phase))


def _control_terms(delta_e, thrust, gust, model: FlightModel, abs_):
    """The parts of the derivative that are constant over one step (zero-order hold)."""
    cl0, clde, cd0, cdde, cm0, cmde, inv_m = model.control_constants
    return (
        cl0 + clde * delta_e,
        cd0 + cdde * abs_(delta_e),
        cm0 + cmde * delta_e,
        thrust * inv_m,
        gust,
    )


def _derivative_components(u, w, q, theta, z, controls, model: FlightModel, ops):
    """State derivative on the components, for floats or arrays (see module docstring).

    :param controls: output of :func:`_control_terms`.
    :param ops: ``_NUMPY_OPS`` or ``_MATH_OPS``.
    :return: ``(u_dot, w_dot, q_dot, theta_dot, x_dot, z_dot)``.
    """
    sin, cos, sqrt, atan2, exp, minimum, maximum, abs_ = ops
    cl_c, cd_c, cm_c, thrust_m, gust = controls
    cla, clu, clq, cda, cdu, cdq, cma, cmu, cmq, k_force, k_moment, g = model.state_constants
    wa = w + gust  # air-relative vertical velocity
    v2 = u * u + wa * wa
    v = sqrt(v2)
    alpha = atan2(wa, u)
    rho = density_components(-z, exp, minimum, maximum)
    cl = cl_c + cla * alpha + clu * u + clq * q
    cd = cd_c + cda * abs_(alpha) + cdu * u + cdq * q
    cm = cm_c + cma * alpha + cmu * u + cmq * q
    f = k_force * rho * v  # qbar S / (m V)
    st = sin(theta)
    ct = cos(theta)
    u_dot = f * (cl * wa - cd * u) + thrust_m - q * w - g * st
    w_dot = q * u + g * ct - f * (cd * wa + cl * u)
    q_dot = k_moment * rho * v2 * cm
    return u_dot, w_dot, q_dot, q, u * ct + w * st, w * ct - u * st


def _check_state(state: ArrayLike) -> np.ndarray:
    s = np.asarray(state, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != N_STATES:
        raise ValueError(f"state must have shape (N, {N_STATES}), got {s.shape}")
    return s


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
    controls = _control_terms(
        np.asarray(delta_e_rad, dtype=np.float64), thrust_n, gust_w_mps, model, np.abs
    )
    parts = _derivative_components(
        s[:, U], s[:, W], s[:, Q], s[:, THETA], s[:, Z], controls, model, _NUMPY_OPS
    )
    out = np.empty_like(s)
    for i, part in enumerate(parts):
        out[:, i] = part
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
    controls = _control_terms(
        np.asarray(delta_e_rad, dtype=np.float64), thrust_n, gust_w_mps, model, np.abs
    )
    ops = _NUMPY_OPS
    u, w, q, th, z = s[:, U], s[:, W], s[:, Q], s[:, THETA], s[:, Z]
    h = 0.5 * dt_s
    k1 = _derivative_components(u, w, q, th, z, controls, model, ops)
    k2 = _derivative_components(
        u + h * k1[0],
        w + h * k1[1],
        q + h * k1[2],
        th + h * k1[3],
        z + h * k1[5],
        controls,
        model,
        ops,
    )
    k3 = _derivative_components(
        u + h * k2[0],
        w + h * k2[1],
        q + h * k2[2],
        th + h * k2[3],
        z + h * k2[5],
        controls,
        model,
        ops,
    )
    k4 = _derivative_components(
        u + dt_s * k3[0],
        w + dt_s * k3[1],
        q + dt_s * k3[2],
        th + dt_s * k3[3],
        z + dt_s * k3[5],
        controls,
        model,
        ops,
    )
    c = dt_s / 6.0
    out = np.empty_like(s)
    for i in range(N_STATES):
        out[:, i] = s[:, i] + c * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    return out


def rk4_step_scalar(
    state,
    delta_e_rad: float,
    thrust_n: float,
    gust_w_mps: float,
    model: FlightModel,
    dt_s: float = 0.01,
) -> tuple[float, float, float, float, float, float]:
    """One RK4 step of a single aircraft on plain Python floats (the fast N = 1 path).

    Same equations and arithmetic as :func:`rk4_step` (shared derivative source).

    :param state: 6 floats ``(u, w, q, theta, x, z)``. Pass Python floats (``.tolist()``):
        numpy scalars work but are slower and come back as numpy scalars.
    :return: the new state as a tuple of 6 floats.
    """
    u, w, q, th, x, z = state
    controls = _control_terms(delta_e_rad, thrust_n, gust_w_mps, model, abs)
    ops = _MATH_OPS
    h = 0.5 * dt_s
    f = _derivative_components
    a0, a1, a2, a3, a4, a5 = f(u, w, q, th, z, controls, model, ops)
    b0, b1, b2, b3, b4, b5 = f(
        u + h * a0, w + h * a1, q + h * a2, th + h * a3, z + h * a5, controls, model, ops
    )
    c0, c1, c2, c3, c4, c5 = f(
        u + h * b0, w + h * b1, q + h * b2, th + h * b3, z + h * b5, controls, model, ops
    )
    d0, d1, d2, d3, d4, d5 = f(
        u + dt_s * c0,
        w + dt_s * c1,
        q + dt_s * c2,
        th + dt_s * c3,
        z + dt_s * c5,
        controls,
        model,
        ops,
    )
    c = dt_s / 6.0
    return (
        u + c * (a0 + 2.0 * (b0 + c0) + d0),
        w + c * (a1 + 2.0 * (b1 + c1) + d1),
        q + c * (a2 + 2.0 * (b2 + c2) + d2),
        th + c * (a3 + 2.0 * (b3 + c3) + d3),
        x + c * (a4 + 2.0 * (b4 + c4) + d4),
        z + c * (a5 + 2.0 * (b5 + c5) + d5),
    )
