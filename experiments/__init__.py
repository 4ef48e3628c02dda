"""Experiment configuration: one home for what the benchmarks, ``make main`` and tuning train.

- :mod:`experiments.presets`: the paper's and the tracking bin edges, elevator levels and
  schedules as ``TabularQ`` keyword sets (:func:`~experiments.presets.get_preset`), and the
  edge families (:func:`~experiments.presets.symmetric_edges`,
  :func:`~experiments.presets.geometric_edges`).
- :mod:`experiments.formulations`: the registry of formulations (task keywords + TabularQ
  keywords + budget) and :data:`~experiments.formulations.DEFAULT_FORMULATION`.
- :mod:`experiments.params`: the parameter schema tuning writes and reads
  (:class:`~experiments.params.TrialSpec`, the ``best.json`` file).

The generic library ``sb3_tabq`` knows nothing of these; the environment's own named
reward presets (``reward="tracking_tight"``) stay with the environment in ``envs.reward``.
"""

from experiments.formulations import (
    DEFAULT_FORMULATION,
    FORMULATIONS,
    MAIN_FORMULATIONS,
    Formulation,
    get_formulation,
    register_formulation,
    resolve_tabularq_kwargs,
)
from experiments.presets import get_preset

__all__ = [
    "DEFAULT_FORMULATION",
    "FORMULATIONS",
    "MAIN_FORMULATIONS",
    "Formulation",
    "get_formulation",
    "get_preset",
    "register_formulation",
    "resolve_tabularq_kwargs",
]
