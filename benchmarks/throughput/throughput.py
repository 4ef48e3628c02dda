"""End-to-end ``learn()`` throughput: TabularQ (1 to 4096 envs) vs SB3 DQN and SAC, same env.

In one run on one machine, on ``ChakaPitch-v0`` (one aircraft; SB3 wraps it in ``Monitor`` +
``DummyVecEnv``) and its batched ``ChakaPitchVecEnv``, with the paper preset (Table 5 bins,
21 elevator levels):

* ``TabularQ.learn`` with 1 env and with 64, 1024 and 4096 batched envs (and 1 env as a
  ``ChakaPitchVecEnv(1)``, which skips ``DummyVecEnv``);
* SB3 ``DQN`` on the same 21 elevator levels (:class:`DiscreteElevator`) and SB3 ``SAC`` on the
  continuous elevator, one env each, SB3 defaults, ``torch.set_num_threads(1)``.

Every run is a fresh model's ``learn()`` (construction untimed) with a callback attached
(:class:`StepCounter`) and logging on (a CSV logger, default ``log_interval``). Each figure is
the best of ``repeats`` runs (as ``timeit`` does: the least disturbed; the median is kept
too), with ``os.getloadavg()`` before and after each. Also recorded: the env alone (to split
env and algorithm cost), TabularQ on a dummy numpy env (the algorithm's own ceiling), a
grouped cProfile of the 4096-env loop, and RSS sampled over a 10-million-step 4096-env run.

Writes ``benchmarks/results/throughput.json`` (+ ``throughput.png``) and re-renders the
README's performance section from it (:func:`throughput_markdown`, through
``benchmarks/tables.py``)::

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
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch
from gymnasium import spaces
from stable_baselines3 import DQN, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

import envs  # registers ChakaPitch-v0
from benchmarks.common import RESULTS_DIR
from benchmarks.tables import refresh_pages
from benchmarks.throughput.tabq_throughput import FastVecEnv
from benchmarks.throughput.throughput_profile import profile_call
from benchmarks.throughput.throughput_report import claims, plot_rates, throughput_markdown
from experiments.presets import PAPER_ELEVATOR_LEVELS_RAD, get_preset
from sb3_tabq import TabularQ

__all__ = ["Budgets", "DiscreteElevator", "StepCounter", "run_benchmark", "throughput_markdown"]

ENV_ID = "ChakaPitch-v0"
RESULTS_JSON = RESULTS_DIR / "throughput.json"
PAPER_STEPS = 10_000_000  # 20,000 episodes x 500 steps


@dataclass(frozen=True)
class Budgets:
    """Env steps per measurement (``batched``: ``(n_envs, steps)`` pairs).

    The defaults take a few minutes on 2 cores; :data:`TINY` is for the smoke test.
    """

    tabq_1env: int = 100_000
    batched: tuple[tuple[int, int], ...] = ((64, 1_280_000), (1024, 4_096_000), (4096, 8_192_000))
    dqn: int = 10_000
    sac: int = 600
    memory_envs: int = 4096
    memory_steps: int = PAPER_STEPS
    profile_envs: int = 4096
    profile_steps: int = 4096 * 300
    env_only_single_steps: int = 20_000
    env_only_vec_steps: int = 300
    repeats: int = 3


TINY = Budgets(tabq_1env=1500, batched=((64, 64 * 20), (4096, 4096 * 10)), dqn=300, sac=110,
               memory_envs=64, memory_steps=64 * 40, profile_envs=64, profile_steps=64 * 20,
               env_only_single_steps=200, env_only_vec_steps=5, repeats=1)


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
def make_tabq(n_envs: int | None, seed: int = 0) -> tuple[TabularQ, str]:
    """TabularQ (paper preset) on ``ChakaPitch-v0`` (``n_envs=None``) or ``ChakaPitchVecEnv``."""
    if n_envs is None:
        return TabularQ(env=gym.make(ENV_ID), seed=seed, **get_preset("paper_mdp")), \
            f"gym.make('{ENV_ID}') (SB3: Monitor + DummyVecEnv)"
    env = envs.ChakaPitchVecEnv(n_envs, seed=seed)
    return TabularQ(env=env, seed=seed, **get_preset("paper_mdp")), f"ChakaPitchVecEnv({n_envs})"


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


def measure(make: Callable[[], tuple[Any, str]], algorithm: str, n_envs: int, timesteps: int,
            repeats: int, max_load: float | None, max_wait_s: float) -> dict[str, Any]:
    """Best and median env-steps/s over ``repeats`` fresh models."""
    runs, env_name = [], ""
    for _ in range(repeats):
        waited = wait_for_load(max_load, max_wait_s)
        model, env_name = make()
        run = timed_learn(model, timesteps, StepCounter())
        run["waited_for_load_s"] = waited
        runs.append(run)
        model.env.close()
        del model
    rates = [r["steps_per_s"] for r in runs]
    result = {"algorithm": algorithm, "env": env_name, "n_envs": n_envs, "timesteps": timesteps,
              "steps_per_s": max(rates), "median_steps_per_s": statistics.median(rates),
              "runs": runs}
    print(f"{algorithm:9s} {n_envs:5d} envs  {max(rates):>14,.0f} env-steps/s  "
          f"(median {statistics.median(rates):,.0f}; load {runs[-1]['loadavg_after'][0]})")
    return result


def env_only(budgets: Budgets) -> dict[str, Any]:
    """The env stepped alone with random grid actions: microseconds per env step (best of
    ``repeats``), for the 1-env stacks and the largest batch."""
    rng = np.random.default_rng(0)
    levels = PAPER_ELEVATOR_LEVELS_RAD.astype(np.float32)
    n = budgets.env_only_single_steps
    model, _ = make_tabq(None)  # the same Monitor + DummyVecEnv stack TabularQ trains on
    big = budgets.batched[-1][0]
    stacks = {"gym_env": (model.env.envs[0], 1), "dummy_vec_env_1": (model.env, 1),
              "vec_env_1": (envs.ChakaPitchVecEnv(1, seed=0), 1),
              f"vec_env_{big}": (envs.ChakaPitchVecEnv(big, seed=0), big)}
    out: dict[str, Any] = {}
    for key, (env, n_envs) in stacks.items():
        is_vec = hasattr(env, "num_envs")
        steps = n if n_envs == 1 else budgets.env_only_vec_steps
        best = float("inf")
        for _ in range(budgets.repeats):
            env.reset() if is_vec else env.reset(seed=0)
            acts = levels[rng.integers(len(levels), size=(steps, n_envs))].reshape(steps, -1, 1)
            t0 = time.perf_counter()
            for a in acts:
                if is_vec:
                    env.step(a)
                elif any(env.step(a[0])[2:4]):
                    env.reset()
            best = min(best, (time.perf_counter() - t0) / (steps * n_envs))
        out[key] = {"us_per_env_step": round(best * 1e6, 4), "steps_per_s": round(1 / best, 1)}
    return out


def algorithm_ceiling(budgets: Budgets) -> dict[str, Any]:
    """TabularQ on a dummy numpy env (``benchmarks/tabq_throughput.FastVecEnv``): the
    algorithm's own cost per env step, with an env that costs almost nothing."""
    n_envs = budgets.profile_envs
    model = TabularQ(env=FastVecEnv(n_envs), seed=0, **get_preset("paper_mdp"))
    run = timed_learn(model, budgets.profile_steps, StepCounter())
    return {"env": f"FastVecEnv({n_envs}) (2-D numpy integrator)", "n_envs": n_envs, **run,
            "us_per_env_step": round(run["seconds"] / run["timesteps"] * 1e6, 4)}


def profile_batched(budgets: Budgets) -> dict[str, Any]:
    """Grouped cProfile of ``TabularQ.learn`` at ``profile_envs`` envs (callback + logger)."""
    model, env_name = make_tabq(budgets.profile_envs)
    callback = StepCounter()
    with tempfile.TemporaryDirectory() as log_dir:
        model.set_logger(configure(log_dir, ["csv"]))
        prof = profile_call(lambda: model.learn(budgets.profile_steps, callback=callback),
                            budgets.profile_steps)
        model.logger.close()
    return {"env": env_name, "n_envs": budgets.profile_envs, **prof}


def memory_run(budgets: Budgets) -> dict[str, Any]:
    """A paper-length run (10M steps at 4096 envs) sampling RSS; RSS after 1M vs at the end."""
    model, env_name = make_tabq(budgets.memory_envs)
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
            "numpy": np.__version__, "torch": torch.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "torch_num_threads": torch.get_num_threads()}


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
    torch.set_num_threads(1)  # DQN/SAC on one thread: fair against single-threaded numpy
    opts = {"repeats": budgets.repeats, "max_load": max_load, "max_wait_s": max_wait_s}
    runs = {"tabq_1env": measure(lambda: make_tabq(None), "TabularQ", 1, budgets.tabq_1env,
                                 **opts)}
    runs["tabq_vec1"] = measure(lambda: make_tabq(1), "TabularQ", 1, budgets.tabq_1env, **opts)
    for n_envs, steps in budgets.batched:
        runs[f"tabq_{n_envs}"] = measure(lambda n=n_envs: make_tabq(n), "TabularQ", n_envs,
                                         steps, **opts)
    wait_for_load(max_load, max_wait_s)
    memory = memory_run(budgets)
    print(f"memory: {memory['timesteps']:,} steps in {memory['seconds']:.1f} s, RSS "
          f"{memory['rss_mib_after_mark']:.1f} -> {memory['rss_mib_end']:.1f} MiB")
    runs["dqn"] = measure(make_dqn, "SB3 DQN", 1, budgets.dqn, **opts)
    runs["sac"] = measure(make_sac, "SB3 SAC", 1, budgets.sac, **opts)
    ratios = {}
    for key, run in runs.items():
        if key.startswith("tabq_"):
            for base in ("dqn", "sac"):
                ratios[f"{key}_over_{base}"] = round(run["steps_per_s"]
                                                     / runs[base]["steps_per_s"], 1)
    result: dict[str, Any] = {
        "schema": 1,
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "machine": machine_info(),
        "budgets": asdict(budgets),
        "method": ("fresh model per run, learn() timed end to end (construction untimed), "
                   "StepCounter callback + CSV logger, default log_interval; best of "
                   f"{budgets.repeats} runs (median kept); torch.set_num_threads(1); "
                   "TabularQ uses get_preset('paper_mdp')"),
        "runs": runs, "ratios": ratios, "memory": memory,
        "env_only": env_only(budgets), "algorithm_ceiling": algorithm_ceiling(budgets),
        "profile": profile_batched(budgets),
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
                        help="only re-render the README from the JSON")
    parser.add_argument("--tiny", action="store_true", help="seconds-long budgets (plumbing)")
    args = parser.parse_args()
    if args.markdown_only:
        refresh_pages()
        return
    base = TINY if args.tiny else Budgets()
    budgets = Budgets(**{**asdict(base), "repeats": args.repeats if not args.tiny else 1})
    command = " ".join(["python", "benchmarks/throughput/throughput.py", *sys.argv[1:]])
    run_benchmark(budgets, args.out, args.markdown, args.max_load, args.max_wait_s,
                  command=command)
    if args.out == RESULTS_JSON:
        refresh_pages()


if __name__ == "__main__":
    main()
