"""Evaluation sets, rollouts and evaluate() on the real task, with the PID and NoControl."""

import json

import numpy as np
import pytest

from envs.evaluation import (
    EVALUATION_SETS,
    NoControl,
    batch_metrics,
    evaluate,
    get_evaluation_set,
    rollout,
    trajectory_metrics,
)
from envs.pid import PIDController
from envs.plots import plot_rollouts


@pytest.fixture(scope="module")
def pid_nominal():
    return rollout(PIDController.tuned(), "nominal")


@pytest.fixture(scope="module")
def pid_nominal_metrics(pid_nominal):
    return [trajectory_metrics(pid_nominal, i) for i in range(pid_nominal.num_envs)]


def test_sets_are_fixed_and_named():
    expected = {
        "nominal",
        "turbulence",
        "noise",
        "turbulence_noise",
        "takeoff",
        "tracking",
        "tracking_disturbed",
    }
    assert expected <= set(EVALUATION_SETS)
    nominal = EVALUATION_SETS["nominal"]
    np.testing.assert_allclose(nominal.theta0_deg, np.linspace(0, 2, 20))
    assert nominal.task_kwargs["episode_seconds"] == 5.0
    assert len({s.seed for s in EVALUATION_SETS.values()}) == len(EVALUATION_SETS)
    with pytest.raises(ValueError, match="nominal"):
        get_evaluation_set("nope")


def test_rollout_shapes_and_initial_sample(pid_nominal):
    tr = pid_nominal
    assert tr.theta_rad.shape == (20, 501) and tr.valid.all()
    np.testing.assert_allclose(tr.time_s[:, -1], 5.0)
    np.testing.assert_allclose(np.rad2deg(tr.theta_rad[:, 0]), np.linspace(0, 2, 20))
    np.testing.assert_allclose(np.rad2deg(tr.theta_des_rad), 1.0)
    np.testing.assert_allclose(tr.error_rad, tr.theta_rad - tr.theta_des_rad, atol=1e-12)
    assert not tr.terminated.any()


def test_tuned_pid_settles_the_nominal_step(pid_nominal_metrics):
    """Sign and closed loop: every IC settles, small overshoot, tiny steady-state error."""
    for m in pid_nominal_metrics:
        assert m["steady_state_error_deg"] < 0.05
        assert m["overshoot_pct"] < 10.0
        assert m["settling_time_s"] is not None and m["settling_time_s"] < 4.0
        assert m["clipped_fraction"] == 0.0


def test_no_control_is_not_a_controller(pid_nominal_metrics):
    tr = rollout(NoControl(), "nominal")
    assert np.ptp(tr.delta_e_rad) == 0.0  # the trim elevator, held
    ms = [trajectory_metrics(tr, i) for i in range(tr.num_envs)]
    # theta hardly moves in 5 s: the error stays near |theta0 - 1 deg| (mean 0.53 deg)
    assert np.mean([m["steady_state_error_deg"] for m in ms]) > 0.3
    assert np.mean([m["itae_deg_s2"] for m in ms]) > 5 * np.mean(
        [m["itae_deg_s2"] for m in pid_nominal_metrics]
    )
    assert all(m["control_effort_rad"] == 0.0 for m in ms)


def test_batch_metrics_agree_with_per_trajectory_metrics(pid_nominal, pid_nominal_metrics):
    batch = batch_metrics(pid_nominal)
    for key in ("itae_deg_s2", "iae_deg_s", "control_effort_rad"):
        np.testing.assert_allclose(batch[key], [m[key] for m in pid_nominal_metrics], rtol=1e-9)


def test_repeats_tile_the_initial_conditions(pid_nominal):
    tr = rollout(PIDController.tuned(), "nominal", repeats=2)
    assert tr.num_envs == 40
    np.testing.assert_allclose(tr.theta_rad[20:], pid_nominal.theta_rad)


def test_evaluate_is_json_serialisable_with_expected_keys(tmp_path):
    out = evaluate(PIDController.tuned(), sets=("nominal", "tracking"))
    text = json.dumps(out, allow_nan=False)  # NaN/inf would not be strict JSON
    assert set(json.loads(text)) == {"nominal", "tracking"}
    nominal = out["nominal"]
    for key in ("description", "seed", "conditions", "per_ic", "aggregate", "n_terminated"):
        assert key in nominal
    for metric in (
        "rise_time_s",
        "overshoot_pct",
        "settling_time_s",
        "steady_state_error_deg",
        "iae_deg_s",
        "itae_deg_s2",
        "rms_error_deg",
        "control_effort_rad",
        "reversals_per_s",
        "episode_reward",
        "terminated",
    ):
        assert len(nominal["per_ic"][metric]) == 20, metric
    assert set(nominal["aggregate"]["itae_deg_s2"]) == {"mean", "max", "min", "n_finite"}
    # tracking: the reference moves, so step-shape metrics are undefined
    tracking = out["tracking"]
    assert all(v is None for v in tracking["per_ic"]["rise_time_s"])
    assert tracking["aggregate"]["rise_time_s"]["n_finite"] == 0
    idle = evaluate(NoControl(), sets=("tracking",))["tracking"]["aggregate"]
    assert tracking["aggregate"]["rms_error_deg"]["mean"] < 0.6 * idle["rms_error_deg"]["mean"]


def test_disturbed_sets_are_seeded():
    a = rollout(PIDController.tuned(), "turbulence_noise")
    b = rollout(PIDController.tuned(), "turbulence_noise")
    np.testing.assert_array_equal(a.theta_rad, b.theta_rad)
    nominal = rollout(PIDController.tuned(), "nominal")
    assert np.max(np.abs(a.theta_rad - nominal.theta_rad)) > 1e-4


def test_plot_rollouts_writes_png(tmp_path, pid_nominal):
    path = plot_rollouts({"pid": pid_nominal}, str(tmp_path / "p.png"), title="t")
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert path.endswith("p.png")


def _trajectories(time_s, theta_deg, theta_des_deg, delta_e_rad, valid):
    from envs.evaluation import Trajectories

    rad = np.deg2rad
    n, _ = time_s.shape
    nan = np.where(valid, 0.0, np.nan)
    return Trajectories(
        time_s=time_s + nan, theta_rad=rad(theta_deg) + nan, theta_des_rad=rad(theta_des_deg),
        q_radps=np.zeros_like(time_s), alpha_rad=np.zeros_like(time_s),
        delta_e_rad=delta_e_rad + nan, reward=np.zeros_like(time_s),
        error_rad=rad(theta_deg - theta_des_deg) + nan, action_clipped=np.zeros_like(valid),
        valid=valid, terminated=~valid[:, -1], diverged=~valid[:, -1],
        theta0_deg=theta_deg[:, 0])


def test_batch_metrics_weight_by_time_since_the_first_sample():
    # two trajectories sampled from t0 = 2.5 s for 3 s: a constant error of 0.7 deg, and
    # 0.4 deg until the env terminates after 1.5 s (samples 0..150 valid)
    t = np.tile(2.5 + np.linspace(0.0, 3.0, 301), (2, 1))
    error = np.array([[0.7], [0.4]]) * np.ones_like(t)
    valid = np.ones_like(t, dtype=bool)
    valid[1, 151:] = False
    de = np.tile(0.01 * np.arange(301) % 0.03, (2, 1))
    trajs = _trajectories(t, 1.0 + error, np.ones_like(t), de, valid)
    batch = batch_metrics(trajs)
    np.testing.assert_allclose(batch["itae_deg_s2"], [0.7 * 3.0**2 / 2, 0.4 * 1.5**2 / 2])
    np.testing.assert_allclose(batch["iae_deg_s"], [0.7 * 3.0, 0.4 * 1.5])
    for i in range(2):
        m = trajectory_metrics(trajs, i)
        for key in ("itae_deg_s2", "iae_deg_s", "control_effort_rad"):
            assert batch[key][i] == pytest.approx(m[key], rel=1e-12), key
