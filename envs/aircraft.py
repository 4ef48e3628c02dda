"""Chaka-50 aircraft data: the paper's Tables 1-4, in SI units.

Table 1 (stability and control derivatives, 1/rad) is held in two frozen
:class:`Derivatives` sets, ``CRUISE`` (the default) and ``TAKEOFF``. The paper gives no
alpha-dot derivatives, so ``CLadot = CDadot = Cmadot = 0``. Each coefficient multiplies
one entry of the regressor vector of the paper's Eq. 3 (corrected, see :mod:`envs.dynamics`)::

    [1, alpha, alphadot*c/(2 V1), (u - u1)/u1, q*c/(2 V1), delta_e]

Table 3 (geometry, mass, inertia) is the frozen :class:`Airframe` ``CHAKA50``.

Table 2 (trim) and Table 4 (linear modes) are *reference values from the paper*, kept
only for comparison (``PAPER_TRIM``, ``PAPER_MODES``). Table 2's thrust column is headed
"lbs", but 21,433 is the drag in newtons near 3.8 km at Table 2's alpha and elevator,
so it is stored as newtons. Table 2's elevator (-2.28 deg) is not an
equilibrium of Table 1's moment equation; nothing here is adjusted to match it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Derivatives:
    """Longitudinal stability and control derivatives of one flight phase (1/rad).

    Rows are lift (``CL*``), drag (``CD*``) and pitching moment (``Cm*``); columns are
    the constant, alpha, alpha-dot, speed, pitch-rate and elevator terms.
    """

    CL0: float
    CLa: float
    CLadot: float
    CLu: float
    CLq: float
    CLde: float
    CD0: float
    CDa: float
    CDadot: float
    CDu: float
    CDq: float
    CDde: float
    Cm0: float
    Cma: float
    Cmadot: float
    Cmu: float
    Cmq: float
    Cmde: float


@dataclass(frozen=True)
class Airframe:
    """Geometry, mass and inertia (Table 3), SI units."""

    wing_area_m2: float = 43.42
    mac_m: float = 1.216
    span_m: float = 28.0
    mass_kg: float = 18418.27
    ixx_kgm2: float = 378056.535
    iyy_kgm2: float = 4914073.496
    izz_kgm2: float = 5670084.803
    ixz_kgm2: float = 0.0


# fmt: off
#: Table 1, cruise column.
CRUISE = Derivatives(
    CL0=0.3180, CLa=14.88, CLadot=0.0, CLu=0.081, CLq=12.53, CLde=0.78,
    CD0=0.0338, CDa=0.8930, CDadot=0.0, CDu=0.041, CDq=0.0, CDde=0.1570,
    Cm0=-0.06, Cma=-11.84, Cmadot=0.0, Cmu=-0.039, Cmq=-40.69, Cmde=-5.98,
)

#: Table 1, take-off column.
TAKEOFF = Derivatives(
    CL0=0.3203, CLa=11.06, CLadot=0.0, CLu=0.0, CLq=11.31, CLde=0.96,
    CD0=0.0378, CDa=0.95, CDadot=0.0, CDu=0.040, CDq=0.0, CDde=0.1550,
    Cm0=-0.07, Cma=-12.18, Cmadot=0.0, Cmu=0.0, Cmq=-40.25, Cmde=-6.15,
)

# fmt: on

#: Table 3.
CHAKA50 = Airframe()

PHASES: dict[str, Derivatives] = {"cruise": CRUISE, "takeoff": TAKEOFF}

#: Table 2 (thrust read as newtons, see the module docstring). For comparison only.
PAPER_TRIM = {"thrust_n": 21433.02, "alpha_deg": 0.39, "delta_e_deg": -2.28}

#: Table 4, Chaka-50 row (upper root of each pair, 1/s). From another study; comparison only.
PAPER_MODES = {"short_period": complex(-0.8, 0.61), "phugoid": complex(-0.0064, 0.05)}

#: V1 = u1, the reference (trim) airspeed of the derivatives, m/s.
REFERENCE_AIRSPEED_MPS = 160.0

#: Elevator deflection limit, rad (the paper's action range).
ELEVATOR_LIMIT_RAD = 0.25


def get_derivatives(phase: str) -> Derivatives:
    """Return the derivative set of a flight phase.

    :param phase: ``"cruise"`` or ``"takeoff"``.
    :raises ValueError: for any other name, listing the valid phases.
    """
    try:
        return PHASES[phase]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown flight phase {phase!r}; valid phases: {sorted(PHASES)}"
        ) from None
