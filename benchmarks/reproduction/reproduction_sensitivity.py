"""Does the paper-MDP reproduction depend on the batch size or the seed?

Trains the ``paper_mdp`` formulation for its full 20,000 episodes with several numbers of
parallel envs (each env step of a batch updates the table from the table as it was before
the step, so the batch size changes the learning dynamics) and several seeds, and records
for each run the first positive trailing-mean episode and the nominal-set ITAE,
steady-state error and reversals of the greedy and FAA controllers, beside the tuned
PID's. Writes ``benchmarks/results/reproduction_sensitivity.json``.

Usage: ``python benchmarks/reproduction/reproduction_sensitivity.py [--n-envs 50 200 1000]
[--seeds 0 1 2] [--episodes 20000]``
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from benchmarks.controller_evaluation import evaluate_controller, mean_metric, reduced_sets
from benchmarks.controllers import pid_controller
from benchmarks.results_io import RESULTS_DIR, write_json
from benchmarks.training import (
    faa_controller,
    first_positive_episode,
    greedy_controller,
    train_formulation,
)
from experiments.formulations import get_formulation

METRICS = ("itae_deg_s2", "steady_state_error_deg", "reversals_per_s")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--n-envs", type=int, nargs="+", default=[50, 200, 1000])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--episodes", type=int, default=None)
    p.add_argument("--window", type=int, default=100)
    p.add_argument("--out", type=Path, default=RESULTS_DIR / "reproduction_sensitivity.json")
    args = p.parse_args(argv)
    sets = reduced_sets(["nominal"], None, None)
    pid, _ = evaluate_controller(pid_controller(), sets)
    runs = []
    # Batch sizes at seed 0, then the other seeds at the reproduction's default batch (200).
    grid = [(n, args.seeds[0]) for n in args.n_envs] + [(200, s) for s in args.seeds[1:]]
    for n_envs, seed in grid:
        run = train_formulation(
            "paper_mdp", get_formulation("paper_mdp"), args.episodes, n_envs, seed
        )
        row = {
            **run.record(),
            "first_positive_episode": first_positive_episode(
                run.episode_returns, args.window
            ),
        }
        for c in (greedy_controller("MDP", run), faa_controller("MDP+FAA", run)):
            m, _ = evaluate_controller(c, sets)
            row[c.label] = {k: mean_metric(m, "nominal", k) for k in METRICS}
        runs.append(row)
        print(n_envs, seed, row["first_positive_episode"], row["MDP+FAA"], flush=True)
    data = {
        "benchmark": "reproduction_sensitivity",
        "command": " ".join(
            ["python", "benchmarks/reproduction/reproduction_sensitivity.py",
             *(argv or sys.argv[1:])]
        ),
        "window": args.window,
        "pid_nominal": {k: mean_metric(pid, "nominal", k) for k in METRICS},
        "runs": runs,
    }
    write_json(args.out, data)
    return data


if __name__ == "__main__":
    main()
