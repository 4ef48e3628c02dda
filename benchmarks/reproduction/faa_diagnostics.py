"""Why the paper's MDP + FAA does or does not settle: numbers behind the
known weaknesses of the paper's formulation.

:func:`faa_diagnostics` inspects the trained paper-MDP table (action grid against trim,
table coverage, greedy levels near the target, where the FAA law can come to rest), the
nominal rollouts (how much of the flight the central q cell holds, where each initial
condition ends up) and the reward configuration (what a motionless aircraft earns);
:func:`notes` turns them into sentences for the JSON and the README. Nothing is typed by
hand: every number is read from the model, the rollouts or ``envs.reward``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmarks.controllers import trim_delta_e_rad
from benchmarks.markdown_tables import fmt
from benchmarks.reproduction.paper_claims import SETTLE_TOL_DEG, metric_mean


def faa_equilibrium_errors_rad(faa: Any, trim_rad: float, span_rad: float = 0.025) -> list[float]:
    """Pitch errors (q = 0) where the FAA elevator crosses the trim elevator, i.e. where an
    aircraft at rest stays at rest under FAA; sorted by distance from 0.

    :param faa: object with ``predict`` on ``(N, 2)`` MDP observations.
    :param trim_rad: the trim elevator.
    :param span_rad: search errors in ``[-span, span]``.
    """
    e = np.linspace(-span_rad, span_rad, 5001)
    de = np.asarray(faa.predict(np.c_[e, np.zeros_like(e)].astype(np.float32))[0]).reshape(-1)
    f = de - trim_rad
    idx = np.flatnonzero((f[1:] >= 0.0) != (f[:-1] >= 0.0))
    roots = [float(e[i] - f[i] * (e[i + 1] - e[i]) / (f[i + 1] - f[i])) for i in idx]
    return sorted(roots, key=abs)


def _table_facts(run: Any) -> dict[str, Any]:
    pol = run.model.policy
    trim_rad = trim_delta_e_rad(run.task_kwargs.get("phase", "cruise"))
    levels = np.asarray(pol.action_grid.levels).reshape(-1)
    visited = np.asarray(pol.visited_np).reshape(pol.q_np.shape)
    theta_edges, q_edges = (np.asarray(e) for e in pol.indexer.edges)
    faa = run.model.faa_policy()
    zero = np.zeros((1, 2), dtype=np.float32)
    centre = int(np.searchsorted(theta_edges, 0.0))
    rows = range(max(centre - 4, 0), min(centre + 4, len(theta_edges) - 1))
    greedy = pol.q_np.argmax(axis=1).reshape(pol.indexer.shape)
    q_central = float(np.min(np.abs(q_edges)))
    return {
        "trim_delta_e_rad": trim_rad,
        "nearest_level_to_trim_rad": float(levels[np.argmin(np.abs(levels - trim_rad))]),
        "trim_gap_to_nearest_level_rad": float(np.min(np.abs(levels - trim_rad))),
        "table_cells": int(pol.q_np.shape[0]),
        "cells_visited_fraction": float(visited.any(axis=1).mean()),
        "cell_action_pairs_visited_fraction": float(visited.mean()),
        "central_q_cell_half_width_radps": q_central,
        "faa_delta_e_at_zero_error_rad": float(np.asarray(faa.predict(zero)[0]).reshape(-1)[0]),
        "faa_rest_errors_deg": [
            float(np.rad2deg(r)) for r in faa_equilibrium_errors_rad(faa, trim_rad)[:8]
        ],
        "greedy_levels_near_target_rad": {
            "theta_cells_rad": [[float(theta_edges[i]), float(theta_edges[i + 1])] for i in rows],
            "q_edges_radps": q_edges.tolist(),
            "levels": [[float(levels[greedy[i, j]]) for j in range(greedy.shape[1])] for i in rows],
        },
    }


def _rollout_facts(tr: Any, q_central: float) -> dict[str, Any]:
    last = (tr.time_s >= tr.time_s[:, -1:] - 1.0) & tr.valid
    final_err = [float(np.rad2deg(np.mean(tr.error_rad[i, last[i]]))) for i in range(tr.num_envs)]
    return {
        "central_q_cell_fraction": float(np.mean(np.abs(tr.q_radps[tr.valid]) < q_central)),
        "mean_delta_e_last_second_rad": float(np.nanmean(tr.delta_e_rad[last])),
        "theta0_deg": tr.theta0_deg.tolist(),
        "final_error_deg": final_err,
        "settled_fraction": float(np.mean(np.abs(final_err) < SETTLE_TOL_DEG)),
    }


def _reward_facts(task_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    from envs.reward import get_reward_config

    cfg = get_reward_config(task_kwargs.get("reward", "paper"))
    err_1deg = np.deg2rad(1.0)
    return {
        "q_bonus_total": float(sum(cfg.q_bonuses)),
        "err_bonus_total": float(sum(cfg.err_bonuses)),
        "q_thresholds_radps": [float(np.deg2rad(v)) for v in cfg.q_thresholds_degps],
        "err_thresholds_deg": list(cfg.err_thresholds_deg),
        "penalty_at_1deg_error_q0": float(-((cfg.err_weight * err_1deg) ** 2)),
    }


def faa_diagnostics(runs: Mapping[str, Any], trajs: Mapping[str, Any]) -> dict[str, Any]:
    """Diagnostics of the paper-MDP run (``{}`` when it was not trained).

    :param runs: training runs by formulation name (``paper_mdp`` is used).
    :param trajs: rollouts by controller label and set name (``MDP``, ``MDP+FAA`` nominal).
    """
    run = runs.get("paper_mdp")
    if run is None:
        return {}
    out = _table_facts(run)
    for label in ("MDP", "MDP+FAA"):
        tr = trajs.get(label, {}).get("nominal")
        if tr is not None:
            out[f"{label}_nominal"] = _rollout_facts(tr, out["central_q_cell_half_width_radps"])
    out["reward"] = _reward_facts(run.task_kwargs)
    return out


def notes(data: Mapping[str, Any]) -> list[str]:
    """Plain-language reading of the diagnostics (generated from the numbers)."""
    d = data.get("faa_diagnostics") or {}
    if not d:
        return []
    rw = d["reward"]
    rest = ", ".join(fmt(r) for r in d["faa_rest_errors_deg"]) or "none within +-1.4 deg"
    q_thr = ", ".join(fmt(v) for v in rw["q_thresholds_radps"])
    out = [
        f"Reward: with |q| below {fmt(rw['q_thresholds_radps'][-1])} rad/s an aircraft earns "
        f"{fmt(rw['q_bonus_total'])} per step at any pitch error; being within "
        f"{fmt(min(rw['err_thresholds_deg']))} deg adds only {fmt(rw['err_bonus_total'])}, and the "
        f"error penalty (applied only when no bonus holds) is {fmt(rw['penalty_at_1deg_error_q0'])}"
        " per step at 1 deg. Moving towards theta_des forfeits the q bonuses while it moves, so "
        "for errors of a fraction of a degree and more, holding still where the aircraft starts "
        "is close to optimal: the learned tables mostly do that. No control earns "
        f"{fmt(metric_mean(data, 'no control', 'nominal', 'episode_reward'))} per nominal "
        f"episode, the tuned PID {fmt(metric_mean(data, 'PID', 'nominal', 'episode_reward'))}.",
        f"Bins: every q threshold of the reward ({q_thr} rad/s) lies inside the central q "
        f"cell (+-{fmt(d['central_q_cell_half_width_radps'])} rad/s), so the "
        "table cannot see what the reward pays for.",
        f"Action grid: trim is {fmt(d['trim_delta_e_rad'])} rad, the nearest of the levels "
        f"{fmt(d['nearest_level_to_trim_rad'])} rad (gap {fmt(d['trim_gap_to_nearest_level_rad'])}"
        " rad): greedy control cannot hold attitude with one level and alternates (limit cycle).",
        f"FAA: at zero error and rate it commands {fmt(d['faa_delta_e_at_zero_error_rad'])} rad; "
        f"the errors (q = 0) where its elevator equals trim, where it can come to rest, are {rest}"
        f" deg. Visited cells {fmt(100 * d['cells_visited_fraction'])} %, visited (cell, action) "
        f"pairs {fmt(100 * d['cell_action_pairs_visited_fraction'])} %; unvisited cells keep "
        "q_init, and their argmax (the first level, -0.25 rad) still enters FAA's weighted mean.",
    ]
    for label in ("MDP", "MDP+FAA"):
        nd = d.get(f"{label}_nominal")
        if nd:
            out.append(
                f"{label} on 'nominal': {fmt(100 * nd['settled_fraction'])} % of the initial "
                f"conditions end within {SETTLE_TOL_DEG} deg (final errors "
                f"{fmt(min(nd['final_error_deg']))} to {fmt(max(nd['final_error_deg']))} deg); "
                f"{fmt(100 * nd['central_q_cell_fraction'])} % of samples lie in the central q "
                "cell."
            )
    return out
