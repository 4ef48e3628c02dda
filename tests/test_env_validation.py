"""The pitch env refuses configurations and options it cannot honour, at the call that sets them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import envs  # noqa: F401  (registers the ids)
from envs import task as task_module
from envs.task import PitchTrackingTask, make_task_config
from envs.vec_env import ChakaPitchVecEnv


@pytest.mark.parametrize("theta0_deg", [90.0, -60.0, 1e9, float("nan")])
def test_reset_option_theta0_outside_the_envelope_raises(theta0_deg):
    env = gym.make("ChakaPitch-v0")
    with pytest.raises(ValueError, match=r"theta0_deg .*\(-60, 60\) deg"):
        env.reset(seed=0, options={"theta0_deg": theta0_deg})


def test_reset_option_theta0_inside_the_envelope_is_kept():
    env = gym.make("ChakaPitch-v0")
    _, info = env.reset(seed=0, options={"theta0_deg": 59.0})
    assert info["theta_rad"] == pytest.approx(np.radians(59.0))


@pytest.mark.parametrize("theta0_deg", [90.0, 1e9])
def test_vec_set_options_theta0_outside_the_envelope_raises_at_once(theta0_deg):
    venv = ChakaPitchVecEnv(2, seed=0)
    with pytest.raises(ValueError, match=r"theta0_deg .*\(-60, 60\) deg"):
        venv.set_options({"theta0_deg": theta0_deg})


def test_vec_set_options_rejects_unknown_keys_like_the_single_env():
    venv = ChakaPitchVecEnv(2, seed=0)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) \['theta_0'\]"):
        venv.set_options({"theta_0": 1.0})
    with pytest.raises(ValueError, match="unknown reset option"):
        venv.set_options([{"theta0_deg": 1.0}, {"bogus": 2}])


@pytest.mark.parametrize("theta0_range_deg", [(0.0, 90.0), (-1e9, 0.0), (60.0, 61.0)])
def test_theta0_range_outside_the_envelope_raises(theta0_range_deg):
    with pytest.raises(ValueError, match=r"theta0_range_deg .*\(-60, 60\) deg"):
        gym.make("ChakaPitch-v0", theta0_range_deg=theta0_range_deg)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"altitude_m": -100.0}, r"altitude_m .*\(0, 20000\) m"),
        ({"altitude_m": 25_000.0}, r"altitude_m .*\(0, 20000\) m"),
        ({"altitude_m": float("nan")}, r"altitude_m .*\(0, 20000\) m"),
        ({"airspeed_mps": 10.0}, r"airspeed_mps .*\(40, 400\) m/s"),
        ({"airspeed_mps": 1000.0}, r"airspeed_mps .*\(40, 400\) m/s"),
        ({"airspeed_mps": float("inf")}, r"airspeed_mps .*\(40, 400\) m/s"),
    ],
)
def test_non_physical_trim_conditions_are_refused_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_task_config(**kwargs)
    with pytest.raises(ValueError, match=match):
        ChakaPitchVecEnv(2, **kwargs)


@pytest.mark.parametrize("name", ["observe_error_integral", "observe_previous_action"])
@pytest.mark.parametrize("value", ["no", 1, None])
def test_bool_fields_take_only_bools(name, value):
    with pytest.raises(ValueError, match=rf"{name} must be True or False"):
        gym.make("ChakaPitch-v0", **{name: value})


def test_bool_fields_accept_numpy_bools():
    env = gym.make("ChakaPitch-v0", observe_error_integral=np.bool_(True))
    assert env.observation_space.shape == (3,)


def test_a_batch_that_cannot_fit_in_memory_is_refused_up_front(monkeypatch):
    monkeypatch.setattr(task_module, "available_memory_bytes", lambda: 2 * 2**30)
    with pytest.raises(ValueError, match=r"10,000,000 envs need about \d+(\.\d)? GB .* 2\.1 GB"):
        ChakaPitchVecEnv(10**7)


def test_memory_estimate_is_within_a_factor_two_of_what_a_batch_uses():
    import tracemalloc

    n = 4000
    config = make_task_config(turbulence=True, sensor_noise=True)
    estimate = task_module.estimated_bytes(n, config)
    tracemalloc.start()
    task = PitchTrackingTask(n, config, seed=0)
    task.reset()
    for _ in range(3):
        task.step(np.zeros((n, 1)))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert 0.5 * peak < estimate < 2.0 * peak, (estimate, peak)
