"""End-to-end ``learn()`` throughput against a compiled RK4-only ceiling, SB3 DQN and SAC.

In one run on one machine, interleaved (every measurement once per round, ``repeats``
rounds, the best round as ``timeit`` does; the median is kept too, with ``os.getloadavg()``
before and after each):

* ``TabularQ.learn`` on the default formulation (``DEFAULT_FORMULATION``, as ``make main``
  trains it) with 1 env (``gym.make("ChakaPitch-v0", ...)``, which SB3 wraps in Monitor +
  DummyVecEnv), 200 and 4096 batched envs, and on the paper's task and preset with 1 and
  4096 envs;
* the env step alone with random grid actions (the DummyVecEnv stack for 1 env,
  ``ChakaPitchVecEnv.step`` for more);
* the ceiling: an RK4-only compiled kernel of the same aircraft at the same N
  (:func:`envs.dynamics.rk4_batch`, one call per step: the rigid body alone, no servo, gust,
  reward, observation, algorithm or Python around it);
* SB3 ``DQN`` on the paper's 21 elevator levels (:class:`DiscreteElevator`) and SB3 ``SAC``
  on the continuous elevator, one env each, SB3 defaults, ``torch.set_num_threads(1)``.

Every ``learn`` is a fresh model's (construction untimed) with a callback attached
(:class:`StepCounter`) and logging on (a CSV logger, default ``log_interval``). Also
recorded: the first-call compile time of the compiled code with an empty numba cache and
with the cache it filled (fresh processes), grouped cProfiles of ``learn`` (where the
remaining time goes), and RSS sampled over a 10-million-step 4096-env run.

Writes ``benchmarks/results/throughput.json`` (+ ``throughput.png``) and re-renders the
performance page from it (:func:`throughput_markdown`, through ``benchmarks/tables.py``)::

    .venv/bin/python benchmarks/throughput/throughput.py [--max-load 1.5] [--repeats 3]
    .venv/bin/python benchmarks/throughput/throughput.py --markdown-only  # tables only
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numba
import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from stable_baselines3 import DQN, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

import envs  # registers ChakaPitch-v0
from benchmarks.results_io import RESULTS_DIR, code_path
from benchmarks.table_registry import refresh_pages
from benchmarks.throughput.throughput_profile import profile_call
from benchmarks.throughput.throughput_report import TABLES as REPORT_TABLES
from benchmarks.throughput.throughput_report import claims, plot_rates, throughput_markdown
from envs.dynamics import rk4_batch
from envs.task import PitchTrackingTask, make_task_config
from experiments.formulations import (
    DEFAULT_FORMULATION,
    get_formulation,
    resolve_tabularq_kwargs,
)
from experiments.presets import PAPER_ELEVATOR_LEVELS_RAD
from sb3_tabq import TabularQ

__all__ = ["Budgets", "DiscreteElevator", "StepCounter", "run_benchmark", "throughput_markdown"]

ENV_ID = "ChakaPitch-v0"
RESULTS_JSON = RESULTS_DIR / "throughput.json"
PAPER_STEPS = 10_000_000  # 20,000 episodes x 500 steps
#: the workloads: the default formulation (what ``make main`` trains) and the paper's task
FORMULATIONS = {"default": DEFAULT_FORMULATION, "paper": "paper_mdp"}


@dataclass(frozen=True)
class Budgets:
    """Env steps (or vectorised steps, or calls) per measurement.

    ``learn``: ``(workload, n_envs, env steps)``, ``n_envs = 1`` meaning ``gym.make`` under
    SB3's DummyVecEnv; ``env_only``: ``(workload, n_envs, vectorised steps)``; ``rk4``:
    ``(n_envs, calls)``; ``profile``: ``(workload, n_envs, env steps)``. The defaults take a
    few minutes on 2 cores; :data:`TINY` is for the smoke test.
    """

    learn: tuple[tuple[str, int, int], ...] = (
        ("default", 1, 20_000), ("default", 200, 408_000), ("default", 4096, 2_088_960),
        ("paper", 1, 20_000), ("paper", 4096, 4_096_000))
    env_only: tuple[tuple[str, int, int], ...] = (
        ("default", 1, 5_000), ("default", 200, 1_000), ("default", 4096, 100),
        ("paper", 4096, 100))
    rk4: tuple[tuple[int, int], ...] = ((1, 20_000), (200, 2_000), (4096, 200))
    dqn: int = 10_000
    sac: int = 600
    memory_envs: int = 4096
    memory_steps: int = PAPER_STEPS
    profile: tuple[tuple[str, int, int], ...] = (("default", 200, 204_000),
                                                 ("paper", 4096, 4096 * 300))
    compile_time: bool = True
    repeats: int = 3


TINY = Budgets(learn=(("default", 1, 300), ("default", 8, 8 * 60), ("paper", 4096, 4096 * 3)),
               env_only=(("default", 1, 50), ("default", 8, 20), ("paper", 4096, 3)),
               rk4=((1, 100), (8, 50), (4096, 5)), dqn=140, sac=104, memory_envs=16,
               memory_steps=16 * 30, profile=(("default", 8, 8 * 60),),
               compile_time=False, repeats=1)


class DiscreteElevator(gym.ActionWrapper):
    """``Discrete(K)`` actions for DQN: index ``i`` sends elevator level ``levels[i]`` (rad).

    :param env: a ``ChakaPitch`` env (Box elevator action)
    :param levels: the elevator levels (default: the paper's 21, -0.25 ... 0.25 rad)
    """

    def __init__(self, env: gym.Env, levels: np.ndarray = PAPER_ELEVATOR_LEVELS_RAD) -> None:
        super().__init__(env)
        self.levels = np.asarray(levels, dtype=np.float32).reshape(-1, 1)
        self.action_space = spaces.Discrete(len(self.levels))

    def action(self, action: int) -> np.ndarray:
        return self.levels[int(action)]


class StepCounter(BaseCallback):
    """A trivial callback (SB3 counts its calls in ``n_calls``), optionally sampling RSS.

    :param rss_every: sample ``(num_timesteps, RSS MiB)`` every this many calls (0: never)
    """

    def __init__(self, rss_every: int = 0) -> None:
        super().__init__()
        self.rss_every = rss_every
        self.rss_samples: list[tuple[int, float]] = []

    def _on_step(self) -> bool:
        if self.rss_every and self.n_calls % self.rss_every == 0:
            self.rss_samples.append((self.num_timesteps, rss_mib()))
        return True


def rss_mib() -> float:
    """Current resident set size in MiB (``/proc/self/statm``; peak RSS where unavailable)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        return peak_rss_mib()


def peak_rss_mib() -> float:
    """Peak RSS of this process so far (``resource.getrusage``; KiB on Linux)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib / 1024 if sys.platform != "darwin" else kib / 2**20


def wait_for_load(max_load: float | None, max_wait_s: float) -> float:
    """Sleep until the 1-minute load average is at most ``max_load`` (or time runs out).

    :return: seconds waited
    """
    t0 = time.monotonic()
    while max_load is not None and os.getloadavg()[0] > max_load:
        if time.monotonic() - t0 > max_wait_s:
            break
        time.sleep(5.0)
    return round(time.monotonic() - t0, 1)


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


# --- model makers: (model, env description) --------------------------------------------------


# --- model makers: (model, env description) --------------------------------------------------
def task_kwargs(workload: str) -> dict[str, Any]:
    """The env keywords of a workload (``"default"`` or ``"paper"``)."""
    return dict(get_formulation(FORMULATIONS[workload]).task_kwargs)


def make_tabq(workload: str, n_envs: int, seed: int = 0) -> tuple[TabularQ, str]:
    """TabularQ of a workload's formulation on ``gym.make`` (1 env) or ``ChakaPitchVecEnv``."""
    formulation = get_formulation(FORMULATIONS[workload])
    kwargs = resolve_tabularq_kwargs(formulation.tabularq_kwargs)
    if n_envs == 1:
        env = gym.make(ENV_ID, **formulation.task_kwargs)
        return TabularQ(env=env, seed=seed, **kwargs), \
            f"gym.make('{ENV_ID}') (SB3: Monitor + DummyVecEnv)"
    env = envs.ChakaPitchVecEnv(n_envs, seed=seed, **formulation.task_kwargs)
    return TabularQ(env=env, seed=seed, **kwargs), f"ChakaPitchVecEnv({n_envs})"


def make_dqn(seed: int = 0) -> tuple[DQN, str]:
    """SB3 DQN (defaults: MlpPolicy 64x64, train_freq 4, learning_starts 100) on 21 levels."""
    env = DiscreteElevator(gym.make(ENV_ID))
    return DQN("MlpPolicy", env, seed=seed, device="cpu"), \
        f"DiscreteElevator(gym.make('{ENV_ID}')) (21 levels)"


def make_sac(seed: int = 0) -> tuple[SAC, str]:
    """SB3 SAC (defaults: MlpPolicy 256x256, train_freq 1, learning_starts 100)."""
    return SAC("MlpPolicy", gym.make(ENV_ID), seed=seed, device="cpu"), f"gym.make('{ENV_ID}')"


# --- measurements ---------------------------------------------------------------------------
def timed_learn(model: Any, timesteps: int, callback: StepCounter) -> dict[str, Any]:
    """One ``learn(timesteps)`` with ``callback`` and a CSV logger; its wall time and load."""
    with tempfile.TemporaryDirectory() as log_dir:
        model.set_logger(configure(log_dir, ["csv"]))
        load0 = _load()
        t0 = time.perf_counter()
        model.learn(timesteps, callback=callback)
        seconds = time.perf_counter() - t0
        load1 = _load()
        model.logger.close()
        rows = (Path(log_dir) / "progress.csv").read_text().count("\n")
    steps = int(model.num_timesteps)
    return {"seconds": round(seconds, 6), "timesteps": steps,
            "steps_per_s": round(steps / seconds, 1), "loadavg_before": load0,
            "loadavg_after": load1, "callback_calls": callback.n_calls,
            "log_dumps": max(rows - 1, 0)}


def learn_once(make: Callable[[], tuple[Any, str]], timesteps: int) -> dict[str, Any]:
    """One fresh model's timed ``learn`` (its env description under ``"env"``)."""
    model, env_name = make()
    run = timed_learn(model, timesteps, StepCounter())
    model.env.close()
    return {**run, "env": env_name}


def env_once(workload: str, n_envs: int, steps: int, seed: int = 0) -> dict[str, Any]:
    """The env stepped alone with random grid actions of the workload's preset: for 1 env the
    stack TabularQ trains on (Monitor + DummyVecEnv), for more ``ChakaPitchVecEnv.step``."""
    model, env_name = make_tabq(workload, n_envs, seed)
    env = model.env
    levels = model.policy.index_to_action(np.arange(model.policy.n_actions))
    rng = np.random.default_rng(seed)
    actions = levels[rng.integers(len(levels), size=(steps, n_envs))]
    env.reset()
    load0 = _load()
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    seconds = time.perf_counter() - t0
    env.close()
    return {"seconds": round(seconds, 9), "timesteps": steps * n_envs,
            "steps_per_s": round(steps * n_envs / seconds, 1), "loadavg_before": load0,
            "loadavg_after": _load(), "env": env_name}


def rk4_once(n_envs: int, calls: int, workload: str = "default") -> dict[str, Any]:
    """The ceiling: ``calls`` calls of the compiled RK4-only kernel on ``n_envs`` aircraft of
    the workload (trimmed, elevator and thrust at trim, no gust; states swapped per call)."""
    task = PitchTrackingTask(1, make_task_config(**task_kwargs(workload)))
    state = np.tile(task.trim_point.state, (n_envs, 1))
    out = np.empty_like(state)
    delta_e = np.full(n_envs, task.trim_point.delta_e_rad)
    thrust = np.full(n_envs, task.trim_point.thrust_n)
    gust = np.zeros(n_envs)
    constants, dt_s = task.model.constants, task.dt_s
    rk4_batch(state, delta_e, thrust, gust, constants, dt_s, out)  # compiled before timing
    load0 = _load()
    t0 = time.perf_counter()
    for _ in range(calls):
        rk4_batch(state, delta_e, thrust, gust, constants, dt_s, out)
        state, out = out, state
    seconds = time.perf_counter() - t0
    return {"seconds": round(seconds, 9), "timesteps": calls * n_envs,
            "steps_per_s": round(calls * n_envs / seconds, 1), "loadavg_before": load0,
            "loadavg_after": _load(),
            "env": f"rk4_batch over {n_envs} aircraft ({FORMULATIONS[workload]} trim)"}


Measurement = tuple[Callable[[], dict[str, Any]], dict[str, Any]]


def measurements(budgets: Budgets) -> dict[str, Measurement]:
    """Every timed measurement: key -> (one round of it, its description)."""
    out: dict[str, Measurement] = {}
    for workload, n, steps in budgets.learn:
        out[f"learn_{workload}_{n}"] = (
            lambda w=workload, n=n, k=steps: learn_once(lambda: make_tabq(w, n), k),
            {"kind": "learn", "algorithm": "TabularQ", "workload": workload,
             "formulation": FORMULATIONS[workload], "n_envs": n, "timesteps": steps})
    for workload, n, steps in budgets.env_only:
        out[f"env_{workload}_{n}"] = (
            lambda w=workload, n=n, k=steps: env_once(w, n, k),
            {"kind": "env", "algorithm": "env step", "workload": workload,
             "formulation": FORMULATIONS[workload], "n_envs": n, "timesteps": steps * n})
    for n, calls in budgets.rk4:
        out[f"rk4_{n}"] = (lambda n=n, c=calls: rk4_once(n, c),
                           {"kind": "rk4", "algorithm": "RK4-only kernel", "n_envs": n,
                            "timesteps": calls * n})
    out["dqn"] = (lambda: learn_once(make_dqn, budgets.dqn),
                  {"kind": "baseline", "algorithm": "SB3 DQN", "n_envs": 1,
                   "timesteps": budgets.dqn})
    out["sac"] = (lambda: learn_once(make_sac, budgets.sac),
                  {"kind": "baseline", "algorithm": "SB3 SAC", "n_envs": 1,
                   "timesteps": budgets.sac})
    return out


def run_rounds(budgets: Budgets, max_load: float | None, max_wait_s: float
               ) -> dict[str, dict[str, Any]]:
    """``repeats`` rounds of every measurement, interleaved; the best round of each."""
    todo = measurements(budgets)
    for workload in FORMULATIONS:  # load (or compile) the compiled code before any timing
        for n_envs in (1, 2):
            make_tabq(workload, n_envs)[0].learn(4 * n_envs)
    rounds: dict[str, list[dict[str, Any]]] = {key: [] for key in todo}
    for _ in range(budgets.repeats):
        for key, (run, _) in todo.items():
            waited = wait_for_load(max_load, max_wait_s)
            result = run()
            result["waited_for_load_s"] = waited
            rounds[key].append(result)
    out = {}
    for key, (_, fields) in todo.items():
        env_name = ""
        for r in rounds[key]:
            env_name = r.pop("env", env_name)
        rates = [r["steps_per_s"] for r in rounds[key]]
        out[key] = {**fields, "env": env_name, "steps_per_s": max(rates),
                    "median_steps_per_s": statistics.median(rates), "runs": rounds[key]}
        print(f"{key:22s} {max(rates):>14,.0f} env-steps/s  (median "
              f"{statistics.median(rates):,.0f})")
    return out


def ratios_of(runs: dict[str, dict[str, Any]]) -> dict[str, float]:
    """Every learn and env rate over the RK4-only ceiling at the same N, and learn over
    DQN and SAC."""
    out = {}
    for key, run in runs.items():
        if run["kind"] not in ("learn", "env"):
            continue
        ceiling = runs.get(f"rk4_{run['n_envs']}")
        if ceiling:
            out[f"{key}_over_rk4"] = round(run["steps_per_s"] / ceiling["steps_per_s"], 6)
        for base in ("dqn", "sac") if run["kind"] == "learn" else ():
            if base in runs:
                out[f"{key}_over_{base}"] = round(
                    run["steps_per_s"] / runs[base]["steps_per_s"], 1)
    return out


COMPILE_PROBE = """
import time
t0 = time.perf_counter()
import envs
from experiments.formulations import get_formulation, resolve_tabularq_kwargs
from sb3_tabq import TabularQ
t1 = time.perf_counter()
f = get_formulation({formulation!r})
model = TabularQ(env=envs.ChakaPitchVecEnv(8, seed=0, **f.task_kwargs), seed=0,
                 **resolve_tabularq_kwargs(f.tabularq_kwargs))
t2 = time.perf_counter()
model.learn(8 * 60)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def compile_time(formulation: str = DEFAULT_FORMULATION) -> dict[str, Any]:
    """Seconds to import, build and run a first short ``learn`` in a fresh process, with an
    empty numba cache (everything compiles) and again with the cache that run filled."""
    out: dict[str, Any] = {"formulation": formulation}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold_cache", "warm_cache"):
            done = subprocess.run(
                [sys.executable, "-c", COMPILE_PROBE.format(formulation=formulation)],
                env=env, capture_output=True, text=True, check=True)
            imports, build, first_learn = (float(x) for x in done.stdout.split()[-3:])
            out[label] = {"import_s": round(imports, 3), "construct_s": round(build, 3),
                          "first_learn_s": round(first_learn, 3),
                          "total_s": round(imports + build + first_learn, 3)}
            print(f"compile, {label}: {out[label]}")
    return out


def profile_learn(workload: str, n_envs: int, steps: int) -> dict[str, Any]:
    """Grouped cProfile of ``TabularQ.learn`` (callback + logger) on a workload."""
    model, env_name = make_tabq(workload, n_envs)
    model.learn(n_envs * 2)  # compiled and warm before profiling
    callback = StepCounter()
    with tempfile.TemporaryDirectory() as log_dir:
        model.set_logger(configure(log_dir, ["csv"]))
        prof = profile_call(lambda: model.learn(steps, callback=callback), steps)
        model.logger.close()
    return {"env": env_name, "workload": workload, "formulation": FORMULATIONS[workload],
            "n_envs": n_envs, **prof}


def memory_run(budgets: Budgets) -> dict[str, Any]:
    """A paper-length run (10M steps at 4096 envs) sampling RSS; RSS after 1M vs at the end."""
    model, env_name = make_tabq("paper", budgets.memory_envs)
    n_vec = budgets.memory_steps // budgets.memory_envs
    callback = StepCounter(rss_every=max(n_vec // 100, 1))
    rss_start = rss_mib()
    run = timed_learn(model, budgets.memory_steps, callback)
    callback.rss_samples.append((int(model.num_timesteps), rss_mib()))  # the end, exactly
    samples = [(0, round(rss_start, 2))] + [(t, round(r, 2)) for t, r in callback.rss_samples]
    mark = min(PAPER_STEPS // 10, budgets.memory_steps // 10)
    after_mark = next((r for t, r in samples if t >= mark), samples[-1][1])
    end = samples[-1][1]
    return {"env": env_name, "n_envs": budgets.memory_envs, **run,
            "episodes": int(model._episode_num), "rss_mib_start": round(rss_start, 2),
            "mark_timesteps": mark, "rss_mib_after_mark": after_mark, "rss_mib_end": end,
            "rss_growth_mib": round(end - after_mark, 2), "peak_rss_mib": round(peak_rss_mib(), 2),
            "rss_samples": samples}


def machine_info() -> dict[str, Any]:
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "numba": numba.__version__, "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "torch_num_threads": torch.get_num_threads(), "code_path": code_path()}


def run_benchmark(budgets: Budgets = Budgets(), out_json: Path = RESULTS_JSON,
                  out_md: Path | None = None, max_load: float | None = None,
                  max_wait_s: float = 600.0, plot: bool = True,
                  command: str = "python benchmarks/throughput/throughput.py") -> dict[str, Any]:
    """Run every measurement, write the JSON (and the markdown, the plot); return the result.

    :param budgets: env steps per measurement and repeats
    :param out_json: where the JSON goes (the plot goes beside it, ``.png``)
    :param out_md: where the markdown goes (None: not rendered)
    :param max_load: wait before each measurement until the 1-min load is at most this
    :param max_wait_s: longest wait for the load, per measurement
    :param plot: write the bar chart
    :param command: the command line recorded in the JSON
    """
    torch.set_num_threads(1)  # DQN/SAC on one thread: fair against single-threaded TabularQ
    compiled = compile_time() if budgets.compile_time else None
    runs = run_rounds(budgets, max_load, max_wait_s)
    wait_for_load(max_load, max_wait_s)
    memory = memory_run(budgets)
    print(f"memory: {memory['timesteps']:,} steps in {memory['seconds']:.1f} s, RSS "
          f"{memory['rss_mib_after_mark']:.1f} -> {memory['rss_mib_end']:.1f} MiB")
    result: dict[str, Any] = {
        "schema": 2,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "machine": machine_info(),
        "budgets": asdict(budgets),
        "method": ("rounds interleaved, each measurement once per round, best of "
                   f"{budgets.repeats} rounds (median kept); learn(): a fresh model per run, "
                   "timed end to end (construction untimed), StepCounter callback + CSV "
                   "logger, default log_interval; env and RK4-only kernel: random grid "
                   "actions / trim, compiled before timing; torch.set_num_threads(1)"),
        "runs": runs, "ratios": ratios_of(runs), "memory": memory,
        "compile": compiled,
        "profiles": [profile_learn(*p) for p in budgets.profile],
    }
    result["claims"] = claims(result)
    for c in result["claims"]:
        print(f"[{'PASS' if c['pass'] else 'FAIL'}] {c['claim']}: {c['value']} "
              f"(target {c['target']} {c['unit']})")
    out_json = Path(out_json)
    out_json.parent.mkdir(parents=True, exist_ok=True)
    out_json.write_text(json.dumps(result, indent=2) + "\n")
    print(out_json)
    if plot:
        plot_rates(result, out_json.with_suffix(".png"))
    if out_md is not None:
        Path(out_md).write_text(throughput_markdown(out_json))
        print(out_md)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=Budgets.repeats)
    parser.add_argument("--max-load", type=float, default=None,
                        help="before each measurement wait until the 1-min load is at most this")
    parser.add_argument("--max-wait-s", type=float, default=600.0)
    parser.add_argument("--out", type=Path, default=RESULTS_JSON)
    parser.add_argument("--markdown", type=Path, default=None,
                        help="also write the performance section to this file")
    parser.add_argument("--markdown-only", action="store_true",
                        help="only re-render the pages from the JSON")
    parser.add_argument("--tiny", action="store_true", help="seconds-long budgets (plumbing)")
    args = parser.parse_args()
    if args.markdown_only:
        refresh_pages(REPORT_TABLES)
        return
    base = TINY if args.tiny else Budgets()
    budgets = Budgets(**{**asdict(base), "repeats": args.repeats if not args.tiny else 1})
    command = " ".join(["python", "benchmarks/throughput/throughput.py", *sys.argv[1:]])
    run_benchmark(budgets, args.out, args.markdown, args.max_load, args.max_wait_s,
                  command=command)
    if args.out == RESULTS_JSON:
        refresh_pages(REPORT_TABLES)


if __name__ == "__main__":
    main()
