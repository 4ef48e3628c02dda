"""International Standard Atmosphere (ISA), troposphere plus the isothermal layer above.

Troposphere (geopotential altitude h below 11 km), temperature falling linearly::

    T(h)   = T0 - L h
    rho(h) = rho0 (T(h) / T0) ** (g0 / (L R) - 1)

with T0 = 288.15 K, L = 0.0065 K/m, rho0 = 1.225 kg/m^3, g0 = 9.80665 m/s^2 and
R = 287.05287 J/(kg K). Above 11 km (the tropopause) the ISA is isothermal,
T = 216.65 K, and the density decays exponentially::

    rho(h) = rho(11 km) exp(-g0 (h - 11 km) / (R T11))

Both layers are written as one branch-free formula (``min``/``max`` of the altitude),
:func:`isa_density_scalar`, compiled by numba and called per aircraft; a diverging aircraft
that climbs past 11 km still gets a finite, physical density. The isothermal layer is exact ISA
up to 20 km and an extrapolation above. Below sea level the troposphere formula is simply
continued. Altitudes are geopotential; the difference from geometric altitude (< 0.2 %
at 11 km) is ignored.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

SEA_LEVEL_DENSITY_KGPM3 = 1.225
SEA_LEVEL_TEMPERATURE_K = 288.15
LAPSE_RATE_KPM = 0.0065
GAS_CONSTANT_JPKGK = 287.05287
STANDARD_GRAVITY_MPS2 = 9.80665
TROPOPAUSE_ALTITUDE_M = 11000.0

_DENSITY_EXPONENT = STANDARD_GRAVITY_MPS2 / (LAPSE_RATE_KPM * GAS_CONSTANT_JPKGK) - 1.0
_LAPSE_OVER_T0 = LAPSE_RATE_KPM / SEA_LEVEL_TEMPERATURE_K
_TROPOPAUSE_TEMPERATURE_K = SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_KPM * TROPOPAUSE_ALTITUDE_M
_STRATOSPHERE_DECAY_PM = STANDARD_GRAVITY_MPS2 / (GAS_CONSTANT_JPKGK * _TROPOPAUSE_TEMPERATURE_K)


@njit(cache=True)
def isa_density_scalar(altitude_m: float) -> float:
    """ISA density for one altitude (m), in kg/m^3: the formula, written once.

    Compiled by numba (the aircraft's step calls it in its RK4 loop); Python callers get the
    compiled function too, and ``NUMBA_DISABLE_JIT=1`` runs the same source as plain Python.
    """
    ratio = 1.0 - _LAPSE_OVER_T0 * min(altitude_m, TROPOPAUSE_ALTITUDE_M)
    above = max(altitude_m - TROPOPAUSE_ALTITUDE_M, 0.0)
    return SEA_LEVEL_DENSITY_KGPM3 * ratio**_DENSITY_EXPONENT * math.exp(
        -_STRATOSPHERE_DECAY_PM * above)


@njit(cache=True)
def _density_batch(altitude_m: np.ndarray, out: np.ndarray) -> None:
    for i in range(altitude_m.size):
        out[i] = isa_density_scalar(altitude_m[i])


def _as_output(value: np.ndarray, like: ArrayLike):
    return float(value) if np.ndim(like) == 0 else value


def isa_density_kgpm3(altitude_m: ArrayLike):
    """ISA air density.

    :param altitude_m: altitude above sea level, m (float or array).
    :return: density in kg/m^3, a float for a float input, else an array.
    """
    h = np.asarray(altitude_m, dtype=np.float64)
    out = np.empty(h.shape)
    _density_batch(np.ascontiguousarray(h).reshape(-1), out.reshape(-1))
    return _as_output(out, altitude_m)


def isa_temperature_k(altitude_m: ArrayLike):
    """ISA static temperature.

    :param altitude_m: altitude above sea level, m (float or array).
    :return: temperature in K, a float for a float input, else an array.
    """
    h = np.asarray(altitude_m, dtype=np.float64)
    temp = SEA_LEVEL_TEMPERATURE_K - LAPSE_RATE_KPM * np.minimum(h, TROPOPAUSE_ALTITUDE_M)
    return _as_output(temp, altitude_m)

