"""The tuning study: a scale-free two-objective study of the mission's groups, its top front
points re-evaluated on fresh seeds, the choice registered as the formulation ``tuned``.

    python benchmarks/tuning_study/tuning_benchmark.py            # 60 min study, 2 workers,
                                                                  # then the re-evaluation
    python benchmarks/tuning_study/tuning_benchmark.py --smoke    # a few minutes, tiny budget

1. runs (or continues) a study with ``tuning/optimize.py`` for ``--minutes``: objectives
   ``itae_ratio`` and ``effort_ratio`` (per set the ratio to the tuned PID's, geometric mean
   over the robust sets; envelope exits a constraint), multi-objective TPE, ``--train-seeds``
   training seeds per trial (mean the value, worst recorded), the two-objective median
   pruner on intermediate evaluations, the ``--groups`` (default the reward weights, the bins,
   the state, the elevator cost and the flight-only FAA group) on top of the hand-made
   default formulation, whose own values are the first trial (``--enqueue-base``), and
   ``--flight-variants`` flight-only trials after each trial that trained, flown from the
   table cache;
2. re-evaluates the ``--n-points`` feasible points closest to beating the hand-made
   default's own trial (the smallest margin, the largest ratio of a point's values to the
   default's; :func:`tuning.selection.top_candidates`) and the hand-made default on
   ``--fresh-seeds`` the study never trained on, and chooses on those numbers only
   (:mod:`tuning.selection`);
3. flies the chosen point's and the default's fresh-seed tables (from the cache, no
   training) on the target sets (undisturbed: nominal, servo, take-off, off-design;
   disturbed: the turbulence, noise and variable-reference sets) and checks the flyable
   targets against the tuned PID there;
4. writes ``--out`` (default ``benchmarks/results/tuning_scale_free.json``) and the chosen
   point's parameter file beside it; with ``--register`` (never with ``--smoke``) also
   ``experiments/tuned_params.json``, which ``experiments.formulations`` registers as
   ``tuned`` and makes the default only when the chosen point dominated the hand-made
   default on the fresh seeds on both objectives without an envelope exit.

The earlier raw-objective studies' result files (``tuning_study*.json``) are rendered by
:func:`study_markdown`.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time
from typing import Any

import numpy as np

from benchmarks.results_io import RESULTS_DIR, repo_relative
from benchmarks.table_registry import TableSpec
from envs.flight_policy import flown_with
from experiments.formulations import HAND_MADE_DEFAULT, TUNED_PARAMS_FILE
from experiments.params import TrialSpec, decode_tabularq_kwargs, save_params
from sb3_tabq.persistence import atomic_write_bytes, atomic_write_text
from tuning import objective as objective_module
from tuning import optimize, selection
from tuning import study as study_lib
from tuning.report import render_markdown as render_tuning_markdown

#: undisturbed target sets: ITAE <= the PID's, effort <= 1.5 x the PID's
UNDISTURBED_TARGET_SETS = ("nominal", "servo", "takeoff", "offdesign_altitude_3km",
                           "offdesign_altitude_6km", "offdesign_airspeed_145",
                           "offdesign_airspeed_175")
#: disturbed target sets: ITAE and effort <= the PID's
DISTURBED_TARGET_SETS = ("turbulence_noise", "tracking_disturbed", "servo_turbulence_noise",
                         "servo_tracking_disturbed")
#: bounds on the ratios to the tuned PID: (ITAE, effort) per kind of set
TARGET_BOUNDS = {"undisturbed": (1.0, 1.5), "disturbed": (1.0, 1.0)}
#: the worst fresh seed may exceed each bound by this factor
WORST_SEED_SLACK = 1.25
#: off design, the steady-state error bound (deg, mean over the fresh seeds)
OFF_DESIGN_STEADY_STATE_DEG = 0.05
METRIC = ("itae_ratio, effort_ratio = geometric mean over the sets of (mean ITAE, mean "
          "Σ|ΔδE|) / the tuned PID's on that set; envelope exits a constraint; FAA policy of "
          "the learned table as the spec flies it")


def target_sets() -> tuple[str, ...]:
    """The target sets ``envs.evaluation`` defines."""
    from envs.evaluation import EVALUATION_SETS

    return tuple(s for s in (*UNDISTURBED_TARGET_SETS, *DISTURBED_TARGET_SETS)
                 if s in EVALUATION_SETS)


def steady_state_error_deg(controller: Any, set_name: str, task_kwargs: dict[str, Any]) -> float:
    """Mean over the set's initial conditions of the steady-state error (deg)."""
    from envs.evaluation import controller_interface, rollout, trajectory_metrics

    trajs = rollout(controller, set_name, controller_interface(task_kwargs))
    return float(np.mean([trajectory_metrics(trajs, i)["steady_state_error_deg"]
                          for i in range(trajs.num_envs)]))


def fly_targets(spec: TrialSpec, config: objective_module.ObjectiveConfig,
                seeds: list[int], cache: Any) -> dict[str, Any]:
    """The fresh-seed tables of ``spec`` (cached, trained only when missing) flown on the
    target sets: per set and seed the ratios of ITAE and effort to the tuned PID's, and off
    design the steady-state error."""
    sets = target_sets()
    run = objective_module.ObjectiveConfig(
        total_timesteps=config.total_timesteps, n_envs=config.n_envs, n_evals=1,
        eval_sets=sets, effort_weight=config.effort_weight, seed=config.seed,
        base=config.base, groups=config.groups, objectives=config.objectives)
    pid = objective_module.reference_parts(sets)
    per_set: dict[str, dict[str, list[float]]] = {
        s: {"itae_ratio": [], "effort_ratio": [], "exit_fraction": [],
            "steady_state_error_deg": []} for s in sets}
    for seed in seeds:
        _, info, model = objective_module.train_and_score(spec, run, seed=seed, cache=cache)
        for s in sets:
            part, ref = info["parts"][s], pid[s]
            per_set[s]["itae_ratio"].append(part["itae_deg_s2"] / ref["itae_deg_s2"])
            per_set[s]["effort_ratio"].append(part["control_effort_rad"]
                                              / ref["control_effort_rad"])
            per_set[s]["exit_fraction"].append(part["terminated_fraction"])
            if s.startswith("offdesign_"):
                per_set[s]["steady_state_error_deg"].append(steady_state_error_deg(
                    flown_with(model.faa_policy(), spec.flight), s, spec.task_kwargs))
    return per_set


def check_targets(per_set: dict[str, dict[str, list[float]]]) -> dict[str, Any]:
    """The flyable targets on the mean of the fresh seeds, and on the worst seed within
    :data:`WORST_SEED_SLACK` of each bound; off design a steady-state error below
    :data:`OFF_DESIGN_STEADY_STATE_DEG` on the mean."""
    rows, all_met = {}, True
    for s, v in per_set.items():
        kind = "undisturbed" if s in UNDISTURBED_TARGET_SETS else "disturbed"
        itae_bound, effort_bound = TARGET_BOUNDS[kind]
        mean_itae, mean_effort = float(np.mean(v["itae_ratio"])), float(np.mean(v["effort_ratio"]))
        worst_itae, worst_effort = float(max(v["itae_ratio"])), float(max(v["effort_ratio"]))
        met = (mean_itae <= itae_bound and mean_effort <= effort_bound
               and worst_itae <= WORST_SEED_SLACK * itae_bound
               and worst_effort <= WORST_SEED_SLACK * effort_bound
               and max(v["exit_fraction"]) == 0.0)
        sse = v["steady_state_error_deg"]
        if sse:
            met = met and float(np.mean(sse)) < OFF_DESIGN_STEADY_STATE_DEG
        rows[s] = {"kind": kind, "itae_ratio_mean": mean_itae, "itae_ratio_worst": worst_itae,
                   "effort_ratio_mean": mean_effort, "effort_ratio_worst": worst_effort,
                   "bounds": [itae_bound, effort_bound],
                   "steady_state_error_deg_mean": float(np.mean(sse)) if sse else None,
                   "met": bool(met)}
        all_met = all_met and met
    return {"sets": rows, "all_met": bool(all_met)}


def tuned_params_record(result: dict[str, Any], chosen: dict[str, Any]) -> dict[str, Any]:
    """The ``study.selection`` record of the tuned parameter file: what
    ``experiments.formulations.register_tuned`` reads to decide the default."""
    wins = bool(result["dominates_reference"])
    ref, fresh = result["reference"], chosen["fresh"]
    verdict = (f"dominated {HAND_MADE_DEFAULT} on fresh seeds {result['fresh_seeds']}"
               if wins else f"did not dominate {HAND_MADE_DEFAULT} on fresh seeds "
                            f"{result['fresh_seeds']}")
    return {"dominates_default": wins, "verdict": verdict, "reference": HAND_MADE_DEFAULT,
            "objectives": result["objectives"], "fresh_seeds": result["fresh_seeds"],
            "chosen_mean": fresh["mean"], "chosen_worst": fresh["worst"],
            "chosen_exit_fraction": fresh["exit_fraction"], "reference_mean": ref["mean"],
            "reference_exit_fraction": ref["exit_fraction"], "reason": result["reason"]}


def write_chosen(path: pathlib.Path, result: dict[str, Any], config: Any,
                 study_name: str) -> pathlib.Path | None:
    """Write the chosen candidate as a parameter file (None when nothing was chosen)."""
    chosen = next((c for c in result["candidates"] if c["trial"] == result["chosen_trial"]),
                  None)
    if chosen is None:
        return None
    p = chosen["params"]
    return save_params(
        path, p["task_kwargs"], decode_tabularq_kwargs(p["tabularq_kwargs"]),
        flight=p.get("flight"),
        training={"total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                  "seeds": result["fresh_seeds"]},
        score=float(np.prod(chosen["fresh"]["mean"])),
        study={"name": study_name, "trial": chosen["trial"],
               "optuna_params": chosen["optuna_params"],
               "study_values": chosen["study_values"],
               "selection": tuned_params_record(result, chosen)})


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


def _f(x: float) -> str:
    return f"{x:.3g}"


def _pair(values: list[float]) -> str:
    return f"{_f(values[0])}, {_f(values[1])}"


def _race_lines(sel: dict[str, Any]) -> list[str]:
    """The race's sentence (nothing without a race)."""
    raced = sel.get("raced") or []
    if not raced:
        return []
    kept = [f"#{r['trial']}" for r in raced if r["kept"]]
    return [f"Race on validation seeds {sel['validation_seeds']}: {len(raced)} points "
            f"closest to beating the default in the study retrained there; kept "
            f"{', '.join(kept)} (the smallest margin over the default on those seeds).", ""]


def scale_free_markdown(data: dict[str, Any]) -> str:
    """The docs block of a scale-free study's results (``tuning_scale_free.json``)."""
    st, sel = data["study"], data["selection"]
    lines = [
        f"Study `{st['name']}`: {st['n_trials']} trials ({st['n_complete']} complete, "
        f"{st['n_pruned']} pruned, {st['n_failed']} failed, {st['n_retried']} retried, "
        f"{st['n_flight_variants']} flight-only, {st['n_infeasible']} infeasible) in "
        f"{st['wall_s'] / 60:.1f} min on {st['workers']} worker(s); "
        f"{st['n_trainings']} trainings run, {st['n_trainings_saved']} saved by the table "
        f"cache; groups {', '.join(st['groups'])} on top of `{st['base_formulation']}`; "
        f"{st['total_timesteps']:,} env steps per training on {st['n_envs']} envs, training "
        f"seeds {st['training_seeds']}; sets {', '.join(st['eval_sets'])}.",
        "",
        *_race_lines(sel),
        f"Re-evaluated on fresh seeds {sel['fresh_seeds']} (mean, worst seed):",
        "",
        "| point | study ITAE ratio, effort ratio | validation (mean) | fresh ITAE ratio "
        "| fresh effort ratio | exits |",
        "|---|---|---|---:|---:|---:|",
    ]
    ref, val_ref = sel["reference"], sel.get("validation_reference")
    base = sel.get("reference_trial")
    base_name = "" if base is None else f" (trial #{base['trial']})"
    lines.append(f"| hand-made `{st['base_formulation']}`{base_name} | "
                 f"{'' if base is None else _pair(base['study_values'])} | "
                 f"{'' if val_ref is None else _pair(val_ref['mean'])} | {_f(ref['mean'][0])} "
                 f"({_f(ref['worst'][0])}) | {_f(ref['mean'][1])} ({_f(ref['worst'][1])}) | "
                 f"{ref['exit_fraction']:.2f} |")
    for c in sel["candidates"]:
        fr, val = c["fresh"], c.get("validation")
        mark = " (chosen)" if c["trial"] == sel["chosen_trial"] else ""
        lines.append(f"| trial #{c['trial']}{mark} | {_pair(c['study_values'])} | "
                     f"{'' if val is None else _pair(val['mean'])} | "
                     f"{_f(fr['mean'][0])} ({_f(fr['worst'][0])}) | {_f(fr['mean'][1])} "
                     f"({_f(fr['worst'][1])}) | {fr['exit_fraction']:.2f} |")
    word = "dominates" if sel["dominates_reference"] else "does **not** dominate"
    lines += ["", f"The chosen point {word} the hand-made default on the fresh seeds "
              f"({sel['reason']})."]
    targets = data.get("targets", {})
    who = [(k, label) for k, label in (("chosen", f"trial #{sel['chosen_trial']}"),
                                       ("reference", f"`{st['base_formulation']}`"))
           if k in targets]
    if who:
        lines += ["", "Against the flyable targets (ratios to the tuned PID on each set, mean "
                  "of the fresh seeds and, in brackets, the worst seed; off design the "
                  "steady-state error too):", "",
                  "| set | bounds (ITAE, effort) | "
                  + " | ".join(f"{label} ITAE | effort | met" for _, label in who) + " |",
                  "|---|---|" + "---:|---:|---|" * len(who)]
        for s in targets[who[0][0]]["sets"]:
            first = targets[who[0][0]]["sets"][s]
            cells = []
            for k, _ in who:
                r = targets[k]["sets"][s]
                sse = ("" if r["steady_state_error_deg_mean"] is None
                       else f", {r['steady_state_error_deg_mean']:.3f}°")
                cells.append(f"{_f(r['itae_ratio_mean'])} ({_f(r['itae_ratio_worst'])}) | "
                             f"{_f(r['effort_ratio_mean'])} ({_f(r['effort_ratio_worst'])}) | "
                             f"{'yes' if r['met'] else 'no'}{sse}")
            lines.append(f"| {s} | {first['bounds'][0]}, {first['bounds'][1]} | "
                         + " | ".join(cells) + " |")
        lines += ["", "All targets met: " + ", ".join(
            f"{label} {'yes' if targets[k]['all_met'] else 'no'}" for k, label in who) + "."]
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them); the raw
#: study's table is rendered by ``tuning.report``, which cannot know the benchmarks
TABLES = [
    TableSpec("tuning", "tuning.json", render_tuning_markdown),
    TableSpec("tuning-study", "tuning_study.json", study_markdown),
    TableSpec("tuning-study-faa", "tuning_study_faa.json", study_markdown),
    TableSpec("tuning-scale-free", "tuning_scale_free.json", scale_free_markdown),
]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--minutes", type=float, default=None,
                   help="study wall-time limit (default 60, with --smoke 3)")
    p.add_argument("--timesteps", type=int, default=8_000_000,
                   help="env steps per training (study and re-evaluation)")
    p.add_argument("--n-envs", type=int, default=4096)
    p.add_argument("--n-trials", type=int, default=2000, help="upper bound on trials")
    p.add_argument("--workers", type=int, default=2, help="processes sharing the study")
    p.add_argument("--study-name", default="scale_free")
    p.add_argument("--storage", default=None, help="default: a journal file in --run-dir")
    p.add_argument("--run-dir", default="runs/tuning")
    p.add_argument("--formulation", default=HAND_MADE_DEFAULT,
                   help="the hand-made base, enqueued first, and the point to beat")
    p.add_argument("--groups", default="reward,bins,state,elevator_cost,faa",
                   help="tuned groups (see tuning/search_space.py)")
    p.add_argument("--eval-sets", default="robust")
    p.add_argument("--train-seeds", type=int, default=3, help="training seeds per trial")
    p.add_argument("--n-evals", type=int, default=2,
                   help="evaluations during the first seed's training (pruning points)")
    p.add_argument("--flight-variants", type=int, default=2,
                   help="flight-only trials queued after each trial that trained")
    p.add_argument("--fresh-seeds", default="100,101,102,103,104",
                   help="re-evaluation seeds, none a training seed of the study")
    p.add_argument("--n-points", type=int, default=5, help="front points re-evaluated")
    p.add_argument("--validation-seeds", default="10,11,12,13,14",
                   help="seeds of the race before the fresh seeds (neither training nor "
                        "fresh); '' for no race")
    p.add_argument("--n-validate", type=int, default=20,
                   help="points the race starts with (the --n-points closest to beating the "
                        "default there go on to the fresh seeds)")
    p.add_argument("--out", default=str(RESULTS_DIR / "tuning_scale_free.json"))
    p.add_argument("--register", action="store_true",
                   help=f"write the choice to {repo_relative(TUNED_PARAMS_FILE)} (the "
                        "formulation 'tuned'); refused with --smoke")
    p.add_argument("--tuned-params-out", default=str(TUNED_PARAMS_FILE),
                   help=argparse.SUPPRESS)
    p.add_argument("--skip-study", action="store_true",
                   help="run no trial: only the re-evaluation of the stored study")
    p.add_argument("--smoke", action="store_true",
                   help="a few minutes: tiny budget, nominal and servo sets, 2 fresh seeds, "
                        "output under runs/tuning_smoke/")
    return p


def _smoke(args: argparse.Namespace) -> None:
    args.minutes = 3.0 if args.minutes is None else args.minutes
    args.timesteps, args.n_envs = 20480, 256
    args.eval_sets, args.fresh_seeds, args.n_evals, args.n_points = "nominal,servo", "100,101", 2, 2
    args.validation_seeds, args.n_validate = "10", 3
    args.run_dir, args.study_name, args.workers = "runs/tuning_smoke", "smoke", 1
    args.out = "runs/tuning_smoke/tuning_scale_free.json"


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = build_parser().parse_args(argv)
    if args.smoke and args.register:
        raise SystemExit("--register is refused with --smoke: a smoke run's choice is no "
                         "tuned formulation")
    if args.smoke:
        _smoke(args)
    args.minutes = 60.0 if args.minutes is None else args.minutes
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"journal:{pathlib.Path(args.run_dir) / args.study_name}.log"
    opt_argv = ["--objectives", "ratio", "--sampler", "tpe", "--pruner", "median",
                "--prune-warmup-evals", "1", "--n-trials", str(args.n_trials),
                "--timeout", str(args.minutes * 60), "--timesteps", str(args.timesteps),
                "--n-envs", str(args.n_envs), "--study-name", args.study_name,
                "--storage", storage, "--run-dir", args.run_dir,
                "--formulation", args.formulation, "--groups", args.groups,
                "--eval-sets", args.eval_sets, "--n-evals", str(args.n_evals),
                "--train-seeds", str(args.train_seeds),
                "--flight-variants", str(args.flight_variants),
                "--best-out", str(out.with_name(out.stem + "_best_params.json")),
                "--workers", str(args.workers), "--no-tensorboard", "--enqueue-base"]
    opt_args = optimize.build_parser().parse_args(opt_argv)
    config = optimize.check_args(opt_args)
    fresh = selection.check_fresh_seeds([int(s) for s in args.fresh_seeds.split(",")], config)
    validation = selection.check_validation_seeds(
        [int(s) for s in args.validation_seeds.split(",") if s.strip()], fresh, config,
        args.n_validate, args.n_points)
    t0 = time.time()
    summary = optimize.main(opt_argv + (["--outputs-only"] if args.skip_study else []))
    study_wall_s = time.time() - t0
    study, _ = optimize._open(opt_args, config)
    cache = optimize.table_cache(opt_args)
    counts = study_lib.study_counts(study)
    print(f"study: {counts}", flush=True)

    t1 = time.time()
    result = selection.reevaluate_front(study, config, fresh, config.base, args.n_points,
                                        cache, progress=lambda line: print(line, flush=True),
                                        validation_seeds=validation, n_validate=args.n_validate)
    chosen_path = write_chosen(out.with_name(out.stem + "_chosen_params.json"), result,
                               config, args.study_name)
    targets = {"reference": check_targets(fly_targets(config.base, config, fresh, cache))}
    chosen = next((c for c in result["candidates"] if c["trial"] == result["chosen_trial"]),
                  None)
    if chosen is not None:
        spec = TrialSpec(chosen["params"]["task_kwargs"],
                         decode_tabularq_kwargs(chosen["params"]["tabularq_kwargs"]),
                         chosen["params"].get("flight") or {})
        targets["chosen"] = check_targets(fly_targets(spec, config, fresh, cache))
    registered = None
    if args.register and chosen_path is not None:
        registered = pathlib.Path(args.tuned_params_out)
        atomic_write_bytes(registered, chosen_path.read_bytes())
    results = {
        "metric": METRIC,
        "command": " ".join(["python benchmarks/tuning_study/tuning_benchmark.py",
                             *(sys.argv[1:] if argv is None else argv)]),
        "study": {"name": args.study_name, "storage": summary["storage"], **counts,
                  "wall_s": counts["span_s"] if args.skip_study else study_wall_s,
                  "workers": args.workers, "groups": list(config.groups),
                  "eval_sets": list(config.eval_sets), "objectives": list(config.objectives),
                  "total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                  "training_seeds": config.train_seeds, "base_formulation": args.formulation,
                  "front_size": len(study_lib.front_trials(study))},
        "selection": result,
        "targets": targets,
        "reevaluation_wall_s": time.time() - t1,
        "chosen_params_file": None if chosen_path is None else repo_relative(chosen_path),
        "registered": None if registered is None else repo_relative(registered),
        "wall_s": time.time() - t0,
    }
    atomic_write_text(out, json.dumps(results, indent=2) + "\n")
    word = "dominates" if result["dominates_reference"] else "does not dominate"
    print(f"chosen trial {result['chosen_trial']} {word} {args.formulation} on fresh seeds "
          f"{fresh}; {counts['n_trainings_saved']} trainings saved by the cache")
    print(out)
    return results


if __name__ == "__main__":
    main()
