"""Evaluation sets, rollouts and evaluate() on the real task, with the PID and NoControl."""

import dataclasses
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
        "servo",
        "servo_turbulence_noise",
        "servo_tracking_disturbed",
        "offdesign_altitude_3km",
        "offdesign_altitude_6km",
        "offdesign_airspeed_145",
        "offdesign_airspeed_175",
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


def test_a_set_of_one_initial_condition_flies_as_that_condition_in_the_full_set(pid_nominal):
    nominal = EVALUATION_SETS["nominal"]
    one = dataclasses.replace(nominal, theta0_deg=(nominal.theta0_deg[0],))
    tr = rollout(PIDController.tuned(), one)
    assert tr.num_envs == 1 and tr.theta_rad.flags.writeable
    np.testing.assert_array_equal(tr.theta_rad[0], pid_nominal.theta_rad[0])
    np.testing.assert_array_equal(tr.time_s[0], pid_nominal.time_s[0])
    assert evaluate(PIDController.tuned(), (one,))["nominal"]["n_envs"] == 1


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


def test_set_summary_is_the_median_and_range_of_the_flying_aircraft(tmp_path):
    from envs.plots import _band, plot_set_summary

    values = np.array([[0.0, 1.0, 5.0], [2.0, 3.0, np.nan], [4.0, 9.0, 7.0]])
    valid = np.array([[True, True, True], [True, True, False], [True, True, True]])
    mid, lo, hi = _band(values, valid)
    np.testing.assert_array_equal(mid, [2.0, 3.0, 6.0])  # the left-out aircraft is not counted
    np.testing.assert_array_equal(lo, [0.0, 1.0, 5.0])
    np.testing.assert_array_equal(hi, [4.0, 9.0, 7.0])
    servo = rollout(PIDController.tuned(), "servo")
    path = plot_set_summary({"PID": servo}, str(tmp_path / "s.png"), "servo",
                            colours={"PID": "tab:red"}, legend_notes={"PID": "ITAE 1"})
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG" and path.endswith("s.png")
    # through the servo, the surface lags the command: the figure draws both
    assert np.nanmax(np.abs(servo.delta_e_command_rad - servo.delta_e_rad)) > 1e-6


def _trajectories(time_s, theta_deg, theta_des_deg, delta_e_rad, valid):
    """Hand-made :class:`Trajectories`; the recorded signals not given here are zeros."""
    import dataclasses

    from envs.evaluation import Trajectories

    nan = np.where(valid, 0.0, np.nan)  # invalid samples are NaN, as a rollout leaves them
    given = {
        "time_s": time_s + nan, "theta_rad": np.deg2rad(theta_deg) + nan,
        "theta_des_rad": np.deg2rad(theta_des_deg), "delta_e_rad": delta_e_rad + nan,
        "error_rad": np.deg2rad(theta_deg - theta_des_deg) + nan,
        "action_clipped": np.zeros_like(valid), "valid": valid,
        "terminated": ~valid[:, -1], "diverged": ~valid[:, -1], "theta0_deg": theta_deg[:, 0],
    }
    names = [f.name for f in dataclasses.fields(Trajectories)
             if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING]
    return Trajectories(**{k: given.get(k, np.zeros_like(time_s)) for k in names})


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


def test_servo_sets_fly_through_the_actuator():
    """The PID on the servo set: the surface lags its command, never moves faster than
    40 deg/s, and travels less than the command does; the conditions are otherwise nominal."""
    from envs.evaluation import SERVO, SERVO_SETS

    assert set(SERVO_SETS) == {"servo", "servo_turbulence_noise", "servo_tracking_disturbed"}
    for name in SERVO_SETS:
        assert {k: EVALUATION_SETS[name].task_kwargs[k] for k in SERVO} == SERVO
    tr = rollout(PIDController.tuned(), "servo")
    rate_degps = np.rad2deg(np.abs(np.diff(tr.delta_e_rad, axis=1))) / 0.01
    assert rate_degps.max() <= 40.0 * (1 + 1e-9)
    assert rate_degps.max() > 39.0  # the first kick of a 1 deg error hits the limit
    lag = np.abs(tr.delta_e_command_rad - tr.delta_e_rad)[:, 1:]
    assert lag.max() > 1e-3
    m = trajectory_metrics(tr, 0)
    assert m["control_effort_rad"] < m["command_effort_rad"]
    nominal = rollout(PIDController.tuned(), "nominal")
    np.testing.assert_array_equal(nominal.delta_e_rad, nominal.delta_e_command_rad)


def test_off_design_sets_give_every_controller_the_design_trim_only():
    from envs.evaluation import OFF_DESIGN_SETS, given_trim_delta_e_rad
    from envs.trim import cruise_trim_delta_e_rad, trim

    assert len(OFF_DESIGN_SETS) == 4
    design = cruise_trim_delta_e_rad()
    for name in OFF_DESIGN_SETS:
        kw = EVALUATION_SETS[name].task_kwargs
        flown = trim("cruise", kw.get("airspeed_mps", 160.0), kw["altitude_m"]).delta_e_rad
        assert abs(flown - design) > np.deg2rad(0.3), name  # really off design
        assert given_trim_delta_e_rad(name) == design
    assert given_trim_delta_e_rad("nominal") == design
    # An absolute-action controller given the design trim and a trim-offset one flying a
    # zero offset hold exactly the same elevator: nobody reads the flown trim.
    name = "offdesign_airspeed_175"
    held = rollout(NoControl(given_trim_delta_e_rad(name)), name)
    offset = rollout(NoControl(action_mode="trim_offset"), name,
                     task_overrides={"action_mode": "trim_offset"})
    np.testing.assert_array_equal(held.delta_e_rad, offset.delta_e_rad)
    np.testing.assert_allclose(held.delta_e_rad, design)
    np.testing.assert_array_equal(held.theta_rad, offset.theta_rad)
    # holding the design trim off design does not hold theta: the aircraft drifts
    drift = np.abs(np.rad2deg(held.theta_rad[:, -1] - held.theta_rad[:, 0]))
    assert drift.min() > 0.5
    # the PID's proportional action leaves an offset there that integral action must remove
    pid = evaluate(PIDController.tuned(trim_delta_e_rad=design), sets=(name,))[name]
    assert pid["n_terminated"] == 0
    assert pid["aggregate"]["steady_state_error_deg"]["min"] > 0.05


def test_benchmark_pid_gets_the_trim_the_tables_get_on_every_set():
    """The benchmarks' PID (and no control) hold the trim a trim-offset table is given:
    the design point's on the off-design sets, never the flown condition's."""
    from benchmarks.controllers import no_control, pid_controller
    from envs.evaluation import given_trim_delta_e_rad

    pid, idle = pid_controller(), no_control()
    for name, s in EVALUATION_SETS.items():
        phase = s.task_kwargs.get("phase", "cruise")
        given = given_trim_delta_e_rad(name)
        assert pid.for_phase(phase).trim_delta_e_rad == pytest.approx(given, abs=1e-12), name
        assert idle.for_phase(phase).action_value == pytest.approx(given, abs=1e-12), name


def test_stacked_controllers_on_the_same_streams_fly_as_each_alone():
    from envs.evaluation import StackedControllers
    from envs.pid import TUNED_GAINS

    gains = [PIDController.tuned(), PIDController(**{k: 0.5 * v for k, v in TUNED_GAINS.items()})]
    stacked = rollout(StackedControllers(gains), "turbulence_noise", repeats=2,
                      same_streams=True)
    for k, pid in enumerate(gains):
        alone = rollout(pid, "turbulence_noise")
        block = slice(20 * k, 20 * (k + 1))
        for name in ("theta_rad", "delta_e_rad", "reward", "valid"):
            np.testing.assert_array_equal(getattr(stacked, name)[block], getattr(alone, name))
    # without them the second block flies other turbulence and noise
    other = rollout(StackedControllers(gains), "turbulence_noise", repeats=2)
    assert not np.array_equal(other.theta_rad[20:], stacked.theta_rad[20:])
