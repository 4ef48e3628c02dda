"""Report side of ``benchmarks/throughput/throughput.py``: the claims, the plot, the docs section.

:func:`throughput_markdown` renders the README performance section from
``benchmarks/results/throughput.json``: every number in the text comes from the JSON;
re-render with ``python benchmarks/throughput/throughput.py --markdown-only``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

PAPER_STEPS = 10_000_000  # 20,000 episodes x 500 steps
ENV_ID = "ChakaPitch-v0"
ROW_ORDER = ("tabq_1env", "tabq_vec1", "tabq_64", "tabq_1024", "tabq_4096", "dqn", "sac")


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
        return f"≥ {t:,.0f}×"
    if unit == "min":
        return f"< {t:g} min"
    return f"≤ {t:g} {unit}"


def _verdict(ok: bool | None) -> str:
    return "–" if ok is None else ("yes" if ok else "**no**")


def _runs_table(res: dict[str, Any]) -> list[str]:
    runs, ratios = res["runs"], res["ratios"]
    lines = ["| Algorithm | Env | Envs | Budget (env steps) | env-steps/s (best) | median "
             "| vs DQN | vs SAC |", "|---|---|---:|---:|---:|---:|---:|---:|"]
    for key in [k for k in ROW_ORDER if k in runs] + [k for k in runs if k not in ROW_ORDER]:
        r = runs[key]
        lines.append(
            f"| {r['algorithm']} | {r['env']} | {r['n_envs']} | {r['timesteps']:,} | "
            f"{_rate(r['steps_per_s'])} | {_rate(r['median_steps_per_s'])} | "
            f"{_ratio(ratios.get(f'{key}_over_dqn', 1.0 if key == 'dqn' else None))} | "
            f"{_ratio(ratios.get(f'{key}_over_sac', 1.0 if key == 'sac' else None))} |")
    return lines


def _profile_table(prof: dict[str, Any]) -> list[str]:
    lines = ["| Where the time goes | share | ns per env step (profiled) |", "|---|---:|---:|"]
    for c in prof["categories"]:
        lines.append(f"| {c['category']} | {100 * c['fraction']:.1f} % | "
                     f"{c['ns_per_env_step']:,.0f} |")
    return lines


def _loads(res: dict[str, Any]) -> tuple[float, float]:
    loads = [x for r in res["runs"].values() for run in r["runs"]
             for x in (run["loadavg_before"][0], run["loadavg_after"][0])]
    return min(loads), max(loads)


def _memory_run_name(mem: dict[str, Any]) -> str:
    if mem["timesteps"] == 10_000_000:
        return f"The paper's 20,000 episodes ({mem['timesteps']:,} steps)"
    return f"A {mem['timesteps']:,}-step run"


def throughput_markdown(json_path: str | Path | Mapping[str, Any]) -> str:
    """The README performance section (markdown) for a ``throughput.json``.

    :param json_path: path of the JSON written by ``benchmarks/throughput/throughput.py``,
        or its content
    """
    res = (json_path if isinstance(json_path, Mapping)
           else json.loads(Path(json_path).read_text()))
    runs, ratios, mem = res["runs"], res["ratios"], res["memory"]
    m = res["machine"]
    big = runs.get("tabq_4096")
    one = runs.get("tabq_1env")
    lo, hi = _loads(res)
    out = []
    if big and one:
        out += [
            f"TabularQ's `learn()` runs at **{_rate(big['steps_per_s'])} env-steps/s** with "
            f"4096 batched aircraft ({_ratio(ratios['tabq_4096_over_dqn'])} SB3 DQN, "
            f"{_ratio(ratios['tabq_4096_over_sac'])} SB3 SAC in the same run) and "
            f"**{_rate(one['steps_per_s'])} env-steps/s** with one env. {_memory_run_name(mem)} "
            f"took **{mem['seconds']:.1f} s** at {mem['n_envs']} envs (measured, below); the "
            f"paper's 10 M steps with one env would take "
            f"{10_000_000 / one['steps_per_s'] / 60:.1f} min, with DQN "
            f"{10_000_000 / runs['dqn']['steps_per_s'] / 3600:.1f} h and with SAC "
            f"{10_000_000 / runs['sac']['steps_per_s'] / 86400:.1f} days.", ""]
    out += _runs_table(res)
    out += ["", "Targets:", "",
            "| Claim | Measured | Target | Met |", "|---|---:|---:|:---:|"]
    out += [f"| {c['claim']} | {_value(c)} | {_target(c)} | {_verdict(c['pass'])} |"
            for c in res["claims"]]
    out += ["", f"**Memory.** Over the {mem['timesteps']:,}-step run ({mem['n_envs']} envs, "
            f"{mem['episodes']:,} episodes, {_rate(mem['steps_per_s'])} env-steps/s sustained) "
            f"RSS was {mem['rss_mib_after_mark']:.1f} MiB after {mem['mark_timesteps']:,} "
            f"steps and {mem['rss_mib_end']:.1f} MiB at the end ({mem['rss_growth_mib']:+.2f} "
            f"MiB); peak RSS of the benchmark process so far {mem['peak_rss_mib']:.0f} MiB "
            f"(`resource.getrusage`; torch and SB3 loaded).", ""]
    env = res["env_only"]
    ceiling = res["algorithm_ceiling"]
    big_key = next((k for k in env if k.startswith("vec_env_") and k != "vec_env_1"), None)
    if big and big_key:
        spread = [r["steps_per_s"] for r in big["runs"]]
        out += [f"**Where the time goes at {big['n_envs']} envs.** The env alone steps at "
                f"{_rate(env[big_key]['steps_per_s'])} env-steps/s "
                f"({env[big_key]['us_per_env_step'] * 1e3:.0f} ns per env step); `learn()` ran "
                f"at {_rate(min(spread))}–{_rate(max(spread))} env-steps/s over its "
                f"{len(spread)} runs, so on this shared machine the env and the whole loop "
                f"cannot be told apart by subtraction. The algorithm's own cost is measured "
                f"on a dummy numpy env ({ceiling['env']}): `learn()` there costs "
                f"{ceiling['us_per_env_step'] * 1e3:.0f} ns per env step, env included. A "
                f"cProfile of {res['profile']['env_steps']:,} env steps on the aircraft "
                f"(C and numpy helpers charged to their callers; profiling inflates "
                f"Python-level code):", ""]
        out += _profile_table(res["profile"])
        out += [""]
    if one:
        text = (f"With one env, `gym.make('{ENV_ID}')` under SB3's Monitor costs "
                f"{env['gym_env']['us_per_env_step']:.0f} µs per step, SB3's DummyVecEnv (which "
                f"deep-copies every step's info dict) brings it to "
                f"{env['dummy_vec_env_1']['us_per_env_step']:.0f} µs (each best of "
                f"{res['budgets']['repeats']}, measured after the `learn()` runs), and `learn()` "
                f"takes {1e6 / one['steps_per_s']:.0f} µs per step in all.")
        vec1 = runs.get("tabq_vec1")
        if vec1:
            text += (f" The same aircraft as `ChakaPitchVecEnv(1)` costs "
                     f"{env['vec_env_1']['us_per_env_step']:.0f} µs per step and `learn()` on it "
                     f"{1e6 / vec1['steps_per_s']:.0f} µs ({_rate(vec1['steps_per_s'])} "
                     f"env-steps/s): the faster way to train sequentially.")
        out += [text, ""]
    out += [f"Measured {res['created']} on {m['cpu_count']} CPUs ({m['platform']}; numpy "
            f"{m['numpy']}, torch {m['torch']}, SB3 {m['stable_baselines3']}), shared with "
            f"other jobs: 1-minute load average {lo:.2f}–{hi:.2f} during the runs (each run's "
            f"load is in the JSON). Method: {res['method']}. Reproduce with "
            f"`.venv/bin/{res['command']}`; raw figures in `benchmarks/results/throughput.json`.",
            ""]
    return "\n".join(out)


def claims(result: dict[str, Any]) -> list[dict[str, Any]]:
    """The throughput targets, checked against the measured figures."""
    runs = result["runs"]
    big = runs.get("tabq_4096")
    one = runs.get("tabq_1env")
    mem = result["memory"]
    out = []

    def add(claim: str, value: float | None, target: float, ok: bool | None, unit: str) -> None:
        out.append({"claim": claim, "value": value, "target": target, "unit": unit,
                    "pass": ok})

    rate = big["steps_per_s"] if big else None
    add("TabularQ learn() at 4096 envs (callback + logging)", rate, 1e6,
        None if rate is None else rate >= 1e6, "env-steps/s")
    ratio = result["ratios"].get("tabq_4096_over_dqn")
    add("TabularQ 4096 envs / SB3 DQN, same run", ratio, 500.0,
        None if ratio is None else ratio >= 500, "x")
    rate1 = one["steps_per_s"] if one else None
    add("TabularQ learn() with 1 env, gym.make (paper's sequential setting)", rate1, 1e4,
        None if rate1 is None else rate1 >= 1e4, "env-steps/s")
    minutes = PAPER_STEPS / rate1 / 60 if rate1 else None
    add("Paper's 10M steps with 1 env", None if minutes is None else round(minutes, 2), 17.0,
        None if minutes is None else minutes < 17.0, "min")
    vec1 = runs.get("tabq_vec1")
    rate_v = vec1["steps_per_s"] if vec1 else None
    add("TabularQ learn() with 1 env as ChakaPitchVecEnv(1) (no DummyVecEnv)", rate_v, 1e4,
        None if rate_v is None else rate_v >= 1e4, "env-steps/s")
    limit = max(5.0, 0.02 * mem["rss_mib_after_mark"])
    add(f"RSS growth from {mem['mark_timesteps']:,} to {mem['timesteps']:,} steps "
        f"({mem['n_envs']} envs)", mem["rss_growth_mib"], round(limit, 2),
        mem["rss_growth_mib"] <= limit, "MiB")
    return out


def plot_rates(result: dict[str, Any], path: Path) -> None:
    """Bar chart (log scale) of env-steps/s per run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = result["runs"]
    labels = [f"{r['algorithm']}\n{r['n_envs']} env{'s' if r['n_envs'] > 1 else ''}"
              + ("\n(VecEnv)" if k == "tabq_vec1" else "") for k, r in runs.items()]
    fig, ax = plt.subplots(figsize=(8, 3.6), dpi=100)
    ax.bar(labels, [r["steps_per_s"] for r in runs.values()],
           color=["C0" if k.startswith("tabq") else "C3" for k in runs])
    ax.set_yscale("log")
    ax.set_ylabel("env-steps/s (learn, end to end)")
    ax.set_title(f"ChakaPitch-v0, {result['machine']['cpu_count']} CPUs")
    ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    print(path)
