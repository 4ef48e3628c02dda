"""Which change buys what: the paper's formulation, then each improvement added.

Trains every rung of the ladder in :mod:`experiments.formulations` (``paper_mdp`` ->
``ladder_*`` -> ``tracking`` -> the default formulation, ``flyable``) for several seeds,
flies the FAA and greedy policies of each table at 100 Hz (dt 0.01 s, whatever rate a rung
was trained at; the FAA policy with the formulation's flight-time settings, e.g. its output
low-pass) on the fixed evaluation sets, beside the tuned PID, and checks the targets of the
flyable controller for the last rung (:func:`targets`): accuracy and elevator activity
against the PID and its ITAE-effort front (``pid_front.json``), the servo sets and the
off-design sets.

Writes ``benchmarks/results/formulation.json`` and ``formulation.png`` (bar chart of ITAE,
control effort and steady-state error per rung) and prints the JSON path::

    python benchmarks/formulation/formulation_study.py          # 3 seeds, full budgets
    python benchmarks/formulation/formulation_study.py --rungs tracking flyable --jobs 3
    python benchmarks/formulation/formulation_study.py --quick  # smoke test (seconds)

``--rungs`` retrains only the rungs named; the others are carried over from the existing
``formulation.json`` (listed under ``carried_over``, with their own training records).
``--jobs`` trains that many (rung, seed) pairs at once, in separate processes.
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.controller_evaluation import evaluate_controller, reduced_sets
from benchmarks.controllers import Controller, controller_overrides, pid_controller
from benchmarks.pid.pid_front import front_itae_at  # noqa: E402
from benchmarks.results_io import RESULTS_DIR, load_json, write_json
from benchmarks.table_registry import TableSpec
from benchmarks.training import train_formulation
from envs.evaluation import OFF_DESIGN_SETS, SERVO_SETS
from envs.flight_policy import flown_with
from experiments.formulations import DEFAULT_FORMULATION, get_formulation

LADDER = ("paper_mdp", "ladder_trim_centred", "ladder_fine_levels", "ladder_fine_bins",
          "ladder_tracking_reward", "ladder_10hz", "tracking", DEFAULT_FORMULATION)
BEST = DEFAULT_FORMULATION
#: rungs flown on every set (the others on the nominal set only): the best and the one before
FULLY_EVALUATED = ("tracking", BEST)
FULL_SETS = ("nominal", "turbulence_noise", "takeoff", "tracking", "tracking_disturbed",
             *SERVO_SETS, *OFF_DESIGN_SETS)
#: steady-state error bound off design (deg), on every initial condition
OFF_DESIGN_SSE_DEG = 0.05
#: elevator activity allowed in turbulence + noise, relative to the PID's
TURBULENCE_EFFORT_FACTOR = 1.5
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


def _check(value: float | None, bound: float | None, *, strict: bool = False) -> dict[str, Any]:
    ok = value is not None and bound is not None and (value < bound if strict else value <= bound)
    return {"pass": bool(ok), "value": value, "bound": bound}


def targets(best: dict[str, Any], pid: dict[str, Any], front: list[dict[str, Any]] | None
            ) -> dict[str, dict[str, Any]]:
    """The flyable controller's pass/fail checks for one seed (FAA policy), with the numbers.

    Each entry is ``{"pass", "value", "bound"}`` (``value`` the preset's, ``bound`` what it
    had to reach, from the tuned PID on the same set unless said otherwise).
    """
    nom, pid_nom = best["nominal"], pid["nominal"]
    checks: dict[str, dict[str, Any]] = {
        "nominal_itae_le_pid": _check(nom["itae_deg_s2"], pid_nom["itae_deg_s2"]),
        "nominal_effort_le_pid": _check(nom["control_effort_rad"], pid_nom["control_effort_rad"]),
    }
    front_itae = None if front is None else front_itae_at(front, nom["control_effort_rad"])
    entry = _check(nom["itae_deg_s2"], front_itae)
    entry["note"] = ("ITAE of the PID front at the preset's effort (log-log interpolation); "
                     "bound None: the effort lies outside the front's range")
    if front_itae is not None:
        entry["itae_over_front"] = nom["itae_deg_s2"] / front_itae
    checks["nominal_on_or_below_pid_front"] = entry
    if "turbulence_noise" in best:
        tn, pid_tn = best["turbulence_noise"], pid["turbulence_noise"]
        checks["turbulence_noise_rms_le_pid"] = _check(tn["rms_error_deg"], pid_tn["rms_error_deg"])
        checks["turbulence_noise_effort_le_1.5x_pid"] = _check(
            tn["control_effort_rad"], TURBULENCE_EFFORT_FACTOR * pid_tn["control_effort_rad"])
    for s in SERVO_SETS:
        if s in best:
            checks[f"{s}_no_envelope_exit"] = _check(best[s]["n_terminated"], 0)
            checks[f"{s}_itae_le_pid"] = _check(best[s]["itae_deg_s2"], pid[s]["itae_deg_s2"])
    for s in OFF_DESIGN_SETS:
        if s in best:
            checks[f"{s}_no_envelope_exit"] = _check(best[s]["n_terminated"], 0)
            checks[f"{s}_sse_below_0.05deg_every_ic"] = _check(
                best[s]["steady_state_error_max_deg"], OFF_DESIGN_SSE_DEG, strict=True)
    for s in ("tracking", "tracking_disturbed"):
        if s in best:
            checks[f"{s}_rms_le_pid"] = _check(best[s]["rms_error_deg"], pid[s]["rms_error_deg"])
    return checks


def run_rung(name: str, seed: int, episodes: int | None, n_envs: int, sets: list[Any],
             tb_dir: Path | None, task_overrides: dict[str, Any] | None = None
             ) -> dict[str, Any]:
    """Train formulation ``name`` (with ``task_overrides`` over its task keywords) on one
    seed and fly its FAA (as the formulation flies it), greedy and, with flight-time
    settings, unshaped FAA policies on ``sets``."""
    form = get_formulation(name)
    run = train_formulation(name, form, episodes=episodes, n_envs=n_envs, seed=seed,
                            tensorboard_log=tb_dir, task_overrides=task_overrides)
    over = flight_overrides(run.task_kwargs)
    out: dict[str, Any] = {"training": run.record(), "flight": dict(form.flight)}
    faa = run.model.faa_policy()
    policies = [("faa", flown_with(faa, form.flight)), ("greedy", run.model)]
    if form.flight:  # the table's own FAA law, without the flight-time shaping, for reference
        policies.append(("faa_unshaped", faa))
    for label, predictor in policies:
        metrics, _ = evaluate_controller(Controller(label, predictor, over), sets)
        out[label] = {s: summary(metrics, s) for s in metrics}
    return out


def _run_rung_job(job: tuple) -> tuple[str, str, dict[str, Any]]:
    name, seed, *rest = job
    return name, str(seed), run_rung(name, seed, *rest)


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


#: the nominal-set tables of the ladder, two metrics each: ((key, column label), ...)
NOMINAL_TABLES = (
    (("itae_deg_s2", "ITAE"), ("control_effort_rad", "effort")),
    (("steady_state_error_deg", "SSE"), ("steady_state_error_max_deg", "SSE max")),
    (("overshoot_pct", "overshoot"), ("overshoot_max_pct", "overshoot max")),
)


def formulation_markdown(data: dict[str, Any]) -> str:
    """The README's ladder table and target checks, rendered from ``formulation.json``."""
    seeds = [str(s) for s in data["seeds"]]
    pid = data["pid"]["nominal"]
    labels = {rung: get_formulation(rung).label or rung for rung in data["ladder"]}
    lines = ["| rung | what it adds |", "|---|---|"]
    lines += [f"| {labels[rung]} | {get_formulation(rung).description} |"
              for rung in data["ladder"]]
    lines += ["", "FAA policy on the nominal set (20 initial conditions), one column per "
              "training seed (s0, s1, ...); every table flown at 100 Hz; the tuned PID has no "
              "training seed: its value is in the first column.", ""]
    # seeds as columns, two metrics per table: a page holds seven narrow columns
    for pair in NOMINAL_TABLES:
        head = [f"{label} s{s}" for _, label in pair for s in seeds]
        lines += ["| rung | " + " | ".join(head) + " |", "|---|" + "---:|" * len(head)]
        lines.append("| tuned PID | " + " | ".join(
            _fmt(pid[key]) if i == 0 else "" for key, _ in pair for i in range(len(seeds)))
            + " |")
        for rung in data["ladder"]:
            per = [data["rungs"][rung][s]["faa"]["nominal"] for s in seeds]
            lines.append(f"| {labels[rung]} | " + " | ".join(
                "–" if p[key] is None else _fmt(p[key]) for key, _ in pair for p in per) + " |")
        lines.append("")
    full = [r for r in data["ladder"] if len(data["rungs"][r][seeds[0]]["faa"]) > 1]
    sets = list(data["pid"])
    lines.append("Rungs flown on every set (FAA): RMS pitch error (deg) and control effort "
                 "(rad), one column per seed, beside the tuned PID; envelope exits per seed:")
    lines.append("")
    head = [*(f"RMS s{s}" for s in seeds), "RMS PID", *(f"effort s{s}" for s in seeds),
            "effort PID", "exits"]
    lines.append("| set | rung | " + " | ".join(head) + " |")
    lines.append("|---|---|" + "---:|" * len(head))
    for name in sets:
        first = True
        for rung in full:
            if name not in data["rungs"][rung][seeds[0]]["faa"]:
                continue
            per = [data["rungs"][rung][s]["faa"][name] for s in seeds]
            cells = [*(_fmt(p["rms_error_deg"]) for p in per),
                     _fmt(data["pid"][name]["rms_error_deg"]),
                     *(_fmt(p["control_effort_rad"]) for p in per),
                     _fmt(data["pid"][name]["control_effort_rad"]),
                     " / ".join(str(p["n_terminated"]) for p in per)]
            lines.append(f"| {f'`{name}`' if first else ''} | {labels[rung]} | "
                         + " | ".join(cells) + " |")
            first = False
    lines.append("")
    names = list(next(iter(data["targets"].values())))
    best = get_formulation(data["best"]).label or data["best"]
    lines.append(f"Targets of the flyable controller ({best}, FAA policy as flown), per seed: "
                 "the preset's value against the bound (the tuned PID's on the same set "
                 "unless named):")
    lines.append("")
    lines.append("| target | " + " | ".join(f"seed {s}" for s in seeds) + " |")
    lines.append("|---|" + "---|" * len(seeds))
    for name in names:
        cells = []
        for s in seeds:
            t = data["targets"][s][name]
            mark = "yes" if t["pass"] else "**no**"
            cells.append(f"{mark} ({_fmt(t['value'])} vs {_fmt(t['bound'])})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("formulation", "formulation.json", formulation_markdown)]


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-envs", type=int, default=256)
    parser.add_argument("--episode-scale", type=float, default=1.0,
                        help="multiply every rung's episode budget (smoke tests)")
    parser.add_argument("--rungs", nargs="+", default=None,
                        help="retrain only these rungs; carry the others over from --out")
    parser.add_argument("--jobs", type=int, default=1,
                        help="(rung, seed) trainings run at once, in separate processes")
    parser.add_argument("--quick", action="store_true",
                        help="tiny budgets, 2 initial conditions, 1 s episodes (seconds)")
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    parser.add_argument("--tensorboard", type=Path, default=None)
    args = parser.parse_args(argv)
    unknown = sorted(set(args.rungs or ()) - set(LADDER))
    if unknown:
        parser.error(f"unknown rung(s) {unknown}; the ladder: {list(LADDER)}")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    scale = 0.002 if args.quick else args.episode_scale
    n_ic, max_s = (2, 1.0) if args.quick else (None, None)
    nominal_sets = reduced_sets(("nominal",), n_ic, max_s)
    best_sets = reduced_sets(FULL_SETS, n_ic, max_s)
    t0 = time.perf_counter()
    previous, carried = _previous(args, scale)
    pid_metrics, _ = evaluate_controller(pid_controller(), best_sets)
    result: dict[str, Any] = {
        "ladder": list(LADDER), "best": BEST, "seeds": args.seeds, "n_envs": args.n_envs,
        "episode_scale": scale, "flown_at_dt_s": 0.01,
        "pid": {s: summary(pid_metrics, s) for s in pid_metrics}, "rungs": {},
        "carried_over": carried,
    }
    jobs = []
    for name in LADDER:
        if name in carried:
            result["rungs"][name] = previous["rungs"][name]
            continue
        episodes = max(1, int(round(get_formulation(name).episodes * scale)))
        sets = best_sets if name in FULLY_EVALUATED else nominal_sets
        jobs += [(name, seed, episodes, args.n_envs, sets, args.tensorboard)
                 for seed in args.seeds]
    done: dict[str, dict[str, Any]] = {}
    if args.jobs == 1:
        outputs = map(_run_rung_job, jobs)
    else:
        pool = ProcessPoolExecutor(max_workers=args.jobs)
        outputs = pool.map(_run_rung_job, jobs)
    for name, seed, out in outputs:
        done.setdefault(name, {})[seed] = out
        print(name, seed, round(out["faa"]["nominal"]["itae_deg_s2"], 3), flush=True)
    for name in LADDER:
        if name in done:
            result["rungs"][name] = {str(s): done[name][str(s)] for s in args.seeds}
    front = _front(args.out)
    result["pid_front_file"] = None if front is None else "pid_front.json"
    result["targets"] = {
        str(seed): targets(result["rungs"][BEST][str(seed)]["faa"], result["pid"], front)
        for seed in args.seeds
    }
    result["all_targets_met_every_seed"] = all(
        all(t["pass"] for t in v.values()) for v in result["targets"].values())
    result["wall_time_s"] = round(time.perf_counter() - t0, 1)
    args.out.mkdir(parents=True, exist_ok=True)
    bar_chart(result, args.out / "formulation.png")
    return write_json(args.out / "formulation.json", result)  # prints the path


def _previous(args: argparse.Namespace, scale: float) -> tuple[dict[str, Any], list[str]]:
    """The existing results and the rungs to carry over from them (``--rungs``)."""
    if args.rungs is None:
        return {}, []
    path = args.out / "formulation.json"
    previous = load_json(path) if path.exists() else {}
    carried = [r for r in LADDER if r not in args.rungs]
    missing = [r for r in carried
               if set(previous.get("rungs", {}).get(r, {})) != {str(s) for s in args.seeds}
               or previous.get("episode_scale") != scale]
    if missing:
        raise SystemExit(f"cannot carry over {missing} from {path}: not there for seeds "
                         f"{args.seeds} at episode scale {scale}; retrain them (--rungs)")
    return previous, carried


def _front(results_dir: Path) -> list[dict[str, Any]] | None:
    path = results_dir / "pid_front.json"
    return load_json(path)["points"] if path.exists() else None


if __name__ == "__main__":
    main()
