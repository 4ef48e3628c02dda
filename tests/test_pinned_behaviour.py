"""Behaviour that one-line bugs changed without any test noticing, pinned by hand-derived
values: the trim in every elevator channel at reset, the per-env hold of the flight
policy, the off-design sets and the reward presets as documented, random step references
over a partial last hold, uniform greedy tie-breaking on both batched paths, and the
tuning's stale rule, duplicates, NaN parts, option boundary and Pareto choice."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
import types

import gymnasium as gym
import numpy as np
import optuna
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from envs.aircraft import REFERENCE_AIRSPEED_MPS
from envs.evaluation import EVALUATION_SETS, OFF_DESIGN_SETS, NoControl, rollout
from envs.flight_policy import HeldFilteredPolicy
from envs.references import RandomStepsReference
from envs.reward import REWARD_PRESETS
from envs.task import PitchTrackingTask, make_task_config
from envs.trim import default_altitude_m, trim
from sb3_tabq import TabularQ
from tuning import objective as objective_module
from tuning import optimize
from tuning import study as study_lib

DEG = math.pi / 180.0


# ------------------------------------------------------------------ trim at reset
@pytest.mark.parametrize("n_envs", [1, 6])  # the float path (N = 1) and the batched one
@pytest.mark.parametrize("case", ["design", "trim_error"])
def test_every_elevator_channel_starts_at_the_given_trim(n_envs, case):
    """The surface, the last command (what the first step's rate and trim-offset action
    start from) and the previous-action observation all start at the trim the controller is
    given: the design point's off design, the reference trim plus the episode's error with
    ``trim_error_deg``; never the flown trim."""
    flown = {"altitude_m": 3000.0} if case == "design" else {}
    extra = {"trim_reference": "design"} if case == "design" else {"trim_error_deg": 2.0}
    cfg = make_task_config(observe_previous_action=True, action_mode="trim_offset",
                           **flown, **extra)
    task = PitchTrackingTask(n_envs, cfg, seed=3)
    obs = task.reset()
    flown_trim = trim("cruise", REFERENCE_AIRSPEED_MPS, flown.get("altitude_m")).delta_e_rad
    design_trim = trim("cruise", REFERENCE_AIRSPEED_MPS, None).delta_e_rad
    given = task.given_trim_rad.copy()
    if case == "design":
        np.testing.assert_allclose(given, design_trim, rtol=0, atol=1e-15)
        assert abs(design_trim - flown_trim) > 1e-3  # the channels can tell them apart
    else:
        errors = given - flown_trim
        assert np.all(np.abs(errors) <= 2.0 * DEG) and np.all(np.abs(errors) > 1e-6)
        if n_envs > 1:
            assert len(set(errors.tolist())) == n_envs  # drawn per env
    np.testing.assert_array_equal(task.delta_e_rad, given)
    np.testing.assert_array_equal(task.delta_e_command_rad, given)
    np.testing.assert_allclose(obs[:, -1], given, rtol=0, atol=1e-7)  # previous action
    # a zero trim offset holds the given trim: no elevator jump on the first step
    _, _, _, _, info = task.step(np.zeros((n_envs, 1)))
    np.testing.assert_allclose(info["delta_e_command_rad"], given, rtol=0, atol=1e-15)


# ------------------------------------------------------------------ flight policy
class _Counting:
    """Call ``c`` returns ``100 c + i`` for env ``i``."""

    def __init__(self):
        self.calls = 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        out = 100.0 * self.calls + np.arange(len(obs), dtype=float)[:, None]
        self.calls += 1
        return out, state


STARTS = [[1, 1], [0, 0], [0, 1], [0, 0], [1, 0], [0, 0], [0, 0], [0, 0]]


def test_each_env_holds_its_own_decision_from_its_own_episode_start():
    """hold_steps=3, env 1 restarting at step 2, env 0 at step 4 (hand-traced)."""
    policy = HeldFilteredPolicy(_Counting(), hold_steps=3)
    out = [policy.predict(np.zeros((2, 1)), episode_start=np.array(s, bool))[0][:, 0].tolist()
           for s in STARTS]
    assert out == [[0, 1], [0, 1], [0, 101], [200, 101], [300, 101], [300, 401], [300, 401],
                   [500, 401]]


def test_each_env_filter_restarts_at_the_initial_action():
    tau, dt, y0 = 0.02, 0.01, -0.5
    gain = 1.0 - math.exp(-dt / tau)
    policy = HeldFilteredPolicy(_Counting(), hold_steps=3, lowpass_tau_s=tau, dt_s=dt,
                                initial_action=y0)
    out = np.array([policy.predict(np.zeros((2, 1)), episode_start=np.array(s, bool))[0][:, 0]
                    for s in STARTS])
    held = np.array([[0, 1], [0, 1], [0, 101], [200, 101], [300, 101], [300, 401],
                     [300, 401], [500, 401]], dtype=float)
    for i in range(2):  # each env: y = y0 at its start, then y += (held - y) * gain
        y = None
        for k, s in enumerate(STARTS):
            y = y0 if s[i] or y is None else y
            y += (held[k, i] - y) * gain
            assert out[k, i] == pytest.approx(y, rel=1e-12), (k, i)


# ------------------------------------------------------------------ sets and presets
def test_off_design_sets_are_the_documented_conditions():
    design_altitude = default_altitude_m("cruise", REFERENCE_AIRSPEED_MPS)
    conditions = {"offdesign_altitude_3km": (3000.0, REFERENCE_AIRSPEED_MPS),
                  "offdesign_altitude_6km": (6000.0, REFERENCE_AIRSPEED_MPS),
                  "offdesign_airspeed_145": (design_altitude, 145.0),
                  "offdesign_airspeed_175": (design_altitude, 175.0)}
    assert set(OFF_DESIGN_SETS) == set(conditions)
    for name, (altitude, airspeed) in conditions.items():
        kw = EVALUATION_SETS[name].task_kwargs
        assert kw["episode_seconds"] == 10.0 and kw["trim_reference"] == "design"
        assert kw["altitude_m"] == pytest.approx(altitude) and kw.get(
            "airspeed_mps", REFERENCE_AIRSPEED_MPS) == airspeed
    trajs = rollout(NoControl(), "offdesign_altitude_3km")
    assert trajs.time_s.shape[1] == 1001  # 10 s at 0.01 s, and the reset sample
    assert np.nanmax(trajs.time_s) == pytest.approx(10.0)


PAPER = {"rate_limit_rad": 0.1, "rate_penalty": -10000.0, "rate_mode": "magnitude",
         "err_thresholds_deg": (0.05, 0.02), "err_bonuses": (300.0, 300.0),
         "q_thresholds_degps": (0.04, 0.02, 0.005), "q_bonuses": (400.0, 600.0, 800.0),
         "bonus_scale": 1.0, "err_weight": 100.0, "q_weight": 40.0,
         "delta_e_change_weight": 0.0, "elevator_offset_weight": 0.0,
         "error_integral_weight": 0.0, "quadratic_always": False, "alive_bonus": 0.0}
TRACKING = {**PAPER, "rate_penalty": -5.0, "rate_mode": "absolute",
            "err_bonuses": (0.25, 0.25), "q_thresholds_degps": (), "q_bonuses": (),
            "err_weight": 180.0 / math.pi,  # cost 1 at 1 deg
            "q_weight": 180.0 / (5.0 * math.pi),  # cost 1 at 5 deg/s
            "delta_e_change_weight": 10.0,  # cost 1 at a 0.1 rad jump
            "quadratic_always": True, "alive_bonus": 1.0}
PRESETS = {"paper": PAPER, "paper_absolute_rate": {**PAPER, "rate_mode": "absolute"},
           "tracking": TRACKING,
           "tracking_tight": {**TRACKING, "err_weight": 180.0 / (0.2 * math.pi),
                              "q_weight": 180.0 / math.pi, "delta_e_change_weight": 0.0}}


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_weight_of_each_reward_preset_is_the_documented_one(name):
    import dataclasses

    assert set(REWARD_PRESETS) == set(PRESETS)
    got = dataclasses.asdict(REWARD_PRESETS[name])
    assert set(got) == set(PRESETS[name])
    for key, want in PRESETS[name].items():
        if isinstance(want, (str, bool)):
            assert got[key] == want, key
        else:
            assert got[key] == pytest.approx(want, rel=1e-12), key


# ------------------------------------------------------------------ references
def test_random_steps_over_a_partial_last_hold():
    """5 s in holds of 2 s: three levels, the third for the last second only."""
    ref = RandomStepsReference(low_deg=-2.0, high_deg=2.0, hold_s=2.0, max_time_s=5.0)
    params = ref.sample(np.random.default_rng(0), 2)
    assert params.shape == (2, 3)
    assert len(set(params[0].tolist())) == 3
    t = np.array([0.0, 1.99, 2.0, 3.99, 4.0, 4.99, 5.0])
    want = [0, 0, 1, 1, 2, 2, 2]
    for i in range(2):
        np.testing.assert_array_equal(ref.value(t, np.repeat(params[i:i + 1], len(t), 0)),
                                      params[i, want])
    # through the task, at 0.01 s steps: theta_des changes exactly at 2 s and 4 s
    task = PitchTrackingTask(2, make_task_config(
        reference={"kind": "random_steps", "hold_s": 2.0, "max_time_s": 5.0},
        episode_seconds=5.0), seed=1)
    task.reset()
    seen = [task.theta_des_rad.copy()]
    for _ in range(task.config.episode_steps):
        task.step(np.full((2, 1), task.trim_delta_e_rad))
        seen.append(task.theta_des_rad.copy())
    seen = np.array(seen)
    changes = [k for k in range(1, len(seen)) if np.any(seen[k] != seen[k - 1])]
    assert changes == [200, 400]
    np.testing.assert_array_equal(seen[450], task.reference_params[:, 2])


# ------------------------------------------------------------------ greedy ties
class _Recorder(gym.Env):
    """One state (of ``n_states`` the space has), four actions, reward 0, never ends; each
    env records the actions it is sent."""

    observation_space = spaces.Discrete(1)
    action_space = spaces.Discrete(4)

    def __init__(self, n_states, log):
        self.observation_space = spaces.Discrete(n_states)
        self.log = log

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        self.log.append(int(action))
        return 0, 0.0, False, False, {}


@pytest.mark.parametrize("n_states", [1, 256], ids=["row-table path", "gather path"])
def test_greedy_ties_are_broken_uniformly_while_exploring(n_states):
    """Q = [0, 1, 0, 1]: with epsilon 0.5 each action is explored with 1/8, and the greedy
    half splits evenly between the tied 1 and 3: P = (1/8, 3/8, 1/8, 3/8). 64 envs: one
    cell is the per-row table path, 256 cells the per-env gather path."""
    log = []
    env = DummyVecEnv([lambda: _Recorder(n_states, log) for _ in range(64)])
    model = TabularQ(env=env, learning_rate=0.0, epsilon=0.5, seed=0)
    model.q_table[:] = [0.0, 1.0, 0.0, 1.0]
    model.learn(64 * 400)
    counts = np.bincount(log, minlength=4)
    n = counts.sum()
    p = np.array([1, 3, 1, 3]) / 8
    sigma = np.sqrt(n * p * (1 - p))
    assert np.all(np.abs(counts - n * p) < 5 * sigma), counts / n
    np.testing.assert_array_equal(model.q_table, np.tile([0.0, 1.0, 0.0, 1.0], (n_states, 1)))


# ------------------------------------------------------------------ tuning
def _dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_retried_trial_is_judged_by_its_own_heartbeat_not_its_originals():
    """The retry inherits the dead original's worker and old heartbeat; a live worker that
    starts it must not see it stale, before or after its own heartbeat starts."""
    study = optuna.create_study()
    original = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    original.set_user_attr("worker", {"host": socket.gethostname(), "pid": _dead_pid(),
                                      "start": None, "trial": original.number})
    original.set_user_attr("heartbeat_unix", time.time() - 1000.0)
    assert study_lib.fail_stale_trials(study, 60.0, study_lib.retry_callback(2)) == [0]
    retry = study.ask()
    assert retry.number == 1 and "failed_trial" in study.trials[1].system_attrs
    assert retry.user_attrs["worker"]["trial"] == 0  # inherited
    assert study_lib.fail_stale_trials(study, 60.0) == []
    with study_lib._Heartbeat(retry, 0.05):
        first = study.trials[1].user_attrs["heartbeat_unix"]
        time.sleep(0.3)
        attrs = study.trials[1].user_attrs
        assert attrs["worker"]["pid"] == os.getpid() and attrs["worker"]["trial"] == 1
        assert attrs["heartbeat_unix"] > first  # it beats
        assert study_lib.fail_stale_trials(study, 60.0) == []
    assert study.trials[1].state == optuna.trial.TrialState.RUNNING


def _fake_train(calls):
    def train(spec, config, report=None, tb=None, seed=None, cache=None):
        calls.append(seed)
        part = {"itae_deg_s2": 2.0 + len(calls), "control_effort_rad": 0.5,
                "terminated_fraction": 0.0, "score": 3.0}
        return None, {"parts": {"nominal": part}, "history": [(64, 0.0)],
                      "stopped": False}, None
    return train


def test_a_duplicate_parameter_set_in_a_two_objective_study_returns_both_values(monkeypatch):
    calls = []
    monkeypatch.setattr(objective_module, "train_and_score", _fake_train(calls))
    config = objective_module.ObjectiveConfig(
        total_timesteps=64, n_envs=64, n_evals=1, eval_sets=("nominal",), n_seeds=1,
        objectives=("itae", "effort"), base=optimize.base_spec("paper", "paper_mdp", {}),
        groups=("faa",))
    study = study_lib.open_study("two", None, config)
    point = study_lib.base_params(config.base, config.groups)
    study.enqueue_trial(point)
    study.enqueue_trial(point)
    study_lib.optimize(study, study_lib.make_objective(config, heartbeat_interval=None), 2)
    first, second = study.trials
    assert [first.state, second.state] == [optuna.trial.TrialState.COMPLETE] * 2
    assert len(calls) == 1  # trained once
    assert second.user_attrs["duplicate_of"] == 0
    assert second.values == first.values == pytest.approx([3.0, 0.5])


def test_objective_values_count_a_nan_part_as_ten_penalties():
    from envs.evaluation import TERMINATED_PENALTY

    parts = {"a": {"itae_deg_s2": float("nan"), "control_effort_rad": 0.2,
                   "terminated_fraction": 0.0, "score": float("nan")},
             "b": {"itae_deg_s2": 2.0, "control_effort_rad": 0.4,
                   "terminated_fraction": 0.5, "score": 4.0}}
    values = objective_module.objective_values(parts, ("itae", "effort", "score"))
    assert values == pytest.approx([10 * TERMINATED_PENALTY, 0.3, 10 * TERMINATED_PENALTY])
    finite = objective_module.objective_values({"b": parts["b"]}, ("itae",))
    assert finite == pytest.approx([2.0 + 0.5 * TERMINATED_PENALTY])


def test_a_grace_period_equal_to_the_heartbeat_interval_is_refused(tmp_path):
    """A trial whose heartbeat is just due would be stale at once."""
    def check(grace):
        optimize._check_options(optimize.build_parser().parse_args(
            ["--run-dir", str(tmp_path), "--heartbeat-interval", "5", "--grace-period", grace]))

    with pytest.raises(ValueError, match=r"--grace-period \(5 s\) must exceed "
                                         r"--heartbeat-interval \(5 s\)"):
        check("5")
    check("6")


@pytest.mark.parametrize("order", [("itae", "effort"), ("effort", "itae")])
def test_the_pareto_choice_is_the_smallest_itae_plus_weighted_effort(order):
    """Front (itae, effort): A (1, 10), B (2, 3), C (5, 1), D (7, 0.5); weight 2 gives
    21, 8, 7, 8: C. Smallest ITAE would be A, smallest effort D, ``2 itae + effort`` or the
    unweighted sum B, so each other rule picks another trial."""
    front = {"A": (1.0, 10.0), "B": (2.0, 3.0), "C": (5.0, 1.0), "D": (7.0, 0.5)}
    study = optuna.create_study(directions=["minimize", "minimize"])
    study.set_user_attr("tuning_config", {"objectives": list(order)})
    dist = {"x": optuna.distributions.FloatDistribution(0, 1)}
    for k, (itae, effort) in enumerate(front.values()):
        values = [itae, effort] if order[0] == "itae" else [effort, itae]
        study.add_trial(optuna.trial.create_trial(params={"x": k / 10}, distributions=dist,
                                                  values=values))
    assert len(study.best_trials) == 4
    config = types.SimpleNamespace(objectives=order, effort_weight=2.0)
    assert study_lib.pareto_choice(study, config).number == 2  # C
