"""The paper's claims checked against a reproduction's numbers.

Everything here reads the JSON-able result of ``benchmarks/reproduction/reproduce_paper.py`` (or the
training runs and trajectories while it is being built); no number is typed by hand. Each
claim is ``{"id", "claim", "definition", "holds": True/False/None, "evidence"}``; ``None``
means the controllers or runs it needs were not part of this reproduction.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from benchmarks.controller_evaluation import mean_metric
from benchmarks.markdown_tables import fmt
from benchmarks.training import first_positive_episode, moving_mean

PAPER_FIRST_POSITIVE_EPISODE = 4000
#: Fraction of the run averaged for "early" and "final" reward levels.
EDGE_FRACTION = 0.1
#: FAA "settles" when its mean steady-state error (last second) is below this (deg).
SETTLE_TOL_DEG = 0.05


# --------------------------------------------------------------------------- reward curves
def curve_summary(returns: np.ndarray, window: int) -> dict[str, Any]:
    """First positive trailing mean, early/final levels and a thinned trailing-mean curve."""
    r = np.asarray(returns, dtype=np.float64)
    n = r.size
    k = max(1, int(round(EDGE_FRACTION * n)))
    m = moving_mean(r, min(window, max(n, 1)))
    step = max(1, window)
    return {
        "episodes": n,
        "window": window,
        "first_positive_episode": first_positive_episode(r, window),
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
def metric_mean(data: Mapping[str, Any], label: str, set_name: str, metric: str) -> float | None:
    return mean_metric(data["metrics"].get(label, {}), set_name, metric)


def n_terminated(data: Mapping[str, Any], label: str, set_name: str) -> int | None:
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
    va, vb = metric_mean(data, a, set_name, metric), metric_mean(data, b, set_name, metric)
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
    rms, ref = (metric_mean(data, lab, set_name, "rms_error_deg") for lab in (label, "no control"))
    term = n_terminated(data, label, set_name)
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
    sse = metric_mean(data, "MDP+FAA", "nominal", "steady_state_error_deg")
    out.append(
        _claim(
            "faa_settles",
            "FAA eliminates the residual error (settles on theta_des)",
            f"MDP+FAA mean steady-state error on 'nominal' < {SETTLE_TOL_DEG} deg",
            None if sse is None else sse < SETTLE_TOL_DEG,
            ", ".join(
                f"{lab} {fmt(metric_mean(data, lab, 'nominal', 'steady_state_error_deg'))} deg"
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
    rms_m = metric_mean(data, "MDP", "tracking_disturbed", "rms_error_deg")
    rms_f = metric_mean(data, "MDP+FAA", "tracking_disturbed", "rms_error_deg")
    term = n_terminated(data, "MDP", "tracking_disturbed")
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
