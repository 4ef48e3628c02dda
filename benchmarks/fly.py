"""Fly a saved TabularQ model on an evaluation set and plot it beside the tuned PID.

Usage::

    python benchmarks/fly.py runs/main/flyable.zip                           # nominal set
    python benchmarks/fly.py runs/main/flyable.zip --set servo_tracking_disturbed
    python benchmarks/fly.py runs/main/paper_mdp.zip --set takeoff --greedy --out fig.png
    python benchmarks/fly.py my_model.zip --formulation flyable   # a plain model.save zip

A model saved by ``make main`` (``benchmarks.model_files.save_model``) records its formulation,
hence the observation layout, action mode and flight settings to fly it with; a plain
``model.save`` zip needs ``--formulation``, the registered formulation it was trained on.
The FAA policy of the table flies (``--greedy`` adds the greedy table policy), beside the
tuned PID with the set's own trim elevator, on every initial condition of the set (or
``--max-ics`` of them). Prints the mean metrics of each and writes the figure
(``<model>_<set>.png`` beside the model unless ``--out`` says otherwise): one colour per
controller, the median over the initial conditions and their range, pitch, error, pitch
rate and elevator (surface and, on servo sets, command), the metrics in the legend.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from benchmarks.controller_evaluation import evaluate_controller, mean_metric, reduced_sets
from benchmarks.controllers import Controller, controller_overrides, pid_controller
from benchmarks.markdown_tables import fmt, markdown_table
from benchmarks.model_files import load_model
from envs.flight_policy import flown_with

#: the metrics printed for each controller (means over the set's initial conditions)
COLUMNS = ("itae_deg_s2", "rms_error_deg", "steady_state_error_deg", "control_effort_rad",
           "reversals_per_s")
#: one colour per kind of controller, the same in every figure
COLOURS = {"FAA": "tab:blue", "greedy": "tab:orange", "PID": "tab:red"}


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from envs.evaluation import EVALUATION_SETS
    from experiments.formulations import FORMULATIONS

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model", type=Path, help="a model zip (make main's, or any model.save)")
    p.add_argument("--set", default="nominal", choices=sorted(EVALUATION_SETS),
                   help="evaluation set to fly")
    p.add_argument("--formulation", choices=sorted(FORMULATIONS), default=None,
                   help="the formulation a plain model.save zip was trained on (a zip from "
                   "make main records its own)")
    p.add_argument("--greedy", action="store_true", help="also fly the greedy table policy")
    p.add_argument("--no-pid", dest="pid", action="store_false", help="leave the PID out")
    p.add_argument("--max-ics", type=_positive_int, default=None,
                   help="fly at most this many of the set's initial conditions, evenly "
                   "spaced (default: all)")
    p.add_argument("--quick", action="store_true",
                   help="2 initial conditions, at most 2 s (smoke tests)")
    p.add_argument("--out", type=Path, default=None, help="PNG to write")
    return p.parse_args(argv)


def controllers(model: Any, record: dict[str, Any], greedy: bool, pid: bool
                ) -> list[Controller]:
    """The model's FAA policy (and greedy policy), and the tuned PID."""
    name = record.get("formulation", "model")
    overrides = controller_overrides(record["task_kwargs"])
    faa = flown_with(model.faa_policy(), record.get("flight"))
    out = [Controller(f"{name} FAA", faa, overrides)]
    if greedy:
        out.append(Controller(f"{name} greedy", model, overrides))
    if pid:
        out.append(pid_controller())
    return out


def colour(label: str) -> str:
    """The figure colour of a controller, by its kind (the last word of its label)."""
    return COLOURS.get(label.split()[-1], "tab:gray")


def legend_note(means: dict[str, float | None]) -> str:
    """The metrics a controller's legend entry carries."""
    return (f"ITAE {fmt(means['itae_deg_s2'])} deg s², RMS {fmt(means['rms_error_deg'])}°, "
            f"effort {fmt(means['control_effort_rad'])} rad")


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Fly, print the table, write the figure; returns ``{"metrics", "figure"}``."""
    from envs.plots import plot_set_summary

    args = parse_args(argv)
    model, record = load_model(args.model, args.formulation)
    n_ics = 2 if args.quick else args.max_ics
    sets = reduced_sets([args.set], n_ics, 2.0 if args.quick else None)
    metrics, trajs = {}, {}
    for c in controllers(model, record, args.greedy, args.pid):
        got, tr = evaluate_controller(c, sets)
        metrics[c.label], trajs[c.label] = got[args.set], tr[args.set]
    means = {label: {k: mean_metric({args.set: m}, args.set, k) for k in COLUMNS}
             for label, m in metrics.items()}
    print(f"{args.set}: {sets[0].description}")
    print(markdown_table(["controller", *COLUMNS],
                                [[label, *row.values()] for label, row in means.items()]))
    out = args.out or args.model.with_name(f"{args.model.stem}_{args.set}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    n = trajs[next(iter(trajs))].num_envs
    plot_set_summary(trajs, str(out),
                     title=f"{args.model.name} on the set {args.set} ({sets[0].description}; "
                     f"{n} initial conditions)",
                     colours={label: colour(label) for label in trajs},
                     legend_notes={label: legend_note(row) for label, row in means.items()})
    print(out)
    return {"metrics": metrics, "figure": str(out)}


if __name__ == "__main__":
    try:
        main()
    except (FileNotFoundError, ValueError) as exc:
        sys.exit(f"fly: {exc}")
