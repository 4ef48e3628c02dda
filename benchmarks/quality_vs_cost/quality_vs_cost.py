"""Control quality against training cost: TabularQ (greedy, FAA), SAC and the PID, every seed.

Both learners train on the same formulation (``--formulation``, default
:data:`experiments.formulations.DEFAULT_FORMULATION`) and are flown on the same fixed sets by
the same evaluator. Reads:

- SAC: ``sac_<formulation>.json`` (``benchmarks/sac/sac_report.py``): per seed its training
  wall time, env steps, per-set numbers and learning curve; the tuned PID flown on the same
  sets.
- TabularQ: ``tabular_<formulation>.json``, which ``--train-tabular`` writes (trains the
  formulation's TabularQ for each seed, here, one after the other, and flies its greedy and
  FAA policies, the FAA policy with the formulation's flight-time settings, on the same
  sets); without it, the formulation study's ``formulation.json`` when it holds the
  formulation.

Writes ``quality_vs_cost.json`` and ``quality_vs_cost.png``: nominal and disturbed
(turbulence + sensor noise) ITAE and control effort against training wall time and env
steps, one marker per seed, SAC's learning curves as thin lines, the PID as a dashed line::

    python benchmarks/quality_vs_cost/quality_vs_cost.py [--train-tabular] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks.markdown_tables import fmt
from benchmarks.results_io import RESULTS_DIR, load_json, machine_load, write_json
from benchmarks.table_registry import TableSpec

NOMINAL = "nominal"
DISTURBED = "turbulence_noise"
#: (set, metric) of the chart's rows
PANELS = ((NOMINAL, "itae_deg_s2"), (NOMINAL, "control_effort_rad"),
          (DISTURBED, "itae_deg_s2"), (DISTURBED, "control_effort_rad"))
POINT_METRICS = ("itae_deg_s2", "control_effort_rad", "rms_error_deg")
MARKERS = {"TabularQ greedy": "o", "TabularQ FAA": "s", "SAC": "^"}


def tabular_path(formulation: str, results_dir: Path = RESULTS_DIR) -> Path:
    """``<results>/tabular_<formulation>.json``."""
    return Path(results_dir) / f"tabular_{formulation}.json"


def train_tabular(formulation: str, seeds: Sequence[int], n_envs: int = 256,
                  sets: Sequence[Any] | None = None, episodes: int | None = None
                  ) -> dict[str, Any]:
    """Train the formulation's TabularQ for each seed here and fly it on ``sets``.

    :param formulation: registered formulation.
    :param seeds: training seeds, trained one after the other in this process.
    :param n_envs: aircraft per vectorised step.
    :param sets: evaluation sets (default: every set, as SAC is flown).
    :param episodes: training episodes (``None``: the formulation's budget).
    :return: ``{"formulation", "seeds", "runs": {seed: run}, ...}``; each run as the
        formulation study records it (training record, ``faa`` and ``greedy`` per set).
    """
    from benchmarks.formulation.formulation_study import run_rung
    from envs.evaluation import EVALUATION_SETS

    sets = list(EVALUATION_SETS if sets is None else sets)
    runs, t0 = {}, time.perf_counter()
    for seed in seeds:
        runs[str(seed)] = run_rung(formulation, seed, episodes, n_envs, sets, None)
        print(f"TabularQ {formulation} seed {seed}: "
              f"{runs[str(seed)]['training']['wall_time_s']:.1f} s training", flush=True)
    return {"formulation": formulation, "seeds": [int(s) for s in seeds], "n_envs": n_envs,
            "episodes": episodes, "runs": runs, "wall_time_s": round(time.perf_counter() - t0, 1),
            "machine_load_end": machine_load()}


def tabular_runs(formulation: str, results_dir: Path) -> tuple[dict[str, Any], str] | None:
    """``(seed -> run, source file)`` of TabularQ on the formulation, or ``None``."""
    own = tabular_path(formulation, results_dir)
    if own.exists():
        return load_json(own)["runs"], own.name
    study = Path(results_dir) / "formulation.json"
    if study.exists():
        runs = load_json(study).get("rungs", {}).get(formulation)
        if runs:
            return runs, study.name
    return None


def _metrics(per_set: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for set_name in (NOMINAL, DISTURBED):
        m = per_set.get(set_name, {})
        out[set_name] = {k: m.get(k) for k in POINT_METRICS}
    out["envelope_exits"] = sum(int(v.get("n_terminated", 0)) for v in per_set.values())
    out["sets_flown"] = len(per_set)
    return out


def tabular_points(runs: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One point per (seed, policy) of TabularQ."""
    points = []
    for seed, run in runs.items():
        for policy, label in (("greedy", "TabularQ greedy"), ("faa", "TabularQ FAA")):
            if policy not in run:
                continue
            points.append({"algorithm": label, "seed": int(seed),
                           "wall_time_s": run["training"]["wall_time_s"],
                           "env_steps": run["training"]["env_steps"], **_metrics(run[policy])})
    return points


def sac_points(sac: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One point per SAC seed (its final policy), with its learning curve."""
    points = []
    for seed, run in sac["per_seed"].items():
        t = run["training"]
        points.append({"algorithm": "SAC", "seed": int(seed), "wall_time_s": t["wall_time_s"],
                       "env_steps": t["env_steps"], "device": t.get("device"),
                       "backend": t.get("backend", "sb3"),
                       **_metrics(run["sets"]), "curve": run["learning_curve"]})
    return points


def _label_log_axes(ax: Any) -> None:
    """Readable log axes: on an axis spanning less than two decades, plain labels at 2 and
    5 × each power of ten (matplotlib's own minor labels overlap there, or are missing
    when the span holds no power of ten); on a wider one, the powers of ten only."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
        if lo > 0 and hi / lo < 100:
            axis.set_minor_locator(LogLocator(base=10, subs=(2.0, 5.0)))
            axis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        else:
            axis.set_minor_formatter(NullFormatter())
        axis.set_tick_params(which="minor", labelsize=7)


def plot(result: Mapping[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(PANELS), 2, figsize=(11, 11), squeeze=False)
    ylabels = {"itae_deg_s2": "ITAE (deg s²)", "control_effort_rad": "effort Σ|ΔδE| (rad)"}
    colours = {"TabularQ greedy": "C0", "TabularQ FAA": "C1", "SAC": "C2"}
    for r, (set_name, metric) in enumerate(PANELS):
        for c, (xkey, xlabel) in enumerate((("wall_time_s", "training wall time (s)"),
                                            ("env_steps", "env steps"))):
            ax = axes[r][c]
            for algo, marker in MARKERS.items():
                pts = [p for p in result["points"] if p["algorithm"] == algo
                       and p[set_name][metric] is not None]
                ax.scatter([p[xkey] for p in pts], [p[set_name][metric] for p in pts],
                           marker=marker, s=45, color=colours[algo], label=algo, zorder=5)
            for p in result["points"]:
                if p["algorithm"] == "SAC" and p.get("curve"):
                    cx = "training_wall_time_s" if xkey == "wall_time_s" else "env_steps"
                    ax.plot([q[cx] for q in p["curve"]],
                            [q[set_name][metric] for q in p["curve"]],
                            lw=0.7, alpha=0.5, color=colours["SAC"])
            pid = result["pid"].get(set_name, {}).get(metric)
            if pid is not None:
                ax.axhline(pid, color="C3", ls="--", lw=1.2, label="tuned PID (no training)")
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.set_ylabel(f"{set_name}\n{ylabels[metric]}", fontsize=8)
            if r == len(PANELS) - 1:
                ax.set_xlabel(xlabel)
    for ax in (a for row in axes for a in row):
        _label_log_axes(ax)
    axes[0][0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Quality against training cost, formulation {result['formulation']} "
                 "(every seed; SAC's learning curves as lines; lower is better)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def quality_markdown(data: Mapping[str, Any]) -> str:
    """The docs' table of ``quality_vs_cost.json``: every seed of every learner, the PID."""
    head = ("| algorithm | seed | env steps | training wall time (s) | nominal ITAE (deg s²) "
            "| nominal effort (rad) | t+n ITAE (deg s²) | t+n RMS error (deg) "
            "| t+n effort (rad) | envelope exits (all sets) |")
    lines = [head, "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for p in data["points"]:
        n, d = p[NOMINAL], p[DISTURBED]
        lines.append(f"| {p['algorithm']} | {p['seed']} | {p['env_steps']:,} "
                     f"| {p['wall_time_s']:,.1f} | {fmt(n['itae_deg_s2'])} "
                     f"| {fmt(n['control_effort_rad'])} | {fmt(d['itae_deg_s2'])} "
                     f"| {fmt(d['rms_error_deg'])} | {fmt(d['control_effort_rad'])} "
                     f"| {p['envelope_exits']} ({p['sets_flown']} sets) |")
    pid_n, pid_d = data["pid"].get(NOMINAL, {}), data["pid"].get(DISTURBED, {})
    lines.append(f"| tuned PID | | (no training) | | {fmt(pid_n.get('itae_deg_s2'))} "
                 f"| {fmt(pid_n.get('control_effort_rad'))} | {fmt(pid_d.get('itae_deg_s2'))} "
                 f"| {fmt(pid_d.get('rms_error_deg'))} "
                 f"| {fmt(pid_d.get('control_effort_rad'))} | |")
    lines += ["", f"Formulation `{data['formulation']}`; t+n: the turbulence + sensor noise "
              f"set. Sources: {', '.join(data['sources'])}. Training wall time on this "
              "machine, without the evaluations; TabularQ's seeds trained one after the other "
              "in one process, SAC's in parallel processes (one CPU thread each)"
              + _sac_setting(data) + "."]
    return "\n".join(lines)


def _sac_setting(data: Mapping[str, Any]) -> str:
    """``"; SAC: sbx on cpu:0, train_freq 16, gradient_steps 16"`` (empty when unknown)."""
    sac = data.get("sac_setting")
    if not sac:
        return ""
    return (f"; SAC: {', '.join(sac['backends'])} on {', '.join(sac['devices'])}, "
            f"{sac['n_envs']} env, train_freq {sac['train_freq']}, gradient_steps "
            f"{sac['gradient_steps']}")


#: the rows of the headline table: (set or None, key, row label, has a PID value)
HEADLINE_ROWS = (
    (NOMINAL, "itae_deg_s2", "nominal ITAE (deg s²)", True),
    (NOMINAL, "control_effort_rad", "nominal effort (rad)", True),
    (DISTURBED, "rms_error_deg", "t+n RMS error (deg)", True),
    (DISTURBED, "control_effort_rad", "t+n effort (rad)", True),
    (None, "envelope_exits", "envelope exits", False),
    (None, "wall_time_s", "training wall time (s)", False),
    (None, "env_steps", "training env steps", False),
)


def _cell(point: Mapping[str, Any], set_name: str | None, key: str) -> str:
    value = point[key] if set_name is None else point[set_name][key]
    return f"{value:,}" if key == "env_steps" else fmt(value)


def headline_markdown(data: Mapping[str, Any]) -> str:
    """The README's comparison: each learner's seeds as columns beside the PID, with the
    training cost (narrow enough for a page: one row per metric and learner)."""
    by_algo = {algo: sorted((p for p in data["points"] if p["algorithm"] == algo),
                            key=lambda p: p["seed"]) for algo in MARKERS}
    by_algo = {a: pts for a, pts in by_algo.items() if pts}
    seeds = sorted({p["seed"] for pts in by_algo.values() for p in pts})
    lines = ["| metric | controller | " + " | ".join(f"seed {s}" for s in seeds)
             + " | tuned PID |", "|---|---|" + "---:|" * (len(seeds) + 1)]
    for set_name, key, label, has_pid in HEADLINE_ROWS:
        pid = fmt(data["pid"].get(set_name, {}).get(key)) if has_pid else ""
        learners = by_algo
        if set_name is None and key != "envelope_exits":  # one training, both policies
            learners = {a.replace(" greedy", ""): pts for a, pts in by_algo.items()
                        if not a.endswith(" FAA")}
        for i, (algo, pts) in enumerate(learners.items()):
            cells = {p["seed"]: _cell(p, set_name, key) for p in pts}
            lines.append(f"| {label if i == 0 else ''} | {algo} | "
                         + " | ".join(cells.get(s, "") for s in seeds)
                         + f" | {pid if i == 0 else ''} |")
    ratios = []
    for algo, pts in by_algo.items():
        parts = []
        for set_name, key, label, has_pid in HEADLINE_ROWS:
            pid = data["pid"].get(set_name, {}).get(key) if has_pid else None
            if pid:
                r = [p[set_name][key] / pid for p in pts]
                parts.append(f"{label.split(' (')[0]} {fmt(min(r), 2)}–{fmt(max(r), 2)}×")
        ratios.append(f"{algo}: " + ", ".join(parts))
    lines += ["", "Against the tuned PID, the range over the seeds: " + "; ".join(ratios) + "."]
    lines += ["", f"Formulation `{data['formulation']}` for both learners; nominal: the set "
              f"`{NOMINAL}`, a 1° step; t+n: the set `{DISTURBED}`, the same step in "
              "turbulence with 10 % sensor noise; envelope exits summed over every evaluation "
              "set; training wall time on this machine" + _sac_setting(data) + "; the tuned "
              "PID needs no training (`benchmarks/results/quality_vs_cost.json`)."]
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [
    TableSpec("quality-vs-cost", "quality_vs_cost.json", quality_markdown),
    TableSpec("quality-headline", "quality_vs_cost.json", headline_markdown),
]


def build(formulation: str, results_dir: Path) -> dict[str, Any]:
    """The chart's data from the result files.

    :raises FileNotFoundError: when the SAC summary or every TabularQ source is missing.
    """
    sac_file = Path(results_dir) / f"sac_{formulation}.json"  # sac_report.summary_path
    if not sac_file.exists():
        raise FileNotFoundError(f"{sac_file} missing: run benchmarks/sac/sac_baseline.py per "
                                "seed, then benchmarks/sac/sac_report.py")
    tab = tabular_runs(formulation, results_dir)
    if tab is None:
        raise FileNotFoundError(f"no TabularQ runs of {formulation!r} in {results_dir}: run "
                                "this script with --train-tabular")
    sac = load_json(sac_file)
    runs, tab_source = tab
    sac_pts = sac_points(sac)
    config = sac.get("config", {})
    setting = {"backends": sorted({p["backend"] for p in sac_pts}),
               "devices": sorted({str(p["device"]) for p in sac_pts}),
               "n_envs": config.get("n_envs"), "train_freq": config.get("train_freq"),
               "gradient_steps": config.get("gradient_steps")}
    return {"formulation": formulation, "sets": [NOMINAL, DISTURBED],
            "points": tabular_points(runs) + sac_pts,
            "sac_setting": setting if config else None,
            "pid": {s: sac["pid"][s] for s in (NOMINAL, DISTURBED) if s in sac["pid"]},
            "sources": [tab_source, sac_file.name]}


def main(argv: list[str] | None = None) -> Path:
    from experiments.formulations import DEFAULT_FORMULATION, get_formulation

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--formulation", default=DEFAULT_FORMULATION)
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    parser.add_argument("--train-tabular", action="store_true",
                        help="train TabularQ for each seed first (tabular_<formulation>.json)")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--n-envs", type=int, default=256)
    parser.add_argument("--episodes", type=int, default=None,
                        help="TabularQ training episodes (default: the formulation's)")
    args = parser.parse_args(argv)
    try:
        get_formulation(args.formulation)
    except ValueError as exc:
        parser.error(str(exc))
    if args.n_envs < 1 or (args.episodes is not None and args.episodes < 1):
        parser.error("--n-envs and --episodes must be >= 1")
    if args.train_tabular:
        write_json(tabular_path(args.formulation, args.results_dir),
                   train_tabular(args.formulation, args.seeds, args.n_envs,
                                 episodes=args.episodes))
    try:
        result = build(args.formulation, args.results_dir)
    except FileNotFoundError as exc:
        parser.error(str(exc))
    plot(result, args.results_dir / "quality_vs_cost.png")
    return write_json(args.results_dir / "quality_vs_cost.json", result)


if __name__ == "__main__":
    main()
