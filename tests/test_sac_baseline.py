"""SAC baseline: the scaling maps and wrappers, and a tiny train-evaluate-save-load run."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from benchmarks.sac.sac_baseline import (
    SACConfig,
    load_sac_controller,
    run,
    sac_table_markdown,
)
from benchmarks.sac.sac_scaling import PitchScaling, ScaledVecEnv, make_scaled_env
from benchmarks.tables import render_blocks
from envs import ChakaPitchEnv, ChakaPitchVecEnv
from envs.evaluation import EVALUATION_SETS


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


def test_smoke_train_evaluate_save_load(tmp_path):
    """A few hundred SAC steps, the shared evaluation on 2 ICs, the JSON, load and table."""
    small = dataclasses.replace(EVALUATION_SETS["nominal"], theta0_deg=(0.0, 2.0))
    cfg = SACConfig(
        timesteps=400,
        n_envs=2,
        learning_starts=100,
        batch_size=32,
        eval_every_steps=200,
        checkpoint_every_steps=200,
        n_eval_episodes=2,
    )
    model_path = tmp_path / "sac.zip"
    out = tmp_path / "sac.json"
    run(cfg, out, model_path, sets=(small,), tensorboard=False, response_sets=(small,))
    data = json.loads(out.read_text())
    t = data["training"]
    assert t["env_steps"] == 400
    assert t["gradient_steps"] == (400 - 100) // 2  # one gradient step per vectorised step
    assert t["wall_time_s"] > 0 and t["env_steps_per_s"] > 0 and t["torch_threads"] == 1
    assert data["learning_curve_png"] == "sac_learning_curve.png"
    assert (tmp_path / "sac_learning_curve.png").stat().st_size > 1000
    assert data["response_pngs"] == ["sac_response_nominal.png"]
    assert set(data["reference_iae_deg_s"]["nominal"]) == {"no control (trim)", "tuned PID"}
    curve = t["learning_curve"]
    assert curve["timesteps"] == [200, 400] and len(curve["nominal_iae_deg_s"]) == 2
    nominal = data["evaluation"]["nominal"]
    assert nominal["n_envs"] == 2 and nominal["per_ic"]["theta0_deg"] == [0.0, 2.0]
    for key in ("iae_deg_s", "itae_deg_s2", "control_effort_rad", "episode_reward"):
        assert nominal["aggregate"][key]["n_finite"] + nominal["n_terminated"] >= 1
    assert data["scaling"]["obs_scales"] == [0.02, 0.05]

    controller = load_sac_controller(model_path)
    assert controller is not None
    obs = np.array([[0.01, 0.0], [-0.02, 0.03]])
    action, _ = controller.predict(obs)
    assert action.shape == (2, 1) and np.all(np.abs(action) <= 0.25)
    assert load_sac_controller(tmp_path / "absent.zip") is None

    table = sac_table_markdown(out)
    assert table.count("| nominal |") == 1 and "400 env steps" in table
    assert "IAE tuned PID" in table
    # the README block renders from the JSON through the one registry of README tables
    text, names = render_blocks("intro\n<!-- BEGIN sac -->\nold\n<!-- END sac -->\nend\n",
                                out.parent, warn=lambda _: None)
    assert names == ["sac"] and "old" not in text and table in text
    assert text.startswith("intro") and text.endswith("end\n")
