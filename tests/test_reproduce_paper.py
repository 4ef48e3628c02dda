"""benchmarks/reproduction/reproduce_paper.py end to end on a tiny budget, and its helpers.

The smoke run trains both paper formulations for 40 episodes on 8 envs (cruise and
take-off), evaluates every controller on the reduced evaluation sets and checks the JSON
schema and the figures. The helper tests use hand-derived numbers.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from benchmarks import tables as readme_tables
from benchmarks.controllers import controller_overrides
from benchmarks.model_files import load_model
from benchmarks.reproduction import faa_diagnostics, paper_claims
from benchmarks.reproduction import reproduce_paper as rp
from benchmarks.results_io import write_json
from benchmarks.training import (
    EpisodeReturnCallback,
    episode_plan,
    first_positive_episode,
    moving_mean,
)
from experiments.formulations import (
    DEFAULT_FORMULATION,
    FORMULATIONS,
    Formulation,
    formulation_from_params,
    get_formulation,
    register_formulation,
    resolve_tabularq_kwargs,
)
from experiments.params import save_params
from sb3_tabq import FAAConfig

DEFAULT = DEFAULT_FORMULATION

#: the shared evaluation: every metric each controller gets on each set.
SPEC_METRICS = (
    "rise_time_s",
    "overshoot_pct",
    "settling_time_s",
    "steady_state_error_deg",
    "iae_deg_s",
    "itae_deg_s2",
    "control_effort_rad",
    "reversals_per_s",
    "episode_reward",
)
CONTROLLERS = ("MDP", "MDP+FAA", "POMDP", "POMDP+FAA", "PID", "no control")


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    argv = ["--episodes", "40", "--n-envs", "8", "--quick", "--n-evals", "2", "--no-progress",
            "--out", str(out)]
    returned = rp.main(argv)
    return out, returned


def test_smoke_json_schema(smoke):
    out, returned = smoke
    data = json.loads((out / "reproduction.json").read_text())
    assert data == returned
    # the default trains the improved formulation beside the paper's two
    assert set(data["training"]) == {DEFAULT, "paper_mdp", "paper_pomdp"}
    for name, steps in (("paper_mdp", 500), ("paper_pomdp", 500), (DEFAULT, 50)):
        t = data["training"][name]
        # 40 episodes on 8 envs: 5 rounds of one episode each, exactly (the default decides at
        # 10 Hz in training: 50 steps of 0.1 s per 5 s episode)
        assert (t["episodes"], t["n_envs"], t["rounds"]) == (40, 8, 5)
        assert t["env_steps"] == 40 * steps
        assert t["episodes_finished"] == 40
        assert t["wall_time_s"] > 0 and t["seed"] == 0
        assert data["reward_curves"][name]["episodes"] == 40
    assert set(CONTROLLERS) <= set(data["controllers"])
    sets = data["evaluation_sets"]
    assert {"nominal", "turbulence_noise", "takeoff", "tracking", "tracking_disturbed"} <= set(sets)
    for label in data["controllers"]:
        for s in sets:
            agg = data["metrics"][label][s]["aggregate"]
            assert set(SPEC_METRICS) <= set(agg), (label, s)
            assert data["metrics"][label][s]["n_envs"] >= 1
    # Trimmed flight never moves the elevator.
    assert data["metrics"]["no control"]["nominal"]["aggregate"]["control_effort_rad"]["max"] == 0
    tt = data["takeoff"]["takeoff_trained"]
    assert set(tt["training"]) == {DEFAULT, "paper_mdp", "paper_pomdp"}
    assert tt["training"]["paper_mdp"]["task_kwargs"]["phase"] == "takeoff"
    assert "takeoff" in tt["metrics"]["MDP+FAA (takeoff-trained)"]
    ids = {c["id"] for c in data["claims"]}
    assert {"faa_beats_pid_itae", "pomdp_never_positive", "mdp_first_positive"} <= ids
    assert all(c["holds"] in (True, False, None) for c in data["claims"])
    assert data["faa_diagnostics"]["table_cells"] == 28 * 7
    assert data["notes"] and "load_before" in data["training"]["paper_mdp"]


def test_smoke_figures_and_markdown(smoke):
    out, data = smoke
    for fname in data["figures"].values():
        path = out / fname
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", fname
    md = (out / "reproduction.md").read_text()
    assert "| MDP+FAA |" in md and "checked claims hold" in md
    assert any((out / "tb").iterdir())  # TensorBoard runs were written


def _tb_scalars(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir), size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    return acc


def test_smoke_saves_every_model_and_logs_evaluation_beside_the_pid(smoke):
    from envs.evaluation import batch_metrics, rollout
    from envs.pid import PIDController

    out, data = smoke
    for name in (DEFAULT, "paper_mdp", "paper_pomdp"):
        assert (out / f"{name}.zip").is_file() and (out / f"{name}_takeoff.zip").is_file()
        assert data["models"][name] == f"{name}.zip"
    # the loaded model knows its formulation, and flies as the one that was trained
    model, record = load_model(out / f"{DEFAULT}.zip")
    assert record["formulation"] == DEFAULT and record["task_kwargs"]["dt_s"] == 0.1
    assert record["flight"] == dict(get_formulation(DEFAULT).flight)
    acc = _tb_scalars(next((out / "tb").glob(f"{DEFAULT}_[0-9]*")))  # not _takeoff_
    tags = set(acc.Tags()["scalars"])
    for metric in ("itae_deg_s2", "control_effort_rad"):
        assert {f"eval/nominal/{metric}_{p}" for p in ("faa", "greedy", "pid")} <= tags
    assert {"tables/policy", "tables/value"} <= set(acc.Tags()["images"])
    assert "custom_scalars__config__" in acc.Tags()["tensors"]  # the vs-PID charts
    # the run's configuration as text (and hparams, tested in test_table_images)
    config = json.loads(acc.Tensors("config/text_summary")[0].tensor_proto.string_val[0])
    assert config["formulation"] == DEFAULT and config["task"] == record["task_kwargs"]
    # 2 evaluations during training, the last at the end: it is the saved table's FAA
    faa = acc.Scalars("eval/nominal/itae_deg_s2_faa")
    assert len(faa) == 2 and faa[-1].step == data["training"][DEFAULT]["env_steps"]
    flown = batch_metrics(rollout(model.faa_policy(), "nominal", {"action_mode": "trim_offset"}))
    assert faa[-1].value == pytest.approx(np.mean(flown["itae_deg_s2"]), rel=1e-5)
    pid = batch_metrics(rollout(PIDController.tuned(), "nominal"))
    assert acc.Scalars("eval/nominal/itae_deg_s2_pid")[-1].value == pytest.approx(
        np.mean(pid["itae_deg_s2"]), rel=1e-5)
    # the take-off training is watched on the take-off set
    acc = _tb_scalars(next((out / "tb").glob("paper_mdp_takeoff_*")))
    assert "eval/takeoff/itae_deg_s2_faa" in acc.Tags()["scalars"]
    # the evaluation time is not counted as training time
    rec = data["training"][DEFAULT]
    assert rec["evaluation_wall_time_s"] > 0 and len(rec["evaluation_history"]) == 2


def test_fly_a_saved_model_beside_the_pid(smoke, tmp_path, capsys):
    from benchmarks import fly

    out, _ = smoke
    png = tmp_path / "fly.png"
    got = fly.main([str(out / "paper_mdp.zip"), "--set", "tracking_disturbed", "--quick",
                    "--greedy", "--out", str(png)])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert set(got["metrics"]) == {"paper_mdp FAA", "paper_mdp greedy", "PID"}
    assert got["metrics"]["PID"]["n_envs"] == 2
    assert "| PID |" in capsys.readouterr().out
    with pytest.raises(FileNotFoundError):
        fly.main([str(tmp_path / "missing.zip")])


def test_fly_takes_a_plain_zip_with_its_formulation_and_refuses_what_it_cannot_fly(
        tmp_path, capsys):
    import zipfile

    import envs
    from benchmarks import fly
    from sb3_tabq import TabularQ

    # a plain model.save zip records no formulation: --formulation says which it was
    plain = TabularQ(env=envs.ChakaPitchVecEnv(2, seed=0), n_bins=3)
    plain.save(tmp_path / "plain.zip")
    with pytest.raises(ValueError, match="records no formulation.*--formulation"):
        fly.main([str(tmp_path / "plain.zip")])
    got = fly.main([str(tmp_path / "plain.zip"), "--formulation", DEFAULT, "--quick",
                    "--out", str(tmp_path / "plain.png")])
    assert set(got["metrics"]) == {f"{DEFAULT} FAA", "PID"}
    assert (tmp_path / "plain.png").read_bytes()[:4] == b"\x89PNG"
    # a zip without a model in it, and a file that is no zip, are named as such
    with zipfile.ZipFile(tmp_path / "empty.zip", "w") as z:
        z.writestr("notes.txt", "no model here")
    with pytest.raises(ValueError, match="holds no saved model"):
        fly.main([str(tmp_path / "empty.zip")])
    (tmp_path / "text.zip").write_text("not a zip")
    with pytest.raises(ValueError, match="is not a zip file"):
        fly.main([str(tmp_path / "text.zip")])
    # bad options are refused at start-up, before any model is read
    for bad in (["--max-ics", "-1"], ["--max-ics", "0"], ["--formulation", "nope"]):
        with pytest.raises(SystemExit) as exc:
            fly.main([str(tmp_path / "missing.zip"), *bad])
        assert exc.value.code == 2
    assert "--max-ics: must be >= 1, got -1" in capsys.readouterr().err


def test_readme_blocks_render_from_json(smoke, tmp_path):
    out, data = smoke
    readme = tmp_path / "README.md"
    readme.write_text(
        "intro\n<!-- BEGIN reproduction-claims -->\nSTALE-TEXT\n<!-- END reproduction-claims -->\n"
        "<!-- BEGIN someone-else -->\nkeep\n<!-- END someone-else -->\n"
    )
    assert readme_tables.main([str(readme), "--results-dir", str(out), "--check"]) == 1
    assert readme_tables.main([str(readme), "--results-dir", str(out)]) == 0
    text = readme.read_text()
    assert "STALE-TEXT" not in text and "keep" in text and "checked claims hold" in text
    assert data["claims"][0]["claim"] in text
    # Idempotent: a second pass finds nothing stale.
    assert readme_tables.main([str(readme), "--results-dir", str(out), "--check"]) == 0


def test_episode_plan_is_exact():
    p = episode_plan(20_000, 200, 500)
    assert (p["n_envs"], p["rounds"], p["total_timesteps"]) == (200, 100, 10_000_000)
    p = episode_plan(20_000, 4096, 500)  # largest divisor of 20,000 below 4096
    assert (p["n_envs"], p["rounds"], p["n_envs_requested"]) == (4000, 5, 4096)
    assert episode_plan(7, 4, 500)["n_envs"] == 1  # 7 is prime
    with pytest.raises(ValueError, match="episodes"):
        episode_plan(0, 4, 500)


def test_first_positive_episode_trailing_mean():
    r = np.array([-1.0, -1.0, -1.0, -1.0, 5.0, -1.0])
    # window 4: means at episodes 4, 5, 6 are -1, 0.5, 0.5 -> first positive at 5
    assert first_positive_episode(r, 4) == 5
    assert first_positive_episode(-np.ones(10), 4) is None
    assert first_positive_episode(np.ones(3), 4) is None  # fewer than a window
    np.testing.assert_allclose(moving_mean(np.arange(5.0), 2), [0.5, 1.5, 2.5, 3.5])


def test_episode_callback_keeps_episode_order():
    cb = EpisodeReturnCallback()
    for dones, rets in (([False, True], [None, 2.0]), ([True, True], [3.0, 4.0])):
        infos = [{} if r is None else {"episode": {"r": r, "l": 500}} for r in rets]
        cb.locals = {"infos": infos, "dones": np.array(dones)}
        cb._on_step()
    assert cb.returns == [2.0, 3.0, 4.0] and cb.lengths == [500, 500, 500]


def test_write_json_converts_and_is_readable(tmp_path, capsys):
    path = write_json(
        tmp_path / "x.json", {"a": np.arange(3), "b": float("nan"), "c": (np.float32(1.5),)}
    )
    assert str(path) in capsys.readouterr().out
    assert json.loads(path.read_text()) == {"a": [0, 1, 2], "b": None, "c": [1.5]}
    assert path.stat().st_mode & 0o044 == 0o044
    assert not list(tmp_path.glob(".*tmp"))


def _data(itae_faa, itae_pid):
    agg = lambda v: {"nominal": {"aggregate": {"itae_deg_s2": {"mean": v}}}}  # noqa: E731
    return {"metrics": {"MDP+FAA": agg(itae_faa), "PID": agg(itae_pid)}, "reward_curves": {}}


def test_claims_follow_the_numbers():
    def faa_vs_pid(data):
        return next(c for c in paper_claims.check_claims(data) if c["id"] == "faa_beats_pid_itae")

    assert faa_vs_pid(_data(1.0, 2.0))["holds"] is True
    assert faa_vs_pid(_data(3.0, 2.0))["holds"] is False
    assert faa_vs_pid({"metrics": {}, "reward_curves": {}})["holds"] is None
    curves = {
        "paper_pomdp": paper_claims.curve_summary(np.array([-5.0, -1.0, 2.0]), 2),
        "paper_mdp": paper_claims.curve_summary(-np.ones(3), 2),
    }
    c = {x["id"]: x for x in paper_claims.check_claims({"metrics": {}, "reward_curves": curves})}
    assert c["pomdp_never_positive"]["holds"] is False  # episode 3 earned 2.0
    assert "first positive episode 3" in c["pomdp_never_positive"]["evidence"]


def test_faa_rest_error_of_a_linear_law():
    class Linear:  # dE = trim + 2 (e - 0.003): rests at e = 0.003 rad
        def predict(self, obs):
            return -0.02 + 2.0 * (obs[:, :1] - 0.003), None

    roots = faa_diagnostics.faa_equilibrium_errors_rad(Linear(), -0.02)
    assert len(roots) == 1 and math.isclose(roots[0], 0.003, abs_tol=1e-6)


def test_formulation_registry_and_params(tmp_path):
    f = get_formulation("paper_mdp")
    assert f.task_kwargs["observation"] == "mdp" and f.episodes == 20_000
    kw = resolve_tabularq_kwargs({**f.tabularq_kwargs, "gamma": 0.9})
    assert kw["gamma"] == 0.9 and len(kw["obs_edges"]) == 2
    with pytest.raises(ValueError, match="registered"):
        get_formulation("nope")
    with pytest.raises(ValueError, match="already"):
        register_formulation("paper_mdp", f)
    path = save_params(tmp_path / "best.json", {"observation": "mdp"},
                       {"gamma": 0.95, "faa": {"sigma_scale": 1.0}},
                       training={"total_timesteps": 150_000, "n_envs": 100})
    name, g = formulation_from_params(path)
    # 150,000 steps of 500-step (5 s at 0.01 s) episodes: 300 episodes
    assert name == "params:best" and g.episodes == 300 and g.label == "best"
    # the FAA settings travel as a TabularQ keyword
    assert g.tabularq_kwargs == {"gamma": 0.95, "faa": FAAConfig(sigma_scale=1.0)}
    # at 10 Hz decisions the same steps are ten times the episodes
    path = save_params(tmp_path / "fast.json", {"observation": "mdp", "dt_s": 0.1}, {},
                       training={"total_timesteps": 150_000})
    assert formulation_from_params(path)[1].episodes == 3000
    assert "params:best" not in FORMULATIONS  # loading does not register
    assert isinstance(g, Formulation)


def test_controller_overrides_keep_only_the_interface():
    kw = {
        "observation": "pomdp",
        "action_mode": "trim_offset",
        "dt_s": 0.05,
        "reward": "paper",
        "turbulence": True,
        "phase": "takeoff",
    }
    # Flight conditions (and the training step) come from the evaluation set.
    assert controller_overrides(kw) == {"observation": "pomdp", "action_mode": "trim_offset"}
