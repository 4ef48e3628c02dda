"""Reproduce the paper: MDP vs POMDP Q-learning, FAA, tuned PID, trimmed flight (and SAC).

Usage (the main command, ``make main``)::

    python benchmarks/reproduction/reproduce_paper.py                 # tracking + paper MDP, POMDP
    python benchmarks/reproduction/reproduce_paper.py --episodes 2000 # shorter budget
    python benchmarks/reproduction/reproduce_paper.py --formulation paper_mdp paper_pomdp
    python benchmarks/reproduction/reproduce_paper.py --params runs/tuning/s1/best.json
    python benchmarks/reproduction/reproduce_paper.py --episodes 40 --n-envs 8 --quick --out /tmp/x
    python benchmarks/reproduction/reproduce_paper.py --out benchmarks/results  # refresh tracked

Output goes to ``runs/main/`` (not tracked) unless ``--out`` says otherwise; the tracked
results under ``benchmarks/results/`` change only with ``--out benchmarks/results``.

Steps, all with fixed seeds:

1. Train ``TabularQ`` for each formulation (default: ``experiments.MAIN_FORMULATIONS``, the
   default formulation of ``experiments/formulations.py`` and the paper's MDP and POMDP,
   section 4 and Table 5)
   on ``ChakaPitchVecEnv`` for an exact number of episodes (the envs used
   divide the episode count: 20,000 = 200 envs x 100 rounds by default), with a progress
   bar and TensorBoard logs under ``<out>/tb/`` (training scalars, Q-table heatmaps, and the
   nominal-set ITAE and effort of the greedy and FAA policies beside the PID's during
   training). Every finished episode's return is kept in episode order, and every trained
   model is saved as ``<out>/<formulation>.zip`` (``benchmarks/fly.py`` flies it).
2. Plot both reward curves (paper Fig. 5) and find the first episode whose trailing
   ``--window``-episode mean return is positive (``None`` if never).
3. Evaluate MDP greedy, MDP + FAA, POMDP greedy, POMDP + FAA, the tuned PID, trimmed flight
   with no control and SAC (when ``benchmarks/sac/sac_baseline.py`` has a trained model) on every
   fixed evaluation set of ``envs.evaluation`` plus the step from theta0 = 0 deg to 1 deg,
   and plot the step response with elevator (Figs. 3 and 6) and the variable-theta tracking
   without and with turbulence + sensor noise (Figs. 7 and 8).
4. Take-off: the cruise-trained tables fly the take-off set (step 3); with
   ``--takeoff-training`` (default on) the formulations are also trained with
   ``phase="takeoff"`` and flown on the same set.
5. Write ``<out>/reproduction.json`` (training records, every metric of every controller
   on every set, claim checks, FAA diagnostics, machine load), the PNGs beside it and
   ``reproduction.md`` (tables rendered from the JSON by
   ``benchmarks/reproduction/reproduction_report.py``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from benchmarks.controller_evaluation import evaluate_controller, reduced_sets
from benchmarks.controllers import Controller, no_control, pid_controller
from benchmarks.model_files import save_model
from benchmarks.reproduction import faa_diagnostics as diag
from benchmarks.reproduction import paper_claims as claims
from benchmarks.reproduction import reproduction_report as report
from benchmarks.results_io import REPO_ROOT, code_path, jsonable, machine_load, write_json
from benchmarks.training import (
    TrainingRun,
    faa_controller,
    first_positive_episode,
    greedy_controller,
    moving_mean,
    train_formulation,
)
from experiments.formulations import (
    MAIN_FORMULATIONS,
    Formulation,
    formulation_from_params,
    get_formulation,
)

#: Extra step set for Figs. 3 and 6: one aircraft from theta0 = 0 deg to theta_des = 1 deg.
STEP_SET_NAME = "step_theta0_0"
FIGURES = {
    "rewards": "reproduction_fig5_rewards.png",
    "step": "reproduction_fig3_fig6_step.png",
    "tracking": "reproduction_fig7_fig8_tracking.png",
    "tracking_disturbed": "reproduction_fig7_fig8_tracking_disturbed.png",
    "takeoff": "reproduction_takeoff_step.png",
}
PAPER_LABELS = {"paper_mdp": "MDP", "paper_pomdp": "POMDP"}
#: where ``make main`` writes unless ``--out`` says otherwise (git ignores ``runs/``)
DEFAULT_OUT = REPO_ROOT / "runs" / "main"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "--episodes",
        type=int,
        default=None,
        help="training episodes per formulation (default: each formulation's "
        "budget, 20,000 for the paper's)",
    )
    p.add_argument(
        "--n-envs",
        type=int,
        default=200,
        help="parallel envs (a divisor of the episode count is used; see episode_plan)",
    )
    p.add_argument("--seed", type=int, default=0, help="training seed")
    p.add_argument(
        "--formulation",
        nargs="+",
        default=list(MAIN_FORMULATIONS),
        help="registered formulations to train (experiments/formulations.py); the default "
        "trains the default formulation beside the paper's MDP and POMDP",
    )
    p.add_argument(
        "--params",
        action="append",
        default=[],
        help="a tuning parameter file (experiments.params schema) to train beside",
    )
    p.add_argument(
        "--window",
        type=int,
        default=100,
        help="episodes in the trailing mean of the positive-reward test",
    )
    p.add_argument(
        "--no-takeoff-training",
        dest="takeoff_training",
        action="store_false",
        help="only fly the cruise-trained tables on the take-off set",
    )
    p.add_argument("--no-tensorboard", dest="tensorboard", action="store_false")
    p.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bars")
    p.add_argument("--n-evals", type=int, default=10,
                   help="evaluations during each training, logged to TensorBoard beside the "
                   "PID's (0: none)")
    p.add_argument(
        "--quick",
        action="store_true",
        help="reduced evaluation sets (2 initial conditions, at most 2 s): smoke tests",
    )
    p.add_argument("--out", "--out-dir", dest="out", type=Path, default=DEFAULT_OUT,
                   help="output folder (default runs/main; benchmarks/results refreshes the "
                   "tracked results)")
    args = p.parse_args(argv)
    if args.episodes is not None and args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.n_evals < 0:
        p.error(f"--n-evals must be >= 0, got {args.n_evals}")
    return args


def sac_controller() -> Controller | None:
    """SAC from ``benchmarks/sac/sac_baseline.py`` when a trained model exists, else ``None``."""
    from benchmarks.sac import sac_baseline

    try:
        got = sac_baseline.load_sac()
    except (FileNotFoundError, OSError) as exc:
        print(f"SAC skipped: {type(exc).__name__}: {exc}")
        return None
    if got is None:
        return None
    controller, overrides, _ = got  # flown as trained: its action mode and flight settings
    return Controller("SAC", controller, overrides)


def shown(path: Path) -> Path:
    """``path`` relative to the working directory when it lies below it (for messages)."""
    try:
        return path.resolve().relative_to(Path.cwd())
    except ValueError:
        return path


def model_path(out: Path, name: str, phase: str | None = None) -> Path:
    """Where the model of formulation ``name`` (trained on ``phase``) is saved."""
    tag = name if phase is None else f"{name}_{phase}"
    return out / f"{tag.replace(':', '_')}.zip"


def train_all(args: argparse.Namespace, forms: dict[str, Formulation], phase: str | None):
    runs = {}
    for i, (name, f) in enumerate(forms.items(), start=1):
        path = model_path(args.out, name, phase)
        tb = args.out / "tb" if args.tensorboard else None
        episodes = f.episodes if args.episodes is None else args.episodes
        where = "" if phase is None else f" on {phase}"
        print(f"[{i}/{len(forms)}] training {name}{where}: {episodes:,} episodes", flush=True)
        runs[name] = train_formulation(
            path.stem,
            f,
            episodes=args.episodes,
            n_envs=args.n_envs,
            seed=args.seed,
            task_overrides=None if phase is None else {"phase": phase},
            tensorboard_log=tb,
            progress_bar=args.progress,
            n_evals=args.n_evals if args.tensorboard else 0,
            heatmaps=args.tensorboard,
        )
        r = runs[name]
        save_model(r, path)
        print(f"    {r.env_steps:,} env steps in {r.wall_time_s:.1f} s -> {shown(path)}",
              flush=True)
    return runs


def evaluate_all(controllers: list[Controller], sets: list[Any], progress: bool
                 ) -> tuple[dict[str, Any], dict[str, Any]]:
    """Every controller on every set, with a progress bar over controllers."""
    metrics, trajs = {}, {}
    for c in tqdm(controllers, desc="evaluating", unit="controller", disable=not progress):
        metrics[c.label], trajs[c.label] = evaluate_controller(c, sets)
    return metrics, trajs


def table_controllers(
    runs: dict[str, TrainingRun], forms: dict[str, Formulation], suffix: str = ""
) -> list[Controller]:
    out = []
    for name, run in runs.items():
        label = PAPER_LABELS.get(name) or forms[name].label or name
        out.append(greedy_controller(label + suffix, run))
        out.append(faa_controller(f"{label}+FAA{suffix}", run))
    return out


def evaluation_sets(quick: bool) -> list[Any]:
    from dataclasses import replace

    from envs.evaluation import EVALUATION_SETS

    names = list(EVALUATION_SETS)
    sets = reduced_sets(names, 2, 2.0) if quick else reduced_sets(names, None, None)
    step = replace(
        EVALUATION_SETS["nominal"],
        name=STEP_SET_NAME,
        theta0_deg=(0.0,),
        description="nominal, one aircraft from theta0 = 0 deg (Figs. 3, 6)",
    )
    return [*sets, step]


def plot_rewards(returns: dict[str, np.ndarray], window: int, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    for label, r in returns.items():
        ep = np.arange(1, r.size + 1)
        line = ax.plot(ep, r, lw=0.4, alpha=0.35)[0]
        m = moving_mean(r, min(window, max(r.size, 1)))
        if m.size:
            ax.plot(
                ep[ep.size - m.size :],
                m,
                color=line.get_color(),
                lw=1.8,
                label=f"{label} ({window}-episode mean)",
            )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_yscale("symlog", linthresh=1e4)
    ax.set_xlabel("episode")
    ax.set_ylabel("episode return")
    ax.set_title("Episode rewards over training (paper Fig. 5)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_sets(
    trajs: dict[str, dict[str, Any]], labels: list[str], set_name: str, path: Path, title: str
) -> None:
    from envs.plots import plot_rollouts

    chosen = {lab: trajs[lab][set_name] for lab in labels if set_name in trajs.get(lab, {})}
    plot_rollouts(chosen, str(path), title=title, max_ics=1)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    forms = {name: get_formulation(name) for name in args.formulation}
    for path in args.params:
        name, f = formulation_from_params(path)
        forms[name] = f

    print(f"training {', '.join(forms)}; output -> {shown(args.out)}", flush=True)
    runs = train_all(args, forms, None)
    sets = evaluation_sets(args.quick)
    controllers = [*table_controllers(runs, forms), pid_controller(), no_control()]
    sac = sac_controller()
    if sac is not None:
        controllers.append(sac)
    metrics, trajs = evaluate_all(controllers, sets, args.progress)

    takeoff: dict[str, Any] = {"cruise_tables_on_takeoff_set": True, "takeoff_trained": None}
    if args.takeoff_training:
        t_runs = train_all(args, forms, "takeoff")
        t_set = [s for s in sets if s.name == "takeoff"]
        t_metrics, t_trajs = evaluate_all(
            table_controllers(t_runs, forms, " (takeoff-trained)"), t_set, args.progress)
        trajs.update(t_trajs)
        takeoff["takeoff_trained"] = {
            "training": {n: r.record() for n, r in t_runs.items()},
            "metrics": t_metrics,
            "first_positive_episode": {
                n: first_positive_episode(r.episode_returns, args.window)
                for n, r in t_runs.items()
            },
        }

    labels = [c.label for c in controllers]
    figures = write_figures(args, runs, forms, trajs, labels)
    data = {
        "benchmark": "reproduce_paper",
        "command": " ".join(["python", "benchmarks/reproduction/reproduce_paper.py",
                             *(argv or sys.argv[1:])]),
        "budget": {
            "episodes": args.episodes,
            "n_envs_requested": args.n_envs,
            "seed": args.seed,
            "quick": args.quick,
            "window": args.window,
        },
        "formulations": {n: f._asdict() for n, f in forms.items()},
        "training": {n: r.record() for n, r in runs.items()},
        "reward_curves": claims.reward_curve_summary(runs, args.window),
        "evaluation_sets": [s.name for s in sets],
        "controllers": labels,
        "metrics": metrics,
        "takeoff": takeoff,
        "figures": figures,
        "models": {
            **{n: model_path(args.out, n).name for n in runs},
            **({f"{n} (takeoff-trained)": model_path(args.out, n, "takeoff").name
                for n in forms} if args.takeoff_training else {}),
        },
    }
    data["claims"] = claims.check_claims(data)
    data["faa_diagnostics"] = diag.faa_diagnostics(runs, trajs)
    data["notes"] = diag.notes(data)
    data["total_wall_time_s"] = round(time.perf_counter() - t_start, 2)
    data["machine_load_end"] = machine_load()
    data["code_path"] = code_path()
    data = jsonable(data)
    write_json(args.out / "reproduction.json", data)
    md = args.out / "reproduction.md"
    md.write_text(report.render_markdown(data) + "\n")
    print(md)
    first = shown(model_path(args.out, next(iter(runs))))
    print(f"\ndone in {data['total_wall_time_s']:.0f} s. Next:\n"
          f"  python benchmarks/fly.py {first} --set tracking_disturbed   # beside the PID\n"
          f"  tensorboard --logdir {shown(args.out / 'tb')}   # curves, heatmaps, ITAE vs PID")
    return data


def write_figures(args, runs, forms, trajs, labels) -> dict[str, str]:
    out = args.out
    returns = {
        PAPER_LABELS.get(n) or forms[n].label or n: r.episode_returns for n, r in runs.items()
    }
    plot_rewards(returns, args.window, out / FIGURES["rewards"])
    plot_sets(
        trajs,
        labels,
        STEP_SET_NAME,
        out / FIGURES["step"],
        "Step to theta_des = 1 deg from theta0 = 0 deg (Figs. 3 and 6)",
    )
    tracking_labels = [lab for lab in labels if "POMDP" not in lab and lab != "no control"]
    plot_sets(
        trajs,
        tracking_labels,
        "tracking",
        out / FIGURES["tracking"],
        "Variable theta tracking, no disturbance (Figs. 7a, 8a)",
    )
    plot_sets(
        trajs,
        tracking_labels,
        "tracking_disturbed",
        out / FIGURES["tracking_disturbed"],
        "Variable theta tracking, turbulence + 10 % sensor noise (Figs. 7b, 8b)",
    )
    takeoff_labels = [lab for lab in trajs if "takeoff" in trajs[lab] and "POMDP" not in lab]
    plot_sets(
        trajs,
        takeoff_labels,
        "takeoff",
        out / FIGURES["takeoff"],
        "Take-off derivatives, step to 1 deg",
    )
    return {k: v for k, v in FIGURES.items()}


if __name__ == "__main__":
    main()
