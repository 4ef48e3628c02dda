"""Tune the PID baseline and record it in ``benchmarks/results/pid.json``.

For each control-effort weight of a small grid,
:func:`benchmarks.pid.gain_tuning.tune_pid` minimises ``mean ITAE + weight * mean sum|d dE|``
over the nominal evaluation set by differential evolution. The weight is then chosen by a
rule, not by eye: the smallest weight whose optimum

* never saturates the elevator on the nominal set, and
* keeps every single-step elevator change below the paper's rate limit (Eq. 11,
  0.1 rad) divided by 1.3, so that 10 % sensor noise at 3 sigma still stays under it.

Small weights give near bang-bang controllers (first-step kicks into saturation); the rule
picks the fastest controller that is still gentle. The chosen gains, the whole weight scan
and the metrics of the chosen PID on the nominal set go to the JSON file, a plot of its
nominal rollouts beside it (``pid_nominal.png``). Paste the gains into
``envs.pid.TUNED_GAINS`` (a test checks they agree).

Usage: ``python benchmarks/pid/tune_pid.py [--maxiter 40] [--popsize 12] [--seed 0]``
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from benchmarks.pid.gain_tuning import tune_pid
from benchmarks.results_io import RESULTS_DIR
from benchmarks.table_registry import TableSpec
from envs.evaluation import NoControl, evaluate, rollout
from envs.pid import PIDController
from envs.plots import plot_rollouts

WEIGHT_GRID = (0.5, 1.0, 2.0, 3.0, 5.0)
PAPER_RATE_LIMIT_RAD = 0.1
NOISE_MARGIN = 1.3  # 10 % multiplicative noise at 3 sigma


def gentleness(gains: dict[str, float]) -> dict[str, float]:
    """Largest elevator step and saturated fraction of the PID on the nominal set."""
    trajs = rollout(PIDController(**gains), "nominal")
    d_de = np.abs(np.diff(trajs.delta_e_rad, axis=1))
    return {
        "max_step_change_rad": float(np.nanmax(d_de)),
        "clipped_fraction": float(np.mean(trajs.action_clipped[:, 1:])),
    }


def pid_markdown(data: dict) -> str:
    """The README's PID block, rendered from ``pid.json``."""
    g, agg = data["gains"], data["nominal"]["aggregate"]

    def mean(key: str) -> str:
        v = agg[key]["mean"]
        return "–" if v is None else f"{v:.4g}"

    lines = [
        f"Gains **kp = {g['kp']:.4g}, ki = {g['ki']:.4g}, kd = {g['kd']:.4g}** "
        f"(rad of elevator per rad of error, per rad s, per rad/s of pitch rate), found by "
        f"{data['method']}; objective: {data['objective_definition']}, effort weight "
        f"{data['effort_weight']:g} ({data['weight_rule']}).",
        "",
        "| nominal set (means over 20 ICs) | rise (s) | overshoot (%) | settling 2 % (s) "
        "| SSE (deg) | ITAE (deg s²) | effort (rad) | reversals/s |",
        "|---|---|---|---|---|---|---|---|",
        f"| tuned PID | {mean('rise_time_s')} | {mean('overshoot_pct')} | "
        f"{mean('settling_time_s')} | {mean('steady_state_error_deg')} | {mean('itae_deg_s2')} "
        f"| {mean('control_effort_rad')} | {mean('reversals_per_s')} |",
    ]
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("pid", "pid.json", pid_markdown)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maxiter", type=int, default=40)
    parser.add_argument("--popsize", type=int, default=12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=RESULTS_DIR / "pid.json")
    args = parser.parse_args()

    start = time.perf_counter()
    scan = []
    for weight in WEIGHT_GRID:
        result = tune_pid(
            effort_weight=weight, seed=args.seed, maxiter=args.maxiter, popsize=args.popsize
        )
        result.update(gentleness(result["gains"]))
        scan.append(result)
        print(
            f"weight {weight:4.1f}: gains {result['gains']}, objective {result['objective']:.4f}, "
            f"max |d dE| {result['max_step_change_rad']:.4f} rad, "
            f"clipped {result['clipped_fraction']:.3f}, {result['wall_time_s']:.1f} s"
        )
    limit = PAPER_RATE_LIMIT_RAD / NOISE_MARGIN
    gentle = [r for r in scan if r["max_step_change_rad"] < limit and r["clipped_fraction"] == 0]
    if not gentle:
        raise RuntimeError(f"no weight in {WEIGHT_GRID} gives a gentle optimum; widen the grid")
    chosen = gentle[0]

    metrics = evaluate(PIDController(**chosen["gains"]), sets=("nominal",))["nominal"]
    no_control = evaluate(NoControl(), sets=("nominal",))["nominal"]["aggregate"]
    plot_path = args.out.with_name("pid_nominal.png")
    plot_rollouts(
        {
            "PID (tuned)": rollout(PIDController(**chosen["gains"]), "nominal"),
            "no control (trim)": rollout(NoControl(), "nominal"),
        },
        str(plot_path),
        title="Nominal set: tuned PID vs trimmed flight with no control",
    )
    record = {
        "gains": chosen["gains"],
        "objective": chosen["objective"],
        "effort_weight": chosen["effort_weight"],
        "objective_definition": (
            "mean over the nominal set's 20 initial pitch angles of ITAE (deg s^2) "
            "+ effort_weight * sum|d dE| (rad) + 1000 * fraction of terminated episodes"
        ),
        "weight_rule": (
            f"smallest weight of {list(WEIGHT_GRID)} whose optimum never saturates and keeps "
            f"max |d dE| < {PAPER_RATE_LIMIT_RAD} / {NOISE_MARGIN} = {limit:.4f} rad"
        ),
        "method": chosen["method"],
        "bounds": chosen["bounds"],
        "converged": chosen["converged"],
        "n_evaluations": chosen["n_evaluations"],
        "max_step_change_rad": chosen["max_step_change_rad"],
        "weight_scan": scan,
        "nominal": metrics,
        "no_control_nominal_aggregate": no_control,
        "plot": plot_path.name,
        "wall_time_s": time.perf_counter() - start,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=2) + "\n")
    agg = metrics["aggregate"]
    print(
        f"chosen weight {chosen['effort_weight']}: gains {chosen['gains']}; nominal mean ITAE "
        f"{agg['itae_deg_s2']['mean']:.4f} deg s^2, overshoot {agg['overshoot_pct']['mean']:.2f} %,"
        f" settling {agg['settling_time_s']['mean']} s"
    )
    print(args.out)


if __name__ == "__main__":
    main()
