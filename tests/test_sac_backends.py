"""SAC's two backends (SB3's torch SAC, SBX's JAX SAC): one formulation, one code path, one
evaluator; checkpoints and resuming of long runs; the interleaved speed benchmark.

The SBX tests skip, with the reason, where the ``sbx`` package is not installed (it is the
optional extra ``[sbx]``, not part of ``make test``'s ``.[dev,postgres]``).
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

import envs.evaluation
from benchmarks.sac import sac_backends, sac_baseline, sac_speed
from benchmarks.sac.sac_backends import (
    algorithm_kwargs,
    check_backend_options,
    make_model,
    parameter_counts,
    resolve_backend,
    sbx_available,
)
from benchmarks.sac.sac_baseline import SACConfig, checkpoint_path, load_sac, parse_args, run
from benchmarks.sac.sac_checkpoint import config_mismatch, latest_checkpoint, save_checkpoint
from envs.evaluation import EVALUATION_SETS

needs_sbx = pytest.mark.skipif(not sbx_available(),
                               reason='sbx not installed (pip install -e ".[sbx]")')
BACKENDS = ["sb3", pytest.param("sbx", marks=needs_sbx)]


def _tiny_sets():
    nominal = dataclasses.replace(EVALUATION_SETS["nominal"], theta0_deg=(0.0, 2.0),
                                  task_kwargs={**EVALUATION_SETS["nominal"].task_kwargs,
                                               "episode_seconds": 1.0})
    noisy = dataclasses.replace(EVALUATION_SETS["turbulence_noise"], theta0_deg=(1.5,),
                                task_kwargs={**EVALUATION_SETS["turbulence_noise"].task_kwargs,
                                             "episode_seconds": 1.0})
    return nominal, noisy


def _tiny_config(backend: str, **changes) -> SACConfig:
    nominal, _ = _tiny_sets()
    kwargs = dict(timesteps=240, n_envs=2, learning_starts=100, batch_size=32,
                  buffer_size=10_000, eval_every_steps=120, curve_sets=(nominal,),
                  backend=backend, device="auto")
    return SACConfig(**{**kwargs, **changes})


# --------------------------------------------------------------- choosing a backend
def test_auto_is_sbx_exactly_where_it_is_installed(monkeypatch, capsys):
    assert resolve_backend("auto") == ("sbx" if sbx_available() else "sb3")
    assert SACConfig().backend == resolve_backend("auto")  # resolved, and so recorded
    monkeypatch.setattr(sac_backends, "sbx_available", lambda: False)
    assert resolve_backend("auto") == "sb3" and SACConfig().backend == "sb3"
    with pytest.raises(ValueError, match="sbx package is not installed"):
        SACConfig(backend="sbx")
    with pytest.raises(SystemExit) as exc:
        parse_args(["--backend", "sbx"])
    assert exc.value.code == 2 and "sbx package is not installed" in capsys.readouterr().err
    with pytest.raises(ValueError, match="backend must be one of"):
        SACConfig(backend="tf")
    with pytest.raises(ValueError, match="is an SBX model"):
        sac_backends.load_model("any.zip", "sbx")


def test_gsde_is_refused_for_sbx_at_construction():
    with pytest.raises(ValueError, match="does not implement gSDE"):
        check_backend_options("sbx", use_sde=True)
    check_backend_options("sb3", use_sde=True)
    if sbx_available():
        with pytest.raises(ValueError, match="gSDE"):
            SACConfig(backend="sbx", use_sde=True)


@needs_sbx
def test_same_hyper_parameters_and_same_networks_on_both():
    """One configuration gives both classes the same keywords (the torch device aside),
    they land where each reads them, and the networks have the same shapes."""
    cfgs = {b: SACConfig(backend=b, buffer_size=1000) for b in ("sb3", "sbx")}
    kw = {b: algorithm_kwargs(c, "cpu") for b, c in cfgs.items()}
    assert {k: v for k, v in kw["sb3"].items() if k != "learning_rate"} == \
        {k: v for k, v in kw["sbx"].items() if k != "learning_rate"}
    models = {b: make_model(c, sac_baseline.make_training_env(c, c.scaling(), 0, 1), "cpu")
              for b, c in cfgs.items()}
    for m in models.values():
        assert (m.gamma, m.tau, m.batch_size, m.learning_starts, m.gradient_steps) == (
            pytest.approx(cfgs["sb3"].gamma), 0.01, 256, 10_000, 1)
        assert m.lr_schedule(1.0) == pytest.approx(7.3e-4)
        assert m.lr_schedule(0.0) == pytest.approx(0.0)  # linear to 0 on both
    # [64, 64], 2 inputs, a mean and a log-std head; two critics on (obs, action)
    actor = 2 * 64 + 64 + 64 * 64 + 64 + 2 * (64 + 1)
    critic = 3 * 64 + 64 + 64 * 64 + 64 + 64 + 1
    for b, m in models.items():
        assert parameter_counts(m, b) == {"actor": actor, "critics": 2 * critic}
    assert type(models["sbx"]).__module__.startswith("sbx.")


@needs_sbx
def test_one_xla_cpu_thread_is_set_before_jax_starts_and_only_then():
    """In a fresh process the settings take effect (set before JAX's CPU backend starts);
    once the backend runs they are left alone, and the record says which happened."""
    import os
    import subprocess
    import sys

    code = ("import json, os; from benchmarks.sac.sac_backends import configure_jax_cpu; "
            "r = configure_jax_cpu(1); import jax; jax.numpy.ones(2).block_until_ready(); "
            "print(json.dumps(r))")
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=1"}
    fresh = json.loads(subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                      capture_output=True, text=True).stdout.splitlines()[-1])
    assert fresh["set_before_backend_start"] and not fresh["cpu_async_dispatch"]
    assert fresh["xla_flags"].split() == ["--xla_force_host_platform_device_count=1",
                                          "--xla_cpu_multi_thread_eigen=false"]
    import jax

    jax.numpy.ones(1).block_until_ready()  # this process's backend has started
    before = os.environ.get("XLA_FLAGS")
    late = sac_backends.configure_jax_cpu(1)
    assert not late["set_before_backend_start"] and os.environ.get("XLA_FLAGS") == before


# --------------------------------------------------------------- one code path, one evaluator
@pytest.fixture(scope="module")
def both_runs(tmp_path_factory):
    """A tiny run of each available backend, with the env factory and the evaluator spied."""
    mp = pytest.MonkeyPatch()
    calls: dict[str, dict[str, list]] = {}
    current: list[str] = []
    make_env, evaluate = sac_baseline.make_training_env, envs.evaluation.evaluate
    build = sac_baseline.make_model

    def spy_model(cfg, env, device, *args, **kwargs):
        model = build(cfg, env, device, *args, **kwargs)
        keywords = algorithm_kwargs(cfg, device)
        lr = keywords.pop("learning_rate")
        keywords.pop("device")  # SBX's is the torch side's, always the CPU
        calls[current[0]]["models"].append(
            (type(model).__module__.split(".")[0], keywords,
             [lr(progress) for progress in (1.0, 0.5, 0.0)]))
        return model

    def spy_env(cfg, scaling, seed, n_envs):
        calls[current[0]]["envs"].append((cfg.task_config(), scaling, seed, n_envs))
        return make_env(cfg, scaling, seed, n_envs)

    def spy_evaluate(controller, sets, overrides=None, *args, **kwargs):
        calls[current[0]]["evaluations"].append(
            (tuple(s if isinstance(s, str) else s.name for s in sets), dict(overrides or {})))
        return evaluate(controller, sets, overrides, *args, **kwargs)

    mp.setattr(sac_baseline, "make_training_env", spy_env)
    mp.setattr(sac_baseline, "make_model", spy_model)
    mp.setattr(envs.evaluation, "evaluate", spy_evaluate)
    out = {}
    tmp = tmp_path_factory.mktemp("backends")
    try:
        for backend in ("sb3", "sbx") if sbx_available() else ("sb3",):
            current[:] = [backend]
            calls[backend] = {"envs": [], "evaluations": [], "models": []}
            cfg = _tiny_config(backend)
            model_file = tmp / "models" / f"sac_{backend}.zip"
            result = run(cfg, tmp / f"sac_{backend}.json", model_file, sets=_tiny_sets(),
                         tensorboard=False, command="test")
            out[backend] = (cfg, model_file, result)
    finally:
        mp.undo()
    return out, calls


@needs_sbx
def test_both_backends_train_on_one_formulation_and_are_scored_by_one_evaluator(both_runs):
    runs, calls = both_runs
    # the same training envs (task configuration, scaling, seed, count) for both
    assert calls["sb3"]["envs"] == calls["sbx"]["envs"]
    assert len(calls["sb3"]["envs"]) == 1
    # one model each, built by the same function from the same keywords and schedule,
    # of each backend's own class
    (sb3_class, sb3_kw, sb3_lr), = calls["sb3"]["models"]
    (sbx_class, sbx_kw, sbx_lr), = calls["sbx"]["models"]
    assert (sb3_class, sbx_class) == ("stable_baselines3", "sbx")
    assert sb3_kw == sbx_kw and sb3_lr == pytest.approx(sbx_lr)
    assert sb3_lr == pytest.approx([7.3e-4, 3.65e-4, 0.0])
    # the same evaluator calls: the curve's sets at each point, then every set at the end
    assert calls["sb3"]["evaluations"] == calls["sbx"]["evaluations"]
    assert [names for names, _ in calls["sbx"]["evaluations"]] == [
        ("nominal",), ("nominal",), ("nominal", "turbulence_noise")]
    for backend, (_, _, result) in runs.items():
        assert result["backend"] == backend == result["training"]["backend"]
        assert result["task_kwargs"] == runs["sb3"][2]["task_kwargs"]
        assert result["evaluation_task_overrides"] == runs["sb3"][2]["evaluation_task_overrides"]
        t = result["training"]
        assert t["env_steps"] == 240 and t["gradient_steps"] == (240 - 100) // 2
        assert [p["env_steps"] for p in t["learning_curve"]] == [120, 240]
    assert runs["sbx"][2]["algorithm"].startswith("SAC (sbx ")
    assert runs["sbx"][2]["training"]["device"] == sac_backends.resolve_device("auto", "sbx")
    assert runs["sbx"][2]["training"]["jax"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_saved_model_of_each_backend_is_flown_to_the_same_numbers(both_runs, backend):
    """The saved model, loaded by ``load_sac`` (which reads the backend from its side file),
    gives the result file's numbers again through the shared evaluator."""
    runs, _ = both_runs
    _, model_file, result = runs[backend]
    controller, overrides, record = load_sac(model_file)
    assert record["config"]["backend"] == backend
    again = envs.evaluation.evaluate(controller, _tiny_sets(), overrides)
    for name in again:
        np.testing.assert_allclose(again[name]["per_ic"]["itae_deg_s2"],
                                   result["evaluation"][name]["per_ic"]["itae_deg_s2"],
                                   rtol=1e-6)


# --------------------------------------------------------------- checkpoints and resuming
class _Crash(BaseCallback):
    """Raise once the run reaches ``at`` env steps, as a killed process would stop."""

    def __init__(self, at: int):
        super().__init__()
        self.at = at

    def _on_step(self) -> bool:
        if self.num_timesteps >= self.at:
            raise RuntimeError("simulated crash")
        return True


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_crashed_run_resumes_from_its_last_checkpoint(backend, tmp_path):
    cfg = _tiny_config(backend, timesteps=300, eval_every_steps=100)  # 2 envs
    model_file = tmp_path / "models" / "sac.zip"
    ckpt = checkpoint_path(model_file)
    with pytest.raises(RuntimeError, match="simulated crash"):
        sac_baseline.train_sac(cfg, model_file, tensorboard=False, checkpoint_dir=ckpt,
                               checkpoint_every=100, extra_callbacks=(_Crash(250),))
    assert not model_file.exists()  # no final model: the run did not finish
    folder, state = latest_checkpoint(ckpt)
    assert state["env_steps"] == 200 and folder.name == "step_000000200"
    assert [p["env_steps"] for p in state["learning_curve"]] == [100, 200]
    assert sorted(p.name for p in ckpt.glob("step_*")) == ["step_000000200"]  # older removed

    model, record = sac_baseline.train_sac(cfg, model_file, tensorboard=False,
                                           checkpoint_dir=ckpt, checkpoint_every=100,
                                           resume=True)
    assert record["env_steps"] == 300 and record["resumed_at_env_steps"] == [200]
    # one gradient step per vectorised step past the learning starts: none lost, none repeated
    assert record["gradient_steps"] == (300 - 100) // 2
    assert model.replay_buffer.size() == 300 // 2  # the checkpoint's transitions kept
    curve = record["learning_curve"]
    assert [p["env_steps"] for p in curve] == [100, 200, 300]
    assert curve[1]["training_wall_time_s"] < curve[2]["training_wall_time_s"]
    assert record["wall_time_s"] > state["training_wall_time_s"]
    # the learning-rate schedule went on to the end of the budget, not from a new start
    assert model._current_progress_remaining == pytest.approx(0.0)
    assert model_file.exists() and latest_checkpoint(ckpt)[1]["env_steps"] == 300


@pytest.mark.parametrize("backend", BACKENDS)
def test_train_freq_16_keeps_one_gradient_step_per_env_step_through_a_resume(backend,
                                                                             tmp_path):
    """The 1,000,000-step runs' setting (``train_freq`` 16, ``gradient_steps`` 16, one env):
    16 gradient steps after each 16 env steps past the learning starts, on both backends,
    and a crash and resume between checkpoints loses and repeats none of them."""
    cfg = _tiny_config(backend, n_envs=1, timesteps=320, learning_starts=96, train_freq=16,
                       gradient_steps=16, eval_every_steps=100)
    model_file = tmp_path / "models" / "sac.zip"
    ckpt = checkpoint_path(model_file)
    with pytest.raises(RuntimeError, match="simulated crash"):
        sac_baseline.train_sac(cfg, model_file, tensorboard=False, checkpoint_dir=ckpt,
                               checkpoint_every=100, extra_callbacks=(_Crash(250),))
    # checkpoints are taken between rollouts: the first start of a rollout at or past
    # 100 and 200 env steps is at 112 and 208 (rollouts of 16 from 0)
    folder, state = latest_checkpoint(ckpt)
    assert folder.name == "step_000000208" and state["env_steps"] == 208
    model, record = sac_baseline.train_sac(cfg, model_file, tensorboard=False,
                                           checkpoint_dir=ckpt, checkpoint_every=100,
                                           resume=True)
    # rollouts end at 16, 32, ...; training follows those ending past 96: 112 ... 320
    assert record["env_steps"] == 320 and record["gradient_steps"] == 320 - 96
    assert record["resumed_at_env_steps"] == [208]
    curve = record["learning_curve"]
    # the curve's points land on their env steps, mid-rollout, with the updates done so far
    assert [p["env_steps"] for p in curve] == [100, 200, 300, 320]
    assert [p["gradient_steps"] for p in curve] == [0, 96, 192, 224]
    assert model.replay_buffer.size() == 320


def test_resume_refuses_another_configuration_and_starts_afresh_without_checkpoint(tmp_path):
    cfg = _tiny_config("sb3", timesteps=150, n_envs=1, eval_every_steps=150)
    ckpt = tmp_path / "ckpt"
    _, record = sac_baseline.train_sac(cfg, None, tensorboard=False, checkpoint_dir=ckpt,
                                       resume=True)  # nothing to resume: a fresh run
    assert record["resumed_at_env_steps"] == [] and record["env_steps"] == 150
    other = dataclasses.replace(cfg, gamma=0.9, timesteps=300)
    with pytest.raises(ValueError, match="another configuration.*gamma.*timesteps"):
        sac_baseline.train_sac(other, None, tensorboard=False, checkpoint_dir=ckpt,
                               resume=True)
    # a longer wall-clock cap is a change a resumed run may make
    assert config_mismatch({**cfg.to_dict(), "minutes": 5.0}, cfg.to_dict()) == []


def test_a_half_written_checkpoint_is_never_the_latest(tmp_path):
    cfg = _tiny_config("sb3", timesteps=120, n_envs=1)
    env = sac_baseline.make_training_env(cfg, cfg.scaling(), 0, 1)
    model = make_model(cfg, env, "cpu")
    model.learn(120)
    save_checkpoint(tmp_path, model, {"config": cfg.to_dict()})
    crashed = tmp_path / "step_000000999"  # a save that died before its state.json
    crashed.mkdir()
    (crashed / "model.zip").write_bytes(b"partial")
    folder, state = latest_checkpoint(tmp_path)
    assert folder.name == "step_000000120" and state["env_steps"] == 120
    save_checkpoint(tmp_path, model, {"config": cfg.to_dict()})
    assert not crashed.exists()


def test_cli_checkpoint_options_are_checked(capsys):
    a, _ = parse_args([])
    assert a.checkpoint_every == sac_baseline.DEFAULT_CHECKPOINT_EVERY and not a.resume
    with pytest.raises(SystemExit):
        parse_args(["--checkpoint-every", "-1"])
    assert "--checkpoint-every" in capsys.readouterr().err


# --------------------------------------------------------------- the speed benchmark
def test_speed_summary_by_hand():
    chunks = [{"backend": b, "train_freq": tf, "gradient_steps_per_train": tf,
               "env_steps_per_s": v, "env_steps": 100, "gradient_steps": 100,
               "cpu_ms_per_env_step": 1e3 / v / 0.8, "cpu_per_wall": 0.8}
              for tf, per in ((16, (("sb3", (100, 90, 110)), ("sbx", (300, 200, 250)))),
                              (1, (("sb3", (80, 80, 80)), ("sbx", (100, 150, 200)))))
              for b, values in per for v in values]
    s16, s1 = sac_speed.speed_summary({"chunks": chunks})["settings"]
    assert (s16["train_freq"], s16["gradient_steps"], s1["train_freq"]) == (16, 16, 1)
    assert s16["per_backend"]["sb3"]["median_env_steps_per_s"] == 100
    assert s16["per_backend"]["sbx"]["gradient_steps_per_env_step"] == 1.0
    assert s16["ratio_sbx_over_sb3"] == pytest.approx(2.5) and s16["meets_target"]
    assert s16["cpu_time_ratio_sb3_over_sbx"] == pytest.approx(2.5)
    assert s16["ratio_per_round"] == pytest.approx([3.0, 200 / 90, 250 / 110], abs=1e-3)
    assert s1["ratio_sbx_over_sb3"] == pytest.approx(150 / 80) and not s1["meets_target"]


def test_speed_benchmark_interleaves_backends_and_settings(tmp_path, capsys):
    backends = ["sb3", "sbx"] if sbx_available() else ["sb3"]
    out = tmp_path / "speed.json"
    result = sac_speed.main(["--backends", *backends, "--train-freq", "4", "1",
                             "--gradient-steps", "4", "1", "--steps", "20", "--rounds", "2",
                             "--warmup", "60", "--learning-starts", "40", "--out", str(out)])
    saved = json.loads(out.read_text())
    assert saved["settings"] == result["settings"]
    assert (saved["train_freq"], saved["gradient_steps"]) == ([4, 1], [4, 1])
    models = [(b, tf) for tf in (4, 1) for b in backends]
    order = [(c["backend"], c["train_freq"]) for c in saved["chunks"]]
    assert order == models + models[::-1]  # alternated, the order reversed each round
    # one gradient step per env step in both settings, on every backend
    assert all(c["env_steps"] == 20 == c["gradient_steps"] and c["env_steps_per_s"] > 0
               for c in saved["chunks"])
    assert [(e["train_freq"], e["gradient_steps"]) for e in saved["settings"]] == [(4, 4),
                                                                                  (1, 1)]
    assert {saved["devices"][b]["backend"] for b in backends} == set(backends)
    params = {json.dumps(saved["devices"][b]["parameters"]) for b in backends}
    assert len(params) == 1  # the same networks
    assert all(("ratio_sbx_over_sb3" in e) == (len(backends) == 2) for e in saved["settings"])
    table = sac_speed.speed_markdown(saved)
    assert table.count("| 4/4 |") == len(backends) and table.count("| 1/1 |") == len(backends)
    assert "--train-freq 4 1" in table


@pytest.mark.parametrize("argv, message", [
    (["--warmup", "1008", "--learning-starts", "1000"], "by at least the largest --train-freq"),
    (["--train-freq", "16", "1", "--gradient-steps", "16"], "must pair up"),
    (["--train-freq", "16", "--gradient-steps", "16", "--steps", "1000"],
     "--steps \\(1000\\) must be a multiple of every --train-freq \\(16\\)"),
    (["--train-freq", "1", "1", "--gradient-steps", "1", "1"], "must be distinct"),
    (["--train-freq", "0", "--gradient-steps", "1"], ">= 1"),
])
def test_speed_benchmark_refuses_bad_settings_at_start_up(argv, message, capsys):
    with pytest.raises(SystemExit) as exc:
        sac_speed.parse_args(["--backends", "sb3", *argv])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err)
