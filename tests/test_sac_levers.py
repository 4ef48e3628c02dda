"""SAC's lever runs: what counts as one lever, the baseline read at the same env steps, and
the table saying which levers the table does not get."""

from __future__ import annotations

import json

import pytest

from benchmarks.sac import sac_levers

BASE_CONFIG = {"formulation": "flyable", "task_overrides": {}, "gamma": 0.95, "seed": 0,
               "timesteps": 1_000_000, "train_freq": 16, "gradient_steps": 16,
               "learning_rate": 7.3e-4, "device": "cpu", "minutes": 0.0}


def _set(itae=1.0, sse=0.1, rms=0.4, exits=0, effort=0.2):
    return {"n_terminated": exits, "aggregate": {
        "itae_deg_s2": {"mean": itae}, "steady_state_error_deg": {"mean": sse},
        "rms_error_deg": {"mean": rms}, "control_effort_rad": {"mean": effort}}}


def _curve_point(steps, itae, rms):
    return {"env_steps": steps, "nominal": {"itae_deg_s2": itae, "rms_error_deg": 0.2},
            "turbulence_noise": {"itae_deg_s2": 3.0, "rms_error_deg": rms}}


def _result(config, steps, nominal, disturbed, curve=()):
    return {"config": config, "command": "python benchmarks/sac/sac_baseline.py ...",
            "training": {"env_steps": steps, "backend": "sbx", "learning_curve": list(curve)},
            "evaluation": {"nominal": nominal, "turbulence_noise": disturbed}}


def test_a_lever_is_what_differs_and_nothing_else_may():
    gamma = {**BASE_CONFIG, "gamma": 0.99, "timesteps": 500_000, "minutes": 80.0}
    assert sac_levers.lever_of(gamma, BASE_CONFIG) == {
        "task": {}, "hyperparameters": {"gamma": 0.99}, "beyond_default_formulation": False}
    integral = {**BASE_CONFIG, "task_overrides": {"observe_error_integral": True}}
    assert sac_levers.lever_of(integral, BASE_CONFIG)["beyond_default_formulation"]
    with pytest.raises(ValueError, match=r"\['learning_rate'\] besides its lever"):
        sac_levers.lever_of({**integral, "learning_rate": 1e-3}, BASE_CONFIG)
    with pytest.raises(ValueError, match="changes nothing"):
        sac_levers.lever_of({**BASE_CONFIG, "timesteps": 500_000}, BASE_CONFIG)


def test_the_summary_reads_the_baseline_at_the_same_steps_and_the_table_marks_levers(tmp_path):
    curve = [_curve_point(s, itae, rms) for s, itae, rms in
             ((20_000, 5.0, 0.9), (480_000, 2.0, 0.5), (500_000, 1.5, 0.45),
              (520_000, 9.0, 9.0))]
    base = _result(BASE_CONFIG, 1_000_000, _set(1.2, 0.12, 0.41), _set(rms=0.41), curve)
    run = _result({**BASE_CONFIG, "task_overrides": {"observe_error_integral": True},
                   "timesteps": 500_000}, 500_000, _set(0.8, 0.03, 0.39),
                  _set(rms=0.39, exits=1))
    pid = {"pid": {"nominal": {"itae_deg_s2": 0.304, "steady_state_error_deg": 0.004,
                               "control_effort_rad": 0.088},
                   "turbulence_noise": {"rms_error_deg": 0.453}}}
    paths = {}
    for name, data in (("base", base), ("run", run), ("summary", pid)):
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps(data))
    data = sac_levers.summarize_levers([paths["run"]], paths["base"], paths["summary"])
    (row,) = data["runs"]
    assert row["baseline_at_same_steps"] == {"env_steps": 500_000, "itae_deg_s2": 1.5,
                                             "disturbed_rms_error_deg": 0.45}
    assert row["final"] == {"itae_deg_s2": 0.8, "steady_state_error_deg": 0.03,
                            "effort_rad": 0.2, "disturbed_rms_error_deg": 0.39,
                            "exits_any_set": 1}
    text = sac_levers.sac_levers_markdown(data)
    assert ("`observe_error_integral` = True | yes (not in the table's default formulation) "
            "| 500,000") in text
    assert "| tuned PID | | | 0.304 | 0.004 | 0.088 | 0.453 |" in text
    # a run longer than the baseline's curve is refused, not compared with a later point
    early = _result(BASE_CONFIG, 1_000_000, _set(), _set(), curve[:1])
    paths["early"] = tmp_path / "early.json"
    paths["early"].write_text(json.dumps({**early, "training": {
        **early["training"], "learning_curve": [_curve_point(600_000, 1.0, 0.4)]}}))
    with pytest.raises(ValueError, match="no point at or before 500000"):
        sac_levers.summarize_levers([paths["run"]], paths["early"], paths["summary"])


def test_the_table_is_trained_with_each_task_lever_and_without(monkeypatch):
    from benchmarks.formulation import formulation_study

    seen = []

    def fake_rung(name, seed, episodes, n_envs, sets, tb_dir, task_overrides=None):
        seen.append((name, seed, dict(task_overrides or {})))
        itae = 0.5 if task_overrides else 1.0
        faa = {"nominal": {"itae_deg_s2": itae + seed, "steady_state_error_deg": 0.01,
                           "control_effort_rad": 0.1, "n_terminated": 0},
               "turbulence_noise": {"rms_error_deg": 0.4, "n_terminated": seed}}
        return {"faa": faa}

    monkeypatch.setattr(formulation_study, "run_rung", fake_rung)
    reward = {"reward": {"preset": "tracking_tight", "bonus_scale": 2.0}}
    levers = [{"task": reward, "hyperparameters": {}},
              {"task": {"observe_error_integral": True}, "hyperparameters": {}},
              {"task": {}, "hyperparameters": {"gamma": 0.99}}]  # SAC's own: no table run
    rows = sac_levers.table_with_levers("flyable", levers, [0, 1])
    assert [(s, t) for _, s, t in seen] == [(0, {}), (1, {}), (0, reward), (1, reward)]
    assert rows["none"] == {"seeds": 2, "itae_deg_s2": 1.5, "steady_state_error_deg": 0.01,
                            "effort_rad": 0.1, "disturbed_rms_error_deg": 0.4,
                            "exits_any_set": 1}
    assert rows[json.dumps(reward, sort_keys=True)]["itae_deg_s2"] == 1.0
    # a lever on the observation needs bins the formulation lacks: recorded, not trained
    assert "needs bins" in rows['{"observe_error_integral": true}']["not_flown"]
    assert list(rows)[0] == "none"
