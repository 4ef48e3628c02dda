"""Control quality against training cost: TabularQ greedy, TabularQ + FAA and SAC.

Reads what the other benchmarks wrote (no training here): ``reproduction.json`` (each
TabularQ formulation's training wall time and env steps, and the nominal-set ITAE of its
greedy and FAA policies) and every ``sac*.json`` (SAC's wall time, env steps and ITAE on the
same evaluation set), plus the tuned PID's ITAE as a reference line. Writes
``benchmarks/results/quality_vs_cost.json`` and ``quality_vs_cost.png`` (ITAE against
training wall time, log-log) and prints the JSON path::

    python benchmarks/quality_vs_cost/quality_vs_cost.py
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from benchmarks.common import RESULTS_DIR, load_json, mean_metric, write_json

SET = "nominal"
METRIC = "itae_deg_s2"


def tabular_points(rep: dict[str, Any]) -> list[dict[str, Any]]:
    """One point per (formulation, policy) of a reproduction."""
    points = []
    for name, record in rep["training"].items():
        label = rep["formulations"][name].get("label") or name
        for policy, controller in (("greedy", label), ("FAA", f"{label}+FAA")):
            itae = mean_metric(rep["metrics"].get(controller, {}), SET, METRIC)
            if itae is None:
                continue
            points.append({"algorithm": f"TabularQ {policy}", "run": name,
                           "controller": controller, "wall_time_s": record["wall_time_s"],
                           "env_steps": record["env_steps"], METRIC: itae})
    return points


def sac_points(results_dir: Path) -> list[dict[str, Any]]:
    """One point per SAC result file."""
    points = []
    for path in sorted(results_dir.glob("sac*.json")):
        data = load_json(path)
        itae = mean_metric(data.get("evaluation", {}), SET, METRIC)
        if itae is None or "training" not in data:
            continue
        points.append({"algorithm": "SAC", "run": path.stem, "controller": data.get("name", "SAC"),
                       "reward": data.get("reward"), "wall_time_s": data["training"]["wall_time_s"],
                       "env_steps": data["training"]["env_steps"], METRIC: itae})
    return points


def plot(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    markers = {"TabularQ greedy": "o", "TabularQ FAA": "s", "SAC": "^"}
    for algo, marker in markers.items():
        pts = [p for p in result["points"] if p["algorithm"] == algo]
        ax.scatter([p["wall_time_s"] for p in pts], [p[METRIC] for p in pts], marker=marker,
                   s=50, label=algo)
        for p in pts:
            ax.annotate(p["run"], (p["wall_time_s"], p[METRIC]), fontsize=7,
                        xytext=(4, 3), textcoords="offset points")
    if result["pid_" + METRIC] is not None:
        ax.axhline(result["pid_" + METRIC], color="C3", ls="--", label="tuned PID")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("training wall time (s), this 2-core machine")
    ax.set_ylabel(f"ITAE on the {SET} set (deg s²), lower is better")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def quality_markdown(data: dict[str, Any]) -> str:
    """The README table of ``quality_vs_cost.json``."""
    lines = ["| algorithm | run | env steps | training wall time (s) | nominal ITAE (deg s²) |",
             "|---|---|---:|---:|---:|"]
    for p in sorted(data["points"], key=lambda p: p[METRIC]):
        lines.append(f"| {p['algorithm']} | {p['run']} | {p['env_steps']:,} | "
                     f"{p['wall_time_s']:,.1f} | {p[METRIC]:.3g} |")
    if data["pid_" + METRIC] is not None:
        lines.append(f"| tuned PID | (no training) | | | {data['pid_' + METRIC]:.3g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    rep = load_json(args.results_dir / "reproduction.json")
    result = {
        "set": SET, "metric": METRIC,
        "points": tabular_points(rep) + sac_points(args.results_dir),
        "pid_" + METRIC: mean_metric(rep["metrics"].get("PID", {}), SET, METRIC),
        "sources": ["reproduction.json", "sac*.json"],
    }
    plot(result, args.results_dir / "quality_vs_cost.png")
    return write_json(args.results_dir / "quality_vs_cost.json", result)


if __name__ == "__main__":
    main()
