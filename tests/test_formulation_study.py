"""The formulation study end to end on a tiny budget, and its README rendering."""

import json

import pytest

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
    assert {"nominal_itae_le_pid", "nominal_effort_le_pid", "nominal_on_or_below_pid_front",
            "turbulence_noise_effort_le_1.5x_pid", "servo_itae_le_pid",
            "servo_tracking_disturbed_no_envelope_exit",
            "offdesign_altitude_6km_sse_below_0.05deg_every_ic",
            "tracking_disturbed_rms_le_pid"} <= set(targets)
    best, pid = data["rungs"][study.BEST]["0"]["faa"], data["pid"]
    assert targets["nominal_itae_le_pid"] == {
        "pass": best["nominal"]["itae_deg_s2"] <= pid["nominal"]["itae_deg_s2"],
        "value": best["nominal"]["itae_deg_s2"], "bound": pid["nominal"]["itae_deg_s2"]}
    assert targets["turbulence_noise_effort_le_1.5x_pid"]["bound"] == (
        1.5 * pid["turbulence_noise"]["control_effort_rad"])
    assert data["all_targets_met_every_seed"] == all(t["pass"] for t in targets.values())
    # the flyable rung is flown with its output low-pass, and also without, for reference
    assert data["rungs"][study.BEST]["0"]["flight"] == {"lowpass_tau_s": 0.05}
    assert set(data["rungs"][study.BEST]["0"]["faa_unshaped"]) == set(study.FULL_SETS)
    assert (tmp_path / "formulation.png").stat().st_size > 0
    table = study.formulation_markdown(data)
    assert table.count("\n| ") >= len(study.LADDER) + len(study.FULL_SETS)


def test_rungs_not_retrained_are_carried_over(tmp_path):
    first = study.main(["--quick", "--seeds", "0", "--n-envs", "8", "--out", str(tmp_path)])
    before = json.loads(first.read_text())
    again = study.main(["--quick", "--seeds", "0", "--n-envs", "8", "--out", str(tmp_path),
                        "--rungs", study.BEST])
    after = json.loads(again.read_text())
    assert after["carried_over"] == [r for r in study.LADDER if r != study.BEST]
    for rung in after["carried_over"]:
        assert after["rungs"][rung] == before["rungs"][rung]
    # a rung missing for the seeds asked cannot be carried over
    with pytest.raises(SystemExit, match="cannot carry over"):
        study.main(["--quick", "--seeds", "0", "1", "--n-envs", "8", "--out", str(tmp_path),
                    "--rungs", study.BEST])


def test_every_rung_is_flown_at_100_hz():
    # a rung trained at 10 Hz is still evaluated with the sets' dt of 0.01 s
    over = study.flight_overrides(dict(get_formulation("tracking").task_kwargs))
    assert "dt_s" not in over and over["action_mode"] == "trim_offset"
