"""Optuna tuning of TabularQ + FAA on the Chaka-50 pitch task.

Modules, one idea each:

- :mod:`tuning.params`: the JSON schema of a parameter file (``best.json``) and
  :func:`tuning.params.load_params`, which turns one into ``(task_kwargs, tabularq_kwargs)``.
- :mod:`tuning.search_space`: the parametrised families (geometric bin edges) and the
  ``suggest_*`` functions of each tunable group.
- :mod:`tuning.objective`: training on ``envs.ChakaPitchVecEnv``, the reward-independent
  score on the fixed evaluation sets, intermediate reports and pruning.
- :mod:`tuning.study`: storages (SQLite, journal file, any URL), samplers, pruners, workers.
- :mod:`tuning.report`: plots and the README section rendered from the results JSON.
- ``tuning/optimize.py``: the command line; ``tuning/benchmark.py``: a study plus the
  comparison with the paper's preset, written to ``benchmarks/results/tuning.json``.
"""
