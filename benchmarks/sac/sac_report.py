"""The SAC seeds together: per-set table against the PID, targets, learning curves.

Reads the per-seed results of ``sac_baseline.py`` (``sac_<formulation>_seed<k>.json``),
flies the tuned PID on the same sets with the same shared evaluator, and writes
``sac_<formulation>.json`` (every seed's headline numbers per set, the PID's, the targets
per seed, the training cost), ``sac_<formulation>_learning_curves.png`` (ITAE and effort on
the nominal and turbulence + noise sets against env steps and training wall time, one
line per seed, the PID as a dashed line) and, when seed 0's model is saved, its responses
beside the PID's (``sac_<formulation>_response_<set>.png``)::

    python benchmarks/sac/sac_report.py [--formulation flyable] [--seeds 0 1 2]
        [--results-dir benchmarks/results] [--out <results-dir>/sac_<formulation>.json]

It prints, and records (``target_verdict``), whether the study's target is met: at least
2 of 3 seeds with nominal ITAE and turbulence + noise RMS error at most the PID's and no
envelope exit on any set.

``sac_table_markdown`` renders the one-row-per-set table of a single result file (the
earlier paper-task runs, ``sac.json`` and ``sac_tracking*.json``).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from benchmarks.markdown_tables import fmt
from benchmarks.results_io import RESULTS_DIR, load_json, write_json

__all__ = ["SUMMARY_METRICS", "TARGET_SEED_FRACTION", "plot_learning_curves", "sac_seeds_markdown",
           "sac_table_markdown", "summarize", "summary_path", "target_verdict", "targets"]

#: per-set numbers kept in the summary (means over the set's initial conditions)
SUMMARY_METRICS = ("itae_deg_s2", "rms_error_deg", "control_effort_rad", "command_effort_rad",
                   "steady_state_error_deg", "overshoot_pct", "reversals_per_s")
#: the disturbed set of the headline and of the targets
DISTURBED = "turbulence_noise"
#: the share of the seeds that must meet every per-seed target (2 of 3)
TARGET_SEED_FRACTION = 2 / 3

TABLE_METRICS = (
    ("rise_time_s", "rise (s)", "{:.2f}"),
    ("overshoot_pct", "overshoot (%)", "{:.1f}"),
    ("settling_time_s", "settling 2 % (s)", "{:.2f}"),
    ("steady_state_error_deg", "ss error (deg)", "{:.4f}"),
    ("iae_deg_s", "IAE (deg s)", "{:.3f}"),
    ("itae_deg_s2", "ITAE (deg s^2)", "{:.3f}"),
    ("control_effort_rad", "effort (rad)", "{:.3f}"),
    ("reversals_per_s", "reversals/s", "{:.1f}"),
    ("episode_reward", "episode reward", "{:,.0f}"),
)


def summary_path(formulation: str, results_dir: Path = RESULTS_DIR) -> Path:
    """``<results>/sac_<formulation>.json``."""
    return Path(results_dir) / f"sac_{formulation}.json"


def set_summary(result: Mapping[str, Any]) -> dict[str, Any]:
    """Headline numbers of one set of an ``evaluate`` result."""
    agg = result["aggregate"]
    out = {m: agg[m]["mean"] for m in SUMMARY_METRICS if m in agg}
    out["n_terminated"] = int(result["n_terminated"])
    out["n_envs"] = int(result["n_envs"])
    return out


def targets(sac: Mapping[str, Any], pid: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    """One seed's checks: no envelope exit on any set, nominal ITAE <= the PID's, RMS error
    under turbulence + noise <= the PID's. Each ``{"pass", "value", "bound"}``."""
    exits = sum(s["n_terminated"] for s in sac.values())
    checks = {"no_envelope_exit_any_set": {"pass": exits == 0, "value": exits, "bound": 0}}
    for name, set_name, metric in (("nominal_itae_le_pid", "nominal", "itae_deg_s2"),
                                   (f"{DISTURBED}_rms_le_pid", DISTURBED, "rms_error_deg")):
        if set_name in sac and set_name in pid:
            value, bound = sac[set_name][metric], pid[set_name][metric]
            ok = value is not None and bound is not None and value <= bound
            checks[name] = {"pass": bool(ok), "value": value, "bound": bound}
    return checks


def target_verdict(checks: Mapping[str, Mapping[str, Mapping[str, Any]]],
                   fraction: float = TARGET_SEED_FRACTION) -> dict[str, Any]:
    """The study's target over the seeds: at least ``fraction`` of them (2 of 3) meet every
    check of :func:`targets` (nominal ITAE and turbulence + noise RMS error <= the PID's,
    no envelope exit on any set).

    :param checks: seed -> :func:`targets` of that seed.
    :return: ``{"pass", "seeds_meeting", "seeds_needed", "seeds", "per_seed",
        "seeds_leaving_envelope"}``; ``per_seed``: seed -> whether it met every check.
    """
    per_seed = {s: all(c["pass"] for c in v.values()) for s, v in checks.items()}
    needed = math.ceil(fraction * len(per_seed) - 1e-9)
    meeting = sum(per_seed.values())
    return {"pass": bool(per_seed) and meeting >= needed, "seeds_meeting": meeting,
            "seeds_needed": needed, "seeds": len(per_seed), "per_seed": per_seed,
            "seeds_leaving_envelope": [s for s, v in checks.items()
                                       if not v["no_envelope_exit_any_set"]["pass"]]}


def verdict_line(verdict: Mapping[str, Any]) -> str:
    """One sentence: how many seeds met every target, against how many must."""
    met = [s for s, ok in verdict["per_seed"].items() if ok]
    exits = verdict["seeds_leaving_envelope"]
    return (f"Target ({verdict['seeds_needed']} of {verdict['seeds']} seeds meeting every "
            f"check): **{'met' if verdict['pass'] else 'missed'}**, "
            f"{verdict['seeds_meeting']} of {verdict['seeds']} "
            f"({'seeds ' + ', '.join(met) if met else 'none'}); "
            + (f"left the envelope on some set: seed(s) {', '.join(exits)}."
               if exits else "no seed left the envelope on any set."))


def _pid_summary(set_names: Sequence[str]) -> dict[str, Any]:
    from benchmarks.controller_evaluation import evaluate_controller
    from benchmarks.controllers import pid_controller

    metrics, _ = evaluate_controller(pid_controller(), list(set_names))
    return {name: set_summary(res) for name, res in metrics.items()}


def summarize(formulation: str, seeds: Sequence[int], results_dir: Path = RESULTS_DIR,
              pid: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The seeds' result files together, beside the PID (flown here unless given).

    :raises FileNotFoundError: naming a seed whose result file is missing.
    """
    from benchmarks.sac.sac_baseline import result_path

    per_seed: dict[str, Any] = {}
    for seed in seeds:
        path = result_path(formulation, seed, results_dir)
        if not path.exists():
            raise FileNotFoundError(f"no SAC result for seed {seed}: {path} (train it with "
                                    f"benchmarks/sac/sac_baseline.py --formulation "
                                    f"{formulation} --seed {seed})")
        data = load_json(path)
        t = data["training"]
        per_seed[str(seed)] = {
            "file": path.name,
            "training": {k: t[k] for k in ("env_steps", "gradient_steps", "wall_time_s",
                                            "env_steps_per_s", "gradient_steps_per_s",
                                            "backend", "device", "gpu", "torch_threads",
                                            "jax", "sbx", "resumed_at_env_steps",
                                            "stopped_by_wall_clock", "load_before",
                                            "load_after") if k in t},
            "learning_curve": t["learning_curve"],
            "sets": {name: set_summary(res) for name, res in data["evaluation"].items()},
            "command": data.get("command"),
        }
    first = load_json(result_path(formulation, seeds[0], results_dir))
    set_names = list(per_seed[str(seeds[0])]["sets"])
    pid = dict(pid) if pid is not None else _pid_summary(set_names)
    checks = {s: targets(per_seed[s]["sets"], pid) for s in per_seed}
    return {
        "formulation": formulation,
        "formulation_label": first.get("formulation_label", formulation),
        "seeds": [int(s) for s in seeds],
        "task_kwargs": first["task_kwargs"],
        "flight": first.get("flight", {}),
        "config": first["config"],
        "scaling": first["scaling"],
        "sets": set_names,
        "per_seed": per_seed,
        "pid": pid,
        "targets": checks,
        "seeds_meeting_all_targets": sum(all(c["pass"] for c in v.values())
                                         for v in checks.values()),
        "target_verdict": target_verdict(checks),
    }


def plot_learning_curves(data: Mapping[str, Any], path: Path) -> Path:
    """ITAE and effort on the curve sets against env steps and training wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    seeds = list(data["per_seed"])
    first_curve = data["per_seed"][seeds[0]]["learning_curve"]
    curve_sets = [k for k in (first_curve[0] if first_curve else {})
                  if isinstance(first_curve[0][k], dict)]
    rows = [(s, m) for s in curve_sets for m in ("itae_deg_s2", "control_effort_rad")]
    fig, axes = plt.subplots(len(rows), 2, figsize=(11, 2.6 * max(1, len(rows))),
                             squeeze=False)
    labels = {"itae_deg_s2": "ITAE (deg s²)", "control_effort_rad": "effort Σ|ΔδE| (rad)"}
    for r, (set_name, metric) in enumerate(rows):
        for c, (xkey, xlabel) in enumerate((("env_steps", "env steps"),
                                            ("training_wall_time_s",
                                             "training wall time (s)"))):
            ax = axes[r][c]
            for k, seed in enumerate(seeds):
                curve = data["per_seed"][seed]["learning_curve"]
                xs = [p[xkey] for p in curve]
                ys = [p[set_name][metric] for p in curve]
                ax.plot(xs, ys, "o-", ms=2.5, lw=1, color=f"C{k}", label=f"SAC seed {seed}")
            pid_value = data["pid"].get(set_name, {}).get(metric)
            if pid_value is not None:
                ax.axhline(pid_value, color="k", ls="--", lw=1, label="tuned PID")
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.set_ylabel(f"{set_name}\n{labels[metric]}", fontsize=8)
            if xkey == "env_steps":  # 50k, 100k: six-digit labels would run into each other
                ax.xaxis.set_major_formatter(EngFormatter(sep=""))
            if r == len(rows) - 1:
                ax.set_xlabel(xlabel)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"SAC on the {data['formulation_label']} formulation: learning curves "
                 "(flown at 100 Hz as evaluated)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def plot_responses(data: Mapping[str, Any], results_dir: Path,
                   sets: Sequence[str] = ("nominal", "servo_tracking_disturbed")) -> list[str]:
    """Seed ``data['seeds'][0]``'s saved model beside the tuned PID and no control."""
    from benchmarks.controllers import trim_delta_e_rad
    from benchmarks.sac.sac_baseline import load_sac, model_path
    from envs.evaluation import NoControl, get_evaluation_set, rollout
    from envs.pid import PIDController
    from envs.plots import plot_rollouts

    seed = data["seeds"][0]
    got = load_sac(model_path(data["formulation"], seed, Path(results_dir) / "models"))
    if got is None:
        return []
    controller, overrides, _ = got
    names = []
    for set_name in sets:
        phase = get_evaluation_set(set_name).task_kwargs.get("phase", "cruise")
        trim = trim_delta_e_rad(phase)
        trajs = {f"SAC seed {seed}": rollout(controller, set_name, overrides),
                 "tuned PID": rollout(PIDController.tuned(trim_delta_e_rad=trim), set_name),
                 "no control": rollout(NoControl(trim), set_name)}
        png = Path(results_dir) / f"sac_{data['formulation']}_response_{set_name}.png"
        plot_rollouts(trajs, str(png), title=f"{set_name}: SAC vs tuned PID", max_ics=3)
        names.append(png.name)
    return names


#: the rows of each set in the seeds table: (metric, label)
SEED_ROWS = (("itae_deg_s2", "ITAE (deg s²)"), ("rms_error_deg", "RMS error (deg)"),
             ("control_effort_rad", "effort (rad)"), ("n_terminated", "left the envelope"))


def sac_seeds_markdown(data: Mapping[str, Any]) -> str:
    """The docs' table of ``sac_<formulation>.json``: every set, every seed, beside the PID."""
    seeds = list(data["per_seed"])
    lines = ["| set | metric | " + " | ".join(f"seed {s}" for s in seeds) + " | tuned PID |",
             "|---|---|" + "---:|" * (len(seeds) + 1)]
    for name in data["sets"]:
        pid = data["pid"].get(name, {})
        for i, (metric, label) in enumerate(SEED_ROWS):
            if metric == "n_terminated":
                cells = [f"{data['per_seed'][s]['sets'][name]['n_terminated']}/"
                         f"{data['per_seed'][s]['sets'][name]['n_envs']}" for s in seeds]
                pid_cell = ""
            else:
                cells = [fmt(data["per_seed"][s]["sets"][name].get(metric)) for s in seeds]
                pid_cell = fmt(pid.get(metric))
            lines.append(f"| {name if i == 0 else ''} | {label} | " + " | ".join(cells)
                         + f" | {pid_cell} |")
    lines += ["", "Means over each set's initial "
              "conditions; every set flown at 100 Hz with the formulation's flight-time "
              "settings.", "", "| target | " + " | ".join(f"seed {s}" for s in seeds) + " |",
              "|---|" + "---|" * len(seeds)]
    for name in next(iter(data["targets"].values())):
        cells = []
        for s in seeds:
            t = data["targets"][s][name]
            cells.append(f"{'yes' if t['pass'] else '**no**'} ({fmt(t['value'])} vs "
                         f"{fmt(t['bound'])})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", verdict_line(data.get("target_verdict") or target_verdict(data["targets"])),
              ""]
    cost = []
    for s in seeds:
        t = data["per_seed"][s]["training"]
        cost.append(f"seed {s}: {t['env_steps']:,} env steps, {t['gradient_steps']:,} gradient "
                    f"steps in {t['wall_time_s'] / 60:.1f} min ({t['env_steps_per_s']:.0f} env "
                    f"steps/s, {t.get('backend', 'sb3')} on {t['device']}, "
                    f"{t['torch_threads']} CPU thread(s), 1-min load "
                    f"{t['load_before']['loadavg'][0]:.1f} at the start"
                    + "".join(f", resumed at {n:,}" for n in t.get("resumed_at_env_steps", []))
                    + (", stopped by the wall-clock cap" if t.get("stopped_by_wall_clock")
                       else "") + ")")
    lines.append("Training cost: " + "; ".join(cost) + ".")
    c = data["config"]
    task = ", ".join(f"{k}={v}" for k, v in data["task_kwargs"].items())
    flight = ", ".join(f"{k}={v}" for k, v in data["flight"].items()) or "none"
    lines += ["", f"Trained on formulation `{data['formulation']}` (task keywords read from the "
              f"registry, `action_limit_rad` SAC's own): {task}. Flight-time settings: "
              f"{flight}. SAC: gamma {c['gamma']:.4g}, net {list(c['net_arch'])}, learning rate "
              f"{c['learning_rate']:g} ({c['lr_schedule']}), batch {c['batch_size']}, tau "
              f"{c['tau']:g}, n_envs {c['n_envs']}, train_freq {c['train_freq']}, gradient_steps "
              f"{c['gradient_steps']}, learning_starts {c['learning_starts']:,}, gSDE "
              f"{'on' if c['use_sde'] else 'off'}, ent_coef {c['ent_coef']}, reward scale "
              f"{c['reward_scale']:g}, observation scales {data['scaling']['obs_scales']}."]
    return "\n".join(lines)


def sac_table_markdown(source: str | Path | Mapping[str, Any] = RESULTS_DIR / "sac.json") -> str:
    """The table of one SAC result file: one column per evaluation set, means over ICs.

    A settling time that is undefined for some ICs shows as ``mean (k/n)``.

    :param source: the result JSON's path, or its loaded content.
    """
    data = source if isinstance(source, Mapping) else json.loads(Path(source).read_text())
    refs = data.get("reference_iae_deg_s", {})
    ref_labels = list(next(iter(refs.values()), {}))
    sets = list(data["evaluation"])
    rows: list[list[str]] = [[label] for _, label, _ in TABLE_METRICS]
    rows += [[f"IAE {label}"] for label in ref_labels] + [["terminated"]]
    for name, res in data["evaluation"].items():
        for row, (key, _, fmt_) in zip(rows, TABLE_METRICS, strict=False):
            agg = res["aggregate"].get(key, {})
            mean, k = agg.get("mean"), agg.get("n_finite", 0)
            cell = "n/a" if mean is None else fmt_.format(mean)
            if mean is not None and k < res["n_envs"]:
                cell += f" ({k}/{res['n_envs']})"
            row.append(cell)
        for row, label in zip(rows[len(TABLE_METRICS):], ref_labels, strict=False):
            row.append(f"{refs.get(name, {}).get(label, float('nan')):.3f}")
        rows[-1].append(f"{res['n_terminated']}/{res['n_envs']}")
    # one column per set: the sets are fewer than the metrics, and a page has more room
    # down than across
    lines = ["| metric | " + " | ".join(f"`{n}`" for n in sets) + " |",
             "|---|" + "---:|" * len(sets)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    t = data["training"]
    lines.append("")
    lines.append(
        f"SAC trained with reward `{data['reward']}` for {t['env_steps']:,} env steps "
        f"({t['gradient_steps']:,} gradient steps) in {t['wall_time_s'] / 60:.1f} min "
        f"({t['env_steps_per_s']:.0f} env steps/s, torch {t['torch_threads']} CPU thread)."
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> Path:
    from experiments.formulations import DEFAULT_FORMULATION, get_formulation

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--formulation", default=DEFAULT_FORMULATION)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    p.add_argument("--no-responses", action="store_true", help="skip the response plots")
    p.add_argument("--out", type=Path, default=None,
                   help="summary JSON (default <results-dir>/sac_<formulation>.json); the "
                        "learning-curve figure is named after it")
    a = p.parse_args(argv)
    try:
        get_formulation(a.formulation)
    except ValueError as exc:
        p.error(str(exc))
    if len(set(a.seeds)) != len(a.seeds):
        p.error(f"--seeds must be distinct, got {a.seeds}")
    try:
        data = summarize(a.formulation, a.seeds, a.results_dir)
    except FileNotFoundError as exc:
        p.error(str(exc))
    out = a.out if a.out is not None else summary_path(a.formulation, a.results_dir)
    png = out.with_name(f"{out.stem}_learning_curves.png")
    plot_learning_curves(data, png)
    data["learning_curves_png"] = png.name
    if not a.no_responses:
        data["response_pngs"] = plot_responses(data, a.results_dir)
    print(verdict_line(data["target_verdict"]).replace("**", ""))
    return write_json(out, data)  # then python benchmarks/tables.py renders the pages


if __name__ == "__main__":
    main()
