"""The studies' one periodic-evaluation callback, through SB3's own ``learn``: the schedule
(every N env steps and once at the end), the probe's time kept apart from the training's,
and a resumed run going on with its curve."""

from __future__ import annotations

import time

import pytest
from stable_baselines3.common.env_util import make_vec_env

from benchmarks.periodic_evaluation import PeriodicEvaluation
from sb3_tabq import TabularQ

PROBE_SLEEP_S = 0.05


class CountingProbe:
    """Records the step of each point and sleeps, so that its time shows."""

    def __init__(self) -> None:
        self.starts = 0

    def start(self, callback: PeriodicEvaluation) -> None:
        self.starts += 1

    def point(self, callback: PeriodicEvaluation) -> dict:
        point = {"env_steps": int(callback.num_timesteps),
                 "training_wall_time_s": callback.training_wall_time_s()}
        time.sleep(PROBE_SLEEP_S)  # flying the sets, after the point's time is read
        return point


def _model() -> TabularQ:
    # 4 envs: num_timesteps moves in fours
    env = make_vec_env("FrozenLake-v1", n_envs=4, seed=0, env_kwargs={"is_slippery": False})
    return TabularQ(env=env, seed=0)


def test_points_every_n_steps_and_at_the_end_with_their_time_apart():
    probe = CountingProbe()
    callback = PeriodicEvaluation(probe, every_steps=40)
    t0 = time.perf_counter()
    _model().learn(100, callback=callback)
    total_s = time.perf_counter() - t0
    # 40, 80 on the schedule, then 100 at the end of training
    assert [p["env_steps"] for p in callback.history] == [40, 80, 100]
    assert probe.starts == 1
    assert callback.eval_wall_time_s >= 3 * PROBE_SLEEP_S
    # the training time leaves the probe's out: it and the probe's add up to the run
    training_s = callback.training_wall_time_s()
    assert training_s + callback.eval_wall_time_s <= total_s
    assert training_s < total_s - 3 * PROBE_SLEEP_S
    # each point's training time excludes the sleeps before it
    times = [p["training_wall_time_s"] for p in callback.history]
    assert times == sorted(times) and times[-1] < training_s


def test_no_extra_point_when_the_end_is_on_the_schedule():
    callback = PeriodicEvaluation(CountingProbe(), every_steps=40)
    _model().learn(80, callback=callback)
    assert [p["env_steps"] for p in callback.history] == [40, 80]


def test_a_resumed_run_goes_on_with_its_curve_and_wall_times():
    first = PeriodicEvaluation(CountingProbe(), every_steps=40)
    model = _model()
    model.learn(80, callback=first)
    second = PeriodicEvaluation(CountingProbe(), every_steps=40)
    second.resume(first.history, training_wall_time_s=100.0, eval_wall_time_s=7.0)
    model.learn(80, callback=second, reset_num_timesteps=False)
    assert [p["env_steps"] for p in second.history] == [40, 80, 120, 160]
    assert second.eval_wall_time_s >= 7.0 + 2 * PROBE_SLEEP_S
    assert second.history[2]["training_wall_time_s"] > 100.0


def test_a_bad_interval_is_refused_at_construction():
    with pytest.raises(ValueError, match="every_steps must be >= 1, got 0"):
        PeriodicEvaluation(CountingProbe(), every_steps=0)
