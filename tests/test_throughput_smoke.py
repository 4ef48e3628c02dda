"""Plumbing of benchmarks/throughput/throughput.py with tiny budgets (no timing is asserted)."""

from __future__ import annotations

import json
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import envs
from benchmarks.throughput import throughput
from benchmarks.throughput.throughput_profile import ENV_KERNEL, categorize, charge_to_owners
from benchmarks.throughput.throughput_report import _rate
from experiments.presets import PAPER_ELEVATOR_LEVELS_RAD, get_preset
from sb3_tabq import TabularQ

BUDGETS = replace(throughput.TINY, learn=(("paper", 1, 300), ("default", 8, 8 * 20),
                                          ("paper", 4096, 4096 * 3)),
                  env_only=(("default", 8, 5), ("paper", 4096, 3)), rk4=((1, 50), (8, 20),
                                                                         (4096, 3)),
                  dqn=140, sac=104, memory_envs=16, memory_steps=16 * 30,
                  profile=(("default", 8, 8 * 10),))


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("throughput")
    res = throughput.run_benchmark(BUDGETS, out / "throughput.json", out / "readme.md")
    return res, out


def test_every_run_is_recorded_with_its_budget_callback_and_load(result):
    res, _ = result
    assert set(res["runs"]) == {"learn_paper_1", "learn_default_8", "learn_paper_4096",
                                "env_default_8", "env_paper_4096", "rk4_1", "rk4_8",
                                "rk4_4096", "dqn", "sac"}
    for run in res["runs"].values():
        assert run["timesteps"] > 0 and len(run["runs"]) == BUDGETS.repeats
        for r in run["runs"]:
            assert r["timesteps"] >= run["timesteps"]
            if run["kind"] in ("learn", "baseline"):
                # learn() ran at least its budget, in whole vectorised steps, calling the
                # callback once per vectorised step
                assert r["callback_calls"] * run["n_envs"] == r["timesteps"]
            assert r["steps_per_s"] == pytest.approx(r["timesteps"] / r["seconds"], rel=1e-3)
            assert len(r["loadavg_before"]) == len(r["loadavg_after"]) == 3
        assert run["steps_per_s"] == max(r["steps_per_s"] for r in run["runs"])


def test_timed_learn_logs_through_the_csv_logger():
    # 5-step episodes: 16 envs finish 16 episodes every 5 steps, past log_interval=4 each time
    env = envs.ChakaPitchVecEnv(16, seed=0, episode_seconds=0.05)
    model = TabularQ(env=env, seed=0, **get_preset("paper_mdp"))
    run = throughput.timed_learn(model, 16 * 20, throughput.StepCounter())
    assert run["log_dumps"] == 4 and run["callback_calls"] == 20


def test_ratios_and_claims_follow_the_figures(result):
    res, _ = result
    runs, ratios = res["runs"], res["ratios"]
    assert ratios["learn_paper_4096_over_dqn"] == pytest.approx(
        runs["learn_paper_4096"]["steps_per_s"] / runs["dqn"]["steps_per_s"], rel=1e-2)
    for key in ("learn_default_8", "env_default_8", "learn_paper_4096", "env_paper_4096"):
        n = runs[key]["n_envs"]  # over the RK4-only kernel at the same N
        assert ratios[f"{key}_over_rk4"] == pytest.approx(
            runs[key]["steps_per_s"] / runs[f"rk4_{n}"]["steps_per_s"], rel=1e-3)
    claims = {c["claim"]: c for c in res["claims"]}
    assert len(claims) == 6
    big = claims["learn() on the paper's task at 4096 envs / RK4-only ceiling"]
    assert big["value"] == ratios["learn_paper_4096_over_rk4"]
    assert big["pass"] == (big["value"] >= 0.6)
    assert claims["learn() on the default formulation at 200 envs / RK4-only ceiling"][
        "value"] is None  # not measured in this run: no verdict
    minutes = claims["Paper's 10M steps with 1 env"]["value"]
    assert minutes == pytest.approx(1e7 / runs["learn_paper_1"]["steps_per_s"] / 60, rel=1e-3)


def test_memory_run_samples_rss_over_the_run(result):
    mem = result[0]["memory"]
    assert mem["timesteps"] == BUDGETS.memory_steps
    steps = [t for t, _ in mem["rss_samples"]]
    assert steps[0] == 0 and steps[-1] == BUDGETS.memory_steps and steps == sorted(steps)
    assert mem["rss_growth_mib"] == pytest.approx(mem["rss_mib_end"] - mem["rss_mib_after_mark"])
    assert mem["peak_rss_mib"] >= max(r for _, r in mem["rss_samples"]) - 1.0


def test_profile_groups_all_time(result):
    (prof,) = result[0]["profiles"]
    cats = {c["category"] for c in prof["categories"]}
    assert {ENV_KERNEL, "TD errors and update, compiled",
            "discretisation, compiled (obs -> cell)"} <= cats
    assert sum(c["fraction"] for c in prof["categories"]) == pytest.approx(1.0, abs=1e-3)


def test_json_plot_and_markdown_are_written_from_the_json(result):
    res, out = result
    on_disk = json.loads((out / "throughput.json").read_text())
    assert on_disk["runs"].keys() == res["runs"].keys()
    assert (out / "throughput.png").stat().st_size > 0
    md = (out / "readme.md").read_text()
    assert md == throughput.throughput_markdown(out / "throughput.json")
    for run in res["runs"].values():  # every figure in the tables comes from the JSON
        assert f"| {_rate(run['steps_per_s'])} |" in md
    # edit the JSON: the markdown follows
    on_disk["runs"]["dqn"]["steps_per_s"] = 1234.0
    (out / "edited.json").write_text(json.dumps(on_disk))
    assert "| 1,234 |" in throughput.throughput_markdown(out / "edited.json")


def test_discrete_elevator_maps_index_to_level():
    env = throughput.DiscreteElevator(gym.make("ChakaPitch-v0"))
    assert env.action_space.n == 21
    assert env.action(0)[0] == np.float32(-0.25) and env.action(20)[0] == np.float32(0.25)
    assert env.action(10)[0] == pytest.approx(PAPER_ELEVATOR_LEVELS_RAD[10])


def test_profile_charges_c_helpers_to_their_callers():
    owner = ("/x/sb3_tabq/td_update.py", 1, "batched_update")
    helper = ("~", 0, "<method 'bincount'>")
    numpy_py = ("/v/site-packages/numpy/_core/numeric.py", 1, "flatnonzero")
    stats = {
        owner: (1, 1, 0.1, 1.0, {}),
        numpy_py: (1, 1, 0.2, 0.5, {owner: (1, 1, 0.2, 0.5)}),
        helper: (2, 2, 0.6, 0.6, {owner: (1, 1, 0.4, 0.4), numpy_py: (1, 1, 0.2, 0.2)}),
    }
    assert categorize(helper) is None and categorize(owner) == "TD errors and update, compiled"
    assert charge_to_owners(stats)[owner] == pytest.approx(0.9)
