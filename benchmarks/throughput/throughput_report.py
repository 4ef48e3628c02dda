"""Report side of ``benchmarks/throughput/throughput.py``: the claims, the plot, the docs page.

:func:`throughput_markdown` renders the performance page's generated block from
``benchmarks/results/throughput.json``: every number in the text comes from the JSON;
re-render with ``python benchmarks/throughput/throughput.py --markdown-only``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from benchmarks.table_registry import TableSpec

PAPER_STEPS = 10_000_000  # 20,000 episodes x 500 steps
ENV_ID = "ChakaPitch-v0"
#: (claim, learn run, target ratio over the RK4-only ceiling at the same N)
CEILING_TARGETS = (
    ("learn() on the default formulation at 200 envs / RK4-only ceiling", "learn_default_200",
     0.5),
    ("learn() on the paper's task at 4096 envs / RK4-only ceiling", "learn_paper_4096", 0.6),
)


def _rate(x: float) -> str:
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e4:
        return f"{x / 1e3:.0f} k"
    return f"{x:,.0f}"


def _ratio(x: float | None) -> str:
    if x is None:
        return "–"
    return f"{x:,.0f}×" if x >= 10 else f"{x:.2f}×"


def _value(c: dict[str, Any]) -> str:
    v = c["value"]
    if v is None:
        return "not measured"
    if c["unit"] == "env-steps/s":
        return f"{_rate(v)} env-steps/s"
    if c["unit"] == "x":
        return _ratio(v)
    return f"{v:,.2f} {c['unit']}"


def _target(c: dict[str, Any]) -> str:
    t, unit = c["target"], c["unit"]
    if unit == "env-steps/s":
        return f"≥ {_rate(t)} env-steps/s"
    if unit == "x":
        return f"≥ {_ratio(t)}"
    if unit == "min":
        return f"< {t:g} min"
    return f"≤ {t:g} {unit}"


def _verdict(ok: bool | None) -> str:
    return "–" if ok is None else ("yes" if ok else "**no**")


def _workload_name(run: Mapping[str, Any]) -> str:
    kind = "default formulation" if run["workload"] == "default" else "paper task"
    return f"{run['formulation']} ({kind})"


def _ceiling_table(res: Mapping[str, Any]) -> list[str]:
    runs, ratios = res["runs"], res["ratios"]
    lines = ["| Workload | Envs | `learn()` env-steps/s (best) | median | env step alone | "
             "RK4-only ceiling | learn / ceiling | env / ceiling | learn / DQN |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for key, run in runs.items():
        if run["kind"] != "learn":
            continue
        env_key = f"env_{run['workload']}_{run['n_envs']}"
        env = runs.get(env_key)
        ceiling = runs.get(f"rk4_{run['n_envs']}")
        lines.append(
            f"| {_workload_name(run)} | {run['n_envs']} | {_rate(run['steps_per_s'])} | "
            f"{_rate(run['median_steps_per_s'])} | "
            f"{_rate(env['steps_per_s']) if env else '–'} | "
            f"{_rate(ceiling['steps_per_s']) if ceiling else '–'} | "
            f"{_ratio(ratios.get(f'{key}_over_rk4'))} | "
            f"{_ratio(ratios.get(env_key + '_over_rk4'))} | "
            f"{_ratio(ratios.get(f'{key}_over_dqn'))} |")
    return lines


def _baselines_table(res: Mapping[str, Any]) -> list[str]:
    lines = ["| Measurement | Env | Envs | Budget (env steps) | env-steps/s (best) | median |",
             "|---|---|---:|---:|---:|---:|"]
    for run in res["runs"].values():
        if run["kind"] == "learn":
            continue
        lines.append(f"| {run['algorithm']} | {run['env']} | {run['n_envs']} | "
                     f"{run['timesteps']:,} | {_rate(run['steps_per_s'])} | "
                     f"{_rate(run['median_steps_per_s'])} |")
    return lines


def _profile_table(prof: Mapping[str, Any]) -> list[str]:
    lines = ["| Where the time goes | share | ns per env step (profiled) |", "|---|---:|---:|"]
    for c in prof["categories"]:
        lines.append(f"| {c['category']} | {100 * c['fraction']:.1f} % | "
                     f"{c['ns_per_env_step']:,.0f} |")
    return lines


def _loads(res: Mapping[str, Any]) -> tuple[float, float]:
    loads = [x for r in res["runs"].values() for run in r["runs"]
             for x in (run["loadavg_before"][0], run["loadavg_after"][0])]
    return min(loads), max(loads)


def _compile_text(compiled: Mapping[str, Any] | None) -> list[str]:
    if not compiled:
        return []
    cold, warm = compiled["cold_cache"], compiled["warm_cache"]
    return [f"**Compile cost, paid once.** The compiled code is cached on disk (numba "
            f"`cache=True`). A fresh process that imports the packages, builds "
            f"`TabularQ` on `ChakaPitchVecEnv(8)` ({compiled['formulation']}) and runs a first "
            f"short `learn()` takes {cold['total_s']:.1f} s with an empty cache (first "
            f"`learn()`, where the step and the update compile: {cold['first_learn_s']:.1f} s; "
            f"construction {cold['construct_s']:.1f} s) and {warm['total_s']:.1f} s once the "
            f"cache is filled (first `learn()` {warm['first_learn_s']:.2f} s; imports "
            f"{warm['import_s']:.1f} s).", ""]


def throughput_markdown(json_path: str | Path | Mapping[str, Any]) -> str:
    """The performance page's generated block (markdown) for a ``throughput.json``.

    :param json_path: path of the JSON written by ``benchmarks/throughput/throughput.py``,
        or its content
    """
    res = (json_path if isinstance(json_path, Mapping)
           else json.loads(Path(json_path).read_text()))
    runs, ratios, mem = res["runs"], res["ratios"], res["memory"]
    m = res["machine"]
    lo, hi = _loads(res)
    out = []
    mid, big, one = (runs.get(k) for k in ("learn_default_200", "learn_paper_4096",
                                           "learn_paper_1"))
    if mid and big:
        out += [f"`TabularQ.learn()` trains the default formulation at "
                f"**{_rate(mid['steps_per_s'])} env-steps/s** with 200 envs, "
                f"**{_ratio(ratios.get('learn_default_200_over_rk4'))}** the rate of a "
                f"compiled kernel that does nothing but integrate the same 200 aircraft (RK4), "
                f"and the paper's task at **{_rate(big['steps_per_s'])} env-steps/s** with "
                f"4096 envs (**{_ratio(ratios.get('learn_paper_4096_over_rk4'))}** that "
                f"ceiling; {_ratio(ratios.get('learn_paper_4096_over_dqn'))} SB3 DQN in the "
                f"same run).", ""]
    out += _ceiling_table(res)
    out += ["", "The ceilings and the baselines of the same run:", ""]
    out += _baselines_table(res)
    out += ["", "![env-steps per second of every measurement](../results/throughput.png)", "",
            "Targets:", "", "| Claim | Measured | Target | Met |", "|---|---:|---:|:---:|"]
    out += [f"| {c['claim']} | {_value(c)} | {_target(c)} | {_verdict(c['pass'])} |"
            for c in res["claims"]]
    out += [""]
    out += _compile_text(res.get("compile"))
    out += [f"**Memory.** Over a {mem['timesteps']:,}-step run of the paper's task "
            f"({mem['n_envs']} envs, {mem['episodes']:,} episodes, "
            f"{_rate(mem['steps_per_s'])} env-steps/s sustained, {mem['seconds']:.1f} s) RSS "
            f"was {mem['rss_mib_after_mark']:.1f} MiB after {mem['mark_timesteps']:,} steps "
            f"and {mem['rss_mib_end']:.1f} MiB at the end ({mem['rss_growth_mib']:+.2f} MiB); "
            f"peak RSS of the benchmark process so far {mem['peak_rss_mib']:.0f} MiB "
            f"(`resource.getrusage`; torch and SB3 loaded).", ""]
    for prof in res.get("profiles", []):
        out += [f"**Where the time goes: {prof['formulation']}, {prof['n_envs']} envs.** A "
                f"cProfile of {prof['env_steps']:,} env steps of `learn()` (a compiled call "
                f"is one entry; C and numpy helpers charged to their callers; profiling "
                f"inflates the Python-level parts):", ""]
        out += _profile_table(prof)
        out += [""]
    if one:
        out += [f"With one env (`gym.make('{ENV_ID}')` under SB3's Monitor + DummyVecEnv, the "
                f"paper's sequential setting) `learn()` takes {1e6 / one['steps_per_s']:.0f} µs "
                f"per step ({_rate(one['steps_per_s'])} env-steps/s); the paper's 10 M steps "
                f"take {PAPER_STEPS / one['steps_per_s'] / 60:.1f} min, with DQN "
                f"{PAPER_STEPS / runs['dqn']['steps_per_s'] / 3600:.1f} h and with SAC "
                f"{PAPER_STEPS / runs['sac']['steps_per_s'] / 86400:.1f} days.", ""]
    out += [f"Measured {res['created']} on {m['cpu_count']} CPUs ({m['platform']}; numpy "
            f"{m['numpy']}, numba {m.get('numba', '?')}, torch {m['torch']}, SB3 "
            f"{m['stable_baselines3']}), shared with other jobs: 1-minute load average "
            f"{lo:.2f}–{hi:.2f} during the runs (each run's load is in the JSON). Method: "
            f"{res['method']}. Reproduce with `.venv/bin/{res['command']}`; raw figures in "
            f"`benchmarks/results/throughput.json`.", ""]
    return "\n".join(out)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("throughput", "throughput.json", throughput_markdown)]


def claims(result: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The throughput targets, checked against the measured figures."""
    runs, ratios = result["runs"], result["ratios"]
    mem = result["memory"]
    out = []

    def add(claim: str, value: float | None, target: float, ok: bool | None, unit: str) -> None:
        out.append({"claim": claim, "value": value, "target": target, "unit": unit,
                    "pass": ok})

    for claim, key, target in CEILING_TARGETS:
        ratio = ratios.get(f"{key}_over_rk4")
        add(claim, ratio, target, None if ratio is None else ratio >= target, "x")
    ratio = ratios.get("learn_paper_4096_over_dqn")
    add("TabularQ 4096 envs / SB3 DQN, same run", ratio, 500.0,
        None if ratio is None else ratio >= 500, "x")
    one = runs.get("learn_paper_1")
    rate1 = one["steps_per_s"] if one else None
    add("TabularQ learn() with 1 env, gym.make (paper's sequential setting)", rate1, 1e4,
        None if rate1 is None else rate1 >= 1e4, "env-steps/s")
    minutes = PAPER_STEPS / rate1 / 60 if rate1 else None
    add("Paper's 10M steps with 1 env", None if minutes is None else round(minutes, 2), 17.0,
        None if minutes is None else minutes < 17.0, "min")
    limit = max(5.0, 0.02 * mem["rss_mib_after_mark"])
    add(f"RSS growth from {mem['mark_timesteps']:,} to {mem['timesteps']:,} steps "
        f"({mem['n_envs']} envs)", mem["rss_growth_mib"], round(limit, 2),
        mem["rss_growth_mib"] <= limit, "MiB")
    return out


COLOURS = {"learn": "C0", "env": "C2", "rk4": "C7", "baseline": "C3"}


def plot_rates(result: Mapping[str, Any], path: Path) -> None:
    """Horizontal bars (log scale) of env-steps/s per measurement, coloured by kind, each
    labelled on one line and with its rate (long labels stay readable)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = list(result["runs"].values())
    labels = [" ".join(filter(None, (r["algorithm"], r.get("workload"))))
              + f", {r['n_envs']} env{'s' if r['n_envs'] != 1 else ''}" for r in runs]
    rates = [r["steps_per_s"] for r in runs]
    fig, ax = plt.subplots(figsize=(9, 0.32 * len(runs) + 1.4), dpi=100)
    y = range(len(runs))
    ax.barh(y, rates, color=[COLOURS[r["kind"]] for r in runs])
    ax.set_yticks(list(y), labels, fontsize=8)
    ax.invert_yaxis()  # the first measurement on top, as in the tables
    ax.set_xscale("log")
    ax.set_xlabel("env-steps/s (log scale)")
    for k, rate in enumerate(rates):
        ax.text(rate * 1.08, k, f"{rate:,.0f}", va="center", fontsize=7)
    ax.set_xlim(right=max(rates) * 6)
    ax.set_title(f"ChakaPitch: learn (blue), env step (green), RK4-only ceiling (grey), "
                 f"SB3 (red); {result['machine']['cpu_count']} CPUs", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    print(path)
