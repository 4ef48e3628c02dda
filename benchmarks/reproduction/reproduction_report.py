"""Markdown tables of a reproduction (``benchmarks/results/reproduction.json``).

Used by ``benchmarks/reproduction/reproduce_paper.py`` (``reproduction.md``) and by
``benchmarks/tables.py`` (the generated blocks of the docs and the README, declared in
:data:`TABLES`), so that every number there comes from the JSON.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from benchmarks.controller_evaluation import mean_metric
from benchmarks.markdown_tables import fmt, markdown_table
from benchmarks.reproduction.paper_claims import metric_mean, n_terminated
from benchmarks.table_registry import TableSpec
from envs.evaluation import EVALUATION_SETS
from experiments.formulations import DEFAULT_FORMULATION

NOMINAL_COLUMNS = (
    ("rise_time_s", "rise (s)"),
    ("overshoot_pct", "overshoot (%)"),
    ("settling_time_s", "settling (s)"),
    ("steady_state_error_deg", "ss error (deg)"),
    ("iae_deg_s", "IAE (deg s)"),
    ("itae_deg_s2", "ITAE (deg s^2)"),
    ("control_effort_rad", "effort (rad)"),
    ("reversals_per_s", "reversals (1/s)"),
    ("episode_reward", "reward"),
)


def render_training(data: Mapping[str, Any]) -> str:
    rows = []
    for name, t in data["training"].items():
        cur = data["reward_curves"].get(name, {})
        rows.append(
            [
                name,
                t["episodes"],
                f"{t['n_envs']} x {t['rounds']}",
                t["env_steps"],
                t["wall_time_s"],
                t["env_steps_per_s"],
                cur.get("first_positive_episode"),
                cur.get("mean_first_10pct"),
                cur.get("mean_last_10pct"),
            ]
        )
    header = [
        "formulation",
        "episodes",
        "envs x rounds",
        "env steps",
        "wall (s)",
        "steps/s",
        f"first positive mean ({data['budget']['window']} ep.)",
        "mean return, first 10 %",
        "last 10 %",
    ]
    load = next(iter(data["training"].values()), {}).get("load_before", {}).get("loadavg")
    load_text = " / ".join(fmt(x) for x in load) if isinstance(load, list) else fmt(load)
    return markdown_table(header, rows) + (
        f"\n\nLoad average (1, 5, 15 min) before training: {load_text}.")


def render_nominal(data: Mapping[str, Any], set_name: str = "nominal") -> str:
    rows = [
        [
            lab,
            *(metric_mean(data, lab, set_name, m) for m, _ in NOMINAL_COLUMNS),
            n_terminated(data, lab, set_name),
        ]
        for lab in data["controllers"]
    ]
    header = ["controller", *(h for _, h in NOMINAL_COLUMNS), "terminated"]
    return markdown_table(header, rows)


def render_sets(data: Mapping[str, Any], metric: str = "itae_deg_s2") -> str:
    """One row per evaluation set, one column per controller (the sets outnumber the
    controllers, and a page has more room down than across)."""
    sets = [s for s in data["evaluation_sets"] if s != "step_theta0_0"]
    rows = [[f"`{s}`", *(metric_mean(data, lab, s, metric) for lab in data["controllers"])]
            for s in sets]
    return f"Mean {metric} per evaluation set:\n\n" + markdown_table(
        ["set", *data["controllers"]], rows)


def render_takeoff(data: Mapping[str, Any]) -> str:
    cols = ("itae_deg_s2", "steady_state_error_deg", "reversals_per_s")
    rows = [
        [lab, "cruise", *(metric_mean(data, lab, "takeoff", m) for m in cols)]
        for lab in data["controllers"]
    ]
    tt = (data.get("takeoff") or {}).get("takeoff_trained") or {}
    for lab, res in tt.get("metrics", {}).items():
        rows.append([lab, "takeoff", *(mean_metric(res, "takeoff", m) for m in cols)])
    return markdown_table(["controller", "trained on", *cols], rows)


def render_claims(data: Mapping[str, Any]) -> str:
    mark = {True: "yes", False: "**no**", None: "n/a"}
    rows = [[c["claim"], mark[c["holds"]], c["evidence"]] for c in data["claims"]]
    held = sum(c["holds"] is True for c in data["claims"])
    checked = sum(c["holds"] is not None for c in data["claims"])
    return f"{held} of {checked} checked claims hold.\n\n" + markdown_table(
        ["paper's claim", "holds", "evidence"], rows
    )


def render_notes(data: Mapping[str, Any]) -> str:
    return "\n".join(f"- {n}" for n in data.get("notes", []))


#: (set, metric, column header, short name) of the headline table
HEADLINE_COLUMNS = (
    ("nominal", "itae_deg_s2", "nominal step: ITAE (deg s²)", "nominal ITAE"),
    ("nominal", "control_effort_rad", "effort (rad)", "effort"),
    ("tracking_disturbed", "rms_error_deg", "disturbed tracking: RMS error (deg)",
     "disturbed RMS error"),
    ("tracking_disturbed", "control_effort_rad", "effort (rad)", "effort"),
)


def render_headline(data: Mapping[str, Any]) -> str:
    """The FAA policy of every trained formulation beside the tuned PID, on the nominal step
    and on the disturbed variable reference (means over the initial conditions), and a
    caption that says which run it is: its command, what it trained, and whether that
    includes the default formulation (a README must not show another run's numbers as the
    default's)."""
    labels = [c for c in data["controllers"] if c.endswith("+FAA") or c == "PID"]
    rows = [[c, *(metric_mean(data, c, s, m) for s, m, _, _ in HEADLINE_COLUMNS)]
            for c in labels]
    trained = ", ".join(
        f"`{name}` ({t['env_steps']:,} env steps, {fmt(t['wall_time_s'])} s)"
        for name, t in data["training"].items())
    sets = "; ".join(f"`{s}`: {EVALUATION_SETS[s].description}"
                     for s in dict.fromkeys(s for s, _, _, _ in HEADLINE_COLUMNS))
    caption = (f"Run `{data['command']}`, seed {data['budget']['seed']}: trained {trained}. "
               f"Sets {sets} (`benchmarks/results/reproduction.json`).")
    ratios = []
    for c in labels[:-1] if labels and labels[-1] == "PID" else []:
        parts = []
        for s, m, _, short in HEADLINE_COLUMNS:
            own, pid = metric_mean(data, c, s, m), metric_mean(data, "PID", s, m)
            if own is not None and pid:
                parts.append(f"{short} {fmt(own / pid, 2)}×")
        ratios.append(f"{c}: " + ", ".join(parts))
    if ratios:
        caption += " Each against the PID's, column by column: " + "; ".join(ratios) + "."
    if DEFAULT_FORMULATION not in data["training"]:
        caption += (f" **This run did not train the default formulation, "
                    f"`{DEFAULT_FORMULATION}`**: `make main ARGS=\"--out benchmarks/results\"` "
                    "replaces it with one that does.")
    return (markdown_table(["controller", *(h for _, _, h, _ in HEADLINE_COLUMNS)], rows)
            + "\n\n" + caption)


def render_markdown(data: Mapping[str, Any]) -> str:
    """All tables of a reproduction, in reading order."""
    parts = [
        f"Command: `{data['command']}`",
        "### Training\n\n" + render_training(data),
        "### Step to theta_des = 1 deg, nominal set (means over initial conditions)\n\n"
        + render_nominal(data),
        "### Every evaluation set\n\n" + render_sets(data),
        "### Take-off derivatives\n\n" + render_takeoff(data),
        "### The paper's claims\n\n" + render_claims(data),
        "### Why FAA does (not) settle\n\n" + render_notes(data),
    ]
    return "\n\n".join(parts)


def render_sensitivity(data: Mapping[str, Any]) -> str:
    """Table of ``reproduction_sensitivity.json``: batch size and seed against the result."""
    rows = [
        [
            r["n_envs"],
            r["seed"],
            r["wall_time_s"],
            r["first_positive_episode"],
            r["MDP"]["itae_deg_s2"],
            r["MDP+FAA"]["itae_deg_s2"],
            r["MDP+FAA"]["steady_state_error_deg"],
            r["MDP+FAA"]["reversals_per_s"],
        ]
        for r in data["runs"]
    ]
    pid = data["pid_nominal"]
    header = [
        "envs",
        "seed",
        "wall (s)",
        f"first positive mean ({data['window']} ep.)",
        "MDP ITAE",
        "MDP+FAA ITAE",
        "MDP+FAA ss error (deg)",
        "MDP+FAA reversals (1/s)",
    ]
    return markdown_table(header, rows) + (
        f"\n\nTuned PID on the same set: ITAE {fmt(pid['itae_deg_s2'])}, steady-state error "
        f"{fmt(pid['steady_state_error_deg'])} deg, {fmt(pid['reversals_per_s'])} reversals/s."
    )


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [
    TableSpec("reproduction-headline", "reproduction.json", render_headline),
    TableSpec("reproduction-training", "reproduction.json", render_training),
    TableSpec("reproduction-nominal", "reproduction.json", render_nominal),
    TableSpec("reproduction-sets", "reproduction.json", render_sets),
    TableSpec("reproduction-takeoff", "reproduction.json", render_takeoff),
    TableSpec("reproduction-claims", "reproduction.json", render_claims),
    TableSpec("reproduction-notes", "reproduction.json", render_notes),
    TableSpec("reproduction", "reproduction.json", render_markdown),
    TableSpec("reproduction-sensitivity", "reproduction_sensitivity.json", render_sensitivity),
]
