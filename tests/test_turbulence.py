"""Dryden vertical gust: statistics, exact discretisation, reproducibility, errors."""


import numpy as np
import pytest
import scipy.linalg
from scipy import integrate, signal

from envs.turbulence import (
    STATIONARY_COVARIANCE,
    DrydenVerticalGust,
    continuous_realisation,
    dryden_autocovariance,
    dryden_psd,
    dryden_transfer,
    exact_discretisation,
)

V = 160.0
SIGMA = 10.0
L = 100.0


def run(num_envs, steps, dt, seed=0, airspeed=V, sigma=SIGMA):
    gust = DrydenVerticalGust(num_envs, dt_s=dt, sigma_w_mps=sigma, length_scale_m=L)
    rng = np.random.default_rng(seed)
    gust.reset(rng)
    speed = np.full(num_envs, airspeed)
    out = np.empty((num_envs, steps))
    for k in range(steps):
        out[:, k] = gust.step(speed, rng)
    return out


@pytest.fixture(scope="module")
def long_run():
    return run(4096, 2000, 0.01)


@pytest.fixture(scope="module")
def half_dt_run():
    return run(2048, 4000, 0.005, seed=1)


def van_loan(airspeed, dt):
    A, B, _ = continuous_realisation(airspeed, SIGMA, L)
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2:], M[2:, 2:] = -A, B @ B.T, A.T
    F = scipy.linalg.expm(M * dt)
    phi = F[2:, 2:].T
    return phi, phi @ F[:2, 2:]


def welch_vs_dryden(samples, dt, band_hz=(0.3, 5.0)):
    f, pxx = signal.welch(samples, fs=1.0 / dt, nperseg=int(round(10.0 / dt)),
                          detrend=False, axis=-1)
    pxx = pxx.mean(axis=0)
    keep = (f >= band_hz[0]) & (f <= band_hz[1])
    model = 2.0 * np.pi * dryden_psd(2.0 * np.pi * f[keep], V, SIGMA, L)  # per Hz
    return f[keep], pxx[keep], model


def test_psd_integrates_to_variance_and_matches_transfer():
    total, _ = integrate.quad(lambda w: dryden_psd(w, V, SIGMA, L), 0.0, np.inf)
    assert total == pytest.approx(SIGMA**2, rel=1e-7)
    w = np.linspace(0.0, 50.0, 11)
    np.testing.assert_allclose(np.abs(dryden_transfer(1j * w, V, SIGMA, L)) ** 2,
                               dryden_psd(w, V, SIGMA, L), rtol=1e-12)


@pytest.mark.parametrize("airspeed", [60.0, 160.0, 240.0])
def test_realisation_transfer_and_stationary_covariance(airspeed):
    A, B, C = continuous_realisation(airspeed, SIGMA, L)
    for s in (0.3j, 1.0 + 2.0j, 4.0):
        h = (C @ np.linalg.solve(s * np.eye(2) - A, B))[0, 0]
        assert h == pytest.approx(np.sqrt(np.pi) * dryden_transfer(s, airspeed, SIGMA, L),
                                  rel=1e-12)
    P = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    np.testing.assert_allclose(P, STATIONARY_COVARIANCE, atol=1e-12)
    assert (C @ P @ C.T)[0, 0] == pytest.approx(SIGMA**2, rel=1e-12)


@pytest.mark.parametrize("airspeed", [20.0, 160.0, 250.0])
@pytest.mark.parametrize("dt", [1e-4, 0.01, 0.05, 0.2])
def test_exact_discretisation_equals_van_loan_expm(airspeed, dt):
    phi, qd = exact_discretisation(airspeed * dt / L)
    phi_ref, qd_ref = van_loan(airspeed, dt)
    np.testing.assert_allclose(phi, phi_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(qd, qd_ref, rtol=1e-9, atol=1e-10)
    # stationarity is preserved exactly: P = Phi P Phi^T + Q
    P = STATIONARY_COVARIANCE
    np.testing.assert_allclose(phi @ P @ phi.T + qd, P, atol=1e-13)


def test_discretisation_series_and_closed_form_agree_at_switch():
    h = np.array([0.05 - 1e-12, 0.05 + 1e-12, 0.0])
    _, qd = exact_discretisation(h)
    np.testing.assert_allclose(qd[0], qd[1], rtol=1e-9)
    np.testing.assert_array_equal(qd[2], np.zeros((2, 2)))


def test_variance_is_sigma_squared(long_run):
    assert long_run.var() == pytest.approx(SIGMA**2, rel=0.03)
    assert abs(long_run.mean()) < 0.05 * SIGMA


def test_stationary_from_reset():
    gust = DrydenVerticalGust(40000, sigma_w_mps=SIGMA)
    rng = np.random.default_rng(3)
    gust.reset(rng)
    assert gust.value.var() == pytest.approx(SIGMA**2, rel=0.03)
    first = gust.step(np.full(40000, V), rng)
    assert first.var() == pytest.approx(SIGMA**2, rel=0.03)


def test_welch_spectrum_matches_dryden(long_run):
    f, pxx, model = welch_vs_dryden(long_run, 0.01)
    ratio = pxx / model
    assert np.max(np.abs(ratio - 1.0)) < 0.08, f[np.argmax(np.abs(ratio - 1.0))]
    assert ratio.mean() == pytest.approx(1.0, abs=0.02)


def test_autocovariance_matches_continuous_process(long_run, half_dt_run):
    for samples, dt in ((long_run, 0.01), (half_dt_run, 0.005)):
        for lag_s in (0.1, 0.5, 1.0, 2.0):
            k = int(round(lag_s / dt))
            emp = np.mean(samples[:, k:] * samples[:, :-k])
            assert emp == pytest.approx(dryden_autocovariance(lag_s, V, SIGMA, L),
                                        abs=0.03 * SIGMA**2)


def test_halving_dt_leaves_variance_and_spectrum_unchanged(long_run, half_dt_run):
    assert half_dt_run.var() == pytest.approx(long_run.var(), rel=0.04)
    f1, p1, m1 = welch_vs_dryden(long_run, 0.01)
    f2, p2, m2 = welch_vs_dryden(half_dt_run, 0.005)
    np.testing.assert_allclose(f1, f2)
    np.testing.assert_allclose(m1, m2)
    assert np.max(np.abs(p2 / m2 - 1.0)) < 0.1
    assert np.mean(p2 / p1) == pytest.approx(1.0, abs=0.03)


def test_varying_airspeed_keeps_variance():
    n = 4096
    gust = DrydenVerticalGust(n, sigma_w_mps=SIGMA)
    rng = np.random.default_rng(5)
    gust.reset(rng)
    speeds = rng.uniform(80.0, 240.0, size=n)
    values = []
    for k in range(600):
        values.append(gust.step(speeds * (1.0 + 0.3 * np.sin(0.05 * k)), rng))
    assert np.var(values) == pytest.approx(SIGMA**2, rel=0.04)


def test_airspeed_sets_time_scale():
    slow, fast = run(2048, 400, 0.01, seed=2, airspeed=80.0), run(2048, 400, 0.01, airspeed=240.0)
    for samples, speed in ((slow, 80.0), (fast, 240.0)):
        emp = np.mean(samples[:, 50:] * samples[:, :-50])  # lag 0.5 s
        assert emp == pytest.approx(dryden_autocovariance(0.5, speed, SIGMA, L),
                                    abs=0.04 * SIGMA**2)


def test_seeded_runs_are_reproducible():
    a, b = run(64, 200, 0.01, seed=11), run(64, 200, 0.01, seed=11)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(64, 200, 0.01, seed=12))


def test_reset_mask_only_touches_masked_envs():
    gust = DrydenVerticalGust(8, sigma_w_mps=SIGMA)
    rng = np.random.default_rng(0)
    gust.reset(rng)
    before = gust.state
    mask = np.zeros(8, dtype=bool)
    mask[[1, 6]] = True
    gust.reset(rng, mask)
    after = gust.state
    np.testing.assert_array_equal(after[~mask], before[~mask])
    assert np.all(after[mask] != before[mask])
    with pytest.raises(ValueError):
        gust.reset(rng, np.ones(3, dtype=bool))


def test_zero_sigma_gives_zeros():
    gust = DrydenVerticalGust(5, sigma_w_mps=0.0)
    rng = np.random.default_rng(0)
    gust.reset(rng)
    np.testing.assert_array_equal(gust.step(np.full(5, V), rng), np.zeros(5))
    np.testing.assert_array_equal(gust.value, np.zeros(5))


def test_bad_airspeed_never_gives_nan():
    gust = DrydenVerticalGust(4, sigma_w_mps=SIGMA)
    rng = np.random.default_rng(0)
    gust.reset(rng)
    out = gust.step(np.array([np.nan, -5.0, np.inf, 0.0]), rng)
    assert np.all(np.isfinite(out))
    assert np.all(np.isfinite(gust.step(V, rng)))  # scalar airspeed broadcasts


@pytest.mark.parametrize("kwargs", [
    {"sigma_w_mps": -1.0}, {"sigma_w_mps": np.nan}, {"length_scale_m": 0.0},
    {"length_scale_m": -100.0}, {"dt_s": 0.0}, {"dt_s": -0.01}, {"dt_s": np.inf},
])
def test_invalid_inputs_raise(kwargs):
    with pytest.raises(ValueError):
        DrydenVerticalGust(4, **kwargs)


def test_invalid_num_envs_raises():
    for n in (0, -2, 2.5):
        with pytest.raises(ValueError):
            DrydenVerticalGust(n)


@pytest.mark.parametrize("dt", [0.2, 0.1, 0.02])
def test_coarse_steps_keep_variance_and_correlation(dt):
    """Exactness shows at coarse steps, where an Euler scheme would be off by ~h = V dt/L."""
    samples = run(4096, int(round(4.0 / dt)), dt, seed=4)  # 4 s
    assert samples.var() == pytest.approx(SIGMA**2, rel=0.03)
    k = int(round(0.6 / dt))
    emp = np.mean(samples[:, k:] * samples[:, :-k])
    assert emp == pytest.approx(dryden_autocovariance(k * dt, V, SIGMA, L), abs=0.03 * SIGMA**2)


def test_from_noise_methods_match_rng_methods():
    n = 6
    a, b = DrydenVerticalGust(n), DrydenVerticalGust(n)
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    a.reset(rng_a)
    b.reset_from_noise(np.arange(n), rng_b.standard_normal((n, 2)))
    np.testing.assert_array_equal(a.state, b.state)
    speed = np.linspace(100.0, 200.0, n)
    for _ in range(5):
        z = rng_b.standard_normal((2, n))
        np.testing.assert_array_equal(a.step(speed, rng_a), b.step_from_noise(speed, z[0], z[1]))
    b.reset_from_noise(np.array([2]), np.array([[0.4, -1.0]]))
    np.testing.assert_array_equal(b.state[2], [-0.3, -1.0])
    off = DrydenVerticalGust(n, sigma_w_mps=0.0)
    off.reset_from_noise(np.arange(n), np.ones((n, 2)))
    np.testing.assert_array_equal(off.step_from_noise(speed, np.ones(n), np.ones(n)), 0.0)
