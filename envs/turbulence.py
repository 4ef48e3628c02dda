"""Dryden vertical gust (paper Eq. 7), batched over N aircraft, discretised exactly.

Model
-----
The vertical gust ``w_g`` is white noise shaped by the Dryden filter

    G_w(s) = sigma_w * sqrt(L / (pi V)) * (1 + sqrt(3) T s) / (1 + T s)**2,   T = L / V,

with ``L`` the turbulence length scale (100 m), ``sigma_w`` the gust intensity (10 m/s)
and ``V`` the current airspeed. The paper prints the denominator as ``1 + (T s)**2``;
that is a typo: the Dryden form (MIL-F-8785C, MIL-HDBK-1797) has the double real pole
``(1 + T s)**2`` used here, and only that one gives the variance ``sigma_w**2``.

Convention: the input ``eta`` has a one-sided power spectral density of 1 per rad/s,
so the gust's one-sided PSD (per rad/s, omega >= 0) is

    Phi(omega) = |G_w(j omega)|**2
               = sigma_w**2 (L / (pi V)) (1 + 3 (L omega / V)**2) / (1 + (L omega / V)**2)**2,

and integral_0^inf Phi d omega = sigma_w**2 (the gust variance). Equivalently
``eta = sqrt(pi) * xi`` with ``xi`` of unit intensity, ``E[xi(t) xi(t')] = delta(t - t')``.
The autocovariance is ``R(tau) = sigma_w**2 exp(-a|tau|) (1 - a|tau|/2)``, ``a = V / L``.

State-space realisation
-----------------------
With ``a = V / L`` and unit-intensity noise ``xi`` the realisation used is

    x2' = -a x2 + sqrt(2 a) xi            (a unit-variance Ornstein-Uhlenbeck process)
    x1' = -a x1 + a x2
    w_g = c1 x1 + c2 x2,   c1 = sigma_w (1 - sqrt 3) / sqrt 2,   c2 = sigma_w sqrt(3/2),

i.e. ``A = a A0``, ``A0 = [[-1, 1], [0, -1]]``, ``B = sqrt(2a) [0, 1]^T``, ``C = [c1, c2]``;
``C (sI - A)^-1 B = sqrt(pi) G_w(s)``. The states are dimensionless and their stationary
covariance ``P_inf = [[1/2, 1/2], [1/2, 1]]`` does not depend on ``V``: a change of
airspeed changes the gust's time scale but neither injects nor removes gust energy.

Exact discretisation (zero-order hold, Van Loan)
------------------------------------------------
Over one step ``dt`` with the current airspeed frozen, only ``h = a dt = V dt / L``
matters. The transition matrix and the discrete noise covariance are

    Phi_d = exp(A dt) = e^-h [[1, h], [0, 1]],
    Q_d   = int_0^dt exp(A s) B B^T exp(A^T s) ds = 2 int_0^h e^-2u [[u^2, u], [u, 1]] du
          = [[P(3, 2h) / 2, P(2, 2h) / 2], [P(2, 2h) / 2, P(1, 2h)]],

where ``P(k, x) = 1 - e^-x sum_{j<k} x^j / j!`` is the regularised lower incomplete
gamma function (this is what Van Loan's block exponential of
``[[-A, B B^T], [0, A^T]] dt`` evaluates to; the tests check it against
``scipy.linalg.expm``). For small ``x = 2h`` the closed forms cancel badly, so
``P(k, x) = e^-x sum_{j>=k} x^j / j!`` is summed as a series (x < 0.1, error < 1e-16
relative). The noise is drawn with the Cholesky factor of ``Q_d`` ordered ``(x2, x1)``:

    l22 = sqrt(Q22),   l12 = Q12 / l22,   l11 = sqrt(Q11 - l12**2),
    x2 <- e^-h x2 + l22 z2,   x1 <- e^-h (x1 + h x2_old) + l12 z2 + l11 z1.

Since ``P_inf = Phi_d P_inf Phi_d^T + Q_d`` holds exactly for every ``h``, the sampled
sequence has exactly the autocovariance ``R(k dt)`` of the continuous process: its
variance and (below the Nyquist frequency, up to aliasing) its spectrum do not depend
on ``dt``. All of this is a handful of float operations per aircraft and step
(:func:`dryden_step_one`, compiled by numba), no matrix exponential.

Robustness: a non-finite or negative airspeed is treated as zero (the gust freezes for
that step) and ``h`` is capped at 50 (``e^-50`` is zero for all purposes), so the gust
never turns NaN.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "DrydenVerticalGust",
    "STATIONARY_COVARIANCE",
    "continuous_realisation",
    "dryden_autocovariance",
    "dryden_psd",
    "dryden_transfer",
    "exact_discretisation",
]

SQRT3 = float(np.sqrt(3.0))
STATIONARY_COVARIANCE = np.array([[0.5, 0.5], [0.5, 1.0]])  # of (x1, x2), any airspeed
_SERIES_SWITCH = 0.1  # x = 2h below which P(k, x) is summed as a series
_H_MAX = 50.0
# 1/(j+3)! for j = 8 .. 0 (Horner order) : R3(x) = sum_{j>=3} x^j/j! = x^3 * poly(x)
_R3_COEFFS = tuple(1.0 / float(np.prod(np.arange(1, j + 4))) for j in range(8, -1, -1))


def _normals(z, n: int) -> np.ndarray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(z, dtype=float), (n,)))


def _check_positive(name: str, value: float, allow_zero: bool = False) -> float:
    value = float(value)
    ok = np.isfinite(value) and (value >= 0.0 if allow_zero else value > 0.0)
    if not ok:
        kind = "finite and >= 0" if allow_zero else "finite and > 0"
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return value


def _output_gains(sigma_w_mps: float) -> tuple[float, float]:
    """(c1, c2) of the realisation: w_g = c1 x1 + c2 x2."""
    return sigma_w_mps * (1.0 - SQRT3) / np.sqrt(2.0), sigma_w_mps * np.sqrt(1.5)


def dryden_transfer(s, airspeed_mps, sigma_w_mps=10.0, length_scale_m=100.0):
    """G_w(s) of Eq. 7 (corrected denominator), for input of one-sided PSD 1 per rad/s."""
    s = np.asarray(s, dtype=complex)
    tau = length_scale_m / np.asarray(airspeed_mps, dtype=float)
    gain = sigma_w_mps * np.sqrt(tau / np.pi)
    return gain * (1.0 + SQRT3 * tau * s) / (1.0 + tau * s) ** 2


def dryden_psd(omega_radps, airspeed_mps, sigma_w_mps=10.0, length_scale_m=100.0):
    """One-sided gust PSD Phi(omega) in (m/s)^2 per rad/s; integrates to sigma_w^2."""
    x2 = (length_scale_m * np.asarray(omega_radps, dtype=float) / airspeed_mps) ** 2
    return sigma_w_mps**2 * length_scale_m / (np.pi * airspeed_mps) * (1 + 3 * x2) / (1 + x2) ** 2


def dryden_autocovariance(lag_s, airspeed_mps, sigma_w_mps=10.0, length_scale_m=100.0):
    """R(tau) = sigma_w^2 exp(-a|tau|) (1 - a|tau|/2), a = V/L."""
    t = np.abs(np.asarray(lag_s, dtype=float)) * airspeed_mps / length_scale_m
    return sigma_w_mps**2 * np.exp(-t) * (1.0 - 0.5 * t)


def continuous_realisation(airspeed_mps, sigma_w_mps=10.0, length_scale_m=100.0):
    """(A, B, C) of the realisation above, driven by unit-intensity white noise."""
    a = float(airspeed_mps) / float(length_scale_m)
    A = a * np.array([[-1.0, 1.0], [0.0, -1.0]])
    B = np.array([[0.0], [np.sqrt(2.0 * a)]])
    C = np.array([_output_gains(float(sigma_w_mps))])
    return A, B, C


@njit(cache=True)
def noise_terms_one(h: float) -> tuple[float, float, float, float]:
    """e^-h and the Cholesky factors (l11, l12, l22) of Q_d for one h >= 0."""
    x = 2.0 * h
    e1 = math.exp(-h)
    e2 = e1 * e1
    p1 = -math.expm1(-x)  # P(1, x), accurate for every x
    if x < _SERIES_SWITCH:
        poly = _R3_COEFFS[0]
        for c in _R3_COEFFS[1:]:
            poly = poly * x + c
        xx = x * x
        r3 = xx * x * poly  # sum_{j>=3} x^j / j!
        p2, p3 = e2 * (0.5 * xx + r3), e2 * r3
    else:
        p2, p3 = 1.0 - e2 * (1.0 + x), 1.0 - e2 * (1.0 + x + 0.5 * x * x)
    l22 = math.sqrt(p1)
    l12 = 0.5 * p2 / max(l22, 1e-300)
    l11 = math.sqrt(max(0.5 * p3 - l12 * l12, 0.0))
    return e1, l11, l12, l22


@njit(cache=True)
def dryden_step_one(x1: float, x2: float, airspeed_mps: float, z1: float, z2: float,
                    h_per_mps: float, c1: float, c2: float) -> tuple[float, float, float]:
    """One exact step of one gust filter: ``(x1, x2, w_g)`` after it (module docstring).

    :param h_per_mps: dt / L (s/m); ``h = V dt / L``, a non-finite or negative airspeed
        counts as 0 and h is capped at 50
    :param z1: standard normal driving x1 only
    :param z2: standard normal driving x2
    :param c1: output gain of x1
    :param c2: output gain of x2
    """
    h = airspeed_mps * h_per_mps
    if not h > 0.0:  # NaN -> 0
        h = 0.0
    h = min(h, _H_MAX)
    e1, l11, l12, l22 = noise_terms_one(h)
    x1 = e1 * (x1 + h * x2) + l12 * z2 + l11 * z1
    x2 = e1 * x2 + l22 * z2
    return x1, x2, c1 * x1 + c2 * x2


@njit(cache=True)
def _noise_terms_batch(h, out):
    for i in range(h.shape[0]):
        out[0, i], out[1, i], out[2, i], out[3, i] = noise_terms_one(h[i])


@njit(cache=True)
def _dryden_batch(x1, x2, airspeed, z1, z2, h_per_mps, c1, c2, out):
    for i in range(x1.shape[0]):
        x1[i], x2[i], out[i] = dryden_step_one(x1[i], x2[i], airspeed[i], z1[i], z2[i],
                                               h_per_mps, c1, c2)


def exact_discretisation(h):
    """(Phi_d, Q_d) as (..., 2, 2) arrays for h = V dt / L (state order x1, x2)."""
    h = np.asarray(h, dtype=float)
    terms = np.empty((4, h.size))
    _noise_terms_batch(np.ascontiguousarray(h).reshape(-1), terms)
    e1, l11, l12, l22 = (t.reshape(h.shape) for t in terms)
    phi = np.zeros(h.shape + (2, 2))
    phi[..., 0, 0] = phi[..., 1, 1] = e1
    phi[..., 0, 1] = e1 * h
    chol = np.zeros(h.shape + (2, 2))  # Q_d = chol @ chol^T
    chol[..., 0, 0], chol[..., 0, 1], chol[..., 1, 1] = l11, l12, l22
    return phi, chol @ np.swapaxes(chol, -1, -2)


class DrydenVerticalGust:
    """N independent Dryden vertical gusts, advanced with the current airspeed each step.

    ``reset(rng, mask)`` draws the masked envs' states from the stationary distribution
    (so the gust is stationary from the first step); ``step(airspeed, rng)`` advances one
    ``dt`` exactly (see the module docstring) and returns the gust at the new time, which
    the caller holds constant over its next integration step. ``value`` is the current
    gust without advancing. A new object starts at zero state until ``reset`` is called.
    ``sigma_w_mps = 0`` gives zeros and consumes no random numbers. ``reset_from_noise``
    and ``step_from_noise`` do the same with standard normals the caller supplies.
    """

    def __init__(self, num_envs: int, dt_s: float = 0.01, sigma_w_mps: float = 10.0,
                 length_scale_m: float = 100.0):
        if int(num_envs) != num_envs or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.dt_s = _check_positive("dt_s", dt_s)
        self.sigma_w_mps = _check_positive("sigma_w_mps", sigma_w_mps, allow_zero=True)
        self.length_scale_m = _check_positive("length_scale_m", length_scale_m)
        self._h_per_mps = self.dt_s / self.length_scale_m
        self._c1, self._c2 = _output_gains(self.sigma_w_mps)
        # the dimensionless filter states, (N,) each, updated in place (the task's compiled
        # step advances them)
        self.x1 = np.zeros(self.num_envs)
        self.x2 = np.zeros(self.num_envs)

    @property
    def output_gains(self) -> tuple[float, float]:
        """``(c1, c2)``: w_g = c1 x1 + c2 x2 (m/s)."""
        return float(self._c1), float(self._c2)

    @property
    def enabled(self) -> bool:
        return self.sigma_w_mps > 0.0

    @property
    def state(self) -> np.ndarray:
        """(N, 2) copy of the dimensionless filter state (x1, x2)."""
        return np.stack([self.x1, self.x2], axis=1)

    @property
    def value(self) -> np.ndarray:
        """Current gust w_g in m/s, (N,)."""
        return self._c1 * self.x1 + self._c2 * self.x2

    def reset(self, rng: np.random.Generator, mask: np.ndarray | None = None) -> None:
        """Draw the state of the envs in ``mask`` (all if None) from the stationary law."""
        if mask is None:
            ids = np.arange(self.num_envs)
        else:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"mask must have shape ({self.num_envs},), got {mask.shape}")
            ids = np.flatnonzero(mask)
        if self.enabled and ids.size:
            self.reset_from_noise(ids, rng.standard_normal((ids.size, 2)))

    def reset_from_noise(self, env_ids, z: np.ndarray) -> None:
        """Stationary start of ``env_ids`` from given standard normals ``z`` (len(ids), 2).

        ``x2 = z[:, 1]``, ``x1 = (z[:, 0] + z[:, 1]) / 2``: covariance [[1/2, 1/2], [1/2, 1]].
        For callers that own the random streams (one generator per env).
        """
        if not self.enabled:
            return
        z = np.asarray(z, dtype=float)
        self.x2[env_ids] = z[:, 1]
        self.x1[env_ids] = 0.5 * (z[:, 0] + z[:, 1])

    def step(self, airspeed_mps, rng: np.random.Generator) -> np.ndarray:
        """Advance every env by dt with its current airspeed (N,) [m/s]; return w_g (N,)."""
        if not self.enabled:
            return np.zeros(self.num_envs)
        z = rng.standard_normal((2, self.num_envs))
        return self.step_from_noise(airspeed_mps, z[0], z[1])

    def step_from_noise(self, airspeed_mps, z1: np.ndarray, z2: np.ndarray) -> np.ndarray:
        """``step`` with given standard normals z1, z2 (N,): z2 drives x2, z1 only x1."""
        if not self.enabled:
            return np.zeros(self.num_envs)
        n = self.num_envs
        v = np.ascontiguousarray(np.broadcast_to(np.asarray(airspeed_mps, dtype=float), (n,)))
        out = np.empty(n)
        _dryden_batch(self.x1, self.x2, v, _normals(z1, n), _normals(z2, n), self._h_per_mps,
                      self._c1, self._c2, out)
        return out

