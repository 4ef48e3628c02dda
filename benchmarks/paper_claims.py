"""The paper's claims checked against a reproduction's numbers, FAA diagnostics, markdown.

Everything here reads the JSON-able result of ``benchmarks/reproduce_paper.py`` (or the
training runs and trajectories while it is being built); no number is typed by hand. Each
claim is ``{"id", "claim", "definition", "holds": True/False/None, "evidence"}``; ``None``
means the controllers or runs it needs were not part of this reproduction.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from benchmarks import common
from benchmarks.common import fmt, markdown_table

PAPER_FIRST_POSITIVE_EPISODE = 4000
#: Fraction of the run averaged for "early" and "final" reward levels.
EDGE_FRACTION = 0.1
#: FAA "settles" when its mean steady-state error (last second) is below this (deg).
SETTLE_TOL_DEG = 0.05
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


# --------------------------------------------------------------------------- reward curves
def curve_summary(returns: np.ndarray, window: int) -> dict[str, Any]:
    """First positive trailing mean, early/final levels and a thinned trailing-mean curve."""
    r = np.asarray(returns, dtype=np.float64)
    n = r.size
    k = max(1, int(round(EDGE_FRACTION * n)))
    m = common.moving_mean(r, min(window, max(n, 1)))
    step = max(1, window)
    return {
        "episodes": n,
        "window": window,
        "first_positive_episode": common.first_positive_episode(r, window),
        "any_positive_episode": bool(np.any(r > 0)) if n else None,
        "first_positive_single_episode": int(np.argmax(r > 0)) + 1 if np.any(r > 0) else None,
        "mean_first_10pct": float(r[:k].mean()) if n else None,
        "mean_last_10pct": float(r[-k:].mean()) if n else None,
        "max_trailing_mean": float(m.max()) if m.size else None,
        "trailing_mean_every_window": {
            "episode": list(range(window, n + 1, step))[: m[::step].size],
            "mean_return": m[::step].tolist(),
        },
    }


def reward_curve_summary(runs: Mapping[str, Any], window: int) -> dict[str, Any]:
    """:func:`curve_summary` of every training run."""
    return {name: curve_summary(run.episode_returns, window) for name, run in runs.items()}


# --------------------------------------------------------------------------- claims
def _metric(data: Mapping[str, Any], label: str, set_name: str, metric: str) -> float | None:
    return common.mean_metric(data["metrics"].get(label, {}), set_name, metric)


def _terminated(data: Mapping[str, Any], label: str, set_name: str) -> int | None:
    try:
        return int(data["metrics"][label][set_name]["n_terminated"])
    except KeyError:
        return None


def _claim(cid: str, claim: str, definition: str, holds: Any, evidence: str) -> dict[str, Any]:
    return {
        "id": cid,
        "claim": claim,
        "definition": definition,
        "holds": None if holds is None else bool(holds),
        "evidence": evidence,
    }


def _compare(data, cid, claim, metric, set_name, a, b, better="lower", unit="") -> dict:
    """Claim "a beats b on metric" (lower is better unless ``better="higher"``)."""
    va, vb = _metric(data, a, set_name, metric), _metric(data, b, set_name, metric)
    holds = None if va is None or vb is None else (va < vb if better == "lower" else va > vb)
    sign = "<" if better == "lower" else ">"
    return _claim(
        cid,
        claim,
        f"mean {metric} on '{set_name}': {a} {sign} {b}",
        holds,
        f"{a} {fmt(va)}{unit} vs {b} {fmt(vb)}{unit}",
    )


def _reward_claims(curves: Mapping[str, Any]) -> list[dict[str, Any]]:
    mdp, pomdp = curves.get("paper_mdp"), curves.get("paper_pomdp")
    out = []
    if mdp is not None:
        n = mdp["first_positive_episode"]
        lo, hi = PAPER_FIRST_POSITIVE_EPISODE / 2, PAPER_FIRST_POSITIVE_EPISODE * 2
        out.append(
            _claim(
                "mdp_first_positive",
                "MDP starts earning positive rewards after about 4000 episodes",
                f"first episode whose trailing {mdp['window']}-episode mean return is > 0, "
                "within a factor 2 of 4000",
                None if mdp["episodes"] < lo else (n is not None and lo <= n <= hi),
                f"episode {fmt(n)} of {fmt(mdp['episodes'])} (paper: ~4000)",
            )
        )
    if pomdp is not None:
        out.append(
            _claim(
                "pomdp_never_positive",
                "POMDP never achieves positive rewards",
                "no single training episode has a return > 0",
                not pomdp["any_positive_episode"],
                f"first positive episode {fmt(pomdp['first_positive_single_episode'])}, first "
                f"positive trailing mean {fmt(pomdp['first_positive_episode'])}, best trailing "
                f"mean {fmt(pomdp['max_trailing_mean'])}",
            )
        )
    if mdp is not None and pomdp is not None:
        out.append(
            _claim(
                "pomdp_better_early",
                "In early episodes POMDP rewards are better than MDP's",
                "mean return of the first 10 % of episodes: POMDP > MDP",
                pomdp["mean_first_10pct"] > mdp["mean_first_10pct"],
                f"POMDP {fmt(pomdp['mean_first_10pct'])} vs MDP {fmt(mdp['mean_first_10pct'])}",
            )
        )
        out.append(
            _claim(
                "mdp_surpasses_pomdp",
                "MDP surpasses POMDP by the end of training",
                "mean return of the last 10 % of episodes: MDP > POMDP",
                mdp["mean_last_10pct"] > pomdp["mean_last_10pct"],
                f"MDP {fmt(mdp['mean_last_10pct'])} vs POMDP {fmt(pomdp['mean_last_10pct'])}",
            )
        )
    return out


def _tracks(data, label: str, set_name: str) -> tuple[bool | None, str]:
    """Tracks = no aircraft left the envelope and the RMS error is at most half the
    no-control RMS error on the same set."""
    rms, ref = (_metric(data, lab, set_name, "rms_error_deg") for lab in (label, "no control"))
    term = _terminated(data, label, set_name)
    if rms is None or ref is None or term is None:
        return None, "missing"
    return term == 0 and rms <= 0.5 * ref, (
        f"{label} RMS error {fmt(rms)} deg vs no control {fmt(ref)} deg, {term} terminated"
    )


def check_claims(data: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Every checkable claim of the paper's sections 4-5, from the numbers in ``data``."""
    out = _reward_claims(data.get("reward_curves", {}))
    c = _compare
    out += [
        c(
            data,
            "faa_beats_pid_itae",
            "MDP+FAA surpasses the tuned PID (abstract)",
            "itae_deg_s2",
            "nominal",
            "MDP+FAA",
            "PID",
        ),
        c(
            data,
            "pid_faster_rise",
            "PID rise time is lower than MDP's",
            "rise_time_s",
            "nominal",
            "PID",
            "MDP",
            unit=" s",
        ),
        c(
            data,
            "pid_faster_rise_pomdp",
            "PID rise time is lower than POMDP's",
            "rise_time_s",
            "nominal",
            "PID",
            "POMDP",
            unit=" s",
        ),
        c(
            data,
            "pid_overshoots_more",
            "PID overshoots (more than MDP+FAA)",
            "overshoot_pct",
            "nominal",
            "PID",
            "MDP+FAA",
            better="higher",
            unit=" %",
        ),
        c(
            data,
            "pomdp_worse_than_mdp",
            "POMDP accuracy is worse than MDP's",
            "itae_deg_s2",
            "nominal",
            "MDP",
            "POMDP",
        ),
        c(
            data,
            "pomdp_better_than_trim",
            "POMDP is much better than trimmed flight",
            "itae_deg_s2",
            "nominal",
            "POMDP",
            "no control",
        ),
        c(
            data,
            "faa_fewer_reversals",
            "FAA removes the MDP's residual oscillation",
            "reversals_per_s",
            "nominal",
            "MDP+FAA",
            "MDP",
            unit="/s",
        ),
        c(
            data,
            "faa_less_effort_than_pid",
            "FAA reduces control effort below the PID's",
            "control_effort_rad",
            "nominal",
            "MDP+FAA",
            "PID",
            unit=" rad",
        ),
        c(
            data,
            "mdp_more_effort_than_pomdp",
            "MDP uses more control effort than POMDP",
            "control_effort_rad",
            "nominal",
            "MDP",
            "POMDP",
            better="higher",
            unit=" rad",
        ),
        c(
            data,
            "faa_fewer_reversals_tracking",
            "FAA lowers the elevator working frequency in variable-theta tracking",
            "reversals_per_s",
            "tracking",
            "MDP+FAA",
            "MDP",
            unit="/s",
        ),
    ]
    sse = _metric(data, "MDP+FAA", "nominal", "steady_state_error_deg")
    out.append(
        _claim(
            "faa_settles",
            "FAA eliminates the residual error (settles on theta_des)",
            f"MDP+FAA mean steady-state error on 'nominal' < {SETTLE_TOL_DEG} deg",
            None if sse is None else sse < SETTLE_TOL_DEG,
            ", ".join(
                f"{lab} {fmt(_metric(data, lab, 'nominal', 'steady_state_error_deg'))} deg"
                for lab in ("MDP+FAA", "MDP", "PID")
            ),
        )
    )
    for cid, label, set_name, claim in (
        ("mdp_tracks", "MDP", "tracking", "MDP tracks a variable theta (no disturbance)"),
        ("faa_tracks", "MDP+FAA", "tracking", "MDP+FAA tracks a variable theta (no disturbance)"),
        (
            "faa_tracks_disturbed",
            "MDP+FAA",
            "tracking_disturbed",
            "MDP+FAA tracks under turbulence + sensor noise",
        ),
    ):
        holds, ev = _tracks(data, label, set_name)
        out.append(
            _claim(
                cid,
                claim,
                f"on '{set_name}': none terminated and RMS error <= 0.5 x no-control RMS error",
                holds,
                ev,
            )
        )
    rms_m = _metric(data, "MDP", "tracking_disturbed", "rms_error_deg")
    rms_f = _metric(data, "MDP+FAA", "tracking_disturbed", "rms_error_deg")
    term = _terminated(data, "MDP", "tracking_disturbed")
    out.append(
        _claim(
            "mdp_diverges_disturbed",
            "MDP greedy starts to diverge under turbulence + noise",
            "on 'tracking_disturbed': MDP has a terminated run, or RMS error > 1.5 x MDP+FAA's",
            None if None in (rms_m, rms_f, term) else (term > 0 or rms_m > 1.5 * rms_f),
            f"MDP RMS {fmt(rms_m)} deg ({fmt(term)} terminated) vs MDP+FAA {fmt(rms_f)} deg",
        )
    )
    return out


# --------------------------------------------------------------------------- FAA diagnostics
def faa_equilibrium_errors_rad(faa, trim_rad: float, span_rad: float = 0.02) -> list[float]:
    """Pitch errors (q = 0) where the FAA elevator crosses the trim elevator: where the
    aircraft can come to rest under FAA (sorted by distance from 0)."""
    e = np.linspace(-span_rad, span_rad, 4001)
    de = np.asarray(faa.predict(np.c_[e, np.zeros_like(e)].astype(np.float32))[0]).reshape(-1)
    f = de - trim_rad
    idx = np.flatnonzero(np.sign(f[1:]) != np.sign(f[:-1]))
    roots = [float(e[i] - f[i] * (e[i + 1] - e[i]) / (f[i + 1] - f[i])) for i in idx]
    return sorted(roots, key=abs)


def faa_diagnostics(runs: Mapping[str, Any], trajs: Mapping[str, Any]) -> dict[str, Any]:
    """Why the paper's MDP + FAA may not settle: numbers behind SPEC section 5's reasons."""
    run = runs.get("paper_mdp")
    if run is None:
        return {}
    model = run.model
    pol = model.policy
    trim_rad = common.trim_delta_e_rad(run.task_kwargs.get("phase", "cruise"))
    levels = np.asarray(pol.action_grid.levels).reshape(-1)
    visited = np.asarray(pol.visited_np).reshape(pol.q_np.shape)
    theta_edges, q_edges = (np.asarray(e) for e in pol.indexer.edges)
    out: dict[str, Any] = {
        "trim_delta_e_rad": trim_rad,
        "nearest_level_to_trim_rad": float(levels[np.argmin(np.abs(levels - trim_rad))]),
        "trim_gap_to_nearest_level_rad": float(np.min(np.abs(levels - trim_rad))),
        "table_cells": int(pol.q_np.shape[0]),
        "cells_visited_fraction": float(visited.any(axis=1).mean()),
        "cell_action_pairs_visited_fraction": float(visited.mean()),
    }
    faa = model.faa_policy()
    out["faa_delta_e_at_zero_error_rad"] = float(
        np.asarray(faa.predict(np.zeros((1, 2), dtype=np.float32))[0]).reshape(-1)[0]
    )
    roots = faa_equilibrium_errors_rad(faa, trim_rad)
    out["faa_rest_errors_deg"] = [float(np.rad2deg(r)) for r in roots[:4]]
    # Greedy levels of the cells around the target, rows theta-error cells, columns q cells.
    centre = int(np.searchsorted(theta_edges, 0.0))
    rows = range(max(centre - 4, 0), min(centre + 4, len(theta_edges) - 1))
    greedy = pol.q_np.argmax(axis=1).reshape(pol.indexer.shape)
    out["greedy_levels_near_target_rad"] = {
        "theta_cells_rad": [[float(theta_edges[i]), float(theta_edges[i + 1])] for i in rows],
        "q_edges_radps": q_edges.tolist(),
        "levels": [[float(levels[greedy[i, j]]) for j in range(greedy.shape[1])] for i in rows],
    }
    for label in ("MDP", "MDP+FAA"):
        tr = trajs.get(label, {}).get("nominal")
        if tr is None:
            continue
        q = tr.q_radps[tr.valid]
        last = tr.time_s >= tr.time_s[:, -1:] - 1.0
        out[f"{label}_nominal"] = {
            "central_q_cell_fraction": float(np.mean(np.abs(q) < 0.005)),
            "mean_delta_e_last_second_rad": float(np.nanmean(tr.delta_e_rad[last & tr.valid])),
        }
    return out


def notes(data: Mapping[str, Any]) -> list[str]:
    """Plain-language reading of the diagnostics (generated from the numbers)."""
    d = data.get("faa_diagnostics") or {}
    if not d:
        return []
    rest = d.get("faa_rest_errors_deg") or []
    out = [
        f"No elevator level sits at trim: trim is {fmt(d['trim_delta_e_rad'])} rad, the nearest "
        f"of the 21 levels {fmt(d['nearest_level_to_trim_rad'])} rad (gap "
        f"{fmt(d['trim_gap_to_nearest_level_rad'])} rad), so greedy control must alternate "
        "levels to hold attitude (limit cycle).",
        f"FAA at zero error and zero rate commands {fmt(d['faa_delta_e_at_zero_error_rad'])} rad; "
        "the pitch errors (q = 0) where the FAA elevator equals trim, i.e. where FAA can come "
        f"to rest, are {', '.join(fmt(r) for r in rest) or 'none in +-1.15 deg'} deg "
        f"(settling tolerance {SETTLE_TOL_DEG} deg).",
        f"Visited table cells: {fmt(100 * d['cells_visited_fraction'])} %, visited (cell, action) "
        f"pairs: {fmt(100 * d['cell_action_pairs_visited_fraction'])} %; unvisited entries keep "
        "q_init and their argmax (the first level, -0.25 rad) still enters FAA's weighted mean.",
    ]
    for label in ("MDP", "MDP+FAA"):
        nd = d.get(f"{label}_nominal")
        if nd:
            out.append(
                f"{label} on 'nominal': {fmt(100 * nd['central_q_cell_fraction'])} % of "
                "samples lie in the central q cell (|q| < 0.005 rad/s), which the table "
                "cannot resolve further."
            )
    nc = _metric(data, "no control", "nominal", "episode_reward")
    pid = _metric(data, "PID", "nominal", "episode_reward")
    out.append(
        f"The paper's reward pays for sitting still: no control earns {fmt(nc)} per "
        f"nominal episode, the tuned PID {fmt(pid)}; judge by ITAE and error, not reward."
    )
    return out


# --------------------------------------------------------------------------- markdown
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
    return markdown_table(header, rows) + f"\n\nLoad average before training: {fmt(load)}."


def render_nominal(data: Mapping[str, Any], set_name: str = "nominal") -> str:
    rows = [
        [
            lab,
            *(_metric(data, lab, set_name, m) for m, _ in NOMINAL_COLUMNS),
            _terminated(data, lab, set_name),
        ]
        for lab in data["controllers"]
    ]
    header = ["controller", *(h for _, h in NOMINAL_COLUMNS), "terminated"]
    return markdown_table(header, rows)


def render_sets(data: Mapping[str, Any], metric: str = "itae_deg_s2") -> str:
    sets = [s for s in data["evaluation_sets"] if s != "step_theta0_0"]
    rows = [[lab, *(_metric(data, lab, s, metric) for s in sets)] for lab in data["controllers"]]
    return f"Mean {metric} per evaluation set:\n\n" + markdown_table(["controller", *sets], rows)


def render_takeoff(data: Mapping[str, Any]) -> str:
    cols = ("itae_deg_s2", "steady_state_error_deg", "reversals_per_s")
    rows = [
        [lab, "cruise", *(_metric(data, lab, "takeoff", m) for m in cols)]
        for lab in data["controllers"]
    ]
    tt = (data.get("takeoff") or {}).get("takeoff_trained") or {}
    for lab, res in tt.get("metrics", {}).items():
        rows.append([lab, "takeoff", *(common.mean_metric(res, "takeoff", m) for m in cols)])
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


RENDERERS: dict[str, Callable[[Mapping[str, Any]], str]] = {
    "reproduction-training": render_training,
    "reproduction-nominal": render_nominal,
    "reproduction-sets": render_sets,
    "reproduction-takeoff": render_takeoff,
    "reproduction-claims": render_claims,
    "reproduction-notes": render_notes,
}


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


RENDERERS["reproduction"] = render_markdown
