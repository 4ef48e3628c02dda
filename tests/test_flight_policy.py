"""HeldFilteredPolicy: decisions held for hold_steps, first-order low-pass, episode restarts."""

import math

import numpy as np
import pytest

from envs.flight_policy import HeldFilteredPolicy


class Counter:
    """Returns the call number of each predict (per call, the same for every env)."""

    def __init__(self):
        self.calls = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        return np.full((obs.shape[0], 1), float(self.calls)), state


class Constant:
    def __init__(self, value):
        self.value = value

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.full((obs.shape[0], 1), self.value), state


def test_decisions_are_held_for_hold_steps():
    inner = Counter()
    pol = HeldFilteredPolicy(inner, hold_steps=10)
    obs = np.zeros((2, 2))
    out = [pol.predict(obs, episode_start=np.array([k == 0] * 2))[0][0, 0] for k in range(25)]
    assert out == [1.0] * 10 + [2.0] * 10 + [3.0] * 5
    assert inner.calls == 3  # the table is asked only when it decides


def test_lowpass_step_response_reaches_63_percent_at_tau():
    pol = HeldFilteredPolicy(Constant(0.02), lowpass_tau_s=0.1, dt_s=0.01)
    obs = np.zeros((1, 2))
    out = [pol.predict(obs)[0][0, 0] for _ in range(20)]
    assert out[9] == pytest.approx(0.02 * (1 - math.exp(-1.0)), rel=1e-12)
    assert out[19] == pytest.approx(0.02 * (1 - math.exp(-2.0)), rel=1e-12)


def test_episode_start_restarts_only_the_marked_envs():
    inner = Counter()
    pol = HeldFilteredPolicy(inner, hold_steps=4, lowpass_tau_s=0.05, initial_action=-0.5)
    obs = np.zeros((2, 1))
    first = pol.predict(obs, episode_start=np.array([True, True]))[0]
    gain = 1 - math.exp(-0.01 / 0.05)
    np.testing.assert_allclose(first[:, 0], -0.5 + (1.0 + 0.5) * gain)
    pol.predict(obs, episode_start=np.array([False, False]))
    out = pol.predict(obs, episode_start=np.array([False, True]))[0]
    # env 1 restarted: new decision (call 2) from the initial state; env 0 still holds 1.0
    assert out[1, 0] == pytest.approx(-0.5 + (2.0 + 0.5) * gain)
    assert out[0, 0] > first[0, 0] and out[0, 0] < 1.0


@pytest.mark.parametrize("kwargs", [{"hold_steps": 0}, {"hold_steps": 2.5},
                                    {"lowpass_tau_s": -0.1}, {"lowpass_tau_s": float("nan")},
                                    {"dt_s": 0.0}, {"initial_action": float("inf")}])
def test_bad_settings_raise(kwargs):
    with pytest.raises(ValueError):
        HeldFilteredPolicy(Constant(0.0), **kwargs)


def test_bad_shapes_raise():
    pol = HeldFilteredPolicy(Constant(0.0))
    with pytest.raises(ValueError, match="shape"):
        pol.predict(np.zeros(3))
    with pytest.raises(ValueError, match="episode_start"):
        pol.predict(np.zeros((2, 1)), episode_start=np.array([True]))
