"""Trim, the default altitude rule, linear modes, and the paper's 1500 s trim flight (Fig. 2)."""

import importlib
import math

import numpy as np
import pytest
from scipy.linalg import expm

from envs.aircraft import CHAKA50, CRUISE, PAPER_MODES, PAPER_TRIM, TAKEOFF
from envs.atmosphere import isa_density_kgpm3
from envs.dynamics import THETA, U, W, Z, make_flight_model, rk4_step_scalar
from envs.trim import default_altitude_m, linearize, longitudinal_modes, mode_properties, trim

# the module, not the function: ``import envs`` exports ``envs.trim`` = trim()
trim_module = importlib.import_module("envs.trim")

G = 9.80665


def hand_forces(d, airspeed, altitude, alpha, de):
    """Lift, drag (N) and Cm at level flight with q = 0, from Table 1 directly."""
    qbar_s = 0.5 * isa_density_kgpm3(altitude) * airspeed**2 * CHAKA50.wing_area_m2
    u_term = (airspeed * math.cos(alpha) - 160.0) / 160.0
    cl = d.CL0 + d.CLa * alpha + d.CLu * u_term + d.CLde * de
    cd = d.CD0 + d.CDa * abs(alpha) + d.CDu * u_term + d.CDde * abs(de)
    cm = d.Cm0 + d.Cma * alpha + d.Cmu * u_term + d.Cmde * de
    return qbar_s * cl, qbar_s * cd, cm


@pytest.mark.parametrize(
    ("phase", "airspeed", "altitude"),
    [
        ("cruise", 160.0, None),
        ("takeoff", 160.0, None),
        ("cruise", 140.0, 3000.0),
        ("cruise", 200.0, 8000.0),
        ("takeoff", 120.0, 0.0),
    ],
)
def test_trim_residual_and_force_balance(phase, airspeed, altitude):
    t = trim(phase, airspeed, altitude)
    assert np.all(np.abs(t.residual) < 1e-8)
    assert t.state[U] == pytest.approx(airspeed * math.cos(t.alpha_rad))
    assert t.state[THETA] == t.alpha_rad and t.state[Z] == -t.altitude_m  # level: theta = alpha
    # Wind axes, gamma = 0, thrust along body x at alpha to the wind:
    #   T cos(alpha) = D,   T sin(alpha) + L = m g,   Cm = 0.
    d = CRUISE if phase == "cruise" else TAKEOFF
    lift, drag, cm = hand_forces(d, airspeed, t.altitude_m, t.alpha_rad, t.delta_e_rad)
    assert t.thrust_n * math.cos(t.alpha_rad) == pytest.approx(drag, rel=1e-9)
    weight = CHAKA50.mass_kg * G
    assert t.thrust_n * math.sin(t.alpha_rad) + lift == pytest.approx(weight, rel=1e-11)
    assert abs(cm) < 1e-10


def test_default_altitude_gives_table2_alpha():
    for phase, (lo, hi) in {"cruise": (3900.0, 4300.0), "takeoff": (3200.0, 3600.0)}.items():
        h = default_altitude_m(phase)
        assert lo < h < hi  # about 4.1 km for cruise
        assert trim(phase).altitude_m == h
        assert trim(phase).alpha_deg == pytest.approx(PAPER_TRIM["alpha_deg"], abs=0.01)
    with pytest.raises(ValueError, match="pass the altitude"):
        default_altitude_m("cruise", 60.0)  # too slow to trim at 0.39 deg anywhere
    with pytest.raises(ValueError, match="valid phases"):
        trim("landing")


def test_model_trim_versus_table2():
    t = trim()
    # The model's own elevator (about -1.35 deg), not Table 2's -2.28 deg.
    assert -1.45 < t.delta_e_deg < -1.25
    a2, de2 = math.radians(PAPER_TRIM["alpha_deg"]), math.radians(PAPER_TRIM["delta_e_deg"])
    # Table 2's elevator leaves Cm = +0.097: not an equilibrium of Table 1.
    _, drag_38, cm2 = hand_forces(CRUISE, 160.0, 3800.0, a2, de2)
    assert cm2 == pytest.approx(0.097, abs=0.001)
    # Table 2's "lbs" are newtons: they balance the drag at Table 2's alpha, delta_e, ~3.8 km.
    assert drag_38 / math.cos(a2) == pytest.approx(PAPER_TRIM["thrust_n"], rel=0.02)
    assert 15000.0 < t.thrust_n < 25000.0


def test_jacobian_entries_and_step_independence(monkeypatch):
    modes = longitudinal_modes()
    t, a = modes.trim, modes.a_matrix
    qbar = 0.5 * isa_density_kgpm3(t.altitude_m) * 160.0**2
    mq = qbar * CHAKA50.wing_area_m2 * CHAKA50.mac_m * CRUISE.Cmq * CHAKA50.mac_m / 320.0
    assert a[2, 2] == pytest.approx(mq / CHAKA50.iyy_kgm2, rel=1e-6)
    assert a[0, 3] == pytest.approx(-G * math.cos(t.alpha_rad), rel=1e-8)
    assert a[1, 3] == pytest.approx(-G * math.sin(t.alpha_rad), rel=1e-6)
    np.testing.assert_array_equal(a[3], [0.0, 0.0, 1.0, 0.0])
    assert modes.b_matrix[0, 1] == pytest.approx(1.0 / CHAKA50.mass_kg, rel=1e-8)
    steps = tuple(10.0 * s for s in trim_module._STATE_STEPS)
    monkeypatch.setattr(trim_module, "_STATE_STEPS", steps)
    a_coarse, _ = linearize(t)
    np.testing.assert_allclose(a_coarse, a, rtol=1e-6, atol=1e-8)


def test_short_period_and_phugoid_are_stable_oscillations():
    for phase in ("cruise", "takeoff"):
        modes = longitudinal_modes(phase)
        sp, ph = modes.short_period, modes.phugoid
        for pair in (sp, ph):
            assert pair[0].real < 0.0 and pair[0].imag > 0.0 and pair[1] == pair[0].conjugate()
        assert abs(sp[0]) > 5.0 * abs(ph[0])
        np.testing.assert_allclose(
            sorted(np.linalg.eigvals(modes.a_matrix), key=abs),
            sorted([*sp, *ph], key=abs),
            rtol=1e-12,
        )
    # Same order of magnitude as Table 4 (another study), not equal.
    wn_sp, _ = mode_properties(longitudinal_modes().short_period[0])
    wn_ph, zeta_ph = mode_properties(longitudinal_modes().phugoid[0])
    assert 0.5 * abs(PAPER_MODES["short_period"]) < wn_sp < 2.0 * abs(PAPER_MODES["short_period"])
    assert 0.04 < wn_ph < 0.15 and 0.0 < zeta_ph < 0.2


def test_linear_model_predicts_small_perturbation_response():
    modes = longitudinal_modes()
    t, model = modes.trim, make_flight_model()
    dx = np.array([0.0, 0.3, 0.002, 0.0])  # w (m/s) and q (rad/s) kick
    state = list(t.state)
    state[W] += dx[1]
    state[2] += dx[2]
    for k in range(1, 501):
        state = rk4_step_scalar(state, t.delta_e_rad, t.thrust_n, 0.0, model)
        if k % 50 == 0:
            linear = expm(modes.a_matrix * k * 0.01) @ dx
            nonlinear = np.array(state[:4]) - t.state[:4]
            assert np.abs(nonlinear - linear).max() < 2e-3 * dx[1]
            assert abs(nonlinear[2] - linear[2]) < 0.01 * dx[2]


def test_1500_s_trim_flight_paper_fig2():
    t, model = trim(), make_flight_model()
    # Exact trim: 150,000 RK4 steps stay at the trim point.
    state = t.state.tolist()
    for _ in range(150_000):
        state = rk4_step_scalar(state, t.delta_e_rad, t.thrust_n, 0.0, model)
    assert all(math.isfinite(v) for v in state)
    assert abs(math.atan2(state[W], state[U]) - t.alpha_rad) < 1e-9
    assert abs(state[THETA] - t.alpha_rad) < 1e-8 and abs(state[Z] - t.state[Z]) < 0.01
    # Pitch disturbed by 1 deg: alpha stays near trim, the phugoid in theta decays.
    state = t.state.tolist()
    state[THETA] += math.radians(1.0)
    alpha, theta = [], []
    for _ in range(150_000):
        state = rk4_step_scalar(state, t.delta_e_rad, t.thrust_n, 0.0, model)
        alpha.append(math.atan2(state[W], state[U]))
        theta.append(state[THETA])
    alpha, theta = np.degrees(alpha), np.degrees(theta)
    assert np.all(np.isfinite(alpha)) and np.abs(alpha - t.alpha_deg).max() < 0.02
    early = np.ptp(theta[:20_000])
    late = np.ptp(theta[-20_000:])
    assert late < 0.2 * early
