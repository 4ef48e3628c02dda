"""The PID's ITAE-effort front: the PID re-tuned for a range of control-effort weights.

For each weight w of :data:`EFFORT_WEIGHTS`, :func:`benchmarks.pid.gain_tuning.tune_pid` minimises
``mean ITAE + w * mean sum|d dE|`` over the nominal set (differential evolution, the same
machinery and settings as ``tune_pid.py``); each optimum is then flown on the nominal and the
turbulence + noise sets. The nominal points are the front: at each effort level, the best
ITAE a PID reaches. A controller lies on or below the front when its ITAE is no worse than
the front's at its own effort (:func:`front_itae_at`, log-log interpolation between points).

Writes ``pid_front.json`` beside the other results and prints its path::

    python benchmarks/pid/pid_front.py            # 7 weights, a few minutes on 2 cores
    python benchmarks/pid/pid_front.py --quick    # 2 weights, tiny DE (smoke test)
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.pid.gain_tuning import pid_objective, tune_pid
from benchmarks.table_registry import TableSpec
from envs.evaluation import evaluate
from envs.pid import PIDController

EFFORT_WEIGHTS = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0)
#: Wider than the baseline tuning's bounds (``gain_tuning.DEFAULT_GAIN_BOUNDS``, kp <= 20), so
#: that the small weights find the fast, high-effort end of the front instead of a bound.
FRONT_GAIN_BOUNDS: dict[str, tuple[float, float]] = {
    "kp": (0.05, 200.0),
    "ki": (0.001, 200.0),
    "kd": (0.01, 100.0),
}
FRONT_SETS = ("nominal", "turbulence_noise")


def front_point(gains: dict[str, float], sets: Sequence[str] = FRONT_SETS) -> dict[str, Any]:
    """Mean ITAE, effort, RMS error and terminations of one PID on each set."""
    report = evaluate(PIDController(**gains), sets=sets)
    out = {}
    for name, r in report.items():
        agg = r["aggregate"]
        out[name] = {"itae_deg_s2": agg["itae_deg_s2"]["mean"],
                     "control_effort_rad": agg["control_effort_rad"]["mean"],
                     "rms_error_deg": agg["rms_error_deg"]["mean"],
                     "n_terminated": r["n_terminated"]}
    return out


def front_itae_at(front: Sequence[dict[str, Any]], effort_rad: float,
                  set_name: str = "nominal") -> float | None:
    """The front's ITAE at an effort, interpolated linearly in log-log between its points.

    The front is the lower envelope: only points not dominated by another (less effort and
    less ITAE) count. ``None`` outside the front's effort range (no PID was tuned there).

    :param front: the ``points`` of ``pid_front.json``.
    :param effort_rad: the effort sum|d dE| (rad) to read the front at.
    :param set_name: the set whose points form the front.
    """
    pts = sorted((p[set_name]["control_effort_rad"], p[set_name]["itae_deg_s2"]) for p in front)
    hull: list[tuple[float, float]] = []
    for e, i in pts:  # keep points whose ITAE beats every point of less effort
        if not hull or i < hull[-1][1]:
            hull.append((e, i))
    if not hull or not (hull[0][0] <= effort_rad <= hull[-1][0]):
        return None
    if len(hull) == 1:
        return hull[0][1]
    le, li = np.log([e for e, _ in hull]), np.log([i for _, i in hull])
    return float(math.exp(np.interp(math.log(effort_rad), le, li)))


def front_markdown(data: dict[str, Any]) -> str:
    """The docs' PID-front table, rendered from ``pid_front.json``."""
    lines = ["| effort weight | kp | ki | kd | nominal ITAE (deg s²) | nominal effort (rad) "
             "| turb.+noise ITAE | turb.+noise effort (rad) |", "|---|---|---|---|---|---|---|---|"]
    for p in sorted(data["points"], key=lambda p: p["effort_weight"]):
        g, nom, tn = p["gains"], p["nominal"], p["turbulence_noise"]
        lines.append(f"| {p['effort_weight']:g} | {g['kp']:.4g} | {g['ki']:.4g} | {g['kd']:.4g} "
                     f"| {nom['itae_deg_s2']:.4g} | {nom['control_effort_rad']:.4g} "
                     f"| {tn['itae_deg_s2']:.4g} | {tn['control_effort_rad']:.4g} |")
    lines += ["", f"{data['method']}; gain bounds {data['bounds']}; "
              f"{data['wall_time_s']:.0f} s (`python benchmarks/pid/pid_front.py`)."]
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("pid-front", "pid_front.json", front_markdown)]


def _qualified(function: Any) -> str:
    """``module.name`` of a function, for the record (it follows the function if it moves)."""
    return f"{function.__module__}.{function.__qualname__}"


def run_front(weights: Sequence[float], maxiter: int, popsize: int, seed: int) -> list[dict]:
    points = []
    for w in weights:
        tuned = tune_pid(effort_weight=w, bounds=FRONT_GAIN_BOUNDS, seed=seed, maxiter=maxiter,
                         popsize=popsize)
        point = {"effort_weight": w, "gains": tuned["gains"], "objective": tuned["objective"],
                 "n_evaluations": tuned["n_evaluations"], "converged": tuned["converged"],
                 "tuning_wall_time_s": round(tuned["wall_time_s"], 2),
                 **front_point(tuned["gains"])}
        points.append(point)
        nom = point["nominal"]
        print(f"weight {w:g}: ITAE {nom['itae_deg_s2']:.4f} deg s^2, effort "
              f"{nom['control_effort_rad']:.4f} rad, gains {tuned['gains']}", flush=True)
    return points


def main(argv: list[str] | None = None) -> Path:
    from benchmarks.results_io import RESULTS_DIR, machine_load, write_json

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--weights", type=float, nargs="+", default=list(EFFORT_WEIGHTS))
    p.add_argument("--maxiter", type=int, default=40)
    p.add_argument("--popsize", type=int, default=12)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="the extreme weights, 3 generations")
    p.add_argument("--out", type=Path, default=RESULTS_DIR / "pid_front.json")
    args = p.parse_args(argv)
    weights = [min(args.weights), max(args.weights)] if args.quick else args.weights
    maxiter, popsize = (3, 4) if args.quick else (args.maxiter, args.popsize)
    t0 = time.perf_counter()
    load = machine_load()
    points = run_front(weights, maxiter, popsize, args.seed)
    data = {
        "benchmark": "pid_front",
        "objective": "mean nominal-set ITAE (deg s^2) + effort_weight * mean sum|d dE| (rad) "
                     f"+ 1000 * fraction terminated ({_qualified(pid_objective)})",
        "method": f"{_qualified(tune_pid)}, differential evolution, seed={args.seed}, "
                  f"maxiter={maxiter}, popsize={popsize}",
        "bounds": {k: list(v) for k, v in FRONT_GAIN_BOUNDS.items()},
        "sets": list(FRONT_SETS),
        "points": points,
        "load_before": load,
        "load_after": machine_load(),
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }
    return write_json(args.out, data)


if __name__ == "__main__":
    main()
