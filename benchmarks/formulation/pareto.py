"""ITAE against control effort: the PID front, the tabular formulations and SAC.

Reads ``pid_front.json`` (``pid_front.py``), ``formulation.json`` (the formulation study:
each rung's greedy and FAA policy, every seed) and the SAC results (``sac*.json``, where
they exist) from the results folder and draws ``pareto.png``: one panel for the nominal set,
one for turbulence + 10 % sensor noise, both axes logarithmic. The PID front is the line
through the re-tuned PIDs (one per effort weight); a point below the line reaches a lower
ITAE than any PID of the same effort.

    python benchmarks/formulation/pareto.py
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

PANELS = (("nominal", "nominal"), ("turbulence_noise", "turbulence + 10 % sensor noise"))
SAC_FILES = ("sac.json", "sac_tracking.json", "sac_tracking_gamma0995.json")


def tabular_points(formulation: dict[str, Any], set_name: str) -> list[dict[str, Any]]:
    """(label, policy, seed, effort, ITAE) of every rung flown on ``set_name``."""
    out = []
    for rung, seeds in formulation.get("rungs", {}).items():
        for seed, res in seeds.items():
            for policy in ("greedy", "faa"):
                m = res.get(policy, {}).get(set_name)
                if m and m.get("itae_deg_s2") is not None:
                    out.append({"rung": rung, "policy": policy, "seed": seed,
                                "effort": m["control_effort_rad"], "itae": m["itae_deg_s2"]})
    return out


def sac_points(results_dir: Path, set_name: str) -> list[dict[str, Any]]:
    from benchmarks.results_io import load_json
    from experiments.formulations import DEFAULT_FORMULATION

    out = []
    seeds = sorted(p.name for p in results_dir.glob(f"sac_{DEFAULT_FORMULATION}_seed*.json"))
    for name in (*SAC_FILES, *seeds):  # the earlier paper-task runs, the default's seeds
        path = results_dir / name
        if not path.exists():
            continue
        agg = load_json(path).get("evaluation", {}).get(set_name, {}).get("aggregate")
        if agg:
            out.append({"label": path.stem, "effort": agg["control_effort_rad"]["mean"],
                        "itae": agg["itae_deg_s2"]["mean"]})
    return out


def plot(results_dir: Path, out: Path, highlight: tuple[str, ...] = ()) -> Path:
    """Draw the two panels and write ``out``; the rungs in ``highlight`` get larger markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from benchmarks.results_io import load_json

    front = load_json(results_dir / "pid_front.json")["points"]
    form_path = results_dir / "formulation.json"
    formulation = load_json(form_path) if form_path.exists() else {}
    fig, axes = plt.subplots(1, 2, figsize=(12.5, 6.2))
    rungs = list(formulation.get("rungs", {}))
    colours = {r: "crimson" if r in highlight else f"C{i % 7}" for i, r in enumerate(rungs)}
    for ax, (set_name, title) in zip(axes, PANELS, strict=True):
        pts = sorted((p[set_name]["control_effort_rad"], p[set_name]["itae_deg_s2"],
                      p["effort_weight"]) for p in front)
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "k-o", lw=1.5, ms=5,
                label="PID front (re-tuned per effort weight)", zorder=5)
        for e, i, w in pts:
            ax.annotate(f"w={w:g}", (e, i), textcoords="offset points", xytext=(4, 4),
                        fontsize=7)
        seen = set()
        for p in tabular_points(formulation, set_name):
            key = (p["rung"], p["policy"])
            marker = "o" if p["policy"] == "faa" else "x"
            big = p["rung"] in highlight
            ax.scatter(p["effort"], p["itae"], marker=marker, color=colours[p["rung"]],
                       s=60 if big else 25, zorder=6 if big else 4,
                       label=None if key in seen else f"{p['rung']} ({p['policy']})")
            seen.add(key)
        for p, marker in zip(sac_points(results_dir, set_name), "s^v", strict=False):
            ax.scatter(p["effort"], p["itae"], marker=marker, color="grey", s=30,
                       label=p["label"].replace("_", " "))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("control effort sum|d delta_e| [rad], mean over ICs")
        ax.set_ylabel("ITAE [deg s^2], mean over ICs")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=7, frameon=False)
    fig.suptitle("ITAE against elevator activity: tabular policies (x greedy, o FAA; each seed), "
                 "SAC and the PID front")
    fig.tight_layout(rect=(0, 0.17, 1, 1))
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(out)
    return out


def main(argv: list[str] | None = None) -> Path:
    from benchmarks.results_io import RESULTS_DIR

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", type=Path, default=RESULTS_DIR)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    from experiments.formulations import DEFAULT_FORMULATION

    return plot(args.results, args.out or args.results / "pareto.png",
                highlight=(DEFAULT_FORMULATION,))


if __name__ == "__main__":
    main()
