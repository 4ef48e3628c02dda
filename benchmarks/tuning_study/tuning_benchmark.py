"""The tuning study: a two-objective robust study, then its chosen front point retrained
against the hand-made default formulation and the PID front.

    python benchmarks/tuning_study/tuning_benchmark.py     # about 55 min

(the defaults are the recorded run: ``--minutes 45 --groups faa,gamma,schedules``)

1. retrains the default formulation (``experiments.formulations.DEFAULT_FORMULATION``) on
   ``--seeds`` with the study's budget, scores the PID front (the effort-weight scan of
   ``benchmarks/results/pid_front.json``) and the tuned PID on the study's sets, and writes their
   (ITAE, effort) points to ``tuning_reference_points.json`` (the study's Pareto plot draws
   them);
2. runs (or continues) a study with ``tuning/optimize.py`` for ``--minutes``: objectives
   ITAE and effort (multi-objective TPE by default), the robust sets, every trial on 2
   training seeds, the ``--groups`` of the search space on top of the default formulation,
   whose own values are the first trial (``--enqueue-base``);
3. chooses a front point (:func:`choose_front_point`): of the front points whose study
   values dominate the default formulation's own trial in the study (the enqueued first
   trial, trained on the same seeds as every trial; the retrained point when the study has
   none), the one with the smallest ITAE + effort_weight * effort; when none does, the
   smallest ITAE + effort_weight * effort of the whole front. It retrains that point on the
   same fresh seeds and says whether it dominates the default formulation on (ITAE, effort)
   averaged over the robust sets, and by how much it falls short where it does not;
4. writes ``--out`` (default ``benchmarks/results/tuning_study.json``) with the trials,
   wall time, failed / retried / duplicate counts, the front, the rows, and copies the
   Pareto PNG and the parameter files beside it.

A smoke run (a couple of minutes): ``--smoke`` (tiny budget, 3 trials, nominal set,
results under ``runs/tuning_smoke/``).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import sys
import time
from typing import Any

import numpy as np

from benchmarks.common import RESULTS_DIR, repo_relative
from experiments.formulations import DEFAULT_FORMULATION
from experiments.params import TrialSpec, decode_tabularq_kwargs, load_param_file, save_params
from tuning import optimize
from tuning.objective import (
    ObjectiveConfig,
    objective_values,
    score_controller,
    train_and_score,
)

METRIC = ("itae = mean over sets of [mean ITAE (deg s²) + 1000 · terminated fraction]; "
          "effort = mean over sets of mean Σ|ΔδE| (rad); FAA policy of the learned table")


def _point(parts: dict[str, dict[str, float]]) -> list[float]:
    return objective_values(parts, ("itae", "effort"))


def retrain(spec: TrialSpec, config: ObjectiveConfig, seeds: list[int]) -> dict[str, Any]:
    """Retrain ``spec`` on each seed with the study's budget and score its FAA policy."""
    runs = []
    for seed in seeds:
        t0 = time.time()
        _, info, _ = train_and_score(spec, config, seed=seed)
        itae, effort = _point(info["parts"])
        runs.append({"seed": seed, "itae": itae, "effort": effort, "parts": info["parts"]})
        print(f"  seed {seed}: itae {itae:.4g}, effort {effort:.4g} "
              f"({time.time() - t0:.0f} s)", flush=True)
    return {"itae": float(np.mean([r["itae"] for r in runs])),
            "effort": float(np.mean([r["effort"] for r in runs])),
            "itae_sd": float(np.std([r["itae"] for r in runs])),
            "effort_sd": float(np.std([r["effort"] for r in runs])), "per_seed": runs}


def pid_front(config: ObjectiveConfig) -> list[dict[str, Any]]:
    """The tuned PID and the PID front (the gains of ``pid_front.json``, else the weight
    scan of ``pid.json``), scored again on the study's sets."""
    from envs.pid import TUNED_GAINS, PIDController

    gains = [("tuned", dict(TUNED_GAINS))]
    front_file, pid_file = RESULTS_DIR / "pid_front.json", RESULTS_DIR / "pid.json"
    if front_file.is_file():
        entries = json.loads(front_file.read_text())["points"]
    elif pid_file.is_file():
        entries = json.loads(pid_file.read_text()).get("weight_scan", [])
    else:
        entries = []
    for entry in entries:
        gains.append((f"weight {entry['effort_weight']}", entry["gains"]))
    rows = []
    for label, g in gains:
        _, parts = score_controller(PIDController(**g), config.eval_sets, None,
                                    config.effort_weight)
        itae, effort = _point(parts)
        rows.append({"label": label, "gains": g, "itae": itae, "effort": effort})
    return rows


def dominance(tuned: dict[str, float], ref: dict[str, float]) -> dict[str, Any]:
    """Whether ``tuned`` dominates ``ref`` on (itae, effort), and the ratios tuned / ref."""
    ratios = {k: tuned[k] / ref[k] if ref[k] else float("inf") for k in ("itae", "effort")}
    better_or_equal = all(tuned[k] <= ref[k] for k in ("itae", "effort"))
    strictly = any(tuned[k] < ref[k] for k in ("itae", "effort"))
    return {"dominates": bool(better_or_equal and strictly), "ratio": ratios,
            "shortfall": {k: max(0.0, r - 1.0) for k, r in ratios.items()}}


def choose_front_point(front: list[dict[str, Any]], reference: dict[str, float],
                       effort_weight: float) -> tuple[dict[str, Any], str]:
    """The front point to retrain, and why it was chosen.

    :param front: ``pareto.json``'s front entries (``values`` with ``itae`` and ``effort``)
    :param reference: the default formulation's ``itae`` and ``effort`` (its own trial
        in the study)
    :param effort_weight: weight of the effort in the tie-breaking score
    :return: ``(entry, reason)``: the smallest ``itae + effort_weight * effort`` among the
        entries that dominate ``reference`` in the study, else among all entries
    """
    if not front:
        raise ValueError("the study has no completed trial: no front point to choose")

    def weighted(entry: dict[str, Any]) -> float:
        return entry["values"]["itae"] + effort_weight * entry["values"]["effort"]

    dominating = [e for e in front if dominance(e["values"], reference)["dominates"]]
    if dominating:
        return min(dominating, key=weighted), "dominates the default formulation in the study"
    return min(front, key=weighted), "smallest weighted score (none dominates in the study)"


def spec_of(entry: dict[str, Any]) -> TrialSpec:
    """The :class:`TrialSpec` a front entry of ``pareto.json`` was trained with."""
    params = entry["params"]
    return TrialSpec(dict(params["task_kwargs"]),
                     decode_tabularq_kwargs(params["tabularq_kwargs"]),
                     dict(params.get("flight") or {}))


def _set_means(rows: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Per evaluation set, the mean over the retraining seeds of ITAE and effort."""
    runs = rows["per_seed"]
    return {name: {k: float(np.mean([r["parts"][name][k] for r in runs]))
                   for k in ("itae_deg_s2", "control_effort_rad")}
            for name in runs[0]["parts"]}


def _g(x: float) -> str:
    return f"{x:.3g}"


def study_markdown(data: dict[str, Any]) -> str:
    """The docs block of ``tuning_study.json``: the study, the verdict, the rows per set."""
    st, ret, verdict = data["study"], data["retrained"], data["tuned_vs_default"]
    tuned, default = ret["tuned"], ret["default_formulation"]
    lines = [
        f"Study `{st['name']}`: {st['n_trials']} trials ({st['n_complete']} complete, "
        f"{st['n_failed']} failed, {st['n_retried']} retried, {st['n_duplicates']} duplicates "
        f"not retrained) in {st['wall_s'] / 60:.1f} min, {st['workers']} worker(s), sampler "
        f"{st['sampler']}, groups {', '.join(st['groups'])} on top of "
        f"`{st['base_formulation']}`; {st['total_timesteps']:,} env steps per trial and seed "
        f"on {st['n_envs']} envs, training seeds {st['training_seeds_per_trial']}; sets "
        f"{', '.join(st['eval_sets'])}. Front: {st['front_size']} points; chosen trial "
        f"#{st['chosen_trial']} ({st['chosen_because']}). Whole benchmark "
        f"{data['wall_s'] / 60:.1f} min.",
        *([] if not st.get("base_trial") else [
            "", f"In the study (training seeds {st['training_seeds_per_trial']}), the default "
            f"formulation's own trial #{st['base_trial']['trial']} scored ITAE "
            f"{_g(st['base_trial']['values']['itae'])}, effort "
            f"{_g(st['base_trial']['values']['effort'])}; the chosen trial ITAE "
            f"{_g(st['chosen_values_in_study']['itae'])}, effort "
            f"{_g(st['chosen_values_in_study']['effort'])}."]),
        "",
        f"Retrained on fresh seeds {ret['seeds']} with the study's budget (mean ± sd over "
        "seeds; ITAE and effort are the means over the sets):",
        "",
        "| controller | ITAE (deg s²) | effort (rad) |",
        "|---|---:|---:|",
        f"| tuned (trial #{st['chosen_trial']}) | {_g(tuned['itae'])} ± {_g(tuned['itae_sd'])} "
        f"| {_g(tuned['effort'])} ± {_g(tuned['effort_sd'])} |",
        f"| hand-made `{st['base_formulation']}` | {_g(default['itae'])} ± "
        f"{_g(default['itae_sd'])} | {_g(default['effort'])} ± {_g(default['effort_sd'])} |",
    ]
    for row in ret["pid_front"]:
        lines.append(f"| PID {row['label']} | {_g(row['itae'])} | {_g(row['effort'])} |")
    word = "**dominates**" if verdict["dominates"] else "does **not** dominate"
    lines += ["", f"The tuned point {word} the hand-made default on (ITAE, effort): ratios "
              f"tuned / default {verdict['ratio']['itae']:.3f} (ITAE) and "
              f"{verdict['ratio']['effort']:.3f} (effort). PID points it dominates: "
              f"{', '.join(data['tuned_dominates_pids']) or 'none'}; PID points that dominate "
              f"it: {', '.join(data['pids_dominating_tuned']) or 'none'}.", "",
              "Per set (means over the retraining seeds):", "",
              "| set | tuned ITAE | default ITAE | tuned effort | default effort |",
              "|---|---:|---:|---:|---:|"]
    t_sets, d_sets = _set_means(tuned), _set_means(default)
    for name, t in t_sets.items():
        d = d_sets[name]
        lines.append(f"| {name} | {_g(t['itae_deg_s2'])} | {_g(d['itae_deg_s2'])} | "
                     f"{_g(t['control_effort_rad'])} | {_g(d['control_effort_rad'])} |")
    params = ", ".join(f"`{k}` {_g(v) if isinstance(v, float) else v}"
                       for k, v in st.get("chosen_optuna_params", {}).items())
    lines += ["", f"The chosen trial's parameters: {params}."]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=45.0, help="study wall-time limit")
    p.add_argument("--timesteps", type=int, default=8_000_000,
                   help="env steps per trial and training seed (and per retraining)")
    p.add_argument("--n-envs", type=int, default=4096)
    p.add_argument("--n-trials", type=int, default=1000, help="upper bound on trials")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--study-name", default="robust_pareto")
    p.add_argument("--storage", default=None, help="default: a journal file in --run-dir")
    p.add_argument("--run-dir", default="runs/tuning")
    p.add_argument("--formulation", default=DEFAULT_FORMULATION,
                   help="the hand-made base and the row the tuned point must dominate")
    p.add_argument("--groups", default="faa,gamma,schedules",
                   help="tuned groups (all: every group; see tuning/search_space.py)")
    p.add_argument("--eval-sets", default="robust")
    p.add_argument("--sampler", default="tpe", help="tpe (multi-objective TPE) or nsga2")
    p.add_argument("--n-evals", type=int, default=4)
    p.add_argument("--seeds", default="100,101,102", help="fresh retraining seeds")
    p.add_argument("--out", default=str(RESULTS_DIR / "tuning_study.json"))
    p.add_argument("--skip-study", action="store_true", help="only redo the comparison")
    p.add_argument("--smoke", action="store_true",
                   help="a couple of minutes: tiny budget, 3 trials, nominal set, output "
                        "under runs/tuning_smoke/")
    return p


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    if args.smoke:
        args.minutes, args.timesteps, args.n_envs, args.n_trials = 3.0, 20480, 256, 3
        args.eval_sets, args.seeds, args.n_evals = "nominal", "100,101", 2
        args.run_dir, args.study_name = "runs/tuning_smoke", "smoke"
        args.out = "runs/tuning_smoke/tuning_study.json"
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"journal:{pathlib.Path(args.run_dir) / args.study_name}.log"
    best_out = out.with_name(out.stem + "_best_params.json")
    opt_argv = ["--objectives", "itae,effort", "--sampler", args.sampler,
                "--n-trials", str(args.n_trials), "--timeout", str(args.minutes * 60),
                "--timesteps", str(args.timesteps), "--n-envs", str(args.n_envs),
                "--study-name", args.study_name, "--storage", storage,
                "--run-dir", args.run_dir, "--formulation", args.formulation,
                "--groups", args.groups, "--eval-sets", args.eval_sets,
                "--n-evals", str(args.n_evals), "--best-out", str(best_out),
                "--workers", str(args.workers), "--no-tensorboard", "--enqueue-base"]
    config = optimize.check_args(optimize.build_parser().parse_args(opt_argv))
    seeds = [int(s) for s in args.seeds.split(",")]
    t_start = time.time()

    print(f"default formulation {args.formulation!r}, seeds {seeds}:", flush=True)
    preset = retrain(config.base, config, seeds)
    pids = pid_front(config)
    refs = {"eval_sets": list(config.eval_sets), "effort_weight": config.effort_weight,
            "points": {"PID front": [[r["itae"], r["effort"]] for r in pids],
                       f"hand-made '{args.formulation}' (retrained)":
                           [[preset["itae"], preset["effort"]]]}}
    refs_path = out.with_name("tuning_reference_points.json")
    refs_path.write_text(json.dumps(refs, indent=2) + "\n")  # the Pareto plot draws these
    opt_argv += ["--reference-points", str(refs_path)]

    t0 = time.time()
    extra = ["--outputs-only"] if args.skip_study else []
    summary = optimize.main(opt_argv + extra)
    study_wall_s = time.time() - t0
    front = json.loads(pathlib.Path(summary["pareto"]).read_text())
    # the default's own trial was trained on the study's seeds, as every front point was
    base = front.get("base_trial")
    reference = base["values"] if base else preset
    chosen, reason = choose_front_point(front["front"], reference, config.effort_weight)
    chosen_path = out.with_name(out.stem + "_chosen_params.json")
    spec = spec_of(chosen)
    save_params(chosen_path, spec.task_kwargs, spec.tabularq_kwargs, flight=spec.flight,
                training={"total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                          "seeds": seeds},
                study={"name": args.study_name, "trial": chosen["trial"], "chosen": reason,
                       "values": chosen["values"], "optuna_params": chosen["optuna_params"]})

    print(f"chosen front point #{chosen['trial']} ({reason}), seeds {seeds}:", flush=True)
    tuned = retrain(spec, config, seeds)
    vs_preset = dominance(tuned, preset)
    dominating_pids = [r["label"] for r in pids if dominance(tuned, r)["dominates"]]
    dominated_by_pids = [r["label"] for r in pids if dominance(r, tuned)["dominates"]]

    pareto_png = out.with_name(out.stem + "_pareto.png")
    shutil.copyfile(summary["plots"]["pareto"], pareto_png)
    st = load_param_file(best_out)["study"]
    results = {
        "metric": METRIC,
        "command": " ".join(["python benchmarks/tuning_study/tuning_benchmark.py",
                             *(sys.argv[1:] if argv is None else argv)]),
        "study": {"name": st["name"], "storage": st["storage"], "n_trials": st["n_trials"],
                  "n_complete": st["n_complete"], "n_pruned": st["n_pruned"],
                  "n_failed": st["n_failed"], "n_retried": st["n_retried"],
                  "n_duplicates": st["n_duplicates"],
                  # this run's study time; with --skip-study, the stored trials' span
                  "wall_s": st.get("span_s") if args.skip_study else study_wall_s,
                  "sampler": args.sampler, "workers": args.workers, "groups": st["groups"],
                  "eval_sets": st["eval_sets"], "effort_weight": st["effort_weight"],
                  "total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                  "training_seeds_per_trial": config.train_seeds,
                  "base_formulation": args.formulation,
                  "front_size": len(front["front"]), "chosen_trial": chosen["trial"],
                  "chosen_because": reason, "chosen_values_in_study": chosen["values"],
                  "chosen_values_worst_seed": chosen.get("values_worst_seed"),
                  "chosen_optuna_params": chosen["optuna_params"],
                  "base_trial": base},
        "front": [{"trial": p["trial"], **p["values"]} for p in front["front"]],
        "retrained": {"seeds": seeds, "tuned": tuned, "default_formulation": preset,
                      "pid_front": pids},
        "tuned_vs_default": vs_preset,
        "tuned_dominates_pids": dominating_pids,
        "pids_dominating_tuned": dominated_by_pids,
        "best_params_file": repo_relative(best_out),
        "chosen_params_file": repo_relative(chosen_path),
        "plots": {"pareto": repo_relative(pareto_png)},
        "wall_s": time.time() - t_start,
    }
    out.write_text(json.dumps(results, indent=2) + "\n")
    verdict = ("dominates" if vs_preset["dominates"] else
               "does not dominate (ratios tuned/default: itae "
               f"{vs_preset['ratio']['itae']:.3g}, effort {vs_preset['ratio']['effort']:.3g})")
    print(f"tuned point {verdict} the default formulation; PIDs it dominates: "
          f"{dominating_pids}; PIDs that dominate it: {dominated_by_pids}")
    print(out)
    return results


if __name__ == "__main__":
    main()
