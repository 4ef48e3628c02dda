"""SAC's steady-state levers: single-seed runs that change one thing, beside the baseline
seed at the same env steps (its learning curve) and at its end, and the tuned PID.

Each lever run is a ``sac_baseline.py`` result written with ``--out``; this script reads
them with the baseline seed's result and ``sac_<formulation>.json`` (the PID's numbers,
flown by the same evaluator), and writes ``sac_levers.json``, which the SAC page renders::

    python benchmarks/sac/sac_levers.py --runs sac_flyable_gamma099_seed0.json ...
        [--baseline sac_flyable_seed0.json] [--summary sac_flyable.json]
        [--results-dir benchmarks/results] [--out <results-dir>/sac_levers.json]

A lever is what differs from the baseline's configuration: task keywords on top of the
formulation (``--task``: an error integral in the observation, a reward change) or a SAC
hyper-parameter (``--gamma``). A task keyword is a lever the default formulation does not
give the table, and the table says so; with ``--table-seeds 0 1 2`` the script also trains
the formulation's TabularQ with each task lever (and without, for reference), one seed
after the other, and flies its FAA policy as the formulation flies it on the same sets,
so that the lever is seen on both learners.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.markdown_tables import fmt
from benchmarks.results_io import RESULTS_DIR, load_json, write_json
from benchmarks.table_registry import TableSpec
from experiments.formulations import DEFAULT_FORMULATION

__all__ = ["lever_of", "summarize_levers", "sac_levers_markdown"]

#: SAC hyper-parameters a lever run may change (the rest must match the baseline's)
HYPERPARAMETER_LEVERS = ("gamma",)
#: configuration entries that may differ without being a lever (budget, logging, device)
NOT_LEVERS = ("timesteps", "minutes", "device", "eval_every_steps", "seed")
NOMINAL, DISTURBED = "nominal", "turbulence_noise"
#: task keywords that change what the agent observes (the table would need new bins)
OBSERVATION_KEYS = ("observation", "observe_error_integral", "observe_previous_action")


def lever_of(run_config: Mapping[str, Any], baseline_config: Mapping[str, Any]
             ) -> dict[str, Any]:
    """What ``run_config`` changes against ``baseline_config``: ``{"task": {...},
    "hyperparameters": {...}, "beyond_default_formulation": bool}``.

    :raises ValueError: when the run differs in anything else (then it is not one lever)
    """
    base_task = baseline_config.get("task_overrides") or {}
    task = {k: v for k, v in (run_config.get("task_overrides") or {}).items()
            if base_task.get(k) != v}
    hyper = {k: run_config.get(k) for k in HYPERPARAMETER_LEVERS
             if run_config.get(k) != baseline_config.get(k)}
    other = sorted(k for k in set(run_config) | set(baseline_config)
                   if k not in (*HYPERPARAMETER_LEVERS, *NOT_LEVERS, "task_overrides")
                   and run_config.get(k) != baseline_config.get(k))
    if other:
        raise ValueError(f"the run differs from the baseline in {other} besides its lever: "
                         f"train it with the baseline's options")
    if not task and not hyper:
        raise ValueError("the run changes nothing against the baseline: give it --task or "
                         "--gamma")
    return {"task": task, "hyperparameters": hyper, "beyond_default_formulation": bool(task)}


def _curve_at(curve: Sequence[Mapping[str, Any]], env_steps: int) -> Mapping[str, Any]:
    """The last learning-curve point at or before ``env_steps``."""
    before = [p for p in curve if p["env_steps"] <= env_steps]
    if not before:
        raise ValueError(f"the baseline's learning curve has no point at or before "
                         f"{env_steps} env steps")
    return before[-1]


def _final(result: Mapping[str, Any]) -> dict[str, Any]:
    ev = result["evaluation"]
    return {"itae_deg_s2": ev[NOMINAL]["aggregate"]["itae_deg_s2"]["mean"],
            "steady_state_error_deg": ev[NOMINAL]["aggregate"]["steady_state_error_deg"]["mean"],
            "effort_rad": ev[NOMINAL]["aggregate"]["control_effort_rad"]["mean"],
            "disturbed_rms_error_deg": ev[DISTURBED]["aggregate"]["rms_error_deg"]["mean"],
            "exits_any_set": sum(int(s["n_terminated"]) for s in ev.values())}


def _table_row(per_seed: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Means over seeds of a TabularQ FAA policy's numbers (``run_rung``'s ``faa``)."""
    def mean(set_name: str, key: str) -> float:
        return float(np.mean([r[set_name][key] for r in per_seed]))

    return {"seeds": len(per_seed), "itae_deg_s2": mean(NOMINAL, "itae_deg_s2"),
            "steady_state_error_deg": mean(NOMINAL, "steady_state_error_deg"),
            "effort_rad": mean(NOMINAL, "control_effort_rad"),
            "disturbed_rms_error_deg": mean(DISTURBED, "rms_error_deg"),
            "exits_any_set": int(sum(v["n_terminated"] for r in per_seed for v in r.values()))}


def table_with_levers(formulation: str, levers: Sequence[Mapping[str, Any]],
                      seeds: Sequence[int]) -> dict[str, Any]:
    """TabularQ on ``formulation`` with each distinct task lever of ``levers`` and without
    (key ``"none"``), per lever the FAA policy's means over ``seeds`` on every set; a lever
    that changes the observation is recorded as not flown, with the reason."""
    from benchmarks.formulation.formulation_study import run_rung
    from envs.evaluation import EVALUATION_SETS

    tasks = {"none": {}}
    out: dict[str, Any] = {"none": None}  # the formulation as it is first
    for lever in levers:
        if not lever["task"]:
            continue
        key = json.dumps(lever["task"], sort_keys=True)
        if set(lever["task"]) & set(OBSERVATION_KEYS):
            out[key] = {"not_flown": "it changes the observation, for which the table needs "
                                     "bins the formulation does not have (the tuning study's "
                                     "state group searches them)"}
        else:
            tasks[key] = dict(lever["task"])
    for key, task in tasks.items():
        per_seed = [run_rung(formulation, int(s), None, 200, list(EVALUATION_SETS), None,
                             task_overrides=task)["faa"] for s in seeds]
        out[key] = _table_row(per_seed)
        print(f"TabularQ {formulation} with {key}: {out[key]}", flush=True)
    return out


def summarize_levers(runs: Sequence[Path], baseline: Path, summary: Path,
                     table_seeds: Sequence[int] = ()) -> dict[str, Any]:
    """The lever runs beside the baseline seed (at the same env steps on its curve, and at
    its end) and the PID of ``summary`` (``sac_<formulation>.json``); with ``table_seeds``
    also the formulation's TabularQ with each task lever (:func:`table_with_levers`)."""
    base = load_json(baseline)
    pid = load_json(summary)["pid"]
    rows = []
    for path in runs:
        run = load_json(path)
        steps = int(run["training"]["env_steps"])
        at = _curve_at(base["training"]["learning_curve"], steps)
        rows.append({
            "file": Path(path).name, "command": run.get("command"),
            "lever": lever_of(run["config"], base["config"]), "env_steps": steps,
            "backend": run["training"].get("backend", "sb3"),
            "final": _final(run),
            "baseline_at_same_steps": {
                "env_steps": int(at["env_steps"]),
                "itae_deg_s2": at[NOMINAL]["itae_deg_s2"],
                "disturbed_rms_error_deg": at[DISTURBED]["rms_error_deg"]},
        })
    table = None
    if table_seeds:
        table = {"seeds": [int(s) for s in table_seeds], "n_envs": 200,
                 "rows": table_with_levers(base["formulation"], [r["lever"] for r in rows],
                                           table_seeds)}
    return {"formulation": base.get("formulation"), "table": table,
            "baseline": {"file": Path(baseline).name,
                         "env_steps": int(base["training"]["env_steps"]),
                         "final": _final(base)},
            "pid": {"itae_deg_s2": pid[NOMINAL]["itae_deg_s2"],
                    "steady_state_error_deg": pid[NOMINAL]["steady_state_error_deg"],
                    "effort_rad": pid[NOMINAL]["control_effort_rad"],
                    "disturbed_rms_error_deg": pid[DISTURBED]["rms_error_deg"]},
            "runs": rows}


def _lever_label(lever: Mapping[str, Any]) -> str:
    parts = [f"`{k}` = {v}" for k, v in {**lever["task"], **lever["hyperparameters"]}.items()]
    return ", ".join(parts)


def sac_levers_markdown(data: Mapping[str, Any]) -> str:
    """The lever runs' table: each run's end, the baseline at the same env steps, the
    baseline's end and the PID (nominal ITAE and steady-state error, RMS error under
    turbulence + noise, envelope exits over every set)."""
    b, pid = data["baseline"], data["pid"]
    lines = ["| run | beyond the default formulation | env steps | nominal ITAE (deg s²) "
             "| steady-state error (deg) | nominal effort (rad) | turbulence + noise RMS "
             "(deg) | exits | baseline at the same steps: ITAE, RMS |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    table = data.get("table")
    for r in data["runs"]:
        f, at = r["final"], r["baseline_at_same_steps"]
        beyond = ("yes (not in the table's default formulation)"
                  if r["lever"]["beyond_default_formulation"] else "no (SAC hyper-parameter)")
        lines.append(
            f"| {_lever_label(r['lever'])} | {beyond} | {r['env_steps']:,} | "
            f"{fmt(f['itae_deg_s2'])} | {fmt(f['steady_state_error_deg'])} | "
            f"{fmt(f.get('effort_rad'))} | "
            f"{fmt(f['disturbed_rms_error_deg'])} | {f['exits_any_set']} | "
            f"{fmt(at['itae_deg_s2'])}, {fmt(at['disturbed_rms_error_deg'])} "
            f"({at['env_steps']:,} steps) |")
    bf = b["final"]
    lines += [f"| baseline (`{b['file']}`), its end | no | {b['env_steps']:,} | "
              f"{fmt(bf['itae_deg_s2'])} | {fmt(bf['steady_state_error_deg'])} | "
              f"{fmt(bf.get('effort_rad'))} | "
              f"{fmt(bf['disturbed_rms_error_deg'])} | {bf['exits_any_set']} | |",
              f"| tuned PID | | | {fmt(pid['itae_deg_s2'])} | "
              f"{fmt(pid['steady_state_error_deg'])} | {fmt(pid.get('effort_rad'))} | "
              f"{fmt(pid['disturbed_rms_error_deg'])} | | |", "",
              "Every run seed 0, its final policy; the baseline's numbers at the same steps "
              "come from its learning curve (the same sets and evaluator, flown every "
              "20,000 env steps)."]
    if table:
        lines += ["", f"TabularQ + FAA on `{data.get('formulation', 'the formulation')}` "
                  f"with the same task levers (means over seeds {table['seeds']}, "
                  f"{table['n_envs']} envs, the formulation's budget, flown as it flies):", "",
                  "| table trained with | nominal ITAE (deg s²) | steady-state error (deg) | "
                  "nominal effort (rad) | turbulence + noise RMS (deg) | exits |",
                  "|---|---:|---:|---:|---:|---:|"]
        for key, r in table["rows"].items():
            label = "the formulation as it is" if key == "none" else ", ".join(
                f"`{k}` = {v}" for k, v in json.loads(key).items())
            if "not_flown" in r:
                lines.append(f"| {label} | not trained: {r['not_flown']} | | | | |")
                continue
            lines.append(f"| {label} | {fmt(r['itae_deg_s2'])} | "
                         f"{fmt(r['steady_state_error_deg'])} | {fmt(r.get('effort_rad'))} | "
                         f"{fmt(r['disturbed_rms_error_deg'])} | {r['exits_any_set']} |")
    return "\n".join(lines)


TABLES = [TableSpec("sac-levers", "sac_levers.json", sac_levers_markdown)]


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", required=True,
                   help="lever result files (names in --results-dir, or paths)")
    p.add_argument("--baseline", default=f"sac_{DEFAULT_FORMULATION}_seed0.json")
    p.add_argument("--summary", default=f"sac_{DEFAULT_FORMULATION}.json",
                   help="the seeds' summary of sac_report.py (the PID's numbers)")
    p.add_argument("--results-dir", type=Path, default=RESULTS_DIR)
    p.add_argument("--out", type=Path, default=None,
                   help="default <results-dir>/sac_levers.json")
    p.add_argument("--table-seeds", type=int, nargs="*", default=[],
                   help="also train TabularQ with each task lever on these seeds")
    a = p.parse_args(argv)

    def resolve(name: str) -> Path:
        path = Path(name) if Path(name).exists() else a.results_dir / name
        if not path.exists():
            p.error(f"no such result file: {name} (looked in {a.results_dir} too)")
        return path

    try:
        data = summarize_levers([resolve(r) for r in a.runs], resolve(a.baseline),
                                resolve(a.summary), a.table_seeds)
    except ValueError as exc:
        p.error(str(exc))
    return write_json(a.out if a.out is not None else a.results_dir / "sac_levers.json", data)


if __name__ == "__main__":
    main()
