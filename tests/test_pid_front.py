"""The PID ITAE-effort front (benchmarks/pid/pid_front.py), its reading, and the Pareto plot."""

import json
import math

import pytest

from benchmarks.formulation import formulation_study as study
from benchmarks.formulation import pareto
from benchmarks.pid import pid_front


def _point(effort, itae, weight=1.0):
    return {"effort_weight": weight, "nominal": {"control_effort_rad": effort, "itae_deg_s2": itae}}


def test_front_is_read_in_log_log_between_its_points():
    front = [_point(0.1, 1.0), _point(0.4, 0.25), _point(0.2, 2.0)]  # (0.2, 2.0) is dominated
    for fn in (pid_front.front_itae_at, study.front_itae_at):
        # halfway in log effort between 0.1 and 0.4 is 0.2: halfway in log ITAE, sqrt(1 * 0.25)
        assert fn(front, 0.2) == pytest.approx(0.5, rel=1e-12)
        assert fn(front, 0.1) == pytest.approx(1.0)
        assert fn(front, 0.4) == pytest.approx(0.25)
        assert fn(front, 0.05) is None and fn(front, 1.0) is None  # outside: not known


def test_targets_record_values_bounds_and_the_front():
    pid = {"nominal": {"itae_deg_s2": 0.3, "control_effort_rad": 0.1}}
    best = {"nominal": {"itae_deg_s2": 0.2, "control_effort_rad": 0.2}}
    front = [_point(0.1, 0.3), _point(0.4, 0.075)]
    t = study.targets(best, pid, front)
    assert t["nominal_itae_le_pid"] == {"pass": True, "value": 0.2, "bound": 0.3}
    assert t["nominal_effort_le_pid"]["pass"] is False
    on_front = t["nominal_on_or_below_pid_front"]
    assert on_front["bound"] == pytest.approx(0.15)  # sqrt(0.3 * 0.075)
    assert on_front["pass"] is False and on_front["itae_over_front"] == pytest.approx(0.2 / 0.15)
    assert study.targets(best, pid, None)["nominal_on_or_below_pid_front"]["pass"] is False


def test_quick_front_and_pareto_plot(tmp_path):
    path = pid_front.main(["--quick", "--out", str(tmp_path / "pid_front.json")])
    data = json.loads(path.read_text())
    assert len(data["points"]) == 2
    # the record names the tuner and the objective where they live
    assert data["method"].startswith("benchmarks.pid.gain_tuning.tune_pid, ")
    assert data["objective"].endswith("(benchmarks.pid.gain_tuning.pid_objective)")
    for p in data["points"]:
        for s in pid_front.FRONT_SETS:
            assert p[s]["itae_deg_s2"] > 0 and p[s]["control_effort_rad"] > 0
    # a heavier effort weight buys less effort
    light, heavy = sorted(data["points"], key=lambda p: p["effort_weight"])
    assert heavy["nominal"]["control_effort_rad"] < light["nominal"]["control_effort_rad"]
    png = pareto.plot(tmp_path, tmp_path / "pareto.png")
    assert png.stat().st_size > 0 and math.isfinite(light["nominal"]["itae_deg_s2"])
