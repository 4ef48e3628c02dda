"""Trim, linear modes and the 1500 s trim flight of the Chaka-50 model, beside Tables 2 and 4.

Writes ``<out>/trim.json`` and ``<out>/trim_flight.png`` (the paper's Fig. 2: alpha and theta
in a trim flight) and prints the JSON path::

    .venv/bin/python benchmarks/trim/trim_report.py [--out benchmarks/results]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from benchmarks.results_io import RESULTS_DIR
from benchmarks.table_registry import TableSpec
from envs.aircraft import CRUISE, PAPER_MODES, PAPER_TRIM, REFERENCE_AIRSPEED_MPS
from envs.dynamics import (
    THETA,
    FlightModel,
    Q,
    U,
    W,
    Z,
    make_flight_model,
    rk4_step,
    rk4_step_scalar,
    state_derivative,
)
from envs.trim import linearize, longitudinal_modes, mode_properties, trim

SIM_SECONDS = 1500.0
DT_S = 0.01
PITCH_KICK_DEG = 1.0


def _root(z: complex) -> dict:
    wn, zeta = mode_properties(z)
    return {"real": z.real, "imag": z.imag, "wn_radps": wn, "zeta": zeta}


def _compare(model: float, paper: float) -> dict:
    return {"model": model, "paper": paper, "difference": model - paper}


def trim_summary(phase: str) -> dict:
    """Trim point and modes of one phase at the default altitude."""
    modes = longitudinal_modes(phase)
    t = modes.trim
    a5, _ = linearize(t, (U, W, Q, THETA, Z))
    roots5 = sorted(np.linalg.eigvals(a5), key=lambda r: (-abs(r), -r.imag))
    return {
        "altitude_m": t.altitude_m,
        "airspeed_mps": t.airspeed_mps,
        "alpha_deg": t.alpha_deg,
        "delta_e_deg": t.delta_e_deg,
        "delta_e_rad": t.delta_e_rad,
        "thrust_n": t.thrust_n,
        "max_abs_residual": float(np.abs(t.residual).max()),
        "short_period": _root(modes.short_period[0]),
        "phugoid": _root(modes.phugoid[0]),
        "roots_with_altitude_5state": [[complex(r).real, complex(r).imag] for r in roots5],
        "a_matrix_u_w_q_theta": modes.a_matrix.tolist(),
        "b_matrix_de_thrust": modes.b_matrix.tolist(),
    }


def table2_checks() -> dict:
    """What Table 2's own numbers imply under Table 1 (cruise, 160 m/s)."""
    model = FlightModel(derivatives=CRUISE)
    alpha = math.radians(PAPER_TRIM["alpha_deg"])
    de = math.radians(PAPER_TRIM["delta_e_deg"])
    v = REFERENCE_AIRSPEED_MPS
    d = CRUISE
    u_term = (v * math.cos(alpha) - v) / v
    cm = d.Cm0 + d.Cma * alpha + d.Cmu * u_term + d.Cmde * de

    def thrust_excess(h: float) -> float:
        state = np.array([[v * math.cos(alpha), v * math.sin(alpha), 0.0, alpha, 0.0, -h]])
        return state_derivative(state, de, PAPER_TRIM["thrust_n"], 0.0, model)[0, U]

    h_balance = brentq(thrust_excess, 0.0, 11000.0, xtol=1e-6)
    return {
        "cm_at_table2_alpha_and_delta_e": cm,
        "altitude_where_table2_thrust_in_newtons_balances_body_x_m": h_balance,
    }


def trim_flight(model: FlightModel, kick_deg: float) -> dict[str, np.ndarray]:
    """1500 s at the trim controls from the trim state, theta raised by ``kick_deg``."""
    t = trim()
    state = t.state.tolist()
    state[THETA] += math.radians(kick_deg)
    n = round(SIM_SECONDS / DT_S)
    alpha, theta = np.empty(n + 1), np.empty(n + 1)
    alpha[0], theta[0] = math.atan2(state[W], state[U]), state[THETA]
    for k in range(1, n + 1):
        state = rk4_step_scalar(state, t.delta_e_rad, t.thrust_n, 0.0, model, DT_S)
        alpha[k], theta[k] = math.atan2(state[W], state[U]), state[THETA]
    return {
        "time_s": np.arange(n + 1) * DT_S,
        "alpha_deg": np.degrees(alpha),
        "theta_deg": np.degrees(theta),
        "final_altitude_m": -state[Z],
    }


def flight_summary(run: dict, alpha_trim_deg: float) -> dict:
    first, last = run["time_s"] <= 100.0, run["time_s"] >= SIM_SECONDS - 100.0
    return {
        "finite": bool(np.all(np.isfinite(run["alpha_deg"]))),
        "max_abs_alpha_error_deg": float(np.abs(run["alpha_deg"] - alpha_trim_deg).max()),
        "final_alpha_deg": float(run["alpha_deg"][-1]),
        "final_theta_deg": float(run["theta_deg"][-1]),
        "theta_peak_to_peak_first_100s_deg": float(np.ptp(run["theta_deg"][first])),
        "theta_peak_to_peak_last_100s_deg": float(np.ptp(run["theta_deg"][last])),
        "final_altitude_m": float(run["final_altitude_m"]),
    }


def plot_flight(runs: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, run in runs.items():
        axes[0].plot(run["time_s"], run["alpha_deg"], label=label, lw=1)
        axes[1].plot(run["time_s"], run["theta_deg"], label=label, lw=1)
    axes[0].axhline(PAPER_TRIM["alpha_deg"], color="k", ls=":", lw=0.8, label="Table 2 alpha")
    axes[0].set_ylabel("alpha (deg)")
    axes[1].set_ylabel("theta (deg)")
    axes[1].set_xlabel("time (s)")
    axes[0].legend(fontsize=8)
    axes[0].set_title("Chaka-50 trim flight, cruise, 160 m/s (cf. paper Fig. 2)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def timing(model: FlightModel, num_envs: int = 4096) -> dict:
    """Wall-clock cost of one RK4 step, batched and scalar (best of 3 runs)."""
    t = trim()
    states = np.tile(t.state, (num_envs, 1))
    de = np.full(num_envs, t.delta_e_rad)
    gust = np.zeros(num_envs)
    batched, scalar = [], []
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(100):
            rk4_step(states, de, t.thrust_n, gust, model)
        batched.append((time.perf_counter() - start) / 100)
        s = t.state.tolist()
        start = time.perf_counter()
        for _ in range(20000):
            s = rk4_step_scalar(s, t.delta_e_rad, t.thrust_n, 0.0, model)
        scalar.append((time.perf_counter() - start) / 20000)
    return {
        "num_envs": num_envs,
        "batched_us_per_aircraft_step": min(batched) * 1e6 / num_envs,
        "batched_aircraft_steps_per_s": num_envs / min(batched),
        "scalar_us_per_step": min(scalar) * 1e6,
        "scalar_steps_per_s": 1.0 / min(scalar),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
    }


def trim_markdown(data: dict) -> str:
    """The README's trim and mode table, rendered from ``trim.json``."""
    t2, t4 = data["table2"], data["table4"]
    cruise, takeoff = data["phases"]["cruise"], data["phases"]["takeoff"]

    def root(r: dict) -> str:
        return f"{r['real']:.4g} ± {abs(r['imag']):.4g}i (ζ {r['zeta']:.3f})"

    def paper_root(t: dict) -> str:
        return f"{t['real']['paper']:.4g} ± {t['imag']['paper']:.4g}i"

    rows = [
        ("altitude (m)", f"{cruise['altitude_m']:.0f}", "not stated",
         f"{takeoff['altitude_m']:.0f}"),
        ("trim α (deg)", f"{t2['alpha_deg']['model']:.3f}", f"{t2['alpha_deg']['paper']:.2f}",
         f"{takeoff['alpha_deg']:.3f}"),
        ("trim δE (deg)", f"{t2['delta_e_deg']['model']:.3f}", f"{t2['delta_e_deg']['paper']:.2f}",
         f"{takeoff['delta_e_deg']:.3f}"),
        ("thrust (N)", f"{t2['thrust_n']['model']:.0f}", f"{t2['thrust_n']['paper']:.0f}",
         f"{takeoff['thrust_n']:.0f}"),
        ("short period", root(cruise["short_period"]), paper_root(t4["short_period"]),
         root(takeoff["short_period"])),
        ("phugoid", root(cruise["phugoid"]), paper_root(t4["phugoid"]), root(takeoff["phugoid"])),
        ("max trim residual", f"{cruise['max_abs_residual']:.1e}", "",
         f"{takeoff['max_abs_residual']:.1e}"),
    ]
    lines = ["| quantity | model, cruise | paper (Tables 2, 4) | model, take-off |",
             "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    lines.append("")
    lines.append(f"Table 2's δE leaves Cm = {t2['cm_at_table2_alpha_and_delta_e']:+.4f} at its α "
                 "(no equilibrium of Table 1); its thrust, read as newtons, balances the drag at "
                 f"{t2['altitude_where_table2_thrust_in_newtons_balances_body_x_m']:.0f} m.")
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("trim", "trim.json", trim_markdown)]


def main(argv: list[str] | None = None) -> Path:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    model = make_flight_model("cruise")

    phases = {phase: trim_summary(phase) for phase in ("cruise", "takeoff")}
    cruise = phases["cruise"]
    runs = {
        "exact trim": trim_flight(model, 0.0),
        f"theta0 = trim + {PITCH_KICK_DEG:g} deg": trim_flight(model, PITCH_KICK_DEG),
    }
    report = {
        "command": "python benchmarks/trim/trim_report.py",
        "phases": phases,
        "table2": {
            "alpha_deg": _compare(cruise["alpha_deg"], PAPER_TRIM["alpha_deg"]),
            "delta_e_deg": _compare(cruise["delta_e_deg"], PAPER_TRIM["delta_e_deg"]),
            "thrust_n": _compare(cruise["thrust_n"], PAPER_TRIM["thrust_n"]),
            **table2_checks(),
        },
        "table4": {
            name: {
                "real": _compare(cruise[name]["real"], PAPER_MODES[name].real),
                "imag": _compare(cruise[name]["imag"], PAPER_MODES[name].imag),
            }
            for name in ("short_period", "phugoid")
        },
        "trim_flight_1500s": {k: flight_summary(r, cruise["alpha_deg"]) for k, r in runs.items()},
        "performance": timing(model),
    }
    plot_flight(runs, args.out / "trim_flight.png")
    path = args.out / "trim.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    print(path)
    return path


if __name__ == "__main__":
    main()
