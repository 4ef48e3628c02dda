"""A trained model as an SB3 zip that knows its formulation: :func:`save_model` and
:func:`load_model` (which also flies a plain ``model.save`` zip given its formulation)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from benchmarks.results_io import jsonable
from benchmarks.training import TrainingRun
from experiments.formulations import FORMULATIONS

#: the attribute of a saved model that says what it was trained on (SB3 keeps it in the zip)
EXPERIMENT_ATTR = "experiment"


def save_model(run: TrainingRun, path: str | Path) -> Path:
    """Save a trained model as an SB3 zip that records its formulation.

    The record (formulation name, task and TabularQ keywords, episodes, seed, flight-time
    settings) rides in the zip as the model attribute :data:`EXPERIMENT_ATTR`, so
    :func:`load_model` knows how to fly it (observation layout, action mode, output
    low-pass) without a side file.

    :param run: the trained run.
    :param path: target ``.zip`` (parent folders are created; the write is atomic).
    :return: the path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    setattr(run.model, EXPERIMENT_ATTR, jsonable({
        "formulation": run.name, "task_kwargs": run.task_kwargs,
        "tabularq_kwargs": run.tabularq_kwargs, "episodes": run.plan["episodes"],
        "seed": run.seed, "flight": run.flight}))
    run.model.save(path)
    return path if path.suffix == ".zip" else path.with_name(path.name + ".zip")


def load_model(path: str | Path, formulation: str | None = None
               ) -> tuple[Any, dict[str, Any]]:
    """A saved model and its record: the one :func:`save_model` put in the zip, or, for a
    plain ``model.save`` zip, the registered ``formulation`` it was trained on.

    :param path: the model zip.
    :param formulation: a registered formulation (``experiments.formulations``): how to fly
        a zip that records none; a zip that records another one is refused.
    :raises FileNotFoundError: if there is no such file.
    :raises ValueError: if the file is not an SB3 zip with a model in it, if it records no
        formulation and none is given, or if the two disagree.
    """
    import zipfile

    from sb3_tabq import TabularQ

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no saved model at {path}")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a zip file: expected a model saved by SB3's save()")
    with zipfile.ZipFile(path) as z:
        names = z.namelist()
    if "data" not in names:
        raise ValueError(f"{path} holds no saved model: an SB3 zip has a 'data' entry, this "
                         f"one has {sorted(names)[:8]}")
    if formulation is not None and formulation not in FORMULATIONS:
        raise ValueError(f"unknown formulation {formulation!r}; valid: {sorted(FORMULATIONS)}")
    model = TabularQ.load(path)
    record = getattr(model, EXPERIMENT_ATTR, None)
    if isinstance(record, dict) and "task_kwargs" in record:
        if formulation is not None and formulation != record.get("formulation"):
            raise ValueError(f"{path} records formulation {record.get('formulation')!r}, "
                             f"not {formulation!r}")
        return model, record
    if formulation is None:
        raise ValueError(f"{path} records no formulation (a plain model.save zip): pass the "
                         f"one it was trained on, --formulation {{{','.join(FORMULATIONS)}}}")
    f = FORMULATIONS[formulation]
    return model, jsonable({"formulation": formulation, "task_kwargs": dict(f.task_kwargs),
                            "tabularq_kwargs": dict(f.tabularq_kwargs), "flight": dict(f.flight)})
