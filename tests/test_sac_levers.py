"""SAC's lever runs: what counts as one lever, the baseline read at the same env steps, and
the table saying which levers the table does not get."""

from __future__ import annotations

import json

import pytest

from benchmarks.sac import sac_levers

BASE_CONFIG = {"formulation": "flyable", "task_overrides": {}, "gamma": 0.95, "seed": 0,
               "timesteps": 1_000_000, "train_freq": 16, "gradient_steps": 16,
               "learning_rate": 7.3e-4, "device": "cpu", "minutes": 0.0}


def _set(itae=1.0, sse=0.1, rms=0.4, exits=0):
    return {"n_terminated": exits, "aggregate": {
        "itae_deg_s2": {"mean": itae}, "steady_state_error_deg": {"mean": sse},
        "rms_error_deg": {"mean": rms}}}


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
    pid = {"pid": {"nominal": {"itae_deg_s2": 0.304, "steady_state_error_deg": 0.004},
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
                            "disturbed_rms_error_deg": 0.39, "exits_any_set": 1}
    text = sac_levers.sac_levers_markdown(data)
    assert "`observe_error_integral` = True | yes (the table does not get it) | 500,000" in text
    assert "| tuned PID | | | 0.304 |" in text
    # a run longer than the baseline's curve is refused, not compared with a later point
    early = _result(BASE_CONFIG, 1_000_000, _set(), _set(), curve[:1])
    paths["early"] = tmp_path / "early.json"
    paths["early"].write_text(json.dumps({**early, "training": {
        **early["training"], "learning_curve": [_curve_point(600_000, 1.0, 0.4)]}}))
    with pytest.raises(ValueError, match="no point at or before 500000"):
        sac_levers.summarize_levers([paths["run"]], paths["early"], paths["summary"])
