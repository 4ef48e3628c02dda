"""Which change buys what: the paper's formulation, then each improvement added.

Trains every rung of the ladder in :mod:`experiments.formulations` (``paper_mdp`` ->
``ladder_*`` -> ``tracking``) for several seeds, flies the FAA and greedy policies of each
table at 100 Hz (dt 0.01 s, whatever rate a rung was trained at) on the fixed evaluation
sets, beside the tuned PID, and checks the targets of the improved formulation for the last rung.

Writes ``benchmarks/results/formulation.json`` and ``formulation.png`` (bar chart of ITAE,
control effort and steady-state error per rung) and prints the JSON path::

    python benchmarks/formulation/formulation_study.py          # 3 seeds, full budgets (~7 min)
    python benchmarks/formulation/formulation_study.py --quick  # smoke test (seconds)
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import (  # noqa: E402
    RESULTS_DIR,
    Controller,
    controller_overrides,
    evaluate_controller,
    pid_controller,
    reduced_sets,
    train_formulation,
    write_json,
)
from experiments.formulations import get_formulation

LADDER = ("paper_mdp", "ladder_trim_centred", "ladder_fine_levels", "ladder_fine_bins",
          "ladder_tracking_reward", "ladder_10hz", "tracking")
BEST = "tracking"
#: rungs flown on every set (the others on the nominal set only): the best and the one before
FULLY_EVALUATED = ("ladder_10hz", BEST)
FULL_SETS = ("nominal", "turbulence_noise", "takeoff", "tracking", "tracking_disturbed")
METRICS = ("steady_state_error_deg", "overshoot_pct", "itae_deg_s2", "control_effort_rad",
           "reversals_per_s", "rms_error_deg", "settling_time_s")


def flight_overrides(task_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Controller interface for evaluation: as trained, flown at the sets' dt = 0.01 s."""
    return controller_overrides(task_kwargs)


def summary(metrics: dict[str, Any], set_name: str) -> dict[str, Any]:
    """Mean (and max for the steady-state error) of the headline metrics of one set."""
    agg = metrics[set_name]["aggregate"]
    out = {m: agg[m]["mean"] for m in METRICS if m in agg}
    out["steady_state_error_max_deg"] = agg["steady_state_error_deg"]["max"]
    out["overshoot_max_pct"] = agg["overshoot_pct"]["max"]
    out["n_terminated"] = metrics[set_name]["n_terminated"]
    return out


def targets(best: dict[str, Any], pid: dict[str, Any]) -> dict[str, Any]:
    """The pass/fail targets for one seed of the best rung (FAA policy)."""
    nominal, pid_nom = best["nominal"], pid["nominal"]
    checks = {
        "sse_below_0.02deg_every_ic": nominal["steady_state_error_max_deg"] < 0.02,
        "overshoot_below_5pct_every_ic": (nominal["overshoot_max_pct"] or 0.0) < 5.0,
        "itae_at_most_2x_pid": nominal["itae_deg_s2"] <= 2.0 * pid_nom["itae_deg_s2"],
        "itae_beats_pid": nominal["itae_deg_s2"] < pid_nom["itae_deg_s2"],
        "effort_not_above_pid": nominal["control_effort_rad"] <= pid_nom["control_effort_rad"],
    }
    for s in ("turbulence_noise", "takeoff"):
        if s in best:
            checks[f"{s}_stable"] = best[s]["n_terminated"] == 0
            checks[f"{s}_rms_within_2x_pid"] = (
                best[s]["rms_error_deg"] <= 2.0 * pid[s]["rms_error_deg"])
    for s in ("tracking", "tracking_disturbed"):
        if s in best:
            checks[f"{s}_stable"] = best[s]["n_terminated"] == 0
            checks[f"{s}_rms_within_2x_pid"] = (
                best[s]["rms_error_deg"] <= 2.0 * pid[s]["rms_error_deg"])
    return checks


def run_rung(name: str, seed: int, episodes: int | None, n_envs: int, sets: list[Any],
             tb_dir: Path | None) -> dict[str, Any]:
    form = get_formulation(name)
    run = train_formulation(name, form, episodes=episodes, n_envs=n_envs, seed=seed,
                            tensorboard_log=tb_dir)
    over = flight_overrides(run.task_kwargs)
    out: dict[str, Any] = {"training": run.record()}
    for label, predictor in (("faa", run.model.faa_policy()), ("greedy", run.model)):
        metrics, _ = evaluate_controller(Controller(label, predictor, over), sets)
        out[label] = {s: summary(metrics, s) for s in metrics}
    return out


def bar_chart(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rungs = result["ladder"]
    labels = [get_formulation(r).label or r for r in rungs]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, metric, title in zip(axes, ("itae_deg_s2", "control_effort_rad",
                                        "steady_state_error_deg"),
                                 ("ITAE [deg s^2]", "control effort [rad]",
                                  "steady-state error [deg]"), strict=True):
        per_seed = np.array([[result["rungs"][r][str(s)]["faa"]["nominal"][metric]
                              for s in result["seeds"]] for r in rungs], dtype=float)
        ax.bar(range(len(rungs)), per_seed.mean(axis=1), yerr=per_seed.std(axis=1),
               color="C0", label="FAA (mean, std over seeds)")
        ax.axhline(result["pid"]["nominal"][metric], color="C3", ls="--", label="tuned PID")
        ax.set_xticks(range(len(rungs)), labels, rotation=35, ha="right", fontsize=8)
        ax.set_yscale("log")
        ax.set_title(title + ", nominal")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(value: Any, digits: int = 3) -> str:
    return "–" if value is None else f"{value:.{digits}g}"


def formulation_markdown(data: dict[str, Any]) -> str:
    """The README's ladder table and target checks, rendered from ``formulation.json``."""
    seeds = [str(s) for s in data["seeds"]]
    pid = data["pid"]["nominal"]
    lines = ["| rung | what it adds | ITAE (deg s²) | effort Σ\\|ΔδE\\| (rad) "
             "| SSE mean ; max (deg) | overshoot mean ; max (%) |", "|---|---|---|---|---|---|"]
    lines.append(f"| tuned PID | | {_fmt(pid['itae_deg_s2'])} | {_fmt(pid['control_effort_rad'])} "
                 f"| {_fmt(pid['steady_state_error_deg'])} ; max "
                 f"{_fmt(pid['steady_state_error_max_deg'])} | {_fmt(pid['overshoot_pct'])} ; max "
                 f"{_fmt(pid['overshoot_max_pct'])} |")
    for rung in data["ladder"]:
        form = get_formulation(rung)
        per = [data["rungs"][rung][s]["faa"]["nominal"] for s in seeds]

        def span(key: str, per: list = per) -> str:
            vals = [p[key] for p in per if p[key] is not None]
            return "–" if not vals else " / ".join(_fmt(v) for v in vals)

        lines.append(f"| {form.label or rung} | {form.description} | {span('itae_deg_s2')} "
                     f"| {span('control_effort_rad')} | {span('steady_state_error_deg')} ; max "
                     f"{span('steady_state_error_max_deg')} | {span('overshoot_pct')} ; max "
                     f"{span('overshoot_max_pct')} |")
    lines.append("")
    lines.append(f"FAA policy, nominal set (20 initial conditions), one figure per training seed "
                 f"({', '.join(seeds)}); every table flown at 100 Hz.")
    lines.append("")
    full = [r for r in data["ladder"]
             if set(data["rungs"][r][seeds[0]]["faa"]) == set(data["pid"])]
    sets = list(data["pid"])
    lines.append("Rungs flown on every set (FAA): RMS pitch error (deg) and control effort "
                 "(rad) per seed, beside the tuned PID:")
    lines.append("")
    lines.append("| set | rung | RMS error, seeds | RMS error, PID | effort, seeds | effort, PID "
                 "| left the envelope |")
    lines.append("|---|---|---|---|---|---|---|")
    for name in sets:
        for rung in full:
            per = [data["rungs"][rung][s]["faa"][name] for s in seeds]
            lines.append(
                f"| {name} | {get_formulation(rung).label or rung} "
                f"| {' / '.join(_fmt(p['rms_error_deg']) for p in per)} "
                f"| {_fmt(data['pid'][name]['rms_error_deg'])} "
                f"| {' / '.join(_fmt(p['control_effort_rad']) for p in per)} "
                f"| {_fmt(data['pid'][name]['control_effort_rad'])} "
                f"| {' / '.join(str(p['n_terminated']) for p in per)} |")
    lines.append("")
    names = list(next(iter(data["targets"].values())))
    lines.append("| target (best rung, FAA) | " + " | ".join(f"seed {s}" for s in seeds) + " |")
    lines.append("|---|" + "---|" * len(seeds))
    for name in names:
        marks = ["yes" if data["targets"][s][name] else "**no**" for s in seeds]
        lines.append(f"| {name} | " + " | ".join(marks) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-envs", type=int, default=256)
    parser.add_argument("--episode-scale", type=float, default=1.0,
                        help="multiply every rung's episode budget (smoke tests)")
    parser.add_argument("--quick", action="store_true",
                        help="tiny budgets, 2 initial conditions, 1 s episodes (seconds)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    parser.add_argument("--tensorboard", type=Path, default=None)
    args = parser.parse_args(argv)
    scale = 0.002 if args.quick else args.episode_scale
    n_ic, max_s = (2, 1.0) if args.quick else (None, None)
    nominal_sets = reduced_sets(("nominal",), n_ic, max_s)
    best_sets = reduced_sets(FULL_SETS, n_ic, max_s)
    t0 = time.perf_counter()
    pid_metrics, _ = evaluate_controller(pid_controller(), best_sets)
    result: dict[str, Any] = {
        "ladder": list(LADDER), "best": BEST, "seeds": args.seeds, "n_envs": args.n_envs,
        "episode_scale": scale, "flown_at_dt_s": 0.01,
        "pid": {s: summary(pid_metrics, s) for s in pid_metrics}, "rungs": {},
    }
    for name in LADDER:
        episodes = max(1, int(round(get_formulation(name).episodes * scale)))
        sets = best_sets if name in FULLY_EVALUATED else nominal_sets
        result["rungs"][name] = {
            str(seed): run_rung(name, seed, episodes, args.n_envs, sets, args.tensorboard)
            for seed in args.seeds
        }
        print(name, {s: round(v["faa"]["nominal"]["itae_deg_s2"], 3)
                     for s, v in result["rungs"][name].items()}, flush=True)
    result["targets"] = {
        str(seed): targets(result["rungs"][BEST][str(seed)]["faa"], result["pid"])
        for seed in args.seeds
    }
    result["all_targets_met_every_seed"] = all(
        all(v.values()) for v in result["targets"].values())
    result["wall_time_s"] = round(time.perf_counter() - t0, 1)
    args.out.mkdir(parents=True, exist_ok=True)
    bar_chart(result, args.out / "formulation.png")
    return write_json(args.out / "formulation.json", result)  # prints the path


if __name__ == "__main__":
    main()
