"""SAC's training speed: Stable-Baselines3's against SBX's, interleaved in one process.

Both backends build their model through the training code (:func:`benchmarks.sac.
sac_backends.make_model` on :func:`benchmarks.sac.sac_baseline.make_training_env`) from one
:class:`~benchmarks.sac.sac_baseline.SACConfig` on the same formulation (default: the
default formulation): one env, one gradient step per env step, the same networks and
hyper-parameters; only ``learning_starts`` is shortened (``--learning-starts``), which does
not change the cost of a step. After a warm-up (the random-action learning starts, then
training steps that compile SBX's JIT functions), rounds alternate the backends (the order
switched each round), each learning ``--steps`` env steps (``reset_num_timesteps=False``,
no learning-curve evaluations), each with ``--torch-threads`` CPU threads (torch's for SB3,
XLA's for SBX). Recorded per chunk: env steps per second, and the process CPU time per
env step and per wall second (how many cores it kept busy; under load, the CPU time per
step is the steadier number)::

    python benchmarks/sac/sac_speed.py [--steps 3000] [--rounds 3] [--warmup 2000]
        [--device auto] [--out benchmarks/results/sac_speed.json]

The headline is the ratio of the medians (SBX over SB3); the per-round ratios show its
spread under the machine's load, which is recorded before and after.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from benchmarks.results_io import RESULTS_DIR, machine_load, write_json
from benchmarks.sac.sac_backends import (
    device_record,
    make_model,
    parameter_counts,
    sbx_available,
    use_device,
)
from benchmarks.sac.sac_baseline import SACConfig, make_training_env
from benchmarks.table_registry import TableSpec
from experiments.formulations import DEFAULT_FORMULATION

__all__ = ["DEFAULT_OUT", "TARGET_RATIO", "measure", "speed_markdown", "speed_summary"]

DEFAULT_OUT = RESULTS_DIR / "sac_speed.json"
#: what the SBX path must reach, in SB3's steps/s, on the default formulation
TARGET_RATIO = 2.5
BACKEND_ORDER = ("sb3", "sbx")


def _chunk(model: Any, steps: int) -> dict[str, float]:
    """Learn ``steps`` more env steps; wall and process CPU time."""
    wall0, cpu0, n0 = time.perf_counter(), time.process_time(), model.num_timesteps
    model.learn(total_timesteps=steps, reset_num_timesteps=False, progress_bar=False)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    done = model.num_timesteps - n0
    return {"env_steps": int(done), "wall_s": round(wall, 4), "cpu_s": round(cpu, 4),
            "env_steps_per_s": round(done / wall, 2),
            "cpu_ms_per_env_step": round(1e3 * cpu / done, 4),
            "cpu_per_wall": round(cpu / wall, 3)}


def measure(configs: dict[str, SACConfig], steps: int, rounds: int,
            warmup: int) -> dict[str, Any]:
    """Warm each backend up, then alternate chunks of ``steps`` env steps, ``rounds`` times.

    :param configs: one configuration per backend (they should differ in ``backend`` only).
    :param steps: env steps per chunk.
    :param rounds: chunks per backend.
    :param warmup: env steps per backend before the first chunk (learning starts included).
    :return: ``{"warmup": {backend: chunk}, "chunks": [...], "devices": {backend: record}}``.
    """
    import torch

    models, devices, warm = {}, {}, {}
    for backend, cfg in configs.items():
        torch.set_num_threads(int(cfg.torch_threads))
        device = use_device(cfg.device, cfg.backend, cfg.torch_threads)
        env = make_training_env(cfg, cfg.scaling(), cfg.seed, cfg.n_envs)
        models[backend] = make_model(cfg, env, device)
        warm[backend] = _chunk(models[backend], warmup)
        devices[backend] = {**device_record(models[backend], cfg.backend),
                            "parameters": parameter_counts(models[backend], cfg.backend)}
    chunks = []
    order = list(configs)
    for r in range(rounds):
        for backend in (order if r % 2 == 0 else order[::-1]):
            chunks.append({"round": r, "backend": backend, **_chunk(models[backend], steps)})
    return {"warmup": warm, "chunks": chunks, "devices": devices}


def speed_summary(measured: dict[str, Any]) -> dict[str, Any]:
    """Median steps/s and CPU time per step per backend; the SBX/SB3 speed ratio of the
    medians and per round, in wall time and in CPU time."""
    per: dict[str, Any] = {}
    for c in measured["chunks"]:
        per.setdefault(c["backend"], []).append(c)
    summary = {b: {"env_steps_per_s": [c["env_steps_per_s"] for c in cs],
                   "median_env_steps_per_s": statistics.median(c["env_steps_per_s"]
                                                               for c in cs),
                   "median_cpu_ms_per_env_step": statistics.median(c["cpu_ms_per_env_step"]
                                                                   for c in cs),
                   "median_cpu_per_wall": statistics.median(c["cpu_per_wall"] for c in cs)}
               for b, cs in per.items()}
    out: dict[str, Any] = {"per_backend": summary}
    if {"sb3", "sbx"} <= set(summary):
        ratios = [x / y for x, y in zip(summary["sbx"]["env_steps_per_s"],
                                        summary["sb3"]["env_steps_per_s"], strict=True)]
        ratio = (summary["sbx"]["median_env_steps_per_s"]
                 / summary["sb3"]["median_env_steps_per_s"])
        cpu_ratio = (summary["sb3"]["median_cpu_ms_per_env_step"]
                     / summary["sbx"]["median_cpu_ms_per_env_step"])
        out |= {"ratio_sbx_over_sb3": round(ratio, 3),
                "ratio_per_round": [round(x, 3) for x in ratios],
                "cpu_time_ratio_sb3_over_sbx": round(cpu_ratio, 3),
                "target_ratio": TARGET_RATIO, "meets_target": bool(ratio >= TARGET_RATIO)}
    return out


def speed_markdown(data: dict[str, Any]) -> str:
    """The docs' table of ``sac_speed.json``: steps/s per backend, the ratio, the setting."""
    lines = ["| backend | device | env steps/s, each round | median | CPU ms per env step "
             "(median) | CPU time / wall time |", "|---|---|---|---:|---:|---:|"]
    for backend, s in data["per_backend"].items():
        dev = data["devices"][backend]
        where = dev["device"] + (f" ({dev['gpu']})" if dev.get("gpu") else "")
        lines.append(f"| {backend} | {where} | "
                     + " / ".join(f"{v:.0f}" for v in s["env_steps_per_s"])
                     + f" | {s['median_env_steps_per_s']:.0f} "
                     f"| {s['median_cpu_ms_per_env_step']:.2f} | {s['median_cpu_per_wall']:.2f} |")
    lines.append("")
    if "ratio_sbx_over_sb3" in data:
        verdict = "meets" if data["meets_target"] else "**misses**"
        lines.append(f"SBX / SB3 in env steps/s: **{data['ratio_sbx_over_sb3']:.2f}×** (per "
                     "round " + ", ".join(f"{r:.2f}" for r in data["ratio_per_round"])
                     + f"; {verdict} the target of {data['target_ratio']}×); in CPU time per "
                     f"env step: {data['cpu_time_ratio_sb3_over_sbx']:.2f}×.")
    c, dev = data["config"], next(iter(data["devices"].values()))
    before, after = data["load_before"]["loadavg"][0], data["load_after"]["loadavg"][0]
    params = next(iter(data["devices"].values()))["parameters"]
    lines += ["", f"Formulation `{data['formulation']}`, {c['n_envs']} env, train_freq "
              f"{c['train_freq']}, gradient_steps {c['gradient_steps']}, net "
              f"{list(c['net_arch'])} (actor {params['actor']:,} and critics "
              f"{params['critics']:,} weights on both), batch {c['batch_size']}; "
              f"{data['rounds']} rounds of {data['steps_per_chunk']:,} env steps per backend "
              f"after {data['warmup_steps']:,} warm-up steps, interleaved in one process; "
              f"torch threads {c['torch_threads']}, XLA flags "
              f"`{data['devices'].get('sbx', {}).get('xla_flags')}`; {dev['cpu_count']} "
              f"CPUs, 1-min load "
              f"{before:.1f} before and {after:.1f} after. Command: `{data['command']}`."]
    return "\n".join(lines)


#: the generated tables this study renders (``benchmarks/tables.py`` finds them)
TABLES = [TableSpec("sac-speed", "sac_speed.json", speed_markdown)]


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, dict[str, SACConfig]]:
    """The command line and one configuration per backend; bad values stop here (exit 2)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--formulation", default=DEFAULT_FORMULATION)
    p.add_argument("--backends", nargs="+", choices=BACKEND_ORDER, default=list(BACKEND_ORDER))
    p.add_argument("--steps", type=int, default=3000, help="env steps per chunk")
    p.add_argument("--rounds", type=int, default=3, help="chunks per backend")
    p.add_argument("--warmup", type=int, default=2000,
                   help="env steps per backend before the first chunk")
    p.add_argument("--learning-starts", type=int, default=1000)
    p.add_argument("--net-arch", type=int, nargs="+", default=[64, 64])
    p.add_argument("--device", default="auto", help="auto, cpu, cuda[:N] (for each backend)")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = p.parse_args(argv)
    for name in ("steps", "rounds"):
        if getattr(a, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(a, name)}")
    if a.warmup <= a.learning_starts:
        p.error(f"--warmup ({a.warmup}) must exceed --learning-starts ({a.learning_starts}), "
                "so that the chunks time gradient steps, compiled")
    if len(set(a.backends)) != len(a.backends):
        p.error(f"--backends must be distinct, got {a.backends}")
    if "sbx" in a.backends and not sbx_available():
        p.error('--backends sbx: the sbx package is not installed (pip install -e ".[sbx]")')
    try:
        configs = {b: SACConfig(formulation=a.formulation, backend=b, device=a.device,
                                seed=a.seed, learning_starts=a.learning_starts,
                                net_arch=tuple(a.net_arch), torch_threads=a.torch_threads)
                   for b in a.backends}
        for cfg in configs.values():
            use_device(cfg.device, cfg.backend, cfg.torch_threads)  # before JAX's first step
    except ValueError as exc:
        p.error(str(exc))
    return a, configs


def main(argv: list[str] | None = None) -> dict[str, Any]:
    a, configs = parse_args(argv)
    command = " ".join(["python", "benchmarks/sac/sac_speed.py",
                        *(sys.argv[1:] if argv is None else argv)])
    load_before = machine_load()
    measured = measure(configs, a.steps, a.rounds, a.warmup)
    summary = speed_summary(measured)
    first = next(iter(configs.values()))
    result = {
        "formulation": a.formulation,
        "what": "env steps per second of learn(), one env, one gradient step per env step, "
                "no learning-curve evaluations; backends interleaved in one process",
        "config": {k: v for k, v in first.to_dict().items() if k != "backend"},
        "steps_per_chunk": a.steps, "rounds": a.rounds, "warmup_steps": a.warmup,
        **summary,
        "devices": measured["devices"],
        "warmup": measured["warmup"],
        "chunks": measured["chunks"],
        "load_before": load_before,
        "load_after": machine_load(),
        "command": command,
    }
    write_json(a.out, result)
    for b, s in summary["per_backend"].items():
        print(f"{b}: median {s['median_env_steps_per_s']:.0f} env steps/s "
              f"({measured['devices'][b]['device']})")
    if "ratio_sbx_over_sb3" in summary:
        print(f"SBX / SB3: {summary['ratio_sbx_over_sb3']:.2f}x (per round "
              f"{summary['ratio_per_round']})")
    return result


if __name__ == "__main__":
    main()
