"""PID controller: control law, anti-windup, SB3 predict face, tuned gains."""

import json
from pathlib import Path

import numpy as np
import pytest

from envs.pid import TUNED_GAINS, PIDController

TRIM = -0.0235
RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "pid.json"


def make(kp=2.0, ki=0.5, kd=1.0, **kw) -> PIDController:
    return PIDController(kp, ki, kd, trim_delta_e_rad=TRIM, **kw)


def test_control_law_and_signs():
    """Nose high (err > 0) or pitching up (q > 0) -> positive (nose-down) elevator."""
    pid = make()
    err, q = 0.01, 0.02
    action, state = pid.predict(np.array([[err, q]]))
    assert state is None
    assert action.shape == (1, 1)
    # the integral includes the current step: I = err * dt
    assert action[0, 0] == pytest.approx(TRIM + 2.0 * err + 0.5 * err * 0.01 + 1.0 * q)
    assert pid.predict(np.array([[-0.01, 0.0]]), episode_start=np.array([True]))[0][0, 0] < TRIM


def test_single_observation_gives_single_action():
    action, _ = make().predict(np.array([0.01, 0.0]))
    assert action.shape == (1,)


def test_integral_accumulates_and_episode_start_resets_it():
    pid = make(kp=0.0, ki=1.0, kd=0.0)
    obs = np.array([[0.01, 0.0], [-0.02, 0.0]])
    for _ in range(10):
        pid.predict(obs)
    np.testing.assert_allclose(pid.integral, [0.001, -0.002])
    action, _ = pid.predict(obs, episode_start=np.array([True, False]))
    np.testing.assert_allclose(pid.integral, [0.0001, -0.0022])
    assert action[0, 0] == pytest.approx(TRIM + 0.0001)


def test_batch_size_change_resets_the_integral():
    pid = make()
    pid.predict(np.full((3, 2), 0.01))
    pid.predict(np.full((2, 2), 0.01))
    np.testing.assert_allclose(pid.integral, [1e-4, 1e-4])
    pid.reset()
    assert pid.integral is None


def test_saturation_and_anti_windup():
    """A large error saturates the elevator; the integral stops growing while it does."""
    pid = make(kp=10.0, ki=5.0, kd=0.0)
    obs = np.array([[0.1, 0.0]])  # 10 * 0.1 = 1 rad demanded, far past 0.25
    for _ in range(200):
        action, _ = pid.predict(obs)
    assert action[0, 0] == pytest.approx(0.25)
    assert pid.integral[0] == 0.0  # held from the start: it was saturated every step
    # error reverses: unwinding is allowed at once, and the command leaves saturation
    action, _ = pid.predict(np.array([[-0.01, 0.0]]))
    assert pid.integral[0] == pytest.approx(-0.01 * 0.01)
    assert -0.25 < action[0, 0] < 0.25


def test_error_derivative_mode_works_on_pomdp_observation():
    pid = make(kp=0.0, ki=0.0, kd=1.0, derivative="error")
    first, _ = pid.predict(np.array([[0.01]]))
    assert first[0, 0] == pytest.approx(TRIM)  # no previous error yet
    second, _ = pid.predict(np.array([[0.012]]))
    assert second[0, 0] == pytest.approx(TRIM + 0.002 / 0.01)
    with pytest.raises(ValueError, match="pitch rate"):
        make().predict(np.array([[0.01]]))


def test_per_env_gains():
    pid = PIDController(np.array([1.0, 2.0]), 0.0, 0.0, trim_delta_e_rad=0.0)
    action, _ = pid.predict(np.array([[0.01, 0.0], [0.01, 0.0]]))
    np.testing.assert_allclose(action[:, 0], [0.01, 0.02])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kp": -1.0}, "kp"),
        ({"dt_s": 0.0}, "dt_s"),
        ({"limit_rad": np.inf}, "limit_rad"),
        ({"derivative": "x"}, "derivative"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


def test_nan_observation_raises():
    with pytest.raises(ValueError, match="NaN"):
        make().predict(np.array([[np.nan, 0.0]]))


def test_default_trim_is_the_cruise_trim():
    from envs.trim import trim

    pid = PIDController.tuned()
    assert pid.trim_delta_e_rad == pytest.approx(trim("cruise").delta_e_rad)
    assert pid.kp == TUNED_GAINS["kp"] and pid.kd == TUNED_GAINS["kd"]


def test_tuned_gains_match_results_file():
    """TUNED_GAINS must be what benchmarks/pid/tune_pid.py found (benchmarks/results/pid.json)."""
    recorded = json.loads(RESULTS.read_text())["gains"]
    assert recorded.keys() == TUNED_GAINS.keys()
    for name, value in TUNED_GAINS.items():
        assert value == pytest.approx(recorded[name], rel=1e-9), name


def test_default_effort_weight_matches_results_file():
    from envs.pid import DEFAULT_EFFORT_WEIGHT

    assert json.loads(RESULTS.read_text())["effort_weight"] == DEFAULT_EFFORT_WEIGHT


def test_tuned_gains_are_a_local_optimum_of_the_objective():
    """Moving kp or kd by 20 % either way raises the tuning cost (ki sits at its bound)."""
    from benchmarks.pid.gain_tuning import pid_objective
    from envs.evaluation import evaluate
    from envs.pid import DEFAULT_EFFORT_WEIGHT

    base = np.array([TUNED_GAINS["kp"], TUNED_GAINS["ki"], TUNED_GAINS["kd"]])
    candidates = [base]
    for i in (0, 2):
        for factor in (0.8, 1.2):
            g = base.copy()
            g[i] *= factor
            candidates.append(g)
    cost = pid_objective(np.array(candidates))
    assert np.all(cost[1:] > cost[0])
    # and the cost is what its definition says, from the per-IC metrics
    agg = evaluate(PIDController.tuned(), sets=("nominal",))["nominal"]["aggregate"]
    expected = (
        agg["itae_deg_s2"]["mean"] + DEFAULT_EFFORT_WEIGHT * agg["control_effort_rad"]["mean"]
    )
    assert cost[0] == pytest.approx(expected, rel=1e-9)
    assert cost[0] == pytest.approx(json.loads(RESULTS.read_text())["objective"], rel=1e-9)
