"""The tuning study: a study of a useful budget, then its best parameters against the presets.

    nice -n 10 python benchmarks/tuning_study/tuning_benchmark.py --minutes 25 --timesteps 10000000

1. runs (or continues) a study with ``tuning/optimize.py`` for ``--minutes``;
2. retrains the best parameters and each ``--compare-presets`` reward preset (with the
   paper's TabularQ preset and FAA sigma) with the same budget, on seeds other than the
   tuning seed, and scores them with the study's metric; the tuned PID is scored too;
3. writes ``benchmarks/results/tuning.json`` (+ the best parameters as
   ``tuning_best_params.json`` and the study's PNGs as ``tuning_*.png`` beside it);
   ``python benchmarks/tables.py`` renders the documentation's block from it.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import time
from typing import Any

import numpy as np

from benchmarks.common import RESULTS_DIR
from envs.task import make_task_config
from experiments.params import TrialSpec, encode_tabularq_kwargs, load_param_file
from tuning import optimize
from tuning.objective import ObjectiveConfig, score_controller, train_and_score

METRIC = ("mean ITAE (deg s²) + effort_weight · mean Σ|ΔδE| (rad) + 1000 · terminated "
          "fraction of the FAA policy")


def _mean_parts(runs: list[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    return {s: {k: float(np.mean([r[s][k] for r in runs])) for k in runs[0][s]}
            for s in runs[0]}


def evaluate_spec(spec: TrialSpec, config: ObjectiveConfig, seeds: list[int],
                  sets: tuple[str, ...]) -> dict[str, Any]:
    """Retrain ``spec`` on each seed; score on the study's sets, report ``sets``."""
    scores, parts = [], []
    for seed in seeds:
        t0 = time.time()
        score, _, model = train_and_score(spec, config, seed=seed)
        _, p = score_controller(model.faa_policy(), sets, spec.task_kwargs,
                                config.effort_weight)
        scores.append(score)
        parts.append(p)
        print(f"  seed {seed}: score {score:.4g} ({time.time() - t0:.0f} s)", flush=True)
    return {"scores": scores, "score_mean": float(np.mean(scores)),
            "score_std": float(np.std(scores)), "parts_mean": _mean_parts(parts),
            "parts_per_seed": parts}


def pid_row(config: ObjectiveConfig, sets: tuple[str, ...]) -> dict[str, Any]:
    from envs.pid import PIDController

    score, _ = score_controller(PIDController.tuned(), config.eval_sets, None,
                                config.effort_weight)
    _, parts = score_controller(PIDController.tuned(), sets, None, config.effort_weight)
    return {"scores": [score], "score_mean": score, "score_std": 0.0, "parts_mean": parts,
            "note": "tuned PID (envs.pid.PIDController.tuned()), no training"}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=25.0, help="study wall-time limit")
    p.add_argument("--timesteps", type=int, default=10_000_000, help="env steps per trial")
    p.add_argument("--n-trials", type=int, default=1000, help="upper bound on trials")
    p.add_argument("--study-name", default="benchmark")
    p.add_argument("--run-dir", default="runs/tuning")
    p.add_argument("--groups", default="reward,bins,schedules,faa,actions")
    p.add_argument("--eval-sets", default="nominal")
    p.add_argument("--n-evals", type=int, default=8)
    p.add_argument("--prune-warmup-evals", type=int, default=4)
    p.add_argument("--report-sets", default="nominal,turbulence_noise",
                   help="sets whose ITAE/effort the comparison reports")
    p.add_argument("--seeds", default="1,2,3", help="retraining seeds of the comparison")
    p.add_argument("--compare-presets", default="paper,tracking",
                   help="envs.reward presets retrained with the paper's TabularQ preset")
    p.add_argument("--out", default=str(RESULTS_DIR / "tuning.json"))
    p.add_argument("--skip-study", action="store_true", help="only redo the comparison")
    args = p.parse_args(argv)

    out = pathlib.Path(args.out)
    best_out = out.with_name("tuning_best_params.json")
    opt_argv = ["--n-trials", str(args.n_trials), "--timeout", str(args.minutes * 60),
                "--timesteps", str(args.timesteps), "--study-name", args.study_name,
                "--run-dir", args.run_dir, "--groups", args.groups,
                "--eval-sets", args.eval_sets, "--best-out", str(best_out),
                "--n-evals", str(args.n_evals),
                "--prune-warmup-evals", str(args.prune_warmup_evals)]
    t0 = time.time()
    # --skip-study: zero new trials, but the outputs (best, plots) are rewritten
    summary = optimize.main(opt_argv + (["--n-trials", "0"] if args.skip_study else []))
    wall_s = time.time() - t0
    if args.skip_study and out.exists():
        wall_s = json.loads(out.read_text())["study"]["wall_s"]
    config = optimize.objective_config(optimize.build_parser().parse_args(opt_argv))
    best_doc = load_param_file(best_out)
    seeds = [int(s) for s in args.seeds.split(",")]
    sets = tuple(dict.fromkeys([*config.eval_sets, *args.report_sets.split(",")]))

    rows: dict[str, Any] = {}
    print("best parameters:", flush=True)
    best_spec = TrialSpec(best_doc["task_kwargs"], best_doc["tabularq_kwargs"])
    rows["tuned (best trial)"] = evaluate_spec(best_spec, config, seeds, sets)
    for preset in args.compare_presets.split(","):
        print(f"reward preset {preset!r} + paper_mdp:", flush=True)
        spec = optimize.base_spec(preset, "paper_mdp", {})
        rows[f"preset: reward '{preset}' + paper_mdp"] = evaluate_spec(spec, config, seeds, sets)
    rows["PID (tuned)"] = pid_row(config, sets)

    plots = {}
    for name, path in summary["plots"].items():
        dst = out.with_name(f"tuning_{name}.png")
        shutil.copyfile(path, dst)
        plots[name] = str(dst)
    st = best_doc["study"]
    results = {
        "metric": METRIC,
        "study": {"name": st["name"], "storage": st["storage"], "n_trials": st["n_trials"],
                  "n_complete": st["n_complete"], "n_pruned": st["n_pruned"],
                  "n_failed": st["n_failed"], "best_trial": st["trial"],
                  "best_value": best_doc["score"], "wall_s": wall_s,
                  "sampler": "tpe", "pruner": "median", "groups": st["groups"],
                  "eval_sets": st["eval_sets"], "effort_weight": st["effort_weight"],
                  "total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                  "episode_steps": make_task_config(**config.base.task_kwargs).episode_steps,
                  "seed": config.seed},
        "best_params": {"task_kwargs": best_doc["task_kwargs"],
                        "tabularq_kwargs": encode_tabularq_kwargs(best_doc["tabularq_kwargs"]),
                        "optuna_params": st["optuna_params"]},
        "best_params_file": str(best_out),
        "comparison": {"seeds": seeds, "eval_sets": list(sets), "rows": rows},
        "plots": plots,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(out)


if __name__ == "__main__":
    main()
