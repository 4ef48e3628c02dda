"""Throughput of the Chaka-50 pitch environment: env-steps per second, random actions.

Measures ``gymnasium.make("ChakaPitch-v0")`` (one aircraft, with gymnasium's wrappers), the
bare :class:`envs.pitch_env.ChakaPitchEnv`, and :class:`envs.vec_env.ChakaPitchVecEnv` at
1, 64, 1024 and 4096 envs (and 4096 with turbulence and sensor noise). Every run steps
through episode ends, so auto-resets and their info dicts are included. Each figure is the
median of ``--repeats`` timed runs (pass/fail uses it); the best run, every run's rate and
the load average before and after are recorded too, so a busy machine shows.

Writes ``<out>/env_throughput.json`` and prints its path::

    .venv/bin/python benchmarks/throughput/env_throughput.py [--out DIR] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3

import envs
from benchmarks.results_io import RESULTS_DIR
from benchmarks.table_registry import TableSpec
from envs.pitch_env import ChakaPitchEnv
from envs.vec_env import ChakaPitchVecEnv

TARGET_SINGLE_STEPS_PER_S = 20_000
TARGET_VEC4096_STEPS_PER_S = 1_000_000
NOISY = {"turbulence": True, "sensor_noise": True}


def _time_single(env: gym.Env, steps: int, repeats: int) -> list[float]:
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for action in actions:
            _, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    return rates


def _time_vec(num_envs: int, steps: int, repeats: int, **kwargs) -> list[float]:
    venv = ChakaPitchVecEnv(num_envs, seed=0, **kwargs)
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.25, 0.25, (64, num_envs, 1)).astype(np.float32)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for k in range(steps):
            venv.step(actions[k % 64])
        rates.append(num_envs * steps / (time.perf_counter() - start))
    return rates


def _entry(rates: list[float], steps: int, num_envs: int, target: float | None = None) -> dict:
    median = float(np.median(rates))
    out = {"env_steps_per_s": median, "best_env_steps_per_s": max(rates),
           "runs_env_steps_per_s": rates, "steps_per_run": steps, "num_envs": num_envs}
    if target is not None:
        out["target_env_steps_per_s"] = target
        out["pass"] = median >= target
    return out


def machine_info() -> dict:
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {"cpu_count": os.cpu_count(), "cpus_available": affinity,
            "processor": platform.processor() or platform.machine(),
            "platform": platform.platform(), "python": platform.python_version(),
            "numpy": np.__version__, "gymnasium": gym.__version__,
            "stable_baselines3": stable_baselines3.__version__}


def run(repeats: int = 5, single_steps: int = 20_000) -> dict:
    """All measurements as a JSON-able dict."""
    load_before = os.getloadavg()
    results = {
        "ChakaPitch-v0 (gymnasium.make)": _entry(
            _time_single(gym.make("ChakaPitch-v0"), single_steps, repeats), single_steps, 1,
            TARGET_SINGLE_STEPS_PER_S),
        "ChakaPitchEnv (bare)": _entry(
            _time_single(ChakaPitchEnv(), single_steps, repeats), single_steps, 1,
            TARGET_SINGLE_STEPS_PER_S),
        "ChakaPitch-v0 turbulence+noise (gymnasium.make)": _entry(
            _time_single(gym.make("ChakaPitch-v0", **NOISY), single_steps // 4, repeats),
            single_steps // 4, 1),
    }
    # (num_envs, steps per run): every run crosses at least one episode end (500 steps)
    for num_envs, steps in ((1, single_steps), (64, 2000), (1024, 600), (4096, 600)):
        target = TARGET_VEC4096_STEPS_PER_S if num_envs == 4096 else None
        results[f"ChakaPitchVecEnv({num_envs})"] = _entry(
            _time_vec(num_envs, steps, repeats), steps, num_envs, target)
    results["ChakaPitchVecEnv(4096) turbulence+noise"] = _entry(
        _time_vec(4096, 600, repeats, **NOISY), 600, 4096)  # no target: the gust and the
    # per-env normals (16k a step, one generator per env) cost extra
    return {
        "benchmark": "env_throughput",
        "description": "env-steps/s with uniformly random actions; figure = median of runs",
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": machine_info(),
        "load_average_1_5_15_min": {"before": load_before, "after": os.getloadavg()},
        "repeats": repeats,
        "results": results,
        "all_targets_pass": all(r.get("pass", True) for r in results.values()),
        "envs_module": envs.__file__,
    }


def env_throughput_markdown(data: Mapping[str, Any]) -> str:
    """The environment page's table, rendered from ``env_throughput.json``."""
    lines = ["| configuration | env-steps/s (median of runs) | target |", "|---|---:|---|"]
    for name, entry in data["results"].items():
        target = entry.get("target_env_steps_per_s")
        verdict = "" if target is None else (
            f"≥ {target:,} ({'pass' if entry['pass'] else '**fail**'})")
        lines.append(f"| {name} | {entry['env_steps_per_s']:,.0f} | {verdict} |")
    before, after = (data["load_average_1_5_15_min"][k][0] for k in ("before", "after"))
    lines += ["", f"Measured {data['date']} on {data['machine']['cpu_count']} CPUs, "
              f"{data['repeats']} runs each, 1-min load average {before:.1f} before and "
              f"{after:.1f} after (`python benchmarks/throughput/env_throughput.py`)."]
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("env-throughput", "env_throughput.json", env_throughput_markdown)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=RESULTS_DIR)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--single-steps", type=int, default=20_000)
    args = parser.parse_args()
    report = run(args.repeats, args.single_steps)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "env_throughput.json"
    path.write_text(json.dumps(report, indent=2) + "\n")
    for name, r in report["results"].items():
        verdict = "" if "pass" not in r else ("  PASS" if r["pass"] else "  FAIL")
        print(f"{name:50s} {r['env_steps_per_s']:>12,.0f} env-steps/s{verdict}")
    print(path)


if __name__ == "__main__":
    main()
