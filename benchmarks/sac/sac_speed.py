"""SAC's training speed: Stable-Baselines3's against SBX's, interleaved in one process.

Both backends build their model through the training code (:func:`benchmarks.sac.
sac_backends.make_model` on :func:`benchmarks.sac.sac_baseline.make_training_env`) from one
:class:`~benchmarks.sac.sac_baseline.SACConfig` on the same formulation (default: the
default formulation): one env, the same networks and hyper-parameters; only
``learning_starts`` is shortened (``--learning-starts``), which does not change the cost of
a step. Each setting of ``--train-freq`` / ``--gradient-steps`` (paired lists; default
16/16, the long runs' setting, and 1/1, rl-zoo3's: one gradient step per env step either
way) gets a model per backend. After a warm-up (the random-action learning starts, then
training steps that compile SBX's JIT functions), rounds alternate all the models (the
order reversed each round), each learning ``--steps`` env steps
(``reset_num_timesteps=False``, no learning-curve evaluations), each with
``--torch-threads`` CPU threads (torch's for SB3, XLA's for SBX). Recorded per chunk: env
steps and gradient steps per second, and the process CPU time per env step and per wall
second (how many cores it kept busy; under load, the CPU time per step is the steadier
number)::

    python benchmarks/sac/sac_speed.py [--train-freq 16 1] [--gradient-steps 16 1]
        [--steps 1600] [--rounds 3] [--warmup 1600] [--device auto]
        [--out benchmarks/results/sac_speed.json]

The headline of each setting is the ratio of the medians (SBX over SB3); the per-round
ratios show its spread under the machine's load, which is recorded before and after.
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import sys
import time
from collections.abc import Mapping, Sequence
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
from experiments.formulations import DEFAULT_FORMULATION

__all__ = ["DEFAULT_OUT", "DEFAULT_SETTINGS", "TARGET_RATIO", "measure", "setting_label",
           "speed_markdown", "speed_summary"]

DEFAULT_OUT = RESULTS_DIR / "sac_speed.json"
#: what the SBX path must reach, in SB3's steps/s, on the default formulation
TARGET_RATIO = 2.5
BACKEND_ORDER = ("sb3", "sbx")
#: (train_freq, gradient_steps) measured by default: the long runs' setting (16 gradient
#: steps after every 16 env steps, one jitted call in SBX) and rl-zoo3's (1 after 1)
DEFAULT_SETTINGS = ((16, 16), (1, 1))


def setting_label(train_freq: int, gradient_steps: int) -> str:
    """``"16/16"``: train_freq / gradient_steps."""
    return f"{int(train_freq)}/{int(gradient_steps)}"


def _chunk(model: Any, steps: int) -> dict[str, float]:
    """Learn ``steps`` more env steps; wall and process CPU time, gradient steps done."""
    wall0, cpu0, n0 = time.perf_counter(), time.process_time(), model.num_timesteps
    updates0 = int(model._n_updates)
    model.learn(total_timesteps=steps, reset_num_timesteps=False, progress_bar=False)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    done, updates = model.num_timesteps - n0, int(model._n_updates) - updates0
    return {"env_steps": int(done), "gradient_steps": updates, "wall_s": round(wall, 4),
            "cpu_s": round(cpu, 4), "env_steps_per_s": round(done / wall, 2),
            "gradient_steps_per_s": round(updates / wall, 2),
            "cpu_ms_per_env_step": round(1e3 * cpu / done, 4),
            "cpu_per_wall": round(cpu / wall, 3)}


def _key(cfg: SACConfig) -> str:
    return f"{cfg.backend} {setting_label(cfg.train_freq, cfg.gradient_steps)}"


def measure(configs: Sequence[SACConfig], steps: int, rounds: int,
            warmup: int) -> dict[str, Any]:
    """Warm each model up, then alternate chunks of ``steps`` env steps, ``rounds`` times.

    :param configs: one configuration per model (they should differ in ``backend``,
        ``train_freq`` and ``gradient_steps`` only).
    :param steps: env steps per chunk.
    :param rounds: chunks per model.
    :param warmup: env steps per model before the first chunk (learning starts included).
    :return: ``{"warmup": {key: chunk}, "chunks": [...], "devices": {backend: record}}``,
        ``key`` as ``"sbx 16/16"``; each chunk names its backend and setting.
    """
    import torch

    models, devices, warm = {}, {}, {}
    for cfg in configs:
        key = _key(cfg)
        torch.set_num_threads(int(cfg.torch_threads))
        device = use_device(cfg.device, cfg.backend, cfg.torch_threads)
        env = make_training_env(cfg, cfg.scaling(), cfg.seed, cfg.n_envs)
        models[key] = (cfg, make_model(cfg, env, device))
        warm[key] = _chunk(models[key][1], warmup)
        devices.setdefault(cfg.backend, {
            **device_record(models[key][1], cfg.backend),
            "parameters": parameter_counts(models[key][1], cfg.backend)})
    chunks = []
    order = list(models)
    for r in range(rounds):
        for key in (order if r % 2 == 0 else order[::-1]):
            cfg, model = models[key]
            chunks.append({"round": r, "backend": cfg.backend, "train_freq": cfg.train_freq,
                           "gradient_steps_per_train": cfg.gradient_steps,
                           **_chunk(model, steps)})
    return {"warmup": warm, "chunks": chunks, "devices": devices}


def _backend_summary(chunks: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    def median(name: str) -> float:
        return statistics.median(c[name] for c in chunks)

    return {"env_steps_per_s": [c["env_steps_per_s"] for c in chunks],
            "median_env_steps_per_s": median("env_steps_per_s"),
            "median_cpu_ms_per_env_step": median("cpu_ms_per_env_step"),
            "median_cpu_per_wall": median("cpu_per_wall"),
            "gradient_steps_per_env_step": round(sum(c.get("gradient_steps", 0) for c in chunks)
                                                 / sum(c["env_steps"] for c in chunks), 4)}


def speed_summary(measured: Mapping[str, Any]) -> dict[str, Any]:
    """Per setting: median steps/s and CPU time per step per backend, and the SBX/SB3
    ratio of the medians and per round, in wall time and in CPU time.

    :return: ``{"settings": [{"train_freq", "gradient_steps", "per_backend", ...}]}``.
    """
    grouped: dict[tuple[int, int], dict[str, list]] = {}
    for c in measured["chunks"]:
        setting = (int(c.get("train_freq", 1)), int(c.get("gradient_steps_per_train", 1)))
        grouped.setdefault(setting, {}).setdefault(c["backend"], []).append(c)
    settings = []
    for (train_freq, gradient_steps), per in grouped.items():
        summary = {b: _backend_summary(cs) for b, cs in per.items()}
        entry: dict[str, Any] = {"train_freq": train_freq, "gradient_steps": gradient_steps,
                                 "per_backend": summary}
        if {"sb3", "sbx"} <= set(summary):
            sbx, sb3 = summary["sbx"], summary["sb3"]
            ratio = sbx["median_env_steps_per_s"] / sb3["median_env_steps_per_s"]
            entry |= {
                "ratio_sbx_over_sb3": round(ratio, 3),
                "ratio_per_round": [round(x / y, 3) for x, y in zip(
                    sbx["env_steps_per_s"], sb3["env_steps_per_s"], strict=True)],
                "cpu_time_ratio_sb3_over_sbx": round(sb3["median_cpu_ms_per_env_step"]
                                                     / sbx["median_cpu_ms_per_env_step"], 3),
                "target_ratio": TARGET_RATIO, "meets_target": bool(ratio >= TARGET_RATIO)}
        settings.append(entry)
    return {"settings": settings}


def speed_markdown(data: Mapping[str, Any]) -> str:
    """The docs' table of ``sac_speed.json``: steps/s per setting and backend, the ratios,
    the conditions."""
    lines = ["| train_freq / gradient_steps | backend | device | env steps/s, each round "
             "| median | CPU ms per env step (median) | CPU time / wall time |",
             "|---|---|---|---|---:|---:|---:|"]
    for entry in data["settings"]:
        label = setting_label(entry["train_freq"], entry["gradient_steps"])
        for backend, s in entry["per_backend"].items():
            dev = data["devices"][backend]
            where = dev["device"] + (f" ({dev['gpu']})" if dev.get("gpu") else "")
            lines.append(f"| {label} | {backend} | {where} | "
                         + " / ".join(f"{v:.0f}" for v in s["env_steps_per_s"])
                         + f" | {s['median_env_steps_per_s']:.0f} "
                         f"| {s['median_cpu_ms_per_env_step']:.2f} "
                         f"| {s['median_cpu_per_wall']:.2f} |")
    lines.append("")
    for entry in data["settings"]:
        if "ratio_sbx_over_sb3" not in entry:
            continue
        verdict = "meets" if entry["meets_target"] else "**misses**"
        lines.append(
            f"- {setting_label(entry['train_freq'], entry['gradient_steps'])}: SBX / SB3 in "
            f"env steps/s **{entry['ratio_sbx_over_sb3']:.2f}×** (per round "
            + ", ".join(f"{r:.2f}" for r in entry["ratio_per_round"])
            + f"; {verdict} the target of {entry['target_ratio']}×); in CPU time per env "
            f"step {entry['cpu_time_ratio_sb3_over_sbx']:.2f}×.")
    c = data["config"]
    before, after = data["load_before"]["loadavg"][0], data["load_after"]["loadavg"][0]
    dev = next(iter(data["devices"].values()))
    params = dev["parameters"]
    lines += ["", f"Formulation `{data['formulation']}`, {c['n_envs']} env, one gradient step "
              f"per env step in every setting, net {list(c['net_arch'])} (actor "
              f"{params['actor']:,} and critics {params['critics']:,} weights on both), batch "
              f"{c['batch_size']}; {data['rounds']} rounds of {data['steps_per_chunk']:,} env "
              f"steps per model after {data['warmup_steps']:,} warm-up steps, all models "
              f"interleaved in one process; torch threads {c['torch_threads']}, XLA flags "
              f"`{data['devices'].get('sbx', {}).get('xla_flags')}`; {dev['cpu_count']} "
              f"CPUs, 1-min load {before:.1f} before and {after:.1f} after"
              + (f" ({data['load_note']})" if data.get("load_note") else "")
              + f". Command: `{data['command']}`."]
    return "\n".join(lines)


def parse_args(argv: list[str] | None = None) -> tuple[argparse.Namespace, list[SACConfig]]:
    """The command line and one configuration per (setting, backend); bad values stop here
    (exit 2)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--formulation", default=DEFAULT_FORMULATION)
    p.add_argument("--backends", nargs="+", choices=BACKEND_ORDER, default=list(BACKEND_ORDER))
    p.add_argument("--train-freq", type=int, nargs="+",
                   default=[tf for tf, _ in DEFAULT_SETTINGS],
                   help="env steps between training phases, one per setting")
    p.add_argument("--gradient-steps", type=int, nargs="+",
                   default=[gs for _, gs in DEFAULT_SETTINGS],
                   help="gradient steps per training phase, paired with --train-freq")
    p.add_argument("--steps", type=int, default=1600, help="env steps per chunk")
    p.add_argument("--rounds", type=int, default=3, help="chunks per model")
    p.add_argument("--warmup", type=int, default=1600,
                   help="env steps per model before the first chunk")
    p.add_argument("--learning-starts", type=int, default=1000)
    p.add_argument("--net-arch", type=int, nargs="+", default=[64, 64])
    p.add_argument("--device", default="auto", help="auto, cpu, cuda[:N] (for each backend)")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--load-note", default=None,
                   help="what else ran on the machine, recorded with the load")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT)
    a = p.parse_args(argv)
    for name in ("steps", "rounds"):
        if getattr(a, name) < 1:
            p.error(f"--{name} must be >= 1, got {getattr(a, name)}")
    if len(a.train_freq) != len(a.gradient_steps):
        p.error(f"--train-freq {a.train_freq} and --gradient-steps {a.gradient_steps} must "
                "pair up: one value of each per setting")
    settings = list(zip(a.train_freq, a.gradient_steps, strict=True))
    if len(set(settings)) != len(settings):
        p.error(f"the settings must be distinct, got {settings}")
    for tf, gs in settings:
        if tf < 1 or gs < 1:
            p.error(f"--train-freq and --gradient-steps must be >= 1, got {tf}/{gs}")
        for name in ("steps", "warmup"):
            if getattr(a, name) % tf:
                p.error(f"--{name} ({getattr(a, name)}) must be a multiple of every "
                        f"--train-freq ({tf}), so that every chunk ends on a training phase")
    if a.warmup < a.learning_starts + max(a.train_freq):
        p.error(f"--warmup ({a.warmup}) must exceed --learning-starts ({a.learning_starts}) "
                f"by at least the largest --train-freq ({max(a.train_freq)}), so that the "
                "chunks time gradient steps, compiled")
    if len(set(a.backends)) != len(a.backends):
        p.error(f"--backends must be distinct, got {a.backends}")
    if "sbx" in a.backends and not sbx_available():
        p.error('--backends sbx: the sbx package is not installed (pip install -e ".[sbx]")')
    try:
        configs = [SACConfig(formulation=a.formulation, backend=b, device=a.device,
                             seed=a.seed, learning_starts=a.learning_starts,
                             net_arch=tuple(a.net_arch), torch_threads=a.torch_threads,
                             train_freq=tf, gradient_steps=gs)
                   for tf, gs in settings for b in a.backends]
        for cfg in configs:
            use_device(cfg.device, cfg.backend, cfg.torch_threads)  # before JAX's first step
    except ValueError as exc:
        p.error(str(exc))
    return a, configs


def main(argv: list[str] | None = None) -> dict[str, Any]:
    a, configs = parse_args(argv)
    command = shlex.join(["python", "benchmarks/sac/sac_speed.py",
                          *(sys.argv[1:] if argv is None else argv)])
    load_before = machine_load()
    measured = measure(configs, a.steps, a.rounds, a.warmup)
    summary = speed_summary(measured)
    shared = {k: v for k, v in configs[0].to_dict().items()
              if k not in ("backend", "train_freq", "gradient_steps")}
    result = {
        "formulation": a.formulation,
        "what": "env steps per second of learn(), one env, one gradient step per env step "
                "in every (train_freq, gradient_steps) setting, no learning-curve "
                "evaluations; every (setting, backend) model interleaved in one process",
        "config": shared,
        "train_freq": list(a.train_freq), "gradient_steps": list(a.gradient_steps),
        "steps_per_chunk": a.steps, "rounds": a.rounds, "warmup_steps": a.warmup,
        **summary,
        "devices": measured["devices"],
        "warmup": measured["warmup"],
        "chunks": measured["chunks"],
        "load_before": load_before,
        "load_after": machine_load(),
        "load_note": a.load_note,
        "command": command,
    }
    write_json(a.out, result)
    for entry in summary["settings"]:
        label = setting_label(entry["train_freq"], entry["gradient_steps"])
        for b, s in entry["per_backend"].items():
            print(f"{label} {b}: median {s['median_env_steps_per_s']:.0f} env steps/s "
                  f"({measured['devices'][b]['device']})")
        if "ratio_sbx_over_sb3" in entry:
            print(f"{label} SBX / SB3: {entry['ratio_sbx_over_sb3']:.2f}x (per round "
                  f"{entry['ratio_per_round']})")
    return result


if __name__ == "__main__":
    main()
