"""The formulation study end to end on a tiny budget, and its README rendering."""

import json

from benchmarks.formulation import formulation_study as study
from experiments.formulations import get_formulation


def test_quick_study_writes_every_rung_target_and_figure(tmp_path):
    path = study.main(["--quick", "--seeds", "0", "--n-envs", "8", "--out", str(tmp_path)])
    data = json.loads(path.read_text())
    assert data["ladder"] == list(study.LADDER) and data["best"] == study.BEST
    for rung in study.LADDER:
        run = data["rungs"][rung]["0"]
        for policy in ("faa", "greedy"):
            nominal = run[policy]["nominal"]
            assert {"itae_deg_s2", "control_effort_rad", "steady_state_error_max_deg"} <= set(
                nominal)
        # the budget follows the rung's own episode count, scaled
        assert run["training"]["episodes"] == max(
            1, round(get_formulation(rung).episodes * data["episode_scale"]))
    # the best rung is flown on every set of the targets, the PID beside it
    assert set(data["rungs"][study.BEST]["0"]["faa"]) == set(study.FULL_SETS) <= set(data["pid"])
    targets = data["targets"]["0"]
    assert {"sse_below_0.02deg_every_ic", "effort_not_above_pid",
            "tracking_disturbed_rms_within_2x_pid"} <= set(targets)
    assert data["all_targets_met_every_seed"] == all(targets.values())
    assert (tmp_path / "formulation.png").stat().st_size > 0
    table = study.formulation_markdown(data)
    assert table.count("\n| ") >= len(study.LADDER) + len(study.FULL_SETS)


def test_every_rung_is_flown_at_100_hz():
    # a rung trained at 10 Hz is still evaluated with the sets' dt of 0.01 s
    over = study.flight_overrides(dict(get_formulation("tracking").task_kwargs))
    assert "dt_s" not in over and over["action_mode"] == "trim_offset"
