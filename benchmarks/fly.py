"""Fly a saved TabularQ model on an evaluation set and plot it beside the tuned PID.

Usage::

    python benchmarks/fly.py runs/main/tracking.zip                          # nominal set
    python benchmarks/fly.py runs/main/tracking.zip --set tracking_disturbed
    python benchmarks/fly.py runs/main/paper_mdp.zip --set takeoff --greedy --out fig.png

The model must have been saved by ``make main`` (``benchmarks.common.save_model``): the zip
records its formulation, hence the observation layout and action mode to fly it with. The
FAA policy of the table flies (``--greedy`` adds the greedy table policy), beside the tuned
PID with the set's own trim elevator, every initial condition of the set. Prints the mean
ITAE, control effort and steady-state error of each and writes the plot
(``<model>_<set>.png`` beside the model unless ``--out`` says otherwise).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from benchmarks import common

#: the metrics printed for each controller (means over the set's initial conditions)
COLUMNS = ("itae_deg_s2", "rms_error_deg", "steady_state_error_deg", "control_effort_rad",
           "reversals_per_s")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from envs.evaluation import EVALUATION_SETS

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("model", type=Path, help="a model zip written by make main")
    p.add_argument("--set", default="nominal", choices=sorted(EVALUATION_SETS),
                   help="evaluation set to fly")
    p.add_argument("--greedy", action="store_true", help="also fly the greedy table policy")
    p.add_argument("--no-pid", dest="pid", action="store_false", help="leave the PID out")
    p.add_argument("--max-ics", type=int, default=5, help="initial conditions plotted")
    p.add_argument("--quick", action="store_true",
                   help="2 initial conditions, at most 2 s (smoke tests)")
    p.add_argument("--out", type=Path, default=None, help="PNG to write")
    return p.parse_args(argv)


def controllers(model: Any, record: dict[str, Any], greedy: bool, pid: bool
                ) -> list[common.Controller]:
    """The model's FAA policy (and greedy policy), and the tuned PID."""
    name = record.get("formulation", "model")
    overrides = common.controller_overrides(record["task_kwargs"])
    faa = common.flight_policy(model.faa_policy(), record.get("flight"))
    out = [common.Controller(f"{name} FAA", faa, overrides)]
    if greedy:
        out.append(common.Controller(f"{name} greedy", model, overrides))
    if pid:
        out.append(common.pid_controller())
    return out


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Fly, print the table, write the plot; returns ``{"metrics", "figure"}``."""
    from envs.plots import plot_rollouts

    args = parse_args(argv)
    model, record = common.load_model(args.model)
    sets = common.reduced_sets([args.set], 2 if args.quick else None,
                               2.0 if args.quick else None)
    metrics, trajs = {}, {}
    for c in controllers(model, record, args.greedy, args.pid):
        got, tr = common.evaluate_controller(c, sets)
        metrics[c.label], trajs[c.label] = got[args.set], tr[args.set]
    rows = [[label, *(common.mean_metric({args.set: m}, args.set, k) for k in COLUMNS)]
            for label, m in metrics.items()]
    print(f"{args.set}: {sets[0].description}")
    print(common.markdown_table(["controller", *COLUMNS], rows))
    out = args.out or args.model.with_name(f"{args.model.stem}_{args.set}.png")
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_rollouts(trajs, str(out), title=f"{args.model.name} on {args.set}",
                  max_ics=args.max_ics)
    print(out)
    return {"metrics": metrics, "figure": str(out)}


if __name__ == "__main__":
    try:
        main()
    except (FileNotFoundError, ValueError) as exc:
        sys.exit(f"fly: {exc}")
