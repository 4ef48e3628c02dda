"""The quality-vs-cost chart reads the learners' result files and shows every seed."""

import json

import pytest

from benchmarks.quality_vs_cost import quality_vs_cost as qvc


def _sets(itae, effort, rms, exits=0):
    return {"nominal": {"itae_deg_s2": itae, "control_effort_rad": effort,
                        "rms_error_deg": rms, "n_terminated": exits},
            "turbulence_noise": {"itae_deg_s2": 10 * itae, "control_effort_rad": 10 * effort,
                                 "rms_error_deg": 2 * rms, "n_terminated": 0}}


def _write_inputs(tmp_path):
    tab = {"runs": {str(s): {"training": {"wall_time_s": 30.0 + s, "env_steps": 16_000_000},
                             "greedy": _sets(0.2, 5.0, 0.1), "faa": _sets(0.1 + s, 0.5, 0.05)}
                    for s in (0, 1)}}
    (tmp_path / "tabular_flyable.json").write_text(json.dumps(tab))
    curve = [{"env_steps": 10, "training_wall_time_s": 1.0, **_sets(9.0, 0.1, 1.0)}]
    sac = {"per_seed": {str(s): {"training": {"wall_time_s": 600.0, "env_steps": 1_000_000,
                                              "device": "cpu:0", "backend": "sbx"},
                                 "sets": _sets(0.5, 0.2, 0.15, exits=s), "learning_curve": curve}
                        for s in (0, 1)},
           "pid": _sets(0.3, 0.09, 0.18),
           "config": {"n_envs": 1, "train_freq": 16, "gradient_steps": 16}}
    (tmp_path / "sac_flyable.json").write_text(json.dumps(sac))


def test_points_tables_and_plot_from_results(tmp_path):
    _write_inputs(tmp_path)
    path = qvc.main(["--results-dir", str(tmp_path), "--formulation", "flyable"])
    data = json.loads(path.read_text())
    got = {(p["algorithm"], p["seed"]): (p["nominal"]["itae_deg_s2"], p["envelope_exits"])
           for p in data["points"]}
    assert got == {("TabularQ greedy", 0): (0.2, 0), ("TabularQ greedy", 1): (0.2, 0),
                   ("TabularQ FAA", 0): (0.1, 0), ("TabularQ FAA", 1): (1.1, 0),
                   ("SAC", 0): (0.5, 0), ("SAC", 1): (0.5, 1)}
    assert data["pid"]["nominal"]["itae_deg_s2"] == 0.3
    assert data["sources"] == ["tabular_flyable.json", "sac_flyable.json"]
    assert (tmp_path / "quality_vs_cost.png").stat().st_size > 0
    rows = qvc.quality_markdown(data).splitlines()
    assert sum(r.startswith("| SAC | ") for r in rows) == 2 and rows[-3].startswith("| tuned PID")
    head = qvc.headline_markdown(data)
    # seeds as columns, the PID's value on each metric's first row
    assert "| metric | controller | seed 0 | seed 1 | tuned PID |" in head
    assert "| nominal ITAE (deg s²) | TabularQ greedy | 0.2 | 0.2 | 0.3 |" in head
    assert "|  | TabularQ FAA | 0.1 | 1.1 |  |" in head
    assert "|  | SAC | 0.5 | 0.5 |  |" in head
    assert "| envelope exits | TabularQ greedy | 0 | 0 |  |" in head
    assert "|  | SAC | 0 | 1 |  |" in head
    # one training gives both TabularQ policies: one row of cost
    assert "| training wall time (s) | TabularQ | 30 | 31 |  |" in head
    assert "|  | SAC | 1,000,000 | 1,000,000 |  |" in head
    # which SAC, at which update setting, under both tables
    setting = "SAC: sbx on cpu:0, 1 env, train_freq 16, gradient_steps 16"
    assert setting in head and setting in qvc.quality_markdown(data)
    assert "TabularQ FAA: nominal ITAE 0.33–3.7×" in head


def test_formulation_study_is_the_fallback_and_missing_inputs_fail(tmp_path, capsys):
    with pytest.raises(SystemExit):
        qvc.main(["--results-dir", str(tmp_path)])
    assert "sac_report.py" in capsys.readouterr().err
    _write_inputs(tmp_path)
    (tmp_path / "tabular_flyable.json").unlink()
    with pytest.raises(SystemExit):
        qvc.main(["--results-dir", str(tmp_path), "--formulation", "flyable"])
    assert "--train-tabular" in capsys.readouterr().err
    study = {"rungs": {"flyable": json.loads(json.dumps(
        {"0": {"training": {"wall_time_s": 9.0, "env_steps": 5}, "faa": _sets(0.1, 0.5, 0.05)}}))}}
    (tmp_path / "formulation.json").write_text(json.dumps(study))
    data = qvc.build("flyable", tmp_path)
    assert data["sources"][0] == "formulation.json"
    assert [p["algorithm"] for p in data["points"]] == ["TabularQ FAA", "SAC", "SAC"]
