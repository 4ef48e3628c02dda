"""Nothing silent, nothing cryptic: bad input to the env, the evaluation, the flight policy,
parameter files and model zips stops where it enters with a message naming the parameter
(or, where the input is valid, gets the right behaviour)."""

from __future__ import annotations

import json
import math
import warnings
import zipfile

import numpy as np
import pytest

import envs
from envs.aircraft import ELEVATOR_LIMIT_RAD
from envs.evaluation import EvaluationSet, NoControl, evaluation_score, rollout
from envs.flight_policy import HeldFilteredPolicy
from experiments.params import load_param_file, save_params
from sb3_tabq import TabularQ


# ------------------------------------------------------------------ task and env
def test_a_trim_error_beyond_the_elevator_travel_is_refused():
    """trim_error_deg=60 started the elevator at up to ~1 rad, four times its travel."""
    with pytest.raises(ValueError, match=r"trim_error_deg=60 .*0\.25 rad travel"):
        envs.ChakaPitchVecEnv(2, seed=0, trim_error_deg=60.0)
    env = envs.ChakaPitchVecEnv(64, seed=0, trim_error_deg=5.0)  # within travel: flies
    env.reset()
    assert np.all(np.abs(env.task.delta_e_rad) <= ELEVATOR_LIMIT_RAD)


def test_the_largest_allowed_trim_error_is_the_one_the_message_gives():
    trim = abs(envs.ChakaPitchVecEnv(1, seed=0).task.trim_delta_e_rad)
    allowed_deg = math.degrees(ELEVATOR_LIMIT_RAD - trim)
    envs.ChakaPitchVecEnv(1, seed=0, trim_error_deg=allowed_deg * 0.999)
    with pytest.raises(ValueError, match=f"<= {allowed_deg:.2f} deg"):
        envs.ChakaPitchVecEnv(1, seed=0, trim_error_deg=allowed_deg * 1.001)


def test_a_servo_rate_too_small_to_compute_with_is_refused():
    """5e-324 deg/s passed the > 0 check and then divided by zero (0 rad/s)."""
    with pytest.raises(ValueError, match="servo_rate_limit_dps"):
        envs.make_task_config(servo_rate_limit_dps=5e-324)
    envs.make_task_config(servo_rate_limit_dps=1e-3)  # slow, but a number


@pytest.mark.parametrize("theta0", [[1, 2], "1", True])
def test_theta0_reset_option_must_be_one_number(theta0):
    env = envs.ChakaPitchEnv()
    with pytest.raises(ValueError, match="theta0_deg must be one number"):
        env.reset(options={"theta0_deg": theta0})
    vec = envs.ChakaPitchVecEnv(2, seed=0)
    with pytest.raises(ValueError, match="theta0_deg must be one number"):
        vec.set_options({"theta0_deg": theta0})


@pytest.mark.parametrize("how", ["terminated", "truncated"])
def test_step_after_the_episode_ended_warns_once_like_gymnasium(how):
    kwargs = {"episode_seconds": 0.05} if how == "truncated" else {}
    env = envs.ChakaPitchEnv(**kwargs)
    # nose up from just below the 60 deg envelope: it leaves it within a few steps
    env.reset(seed=0, options={"theta0_deg": 59.5 if how == "terminated" else 1.0})
    action = np.array([-0.25 if how == "terminated" else 0.0], dtype=np.float32)
    for _ in range(2000):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    assert (terminated, truncated) == (how == "terminated", how == "truncated")
    with pytest.warns(UserWarning, match=f"already returned {how} = True.*reset"):
        env.step(action)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(action)  # once per episode, as gymnasium's CartPole
        env.reset(seed=0)
        env.step(action)  # a new episode: nothing to warn about


# ------------------------------------------------------------------ evaluation
def _set(theta0, seed=1):
    return EvaluationSet("custom", {"episode_seconds": 0.1}, theta0, seed)


@pytest.mark.parametrize(("theta0", "named"), [
    ((90.0,), "envelope"), ("1.0", "theta0_deg must be a sequence of numbers"),
    (("a",), "theta0_deg must be a sequence of numbers"), ((), "at least one"),
])
def test_a_custom_evaluation_set_is_checked_at_construction(theta0, named):
    """theta0 90 deg terminated every env without a word; a string gave numpy's error."""
    with pytest.raises(ValueError, match=named):
        _set(theta0)


def test_an_evaluation_set_seed_must_be_a_count():
    with pytest.raises(ValueError, match="seed"):
        _set((1.0,), seed=-3)


@pytest.mark.parametrize("repeats", [2.5, 0, "2", True])
def test_rollout_repeats_must_be_a_whole_count(repeats):
    with pytest.raises(ValueError, match="repeats"):
        rollout(NoControl(), _set((1.0,)), repeats=repeats)


class _Returns:
    def __init__(self, value):
        self.value = value

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return self.value(len(obs)), state


@pytest.mark.parametrize("output", [lambda n: None, lambda n: np.zeros((n + 1, 1)),
                                    lambda n: np.array(["x"] * n)])
def test_a_controller_returning_the_wrong_actions_is_named(output):
    with pytest.raises(ValueError, match=r"_Returns\.predict must return one action per"):
        rollout(_Returns(output), _set((1.0, 1.5)))


def test_a_controller_may_return_flat_actions():
    trajs = rollout(_Returns(lambda n: np.full(n, -0.02)), _set((1.0, 1.5)))
    np.testing.assert_allclose(trajs.delta_e_command_rad[:, 1:], -0.02)


@pytest.mark.parametrize("weight", [float("nan"), -1.0, float("inf"), "3"])
def test_evaluation_score_refuses_a_weight_that_is_no_weight(weight):
    """NaN made every score the divergence penalty; a negative weight rewarded effort."""
    trajs = rollout(NoControl(), _set((1.0,)))
    with pytest.raises(ValueError, match="effort_weight"):
        evaluation_score(trajs, weight)
    with pytest.raises(ValueError, match="terminated_penalty"):
        evaluation_score(trajs, 1.0, terminated_penalty=weight)


# ------------------------------------------------------------------ flight policy
def test_held_filtered_policy_takes_numpy_scalars():
    policy = HeldFilteredPolicy(NoControl(action_mode="trim_offset"),
                                lowpass_tau_s=np.float32(0.05), dt_s=np.float64(0.01),
                                initial_action=np.float32(0.0))
    assert policy.lowpass_tau_s == pytest.approx(0.05)


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"initial_action": "0"}, "initial_action"), ({"initial_action": float("nan")},
                                                  "initial_action"),
    ({"lowpass_tau_s": "0.05"}, "lowpass_tau_s"), ({"dt_s": True}, "dt_s"),
])
def test_held_filtered_policy_refuses_non_numbers_by_name(kwargs, named):
    with pytest.raises(ValueError, match=named):
        HeldFilteredPolicy(NoControl(), **kwargs)


def test_held_filtered_policy_names_a_predictor_with_the_wrong_shape():
    policy = HeldFilteredPolicy(_Returns(lambda n: np.zeros((n, 2))))
    with pytest.raises(ValueError, match=r"_Returns\.predict must return one action per"):
        policy.predict(np.zeros((3, 2)))


# ------------------------------------------------------------------ files
def _params(tmp_path, **changes):
    path = save_params(tmp_path / "p.json", {"reward": "paper"}, {"gamma": 0.9},
                       training={"total_timesteps": 1000, "n_envs": 4})
    doc = json.loads(path.read_text())
    for key, value in changes.items():
        section, _, field = key.partition("__")
        if field:
            doc[section][field] = value
        else:
            doc[section] = value
    path.write_text(json.dumps(doc))
    return path


def test_a_parameter_file_that_is_not_json_names_the_file(tmp_path):
    path = tmp_path / "p.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match=r"p\.json: not a tuning parameter file: not JSON"):
        load_param_file(path)


def test_a_misspelt_top_level_entry_is_refused(tmp_path):
    """"fligth" used to drop the flight settings without a word."""
    with pytest.raises(ValueError, match=r"unknown top-level entries \['fligth'\]"):
        load_param_file(_params(tmp_path, fligth={"lowpass_tau_s": 0.05}))


@pytest.mark.parametrize("value", [-5, 0, 2.5, "1000"])
def test_training_counts_must_be_counts(tmp_path, value):
    """A negative total_timesteps became one episode."""
    with pytest.raises(ValueError, match="training.total_timesteps"):
        load_param_file(_params(tmp_path, training__total_timesteps=value))


@pytest.mark.parametrize("schedule", [{"schedule": "linear", "start": 0.1},
                                      {"schedule": "linear", "start": 0.1, "end": "x"},
                                      {"schedule": "linear", "start": 0.1, "end": 0.0,
                                       "stop": 1},
                                      {"schedule": "constant"}])
def test_a_schedule_missing_or_misspelling_a_field_is_named(tmp_path, schedule):
    """A linear schedule without "end" gave KeyError: 'end'."""
    with pytest.raises(ValueError, match=r"p\.json: tabularq_kwargs\.learning_rate: a"):
        load_param_file(_params(tmp_path, tabularq_kwargs__learning_rate=schedule))


def test_a_zip_whose_data_is_not_json_names_the_file(tmp_path):
    path = tmp_path / "broken.zip"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("data", "{this is not json")
    with pytest.raises(ValueError, match=r"broken\.zip: its 'data' member is not JSON"):
        TabularQ.load(path)
