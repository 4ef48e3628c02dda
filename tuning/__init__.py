"""Optuna tuning of TabularQ + FAA on the Chaka-50 pitch task.

Modules, one idea each:

- :mod:`tuning.search_space`: what a trial may change, group by group (the ``suggest_*``
  functions), drawing edges from :func:`experiments.presets.geometric_edges`.
- :mod:`tuning.objective`: training on ``envs.ChakaPitchVecEnv``, the reward-independent
  score (:func:`envs.evaluation.evaluation_score`) on the fixed evaluation sets, the
  scale-free ratio objectives and the envelope-exit constraint, intermediate reports.
- :mod:`tuning.table_cache`: train once, fly many (tables cached by what trained them).
- :mod:`tuning.study`: storages (SQLite, journal file, any URL), samplers, pruners, workers,
  flight-only variants, the feasible front.
- :mod:`tuning.selection`: the top front points re-evaluated on fresh seeds, the choice.
- :mod:`tuning.report`: plots and the documentation section rendered from the results JSON.
- ``tuning/optimize.py``: the command line.

A trial's parameters are an :class:`experiments.params.TrialSpec`, written as the parameter
file of :mod:`experiments.params` (``best.json``), the one schema tuning writes and the
benchmarks read. The tuning *study* (a study plus the comparison with the presets,
``benchmarks/results/tuning.json``) is ``benchmarks/tuning_study/tuning_benchmark.py``.
"""
