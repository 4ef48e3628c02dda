"""Benchmarks: one folder per study; the shared helpers, one concern a module, beside them:
:mod:`benchmarks.results_io` (result JSON and provenance), :mod:`benchmarks.training`
(training a formulation, its callbacks and learning curve),
:mod:`benchmarks.periodic_evaluation` (evaluation during training, on a schedule),
:mod:`benchmarks.model_files`
(save and load a trained model), :mod:`benchmarks.controllers` (the baselines),
:mod:`benchmarks.controller_evaluation` (flying them on the evaluation sets),
:mod:`benchmarks.markdown_tables` (numbers for the docs) and
:mod:`benchmarks.table_registry` (the generated tables each study declares, and their
rendering)."""
