"""The quality-vs-cost chart reads the other benchmarks' JSON and plots every run."""

import json

from benchmarks.quality_vs_cost import quality_vs_cost as qvc


def _agg(itae):
    return {"nominal": {"aggregate": {"itae_deg_s2": {"mean": itae}}}}


def test_points_table_and_plot_from_results(tmp_path):
    rep = {
        "formulations": {"paper_mdp": {"label": "MDP"}, "tracking": {"label": "tracking"}},
        "training": {"paper_mdp": {"wall_time_s": 40.0, "env_steps": 10_000_000},
                     "tracking": {"wall_time_s": 60.0, "env_steps": 16_000_000}},
        "metrics": {"MDP": _agg(7.0), "MDP+FAA": _agg(6.0), "tracking": _agg(0.2),
                    "tracking+FAA": _agg(0.1), "PID": _agg(0.3)},
    }
    (tmp_path / "reproduction.json").write_text(json.dumps(rep))
    sac = {"name": "SAC", "reward": "paper", "evaluation": _agg(6.5),
           "training": {"wall_time_s": 900.0, "env_steps": 260_000}}
    (tmp_path / "sac.json").write_text(json.dumps(sac))
    path = qvc.main(["--results-dir", str(tmp_path)])
    data = json.loads(path.read_text())
    runs = {(p["algorithm"], p["run"]): p["itae_deg_s2"] for p in data["points"]}
    assert runs == {("TabularQ greedy", "paper_mdp"): 7.0, ("TabularQ FAA", "paper_mdp"): 6.0,
                    ("TabularQ greedy", "tracking"): 0.2, ("TabularQ FAA", "tracking"): 0.1,
                    ("SAC", "sac"): 6.5}
    assert data["pid_itae_deg_s2"] == 0.3
    assert (tmp_path / "quality_vs_cost.png").stat().st_size > 0
    table = qvc.quality_markdown(data)
    # sorted by quality, best first; the PID closes the table
    rows = [line for line in table.splitlines()[2:]]
    assert rows[0].startswith("| TabularQ FAA | tracking |") and rows[-1].startswith("| tuned PID")
