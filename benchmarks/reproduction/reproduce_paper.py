"""Reproduce the paper: MDP vs POMDP Q-learning, FAA, tuned PID, trimmed flight (and SAC).

Usage (the main command, ``make main``)::

    python benchmarks/reproduction/reproduce_paper.py                 # tracking + paper MDP, POMDP
    python benchmarks/reproduction/reproduce_paper.py --episodes 2000 # shorter budget
    python benchmarks/reproduction/reproduce_paper.py --formulation paper_mdp paper_pomdp
    python benchmarks/reproduction/reproduce_paper.py --params runs/tuning/s1/best.json
    python benchmarks/reproduction/reproduce_paper.py --episodes 40 --n-envs 8 --quick \
        --out-dir /tmp/x

Steps, all with fixed seeds:

1. Train ``TabularQ`` for each formulation (default: ``experiments.MAIN_FORMULATIONS``, the
   default formulation of ``experiments/formulations.py`` and the paper's MDP and POMDP,
   section 4 and Table 5)
   on ``ChakaPitchVecEnv`` for an exact number of episodes (the envs used
   divide the episode count: 20,000 = 200 envs x 100 rounds by default), with TensorBoard
   logs under ``<out-dir>/tb/``. Every finished episode's return is kept in episode order.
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
5. Write ``<out-dir>/reproduction.json`` (training records, every metric of every controller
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

from benchmarks import common
from benchmarks.reproduction import faa_diagnostics as diag
from benchmarks.reproduction import paper_claims as claims
from benchmarks.reproduction import reproduction_report as report
from experiments.formulations import MAIN_FORMULATIONS, Formulation, get_formulation
from experiments.params import formulation_from_params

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
        help="parallel envs (a divisor of the episode count is used; see common.episode_plan)",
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
    p.add_argument(
        "--quick",
        action="store_true",
        help="reduced evaluation sets (2 initial conditions, at most 2 s): smoke tests",
    )
    p.add_argument("--out-dir", type=Path, default=common.RESULTS_DIR)
    return p.parse_args(argv)


def sac_controller() -> common.Controller | None:
    """SAC from ``benchmarks/sac/sac_baseline.py`` when a trained model exists, else ``None``."""
    from benchmarks.sac import sac_baseline

    try:
        got = sac_baseline.load_sac_controller()
    except (FileNotFoundError, OSError) as exc:
        print(f"SAC skipped: {type(exc).__name__}: {exc}")
        return None
    if got is None:
        return None
    overrides = dict(sac_baseline.EVAL_TASK_OVERRIDES)
    return common.Controller("SAC", got, common.controller_overrides(overrides))


def train_all(args: argparse.Namespace, forms: dict[str, Formulation], phase: str | None):
    runs = {}
    for name, f in forms.items():
        tag = name if phase is None else f"{name}_{phase}"
        tb = args.out_dir / "tb" if args.tensorboard else None
        runs[name] = common.train_formulation(
            tag.replace(":", "_"),
            f,
            episodes=args.episodes,
            n_envs=args.n_envs,
            seed=args.seed,
            task_overrides=None if phase is None else {"phase": phase},
            tensorboard_log=tb,
        )
        r = runs[name]
        print(
            f"trained {tag}: {r.plan['episodes']} episodes, {r.env_steps:,} steps, "
            f"{r.wall_time_s:.1f} s"
        )
    return runs


def table_controllers(
    runs: dict[str, common.TrainingRun], forms: dict[str, Formulation], suffix: str = ""
) -> list[common.Controller]:
    out = []
    for name, run in runs.items():
        label = PAPER_LABELS.get(name) or forms[name].label or name
        out.append(common.greedy_controller(label + suffix, run))
        out.append(common.faa_controller(f"{label}+FAA{suffix}", run))
    return out


def evaluation_sets(quick: bool) -> list[Any]:
    from dataclasses import replace

    from envs.evaluation import EVALUATION_SETS

    names = list(EVALUATION_SETS)
    sets = common.reduced_sets(names, 2, 2.0) if quick else common.reduced_sets(names, None, None)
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
        m = common.moving_mean(r, min(window, max(r.size, 1)))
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
    args.out_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    forms = {name: get_formulation(name) for name in args.formulation}
    for path in args.params:
        name, f = formulation_from_params(path)
        forms[name] = f

    runs = train_all(args, forms, None)
    sets = evaluation_sets(args.quick)
    controllers = [*table_controllers(runs, forms), common.pid_controller(), common.no_control()]
    sac = sac_controller()
    if sac is not None:
        controllers.append(sac)
    metrics, trajs = {}, {}
    for c in controllers:
        metrics[c.label], trajs[c.label] = common.evaluate_controller(c, sets)
        print(f"evaluated {c.label}")

    takeoff: dict[str, Any] = {"cruise_tables_on_takeoff_set": True, "takeoff_trained": None}
    if args.takeoff_training:
        t_runs = train_all(args, forms, "takeoff")
        t_set = [s for s in sets if s.name == "takeoff"]
        t_metrics = {}
        for c in [*table_controllers(t_runs, forms, " (takeoff-trained)")]:
            t_metrics[c.label], tr = common.evaluate_controller(c, t_set)
            trajs[c.label] = tr
        takeoff["takeoff_trained"] = {
            "training": {n: r.record() for n, r in t_runs.items()},
            "metrics": t_metrics,
            "first_positive_episode": {
                n: common.first_positive_episode(r.episode_returns, args.window)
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
    }
    data["claims"] = claims.check_claims(data)
    data["faa_diagnostics"] = diag.faa_diagnostics(runs, trajs)
    data["notes"] = diag.notes(data)
    data["total_wall_time_s"] = round(time.perf_counter() - t_start, 2)
    data["machine_load_end"] = common.machine_load()
    data = common.jsonable(data)
    common.write_json(args.out_dir / "reproduction.json", data)
    md = args.out_dir / "reproduction.md"
    md.write_text(report.render_markdown(data) + "\n")
    print(md)
    return data


def write_figures(args, runs, forms, trajs, labels) -> dict[str, str]:
    out = args.out_dir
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
