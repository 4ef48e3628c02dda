"""What one trial of the tuning study costs: a trained trial and a flight-only one.

    python benchmarks/tuning_study/trial_cost.py                   # the study's defaults
    python benchmarks/tuning_study/trial_cost.py --timesteps 4000000

One trial of ``tuning_benchmark.py``'s defaults on the hand-made default formulation
(``--train-seeds`` seeds, ``--n-evals`` scored evaluations on the first, one at the end of
each further seed, the robust sets), timed as the study runs it:

- **trained**: every seed trained and scored (``tuning.objective.train_and_score``), the
  tables stored in a fresh table cache;
- **flight-only**: the same trial again, every seed's table flown from the cache in one
  batched rollout per set (``tuning.objective.fly_cached_seeds``), and beside it, in the
  same run, the plain path that flies each seed's table on its own (``train_and_score``
  from the cache); both must give the same values, bit for bit.

It writes ``--out`` (default ``benchmarks/results/tuning_trial_cost.json``): the wall and
CPU seconds (on a shared machine the wall time counts the other jobs; the CPU time is what a
worker with a core of its own would wait), the values, the machine load, and the trials per
hour the study would reach with ``--workers`` processes on a core each and
``--flight-variants`` flight-only trials after each trained one, before pruning.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from typing import Any

from benchmarks.results_io import RESULTS_DIR, machine_load, write_json
from tuning import objective as objective_module
from tuning.optimize import formulation_spec
from tuning.table_cache import TableCache


def _trial(spec: Any, config: objective_module.ObjectiveConfig, cache: TableCache,
           batched: bool) -> tuple[float, float, list[list[float]]]:
    """Wall and CPU seconds and per-seed values of one trial (trained, or flown from
    ``cache``)."""
    start, cpu = time.perf_counter(), time.process_time()
    flown = (objective_module.fly_cached_seeds(spec, config, config.train_seeds, cache)
             if batched else None)
    values = []
    for k, seed in enumerate(config.train_seeds):
        run = config if k == 0 else dataclasses.replace(config, n_evals=1)
        if flown is not None:
            info = objective_module.report_flown(flown[k], run)
        else:
            info = objective_module.train_and_score(spec, run, seed=seed, cache=cache)[1]
        values.append(objective_module.objective_values(info["parts"], config.objectives))
    return time.perf_counter() - start, time.process_time() - cpu, values


def main(argv: list[str] | None = None) -> dict[str, Any]:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=8_000_000)
    p.add_argument("--n-envs", type=int, default=4096)
    p.add_argument("--train-seeds", type=int, default=3)
    p.add_argument("--n-evals", type=int, default=2)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--flight-variants", type=int, default=2)
    p.add_argument("--formulation", default="flyable")
    p.add_argument("--out", default=str(RESULTS_DIR / "tuning_trial_cost.json"))
    args = p.parse_args(argv)
    spec = formulation_spec(args.formulation, {})
    config = objective_module.ObjectiveConfig(
        total_timesteps=args.timesteps, n_envs=args.n_envs, n_evals=args.n_evals,
        n_seeds=args.train_seeds, objectives="ratio", base=spec)
    objective_module.reference_parts(config.eval_sets)  # the PID's, once per process
    load_before = machine_load()
    with tempfile.TemporaryDirectory() as root:
        cache = TableCache(root)
        trained_s, trained_cpu, trained_values = _trial(spec, config, cache, batched=False)
        plain_s, plain_cpu, plain_values = _trial(spec, config, cache, batched=False)
        batched_s, batched_cpu, batched_values = _trial(spec, config, cache, batched=True)
    if not (trained_values == plain_values == batched_values):
        raise SystemExit(f"the flight-only values differ from the trained ones: "
                         f"{trained_values}, {plain_values}, {batched_values}")
    # a worker with a core of its own: the CPU seconds (the wall time counts other jobs)
    cycle_s = trained_cpu + args.flight_variants * batched_cpu
    per_hour = args.workers * 3600.0 * (1 + args.flight_variants) / cycle_s
    result = {
        "benchmark": "tuning_trial_cost",
        "formulation": args.formulation,
        "timesteps": args.timesteps, "n_envs": args.n_envs, "train_seeds": args.train_seeds,
        "n_evals": args.n_evals, "eval_sets": list(config.eval_sets),
        "trained_trial_s": trained_s, "trained_trial_cpu_s": trained_cpu,
        "flight_only_trial_s": batched_s, "flight_only_trial_cpu_s": batched_cpu,
        "flight_only_trial_one_rollout_per_seed_s": plain_s,
        "flight_only_trial_one_rollout_per_seed_cpu_s": plain_cpu,
        "batched_speed_up_cpu": plain_cpu / batched_cpu,
        "values_per_seed": trained_values,
        "workers": args.workers, "flight_variants": args.flight_variants,
        "trials_per_hour_before_pruning": per_hour,
        "machine_load": {"before": load_before, "after": machine_load()},
    }
    write_json(args.out, result)
    print(f"CPU (wall) seconds: trained trial {trained_cpu:.1f} ({trained_s:.1f}), flight-only "
          f"{batched_cpu:.2f} ({batched_s:.2f}), one rollout per seed {plain_cpu:.2f} "
          f"({plain_s:.2f}); {per_hour:.0f} trials/h with {args.workers} workers on a core "
          f"each and {args.flight_variants} flight variants, before pruning -> {args.out}")
    return result


if __name__ == "__main__":
    main()
