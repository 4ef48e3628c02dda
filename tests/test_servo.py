"""The elevator servo (envs/servo.py) and the design-point trim reference, in the task."""

import math

import numpy as np
import pytest

from envs.aircraft import REFERENCE_AIRSPEED_MPS
from envs.servo import (
    REGIONAL_JET_RATE_LIMIT_DPS,
    REGIONAL_JET_TIME_CONSTANT_S,
    servo_step,
    servo_step_scalar,
)
from envs.task import PitchTrackingTask, make_task_config
from envs.trim import default_altitude_m, trim
from envs.vec_env import ChakaPitchVecEnv

SERVO = {"servo_time_constant_s": REGIONAL_JET_TIME_CONSTANT_S,
         "servo_rate_limit_dps": REGIONAL_JET_RATE_LIMIT_DPS}


def make_task(num_envs=1, seed=0, **kwargs):
    return PitchTrackingTask(num_envs, make_task_config(**kwargs), seed=seed)


def run_servo(command, dt, n, tau, rate, start=0.0):
    """Positions and step means of the servo alone, holding ``command`` for ``n`` steps."""
    pos, means = np.array([start]), []
    out = [start]
    for _ in range(n):
        pos, mean = servo_step(pos, np.array([command]), dt, tau, rate)
        out.append(pos[0])
        means.append(mean[0])
    return np.array(out), np.array(means)


def test_first_order_lag_reaches_63_percent_at_tau():
    tau = 0.05
    pos, _ = run_servo(0.01, 0.001, 200, tau, math.inf)
    # 1 - 1/e of the step at t = tau (step 50 of 1 ms), 1 - 1/e^2 at 2 tau; a small step
    # (0.01 rad) with no rate limit: the pure lag
    assert pos[50] == pytest.approx(0.01 * (1.0 - math.exp(-1.0)), rel=1e-12)
    assert pos[100] == pytest.approx(0.01 * (1.0 - math.exp(-2.0)), rel=1e-12)
    assert pos[50] / 0.01 == pytest.approx(0.632, abs=5e-4)


def test_large_step_ramps_at_the_rate_limit_then_lags():
    tau, rate = 0.05, math.radians(40.0)
    step = 0.2  # rad: far beyond rate * tau = 0.035 rad, so the ramp binds first
    dt = 0.001
    pos, means = run_servo(step, dt, 1000, tau, rate)
    t_ramp = (step - rate * tau) / rate  # 0.236 s
    k = int(t_ramp / dt) - 5
    slope = np.diff(pos[: k + 1]) / dt
    np.testing.assert_allclose(slope, rate, rtol=1e-9)  # 40 deg/s exactly on the ramp
    # after the ramp the remaining error rate * tau decays with tau
    t = 0.4
    remaining = rate * tau * math.exp(-(t - t_ramp) / tau)
    assert step - pos[int(round(t / dt))] == pytest.approx(remaining, rel=1e-6)
    # never faster than the limit anywhere, and the step means sit between the ends
    assert np.all(np.diff(pos) <= rate * dt * (1 + 1e-12))
    assert np.all((means >= pos[:-1] - 1e-15) & (means <= pos[1:] + 1e-15))


def test_pure_rate_limiter_and_no_servo():
    rate = math.radians(40.0)
    pos, means = run_servo(-0.05, 0.01, 10, 0.0, rate)
    np.testing.assert_allclose(pos[:8], -rate * 0.01 * np.arange(8), rtol=1e-12)
    assert pos[-1] == -0.05  # reached within 0.0716 s and held
    end, mean = servo_step(np.array([0.1]), np.array([-0.2]), 0.01, 0.0, math.inf)
    assert end[0] == mean[0] == -0.2


@pytest.mark.parametrize("tau, rate_dps", [(0.05, 40.0), (0.05, None), (0.0, 40.0),
                                           (0.2, 10.0)])
def test_servo_is_dt_independent_for_a_held_command(tau, rate_dps):
    """One 0.1 s step equals ten 0.01 s steps (and a hundred 1 ms steps) with the command
    held: end position and mean position over the interval, to rounding."""
    rate = math.inf if rate_dps is None else math.radians(rate_dps)
    rng = np.random.default_rng(0)
    commands = rng.uniform(-0.25, 0.25, 30)
    coarse = fine = finest = np.array([0.0])
    for c in commands:
        cmd = np.array([c])
        coarse, coarse_mean = servo_step(coarse, cmd, 0.1, tau, rate)
        fine_means, finest_means = [], []
        for _ in range(10):
            fine, m = servo_step(fine, cmd, 0.01, tau, rate)
            fine_means.append(m[0])
            for _ in range(10):
                finest, m2 = servo_step(finest, cmd, 0.001, tau, rate)
                finest_means.append(m2[0])
        np.testing.assert_allclose(fine, coarse, rtol=0, atol=1e-13)
        np.testing.assert_allclose(finest, coarse, rtol=0, atol=1e-13)
        assert np.mean(fine_means) == pytest.approx(coarse_mean[0], abs=1e-13)
        assert np.mean(finest_means) == pytest.approx(coarse_mean[0], abs=1e-13)


@pytest.mark.parametrize("tau, rate", [(0.05, math.radians(40.0)), (0.05, math.inf),
                                       (0.0, math.radians(40.0)), (0.0, math.inf)])
def test_scalar_servo_equals_the_array_servo(tau, rate):
    rng = np.random.default_rng(3)
    starts, commands = rng.uniform(-0.25, 0.25, (2, 200))
    commands[:5] = starts[:5]  # no error at all
    for dt in (0.01, 0.1):
        ends, means = servo_step(starts, commands, dt, tau, rate)
        for i in range(starts.size):
            e, m = servo_step_scalar(float(starts[i]), float(commands[i]), dt, tau, rate)
            assert e == pytest.approx(ends[i], abs=1e-15)
            assert m == pytest.approx(means[i], abs=1e-15)


def test_task_applies_the_servo_and_reports_command_and_surface():
    task = make_task(1, **SERVO)
    trim_de = task.trim_delta_e_rad
    task.reset(theta0_rad=math.radians(1.0))
    _, _, _, _, info = task.step_single(np.array([trim_de + 0.1]))
    assert info["delta_e_command_rad"] == pytest.approx(trim_de + 0.1)
    # 0.1 rad > rate * tau: the first 10 ms are on the rate limit
    assert info["delta_e_rad"] - trim_de == pytest.approx(math.radians(40.0) * 0.01, rel=1e-9)
    assert not info["action_clipped"]  # lag is not clipping
    env = ChakaPitchVecEnv(2, seed=0, **SERVO)
    env.reset()
    env.step(np.full((2, 1), trim_de + 0.1, dtype=np.float32))
    np.testing.assert_allclose(env.last_info["delta_e_command_rad"], trim_de + 0.1, rtol=1e-6)
    np.testing.assert_allclose(env.last_info["delta_e_rad"] - trim_de,
                               math.radians(40.0) * 0.01, rtol=1e-5)


def test_servo_off_leaves_the_task_unchanged():
    """Both servo fields None (the default) and an explicit 0 lag: the paper's instant
    elevator, bit for bit."""
    rng = np.random.default_rng(2)
    actions = rng.uniform(-0.25, 0.25, (200, 3, 1))
    a = make_task(3, seed=5, sensor_noise=True)
    b = make_task(3, seed=5, sensor_noise=True, servo_time_constant_s=0.0)
    assert not b.config.servo_enabled
    np.testing.assert_array_equal(a.reset(), b.reset())
    for act in actions:
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[4]["delta_e_rad"], rb[4]["delta_e_command_rad"])
        np.testing.assert_array_equal(ra[4]["delta_e_rad"], act[:, 0])


def test_servo_slows_the_pitch_response():
    """Same commands, with and without the servo: the servo delays the response."""
    fast, slow = make_task(1), make_task(1, **SERVO)
    for t in (fast, slow):
        t.reset(theta0_rad=0.0)
    for _ in range(20):
        cmd = np.array([fast.trim_delta_e_rad - 0.05])
        fast.step_single(cmd)
        slow.step_single(cmd)
    q_fast, q_slow = fast.state[0, 2], slow.state[0, 2]
    assert 0.0 < q_slow < q_fast


@pytest.mark.parametrize("kwargs", [{**SERVO}, {**SERVO, "action_mode": "incremental",
                                                "observe_previous_action": True}])
def test_single_env_equals_vec_env_with_the_servo(kwargs):
    import gymnasium as gym

    import envs  # noqa: F401

    n, seed = 3, 4
    rng = np.random.default_rng(9)
    limit = 0.25 if "action_mode" not in kwargs else 0.01
    actions = rng.uniform(-limit, limit, (400, n, 1)).astype(np.float32)
    singles = [gym.make("ChakaPitch-v0", turbulence=True, sensor_noise=True, **kwargs)
               for _ in range(n)]
    s_obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    venv = ChakaPitchVecEnv(n, seed=seed, turbulence=True, sensor_noise=True, **kwargs)
    np.testing.assert_array_equal(venv.reset(), np.array(s_obs))
    for act in actions:
        obs, rew, done, _ = venv.step(act)
        rows = []
        for i, e in enumerate(singles):
            o, r, term, trunc, info = e.step(act[i])
            assert info["delta_e_rad"] == pytest.approx(venv.last_info["delta_e_rad"][i],
                                                        abs=1e-12)
            assert info["delta_e_command_rad"] == pytest.approx(
                venv.last_info["delta_e_command_rad"][i], abs=1e-12)
            if term or trunc:
                o, _ = e.reset()
            rows.append((o, r, term or trunc))
        np.testing.assert_allclose(obs, np.array([r[0] for r in rows]), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(rew, np.array([r[1] for r in rows]), rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(done, np.array([r[2] for r in rows]))


def test_aircraft_with_servo_is_dt_independent_within_tolerance():
    """A command sequence held for 0.1 s, flown at dt 0.1 s and at dt 0.01 s: the surface
    positions agree to rounding (the servo is exact) and the pitch angle to within 1 % of
    its excursion (measured: 0.26 %; the body sees the step's mean surface position, so a
    0.1 s step misses the moment's shape within the step, not its impulse)."""
    commands = np.r_[np.full(5, -0.06), np.full(5, 0.04), np.full(10, 0.0)]
    results = {}
    for servo in (True, False):
        extra = SERVO if servo else {}
        runs = {}
        for dt in (0.1, 0.01):
            task = make_task(1, dt_s=dt, action_mode="trim_offset", episode_seconds=3.0,
                             **extra)
            task.reset(theta0_rad=0.0)
            theta, surface = [], []
            for c in commands:
                for _ in range(int(round(0.1 / dt))):
                    _, _, term, _, info = task.step_single(np.array([c]))
                    assert not term
                theta.append(info["state"][3])
                surface.append(info["delta_e_rad"])
            runs[dt] = (np.array(theta), np.array(surface))
        results[servo] = runs
    on = results[True]
    np.testing.assert_allclose(on[0.1][1], on[0.01][1], atol=1e-12)
    excursion = np.ptp(on[0.01][0])
    assert excursion > math.radians(0.5)
    err_on = np.max(np.abs(on[0.1][0] - on[0.01][0]))
    off = results[False]
    err_off = np.max(np.abs(off[0.1][0] - off[0.01][0]))
    assert err_on < 0.01 * excursion
    assert err_off < 0.01 * np.ptp(off[0.01][0])


@pytest.mark.parametrize("kwargs, match", [
    ({"servo_time_constant_s": -0.05}, "servo_time_constant_s"),
    ({"servo_time_constant_s": float("nan")}, "servo_time_constant_s"),
    ({"servo_time_constant_s": "fast"}, "servo_time_constant_s"),
    ({"servo_time_constant_s": True}, "servo_time_constant_s"),
    ({"servo_rate_limit_dps": 0.0}, "servo_rate_limit_dps"),
    ({"servo_rate_limit_dps": -40.0}, "servo_rate_limit_dps"),
    ({"servo_rate_limit_dps": float("inf")}, "servo_rate_limit_dps"),
    ({"trim_reference": "true"}, "design"),
])
def test_bad_servo_and_trim_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_task_config(**kwargs)


def test_design_trim_reference_hides_the_flown_trim():
    h = default_altitude_m("cruise", REFERENCE_AIRSPEED_MPS)
    design = trim("cruise").delta_e_rad
    flown = trim("cruise", 175.0, h).delta_e_rad
    assert abs(flown - design) > math.radians(0.5)
    oracle = make_task(1, airspeed_mps=175.0, altitude_m=h, action_mode="trim_offset")
    honest = make_task(1, airspeed_mps=175.0, altitude_m=h, action_mode="trim_offset",
                       trim_reference="design")
    assert oracle.trim_delta_e_rad == pytest.approx(flown)
    assert honest.trim_delta_e_rad == pytest.approx(design)
    for task, start in ((oracle, flown), (honest, design)):
        task.reset(theta0_rad=math.radians(1.0))
        assert task.delta_e_rad[0] == pytest.approx(start)  # the elevator it takes over
        _, _, _, _, info = task.step_single(np.zeros(1))
        assert info["delta_e_rad"] == pytest.approx(start)  # zero offset: that trim
    # at the design point the two references agree
    assert make_task(1, trim_reference="design").trim_delta_e_rad == pytest.approx(design)
    # a zero offset holds the flown trim (the oracle) in steady flight; the design trim
    # does not, so the aircraft drifts off theta_des = theta0
    for task in (oracle, honest):
        task.reset(theta0_rad=math.radians(1.0))
        for _ in range(300):
            task.step_single(np.zeros(1))
    assert abs(oracle.state[0, 3] - math.radians(1.0)) < math.radians(0.01)
    assert abs(honest.state[0, 3] - math.radians(1.0)) > math.radians(0.3)


def test_trim_error_draws_a_given_trim_per_episode_and_leaves_other_streams_alone():
    base = make_task(4, seed=3, action_mode="trim_offset", sensor_noise=True)
    off = make_task(4, seed=3, action_mode="trim_offset", sensor_noise=True,
                    trim_error_deg=1.0)
    trim_de = base.trim_delta_e_rad
    base.reset()
    off.reset()
    np.testing.assert_array_equal(base.state, off.state)  # theta0 drawn as before
    err = off.given_trim_rad - trim_de
    assert np.all(np.abs(err) <= math.radians(1.0)) and np.unique(err).size == 4
    np.testing.assert_allclose(off.delta_e_rad, off.given_trim_rad)  # takes over mistrimmed
    _, _, _, _, info = off.step(np.zeros((4, 1)))
    np.testing.assert_allclose(info["delta_e_rad"], off.given_trim_rad)  # zero offset
    first = off.given_trim_rad.copy()
    off.reset()
    assert not np.allclose(off.given_trim_rad, first)  # a new error each episode
    with pytest.raises(ValueError, match="trim_error_deg"):
        make_task_config(trim_error_deg=-1.0)
