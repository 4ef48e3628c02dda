"""Equations of motion and RK4: hand-derived derivative, sign conventions, both paths equal."""

import math

import numpy as np
import pytest

from envs.aircraft import CHAKA50, CRUISE, TAKEOFF
from envs.dynamics import (
    N_STATES,
    STATE_NAMES,
    THETA,
    FlightModel,
    Q,
    make_flight_model,
    rk4_step,
    rk4_step_scalar,
    state_derivative,
)

MODEL = make_flight_model("cruise")


def hand_derivative(state, de, thrust, gust, d=CRUISE, a=CHAKA50):
    """First principles, written independently of envs.dynamics."""
    u, w, q, theta, _x, z = state
    g, v1 = 9.80665, 160.0
    h = -z
    rho = 1.225 * (1.0 - 0.0065 * h / 288.15) ** (9.80665 / (0.0065 * 287.05287) - 1.0)
    wa = w + gust
    airspeed = math.hypot(u, wa)
    alpha = math.atan2(wa, u)
    regress = [1.0, alpha, 0.0, (u - v1) / v1, q * a.mac_m / (2 * v1), de]
    drag_regress = [1.0, abs(alpha), 0.0, (u - v1) / v1, q * a.mac_m / (2 * v1), abs(de)]
    cl = np.dot([d.CL0, d.CLa, d.CLadot, d.CLu, d.CLq, d.CLde], regress)
    cd = np.dot([d.CD0, d.CDa, d.CDadot, d.CDu, d.CDq, d.CDde], drag_regress)
    cm = np.dot([d.Cm0, d.Cma, d.Cmadot, d.Cmu, d.Cmq, d.Cmde], regress)
    qbar = 0.5 * rho * airspeed**2
    lift, drag = qbar * a.wing_area_m2 * cl, qbar * a.wing_area_m2 * cd
    fx = -drag * math.cos(alpha) + lift * math.sin(alpha) + thrust
    fz = -drag * math.sin(alpha) - lift * math.cos(alpha)
    moment = qbar * a.wing_area_m2 * a.mac_m * cm
    m = a.mass_kg
    return np.array(
        [
            -q * w + fx / m - g * math.sin(theta),
            q * u + fz / m + g * math.cos(theta),
            moment / a.iyy_kgm2,
            q,
            u * math.cos(theta) + w * math.sin(theta),
            -u * math.sin(theta) + w * math.cos(theta),
        ]
    )


@pytest.mark.parametrize(
    ("state", "de", "thrust", "gust"),
    [
        ((150.0, 5.0, 0.02, 0.05, 10.0, -3000.0), 0.03, 25000.0, 2.0),
        ((170.0, -8.0, -0.05, -0.1, 0.0, -4500.0), -0.05, 15000.0, -1.5),  # alpha, de < 0
        ((160.0, 1.0, 0.0, 0.3, 0.0, -500.0), 0.0, 0.0, 0.0),
    ],
)
def test_state_derivative_matches_hand_calculation(state, de, thrust, gust):
    got = state_derivative(np.array([state]), de, thrust, gust, MODEL)
    np.testing.assert_allclose(
        got[0], hand_derivative(state, de, thrust, gust), rtol=1e-12, atol=1e-13
    )
    scalar_model = FlightModel(derivatives=TAKEOFF)
    got = state_derivative(np.array([state]), de, thrust, gust, scalar_model)
    np.testing.assert_allclose(
        got[0], hand_derivative(state, de, thrust, gust, d=TAKEOFF), rtol=1e-12, atol=1e-13
    )


def test_gust_changes_aerodynamics_only():
    state = np.array([[160.0, 1.0, 0.01, 0.02, 0.0, -4000.0]])
    still = state_derivative(state, -0.02, 20000.0, 0.0, MODEL)[0]
    gusty = state_derivative(state, -0.02, 20000.0, 3.0, MODEL)[0]
    # a downward gust raises alpha: more lift (w_dot more negative), nose-down moment (Cma<0)
    assert gusty[1] < still[1] - 0.5 and gusty[2] < still[2]
    np.testing.assert_array_equal(gusty[3:], still[3:])  # kinematics use the inertial w


def test_positive_elevator_pitches_nose_down():
    state = np.array([[159.996, 1.09, 0.0, 0.0068, 0.0, -4100.0]])
    base = state_derivative(state, -0.0235, 19600.0, 0.0, MODEL)[0]
    down = state_derivative(state, -0.0235 + 0.01, 19600.0, 0.0, MODEL)[0]
    assert down[Q] < base[Q] - 1e-3  # trailing edge down -> nose-down pitch acceleration
    s_base, s_down = state, state
    for _ in range(100):
        s_base = rk4_step(s_base, -0.0235, 19600.0, 0.0, MODEL)
        s_down = rk4_step(s_down, -0.0135, 19600.0, 0.0, MODEL)
    assert s_down[0, THETA] < s_base[0, THETA] - 1e-3


def test_batched_and_scalar_rk4_agree():
    rng = np.random.default_rng(0)
    n = 64
    states = np.column_stack(
        [
            rng.uniform(120, 200, n),
            rng.uniform(-10, 10, n),
            rng.uniform(-0.3, 0.3, n),
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-1e3, 1e3, n),
            rng.uniform(-12000, 0, n),
        ]
    )
    de, thrust, gust = rng.uniform(-0.25, 0.25, n), rng.uniform(0, 4e4, n), rng.normal(0, 10, n)
    batched = rk4_step(states, de, thrust, gust, MODEL)
    assert batched.shape == (n, N_STATES) and batched.dtype == np.float64
    for i in range(n):
        args = float(de[i]), float(thrust[i]), float(gust[i])
        single = rk4_step_scalar(states[i].tolist(), *args, MODEL)
        assert all(type(v) is float for v in single)
        np.testing.assert_allclose(single, batched[i], rtol=1e-12, atol=1e-12)


def test_rk4_is_fourth_order():
    start = np.array([[150.0, 6.0, 0.05, 0.1, 0.0, -4000.0]])

    def fly(dt):
        s = start
        for _ in range(round(2.0 / dt)):
            s = rk4_step(s, 0.02, 20000.0, 1.0, MODEL, dt)
        return s[0]

    ref = fly(0.005)
    err_coarse = np.abs(fly(0.08) - ref)[:4].max()
    err_fine = np.abs(fly(0.04) - ref)[:4].max()
    assert 12.0 < err_coarse / err_fine < 20.0  # halving dt divides the error by ~16


def test_scalar_broadcast_controls_and_bad_shapes():
    states = np.tile([160.0, 1.0, 0.0, 0.0068, 0.0, -4100.0], (3, 1))
    same = rk4_step(states, np.full(3, -0.02), np.full(3, 2e4), np.zeros(3), MODEL)
    np.testing.assert_array_equal(rk4_step(states, -0.02, 2e4, 0.0, MODEL), same)
    with pytest.raises(ValueError, match="shape"):
        rk4_step(states[:, :4], -0.02, 2e4, 0.0, MODEL)
    with pytest.raises(ValueError, match="shape"):
        state_derivative(states[0], -0.02, 2e4, 0.0, MODEL)


def test_extreme_states_stay_finite():
    states = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, -4000.0], [160.0, 0.0, 0.0, 0.0, 0.0, -30000.0]])
    assert np.all(np.isfinite(state_derivative(states, 0.25, 2e4, 0.0, MODEL)))


def test_model_construction():
    assert make_flight_model("takeoff") == MODEL.with_phase("takeoff")
    assert hash(make_flight_model()) == hash(MODEL)
    assert STATE_NAMES[THETA] == "theta_rad"
    with pytest.raises(ValueError, match="valid phases"):
        make_flight_model("landing")
    with pytest.raises(ValueError, match="alpha-dot"):
        FlightModel(derivatives=CRUISE.__class__(**{**CRUISE.__dict__, "Cmadot": -5.0}))
