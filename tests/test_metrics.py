"""Metric functions on hand-built signals with known answers."""

import numpy as np
import pytest

from envs import metrics
from envs.metrics import step_metrics

DT = 1e-3


def first_order(tau: float = 0.5, t_end: float = 5.0, start: float = 0.0, target: float = 1.0):
    t = np.arange(0.0, t_end + DT / 2, DT)
    return t, start + (target - start) * (1.0 - np.exp(-t / tau))


def test_first_order_step_response():
    tau = 0.5
    t, x = first_order(tau)
    m = step_metrics(t, x, np.ones_like(t))
    assert m["step_deg"] == pytest.approx(1.0)
    assert m["rise_time_s"] == pytest.approx(tau * np.log(9.0), abs=1e-5)
    assert m["overshoot_pct"] == 0.0
    assert m["settling_time_s"] == pytest.approx(tau * np.log(50.0), abs=1e-5)
    # error e^{-t/tau}: IAE = tau (1 - e^{-T/tau}), ITAE = tau^2 (1 - (1 + T/tau) e^{-T/tau})
    T = t[-1]
    assert m["iae_deg_s"] == pytest.approx(tau * (1 - np.exp(-T / tau)), rel=1e-5)
    assert m["itae_deg_s2"] == pytest.approx(
        tau**2 * (1 - (1 + T / tau) * np.exp(-T / tau)), rel=1e-5
    )


def test_downward_step_is_symmetric():
    """A step from 2 deg down to 1 deg has the same shape metrics as an upward one."""
    tau = 0.3
    t, x = first_order(tau, start=2.0, target=1.0)
    m = step_metrics(t, x, np.ones_like(t))
    assert m["step_deg"] == pytest.approx(-1.0)
    assert m["rise_time_s"] == pytest.approx(tau * np.log(9.0), abs=1e-5)
    assert m["settling_time_s"] == pytest.approx(tau * np.log(50.0), abs=1e-5)


def test_known_overshoot_of_second_order_response():
    zeta, wn = 0.3, 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.arange(0.0, 10.0, DT)
    x = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    m = step_metrics(t, x, np.ones_like(t))
    expected = 100.0 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta**2))  # about 37.2 %
    assert m["overshoot_pct"] == pytest.approx(expected, abs=1e-3)
    assert m["overshoot_deg"] == pytest.approx(expected / 100, abs=1e-5)
    # the envelope enters the 2 % band near ln(50 / sqrt(1 - zeta^2)) / (zeta wn)
    assert m["settling_time_s"] < np.log(50 / np.sqrt(1 - zeta**2)) / (zeta * wn) + 1e-3


def test_itae_and_iae_of_constant_error():
    e, T = 0.7, 3.0
    t = np.linspace(0.0, T, 301)
    m = step_metrics(t, np.full_like(t, 1.0 + e), np.ones_like(t))
    assert m["itae_deg_s2"] == pytest.approx(e * T**2 / 2)
    assert m["iae_deg_s"] == pytest.approx(e * T)
    assert m["rms_error_deg"] == pytest.approx(e)
    assert m["steady_state_error_deg"] == pytest.approx(e)


def test_steady_state_error_uses_last_second_only():
    t = np.linspace(0.0, 5.0, 501)
    err = np.where(t < 4.0, 1.0, -0.1)  # sign ignored: mean |err|
    m = step_metrics(t, 1.0 + err, np.ones_like(t))
    assert m["steady_state_error_deg"] == pytest.approx(0.1)


def test_never_settling_and_never_rising():
    t = np.linspace(0.0, 5.0, 501)
    x = 0.5 * (1 - np.exp(-t))  # stalls at half the step
    m = step_metrics(t, x, np.ones_like(t))
    assert m["rise_time_s"] is None
    assert m["settling_time_s"] is None
    assert m["overshoot_pct"] == 0.0


def test_tiny_step_and_tracking_reference_leave_shape_metrics_undefined():
    t = np.linspace(0.0, 5.0, 501)
    tiny = step_metrics(t, np.full_like(t, 0.98), np.ones_like(t))  # 0.02 deg step
    assert tiny["step_deg"] == pytest.approx(0.02)
    assert tiny["rise_time_s"] is None and tiny["overshoot_pct"] is None
    assert tiny["overshoot_deg"] is None
    assert tiny["settling_time_s"] is None
    assert tiny["iae_deg_s"] == pytest.approx(0.02 * 5.0)
    tracking = step_metrics(t, np.sin(t), np.sin(t))
    assert tracking["step_deg"] is None and tracking["rise_time_s"] is None
    assert tracking["iae_deg_s"] == pytest.approx(0.0)


def test_settling_band_floor():
    """For a 0.1 deg step, 2 % is 0.002 deg < floor: the band is the floor."""
    tau = 0.5
    t, x = first_order(tau, start=0.9, target=1.0)
    m = step_metrics(t, x, np.ones_like(t))
    floor = metrics.SETTLING_BAND_FLOOR_DEG
    assert m["settling_time_s"] == pytest.approx(tau * np.log(0.1 / floor), abs=1e-5)


def test_control_effort_and_reversals_of_square_wave():
    t = np.arange(0.0, 4.0, DT)
    period = 0.5
    de = np.where((t % period) < period / 2, 0.1, -0.1)  # 16 half-periods, 15 edges
    m = step_metrics(t, np.ones_like(t), np.ones_like(t), delta_e_rad=de)
    assert m["control_effort_rad"] == pytest.approx(15 * 0.2)
    assert m["reversals_per_s"] == pytest.approx(14 / t[-1])  # 15 alternating edges
    # jitter under the tolerance is not a reversal; a monotone ramp has none
    jitter = 0.05 + 1e-7 * (-1.0) ** np.arange(t.size)
    assert metrics.reversals_per_s(t, jitter) == 0.0
    assert metrics.reversals_per_s(t, np.linspace(0, 0.2, t.size)) == 0.0


def test_bad_input_raises():
    t = np.linspace(0, 1, 11)
    with pytest.raises(ValueError, match="samples"):
        step_metrics(t, np.ones(10), np.ones(11))
    with pytest.raises(ValueError, match="increasing"):
        step_metrics(t[::-1], np.ones(11), np.ones(11))


def test_itae_weights_by_time_since_the_first_sample():
    # a trajectory that starts at t0 = 2.5 s: ITAE = int_0^T t' |e| dt' with t' = t - t0
    e, T, t0 = 0.7, 3.0, 2.5
    t = t0 + np.linspace(0.0, T, 301)
    m = step_metrics(t, np.full_like(t, 1.0 + e), np.ones_like(t))
    assert m["itae_deg_s2"] == pytest.approx(e * T**2 / 2)  # 3.15; absolute time gives 8.4
    assert m["iae_deg_s"] == pytest.approx(e * T)
    # the error of a first-order step, e^{-t'/tau}: the closed form of the t0 = 0 test
    tau = 0.5
    ts, x = first_order(tau)
    m = step_metrics(ts + t0, x, np.ones_like(ts))
    T = ts[-1]
    assert m["itae_deg_s2"] == pytest.approx(
        tau**2 * (1 - (1 + T / tau) * np.exp(-T / tau)), rel=1e-5)


@pytest.mark.parametrize("t0", [0.75, 40.0])
def test_every_metric_is_unchanged_by_a_shift_of_the_time_origin(t0):
    zeta, wn = 0.3, 4.0
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.arange(0.0, 6.0, DT)
    x = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    de = 0.02 * np.sin(3.0 * t)
    at_zero = step_metrics(t, x, np.ones_like(t), delta_e_rad=de)
    shifted = step_metrics(t + t0, x, np.ones_like(t), delta_e_rad=de)
    assert shifted.keys() == at_zero.keys()
    for key, value in at_zero.items():
        assert shifted[key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
