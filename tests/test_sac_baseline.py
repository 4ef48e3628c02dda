"""SAC baseline: scaling maps, task keywords from the registry, device, CLI checks, and a tiny
train-evaluate-save-load run flown by the shared evaluator."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from benchmarks.sac import sac_baseline
from benchmarks.sac.sac_backends import resolve_device
from benchmarks.sac.sac_baseline import (
    SACConfig,
    load_sac,
    load_sac_controller,
    make_training_env,
    parse_args,
    run,
)
from benchmarks.sac.sac_report import (
    sac_seeds_markdown,
    summarize,
    target_verdict,
    targets,
    verdict_line,
)
from benchmarks.sac.sac_scaling import (
    PitchScaling,
    ScaledVecEnv,
    make_scaled_env,
    observed_fields,
    scaling_for_task,
)
from envs import ChakaPitchEnv, ChakaPitchVecEnv
from envs.evaluation import EVALUATION_SETS, controller_interface, evaluate
from envs.flight_policy import HeldFilteredPolicy
from envs.task import make_task_config
from experiments.formulations import (
    DEFAULT_FORMULATION,
    FORMULATIONS,
    Formulation,
    get_formulation,
)


def test_action_map_endpoints_and_round_trip():
    s = PitchScaling()
    np.testing.assert_allclose(
        s.action_to_raw(np.array([-1.0, 0.0, 0.5, 1.0])), [-0.25, 0.0, 0.125, 0.25]
    )
    raw = np.random.default_rng(0).uniform(-0.25, 0.25, size=(100, 1))
    np.testing.assert_allclose(s.action_to_raw(s.action_to_model(raw)), raw, atol=1e-15)
    # model actions outside [-1, 1] saturate at the elevator limit
    np.testing.assert_allclose(s.action_to_raw(np.array([-3.0, 7.0])), [-0.25, 0.25])


def test_observation_scaling_and_bad_input():
    s = PitchScaling(obs_scales=(0.02, 0.05))
    np.testing.assert_allclose(s.scale_observation(np.array([[0.01, -0.1]])), [[0.5, -2.0]])
    with pytest.raises(ValueError, match="obs_scales"):
        PitchScaling(obs_scales=(0.0, 1.0))
    with pytest.raises(ValueError, match="entries"):
        s.scale_observation(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="fields"):
        PitchScaling(obs_scales=(0.02, 0.05), fields=("error",))


@pytest.mark.parametrize("kwargs", [
    {"observation": "mdp"},
    {"observation": "pomdp", "action_mode": "trim_offset", "action_limit_rad": 0.1},
    {"observation": "mdp", "observe_error_integral": True, "observe_previous_action": True},
])
def test_scaling_for_task_follows_the_task_spaces(kwargs):
    cfg = make_task_config(**kwargs)
    env = ChakaPitchVecEnv(1, seed=0, **kwargs)
    s = scaling_for_task(cfg)
    assert len(s.obs_scales) == env.observation_space.shape[0] == len(observed_fields(cfg))
    assert (s.action_low_rad, s.action_high_rad) == pytest.approx(
        (float(env.action_space.low[0]), float(env.action_space.high[0])))
    with pytest.raises(ValueError, match="observes"):
        scaling_for_task(cfg, obs_scales=(1.0,) * (len(s.obs_scales) + 1))


def test_gymnasium_wrapper_applies_the_same_maps():
    """RescaleAction + TransformObservation give what PitchScaling computes."""
    s = PitchScaling()
    env = make_scaled_env(s, reward_scale=1e-3)
    raw_env = ChakaPitchEnv()
    assert env.action_space.low[0] == -1.0 and env.action_space.high[0] == 1.0
    obs, _ = env.reset(seed=3)
    raw_obs, _ = raw_env.reset(seed=3)
    np.testing.assert_allclose(obs, raw_obs / np.array(s.obs_scales), rtol=1e-6)
    for a in (-0.3, 0.9, -1.0):
        model_a = np.array([a], dtype=np.float32)
        obs, reward, *_ = env.step(model_a)
        raw_obs, raw_reward, *_ = raw_env.step(s.action_to_raw(model_a).astype(np.float32))
        np.testing.assert_allclose(obs, raw_obs / np.array(s.obs_scales), rtol=1e-5)
        np.testing.assert_allclose(reward, raw_reward * 1e-3, rtol=1e-5)


def test_scaled_vec_env_matches_raw_env():
    s = PitchScaling()
    raw = ChakaPitchVecEnv(3, seed=7)
    wrapped = ScaledVecEnv(ChakaPitchVecEnv(3, seed=7), s, reward_scale=1e-3)
    np.testing.assert_allclose(wrapped.reset(), raw.reset() / np.array(s.obs_scales), rtol=1e-6)
    model_a = np.array([[-1.0], [0.0], [0.2]], dtype=np.float32)
    raw.step_async(s.action_to_raw(model_a))
    r_obs, r_rew, _, _ = raw.step_wait()
    wrapped.step_async(model_a)
    w_obs, w_rew, _, _ = wrapped.step_wait()
    np.testing.assert_allclose(w_obs, r_obs / np.array(s.obs_scales), rtol=1e-6)
    np.testing.assert_allclose(w_rew, r_rew * 1e-3, rtol=1e-6)


# --------------------------------------------------------------- the task from the registry
def test_default_trains_on_the_default_formulation():
    cfg = SACConfig()
    form = get_formulation(DEFAULT_FORMULATION)
    assert cfg.formulation == DEFAULT_FORMULATION
    assert cfg.task_kwargs() == {**form.task_kwargs, "action_limit_rad": 0.1}
    assert cfg.flight() == dict(form.flight)
    dt = make_task_config(**form.task_kwargs).dt_s
    assert cfg.gamma == pytest.approx(1.0 - dt / 2.0)  # the 2 s horizon at the decision step


def test_task_keywords_follow_the_registry(monkeypatch):
    """A formulation changed in the registry is what SAC trains on: nothing is copied."""
    task = {"observation": "mdp", "action_mode": "trim_offset", "reward": "tracking",
            "dt_s": 0.05, "theta0_range_deg": (-0.5, 0.5), "turbulence_sigma_mps": 2.0,
            "servo_time_constant_s": 0.1, "servo_rate_limit_dps": 20.0}
    monkeypatch.setitem(FORMULATIONS, "probe", Formulation(task, {}, 10, "probe",
                                                           flight={"hold_steps": 5}))
    cfg = SACConfig(formulation="probe")
    assert cfg.task_kwargs() == {**task, "action_limit_rad": 0.1}
    assert cfg.flight() == {"hold_steps": 5}
    assert SACConfig(formulation="probe", action_limit_rad=0.2).task_kwargs() == {
        **task, "action_limit_rad": 0.2}
    assert cfg.gamma == pytest.approx(1.0 - 0.05 / 2.0) and cfg.reward_scale == 1.0
    env = make_training_env(cfg, cfg.scaling(), seed=0, n_envs=2)
    raw = env.venv.venv  # ScaledVecEnv(VecMonitor(ChakaPitchVecEnv))
    assert raw.task.config == make_task_config(**task, action_limit_rad=0.1)
    assert env.action_space.low[0] == -1.0 and cfg.scaling().action_high_rad == 0.1
    # the paper's raw task: 100 Hz, absolute elevator in +-0.25 rad, the paper reward scaled
    paper = SACConfig(formulation="paper_mdp")
    assert paper.scaling().action_high_rad == 0.25
    assert paper.task_kwargs() == dict(get_formulation("paper_mdp").task_kwargs)
    assert paper.gamma == pytest.approx(0.995) and paper.reward_scale == 1e-3


def test_task_overrides_go_on_top_of_the_formulation():
    cfg = SACConfig(task_overrides={"observe_error_integral": True})
    form = get_formulation(DEFAULT_FORMULATION)
    assert cfg.task_kwargs() == {**form.task_kwargs, "observe_error_integral": True,
                                 "action_limit_rad": 0.1}
    # the policy sees the integral, and the evaluator flies it with the same interface
    assert cfg.scaling().fields == ("error", "q", "error_integral")
    env = make_training_env(cfg, cfg.scaling(), seed=0, n_envs=2)
    assert env.observation_space.shape == (3,)
    assert SACConfig(task_overrides={"dt_s": 0.05}).gamma == pytest.approx(1.0 - 0.05 / 2.0)
    with pytest.raises(ValueError, match="unknown task option.*foo"):
        SACConfig(task_overrides={"foo": 1})


def test_config_refuses_bad_values():
    with pytest.raises(ValueError, match="unknown formulation"):
        SACConfig(formulation="nope")
    with pytest.raises(ValueError, match="action_limit_rad"):
        SACConfig(action_limit_rad=2.0)
    with pytest.raises(ValueError, match="gamma"):
        SACConfig(gamma=1.0)
    with pytest.raises(ValueError, match="net_arch"):
        SACConfig(net_arch=(64, 0))
    with pytest.raises(ValueError, match="unknown evaluation set"):
        SACConfig(curve_sets=("nope",))


@pytest.mark.parametrize("argv, message", [
    (["--formulation", "nope"], "unknown formulation"),
    (["--timesteps", "0"], "timesteps"),
    (["--gamma", "1.5"], "gamma"),
    (["--device", "tpu"], "device"),
    (["--net-arch", "64", "-1"], "net_arch"),
    (["--action-limit", "3"], "action_limit_rad"),
    (["--minutes", "-1"], "--minutes"),
    (["--learning-starts", "-5"], "learning_starts"),
    (["--lr-schedule", "cosine"], "lr-schedule"),
    (["--task", "{oops"], "--task is not JSON"),
    (["--task", "[1]"], "--task must be a JSON object"),
    (["--task", '{"foo": 1}'], "unknown task option"),
])
def test_cli_refuses_bad_arguments_at_start_up(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_device_auto_picks_the_gpu_only_when_there_is_one(monkeypatch, capsys):
    import torch

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == "cpu" and resolve_device("cpu") == "cpu"
    with pytest.raises(ValueError, match="no CUDA device"):
        resolve_device("cuda")
    with pytest.raises(SystemExit):
        parse_args(["--backend", "sb3", "--device", "cuda"])
    assert "no CUDA device" in capsys.readouterr().err
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == "cuda" and resolve_device("cuda:1") == "cuda:1"


# --------------------------------------------------------------- a tiny run, end to end
def _small_sets():
    nominal = dataclasses.replace(EVALUATION_SETS["nominal"], theta0_deg=(0.0, 2.0),
                                  task_kwargs={**EVALUATION_SETS["nominal"].task_kwargs,
                                               "episode_seconds": 1.0})
    servo = dataclasses.replace(EVALUATION_SETS["servo"], theta0_deg=(1.5,),
                                task_kwargs={**EVALUATION_SETS["servo"].task_kwargs,
                                             "episode_seconds": 1.0})
    return nominal, servo


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sac")
    nominal, servo = _small_sets()
    cfg = SACConfig(timesteps=240, n_envs=2, learning_starts=100, batch_size=32,
                    eval_every_steps=120, curve_sets=(nominal,), backend="sb3", device="auto")
    out, model_file = tmp / "sac_flyable_seed0.json", tmp / "models" / "sac_flyable_seed0.zip"
    result = run(cfg, out, model_file, sets=(nominal, servo), tensorboard=False,
                 command="test")
    return cfg, out, model_file, result, (nominal, servo)


def test_tiny_run_records_steps_device_and_curve(tiny_run):
    cfg, out, _, result, _ = tiny_run
    assert json.loads(out.read_text())["training"]["env_steps"] == 240
    t = result["training"]
    assert t["gradient_steps"] == (240 - 100) // 2  # one gradient step per vectorised step
    assert t["device"] == resolve_device("auto") and t["torch_threads"] == 1
    assert 0 < t["wall_time_s"] < t["total_wall_time_s"]  # the curve's evaluations apart
    curve = t["learning_curve"]
    assert [p["env_steps"] for p in curve] == [120, 240]
    assert curve[0]["training_wall_time_s"] < curve[1]["training_wall_time_s"]
    assert set(curve[0]["nominal"]) == {"itae_deg_s2", "control_effort_rad", "rms_error_deg",
                                        "n_terminated"}
    assert result["task_kwargs"] == cfg.task_kwargs()
    assert result["config"]["gamma"] == pytest.approx(cfg.gamma)


def test_tiny_run_is_flown_by_the_shared_evaluator(tiny_run):
    """The saved model, loaded and flown by envs.evaluation.evaluate with the formulation's
    interface and flight settings, gives exactly the numbers of the result file."""
    cfg, _, model_file, result, sets = tiny_run
    got = load_sac(model_file)
    assert got is not None
    controller, overrides, record = got
    assert overrides == controller_interface(cfg.task_kwargs()) == \
        result["evaluation_task_overrides"]
    assert overrides["action_mode"] == "trim_offset" and overrides["action_limit_rad"] == 0.1
    flight = get_formulation(DEFAULT_FORMULATION).flight
    if flight:
        assert isinstance(controller, HeldFilteredPolicy)
        assert controller.lowpass_tau_s == flight.get("lowpass_tau_s", 0.0)
    assert record["formulation"] == DEFAULT_FORMULATION
    again = evaluate(controller, sets, overrides)
    assert list(again) == list(result["evaluation"]) == ["nominal", "servo"]
    for name in again:
        assert again[name]["per_ic"]["itae_deg_s2"] == pytest.approx(
            result["evaluation"][name]["per_ic"]["itae_deg_s2"], rel=1e-9)
    raw = load_sac_controller(model_file)
    action, _ = raw.predict(np.array([[0.01, 0.0], [-0.02, 0.03]]))
    assert action.shape == (2, 1) and np.all(np.abs(action) <= 0.1 + 1e-12)
    assert load_sac(model_file.with_name("absent.zip")) is None


def test_report_over_seeds_and_its_table(tiny_run, tmp_path):
    _, out, _, result, sets = tiny_run
    for seed in (0, 1):
        (tmp_path / f"sac_flyable_seed{seed}.json").write_text(out.read_text())
    pid = {name: {"itae_deg_s2": 1e9, "rms_error_deg": 1e9, "control_effort_rad": 1.0,
                  "n_terminated": 0} for name in result["evaluation"]}
    data = summarize("flyable", [0, 1], tmp_path, pid=pid)
    assert data["seeds"] == [0, 1] and data["sets"] == ["nominal", "servo"]
    exits = sum(r["n_terminated"] for r in result["evaluation"].values())
    assert data["seeds_meeting_all_targets"] == (2 if exits == 0 else 0)
    assert data["target_verdict"]["pass"] == (exits == 0)
    table = sac_seeds_markdown(data)
    assert table.count("| nominal |") == 1 and "| servo |" in table
    assert "240 env steps" in table
    assert verdict_line(data["target_verdict"]) in table
    with pytest.raises(FileNotFoundError, match="seed 7"):
        summarize("flyable", [7], tmp_path, pid=pid)


def test_targets_by_hand():
    pid = {"nominal": {"itae_deg_s2": 0.3, "rms_error_deg": 0.2},
           "turbulence_noise": {"itae_deg_s2": 4.4, "rms_error_deg": 0.45}}
    sac = {"nominal": {"itae_deg_s2": 0.3, "rms_error_deg": 0.1, "n_terminated": 0},
           "turbulence_noise": {"itae_deg_s2": 3.0, "rms_error_deg": 0.46, "n_terminated": 0},
           "tracking": {"itae_deg_s2": 50.0, "rms_error_deg": 0.5, "n_terminated": 1}}
    t = targets(sac, pid)
    assert t["nominal_itae_le_pid"]["pass"]  # equal is enough
    assert not t["turbulence_noise_rms_le_pid"]["pass"]
    assert not t["no_envelope_exit_any_set"]["pass"]
    assert t["no_envelope_exit_any_set"]["value"] == 1


def test_target_verdict_two_of_three_seeds_by_hand():
    def seed(itae_ok, rms_ok, exits):
        return {"nominal_itae_le_pid": {"pass": itae_ok},
                "turbulence_noise_rms_le_pid": {"pass": rms_ok},
                "no_envelope_exit_any_set": {"pass": exits == 0, "value": exits}}

    two = target_verdict({"0": seed(True, True, 0), "1": seed(False, True, 0),
                          "2": seed(True, True, 0)})
    assert two["pass"] and (two["seeds_meeting"], two["seeds_needed"]) == (2, 2)
    assert two["per_seed"] == {"0": True, "1": False, "2": True}
    assert two["seeds_leaving_envelope"] == []
    assert "**met**, 2 of 3 (seeds 0, 2)" in verdict_line(two)
    # an envelope exit fails the seed however good its ITAE and RMS error are
    one = target_verdict({"0": seed(True, True, 1), "1": seed(False, True, 0),
                          "2": seed(True, True, 0)})
    assert not one["pass"] and one["seeds_meeting"] == 1
    assert one["seeds_leaving_envelope"] == ["0"]
    assert "**missed**, 1 of 3 (seeds 2)" in verdict_line(one)
    assert "seed(s) 0" in verdict_line(one)
    assert target_verdict({"0": seed(True, True, 0)})["seeds_needed"] == 1
    assert not target_verdict({})["pass"]


def test_default_model_path_names_the_default_formulation():
    assert sac_baseline.DEFAULT_MODEL_PATH.name == f"sac_{DEFAULT_FORMULATION}_seed0.zip"
