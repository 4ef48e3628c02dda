"""Where the time of a ``TabularQ.learn`` loop goes: cProfile, grouped by what the code does.

:func:`profile_call` runs a call under ``cProfile`` and sums self time per category
(:data:`CATEGORIES`: the compiled aircraft step, the env's Python around it, the compiled
discretisation, epsilon-greedy and TD update, the training loop's Python, SB3's callbacks
and logger). A compiled (numba) function is one call to cProfile, its whole time its own.
Self time of C functions and of numpy's and the standard library's Python helpers is charged
to the project or SB3 function that called them (cProfile records the time per caller), so
the numpy uniforms drawn in ``_explore`` count as epsilon-greedy.

cProfile slows Python-level code more than compiled loops, so the fractions lean towards the
Python parts; :mod:`benchmarks.throughput` reports them beside unprofiled timings.
"""

from __future__ import annotations

import cProfile
import pstats
from collections import defaultdict
from collections.abc import Callable
from typing import Any

#: (category, file suffix, function names or None for all) checked in order, first match wins
ENV_KERNEL = "aircraft step, compiled (servo, gust, RK4, reference, reward, observation)"
ENV_PYTHON = "env step, Python (action check, noise refills, resets, episode infos)"
LOOP = "training loop, Python (schedules, bootstrap cells, episode statistics)"
SB3 = "SB3 callbacks and logger"
CATEGORIES: tuple[tuple[str, str, tuple[str, ...] | None], ...] = (
    (ENV_KERNEL, "envs/step_kernel.py", ("task_step",)),
    (ENV_PYTHON, "envs/", None),
    (ENV_PYTHON, "/gymnasium/", None),
    ("discretisation, compiled (obs -> cell)", "sb3_tabq/discretize.py", None),
    ("epsilon-greedy, compiled (and the numpy uniforms)", "sb3_tabq/exploration.py", None),
    ("epsilon-greedy, compiled (and the numpy uniforms)", "sb3_tabq/tabular_q.py",
     ("_explore",)),
    ("TD errors and update, compiled", "sb3_tabq/td_update.py", None),
    (LOOP, "sb3_tabq/", None),
    (SB3, "stable_baselines3/", None),
    (SB3, "benchmarks/", None),
)
OTHER = "other"

Func = tuple[str, int, str]


def categorize(func: Func) -> str | None:
    """The category of a profiled function, or None for a helper charged to its caller."""
    filename, _, name = func
    path = filename.replace("\\", "/")
    stdlib = "/lib/python3" in path and "/site-packages/" not in path
    if filename == "~" or stdlib or "/site-packages/numpy/" in path:
        return None
    for category, suffix, names in CATEGORIES:
        if suffix in path and (names is None or name in names):
            return category
    return OTHER


def charge_to_owners(stats: dict[Func, Any]) -> dict[Func, float]:
    """Self time per owning function (C and library helpers charged to their callers).

    :param stats: ``pstats.Stats(...).stats``
    :return: seconds per function that has a category
    """
    owned: dict[Func, float] = defaultdict(float)
    pending: dict[Func, float] = defaultdict(float)
    for func, (_, _, tt, _, _) in stats.items():
        (pending if categorize(func) is None else owned)[func] += tt
    for _ in range(50):  # helpers calling helpers: push up until every second has an owner
        if not pending:
            break
        nxt: dict[Func, float] = defaultdict(float)
        for func, seconds in pending.items():
            callers = stats.get(func, (0, 0, 0, 0, {}))[4]
            total = sum(c[2] for c in callers.values())
            if not callers or total <= 0:
                owned[("~", 0, f"<unattributed {func[2]}>")] += seconds
                continue
            for caller, c in callers.items():
                share = seconds * c[2] / total
                (nxt if categorize(caller) is None else owned)[caller] += share
        pending = nxt
    for func, seconds in pending.items():
        owned[func] += seconds
    return owned


def profile_call(fn: Callable[[], Any], env_steps: int, top: int = 12) -> dict[str, Any]:
    """Run ``fn`` under cProfile and group its time.

    :param fn: the call to profile (e.g. ``lambda: model.learn(n)``)
    :param env_steps: env steps it makes (for ns per env step)
    :param top: how many of the costliest functions to list
    :return: JSON-able ``{"profiled_seconds", "categories": [...], "top_functions": [...]}``
    """
    profiler = cProfile.Profile()
    profiler.runcall(fn)
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    owned = charge_to_owners(stats)
    total = sum(owned.values())
    per_cat: dict[str, float] = defaultdict(float)
    for func, seconds in owned.items():
        per_cat[categorize(func) or OTHER] += seconds
    categories = [
        {
            "category": cat,
            "seconds": round(sec, 4),
            "fraction": round(sec / total, 4) if total else 0.0,
            "ns_per_env_step": round(sec / env_steps * 1e9, 1),
        }
        for cat, sec in sorted(per_cat.items(), key=lambda kv: -kv[1])
    ]
    funcs = sorted(owned.items(), key=lambda kv: -kv[1])[:top]
    top_functions = [
        {"function": f"{_short(f[0])}:{f[2]}", "seconds": round(s, 4),
         "fraction": round(s / total, 4) if total else 0.0}
        for f, s in funcs
    ]
    return {"profiled_seconds": round(total, 4), "env_steps": env_steps,
            "categories": categories, "top_functions": top_functions}


def _short(filename: str) -> str:
    path = filename.replace("\\", "/")
    for root in ("envs/", "sb3_tabq/", "stable_baselines3/", "benchmarks/"):
        i = path.rfind("/" + root)
        if i >= 0:
            return path[i + 1 :]
    return path.rsplit("/", 1)[-1]
