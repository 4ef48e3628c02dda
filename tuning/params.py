"""The parameter file (``best.json``) that tuning writes and training scripts read.

Schema (``"schema": "sb3_tabq-tuning-params/1"``), every value plain JSON::

    {
      "schema": "sb3_tabq-tuning-params/1",
      "task_kwargs": {...},        # keywords of envs.ChakaPitchVecEnv / make_task_config;
                                   # "reward" is a preset name or a dict of RewardConfig
                                   # fields with "preset" naming the base preset
      "tabularq_kwargs": {         # keywords of sb3_tabq.TabularQ (env and policy excluded)
        "gamma": 0.99,
        "learning_rate": {"schedule": "linear", "start": 0.02, "end": 0.002,
                          "end_fraction": 1.0},     # or a number (constant)
        "epsilon": {"schedule": "linear", ...},     # or a number
        "obs_edges": [[...theta error edges, rad], [...q edges, rad/s]],
        "action_levels": [...],                     # rad
        "faa_window": null, "q_init": 0.0, ...      # any other TabularQ keyword
      },
      "faa": {"sigma_scale": 1.0},  # FAA membership sigma = sigma_scale * half cell width
      "training": {"total_timesteps": 10000000, "n_envs": 4096},
      "score": 3.21,               # the tuning objective of this trial (lower is better)
      "study": {"name": ..., "storage": ..., "trial": ..., "metric": ..., ...}
    }

:func:`load_params` returns ``(task_kwargs, tabularq_kwargs)`` ready for
``TabularQ(env=ChakaPitchVecEnv(n, **task_kwargs), **tabularq_kwargs)``; schedules come back
as SB3 ``LinearSchedule`` objects and edges as numpy arrays. :func:`load_param_file` returns
the whole decoded file (``faa`` and ``training`` included).
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import tempfile
from collections.abc import Mapping
from typing import Any

import numpy as np

from sb3_tabq.schedules import constant_schedule, linear_schedule

SCHEMA = "sb3_tabq-tuning-params/1"
_SCHEDULE_KEYS = ("learning_rate", "epsilon")
_ARRAY_LIST_KEYS = ("obs_edges",)
_ARRAY_KEYS = ("action_levels",)
_REQUIRED = ("task_kwargs", "tabularq_kwargs")

__all__ = [
    "SCHEMA",
    "decode_tabularq_kwargs",
    "encode_schedule",
    "encode_tabularq_kwargs",
    "load_param_file",
    "load_params",
    "save_params",
]


def encode_schedule(value: Any) -> float | dict[str, Any]:
    """A number, or ``{"schedule": "linear", start, end, end_fraction}`` for SB3's
    ``LinearSchedule`` (and any object with those three attributes). Idempotent.

    :param value: a float or a linear schedule
    :raises ValueError: for other callables (they cannot be written to JSON)
    """
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, Mapping):  # already encoded: check it and pass it through
        decode_schedule(value, "schedule")
        return dict(value)
    if all(hasattr(value, a) for a in ("start", "end", "end_fraction")):
        return {"schedule": "linear", "start": float(value.start), "end": float(value.end),
                "end_fraction": float(value.end_fraction)}
    if hasattr(value, "val"):  # SB3 ConstantSchedule
        return float(value.val)
    raise ValueError(f"cannot write schedule {value!r} to JSON: use a number or a "
                     "LinearSchedule")


def decode_schedule(value: Any, name: str) -> Any:
    """The inverse of :func:`encode_schedule` (a float stays a float)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, Mapping) and value.get("schedule") == "linear":
        return linear_schedule(value["start"], value["end"], value.get("end_fraction", 1.0))
    if isinstance(value, Mapping) and value.get("schedule") == "constant":
        return constant_schedule(value["value"])
    raise ValueError(f"{name}: expected a number or {{'schedule': 'linear', 'start', 'end'}}, "
                     f"got {value!r}")


def _to_list(x: Any) -> Any:
    return None if x is None else np.asarray(x, dtype=np.float64).tolist()


def encode_tabularq_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """JSON-able TabularQ keywords (schedules as dicts, arrays as lists).

    :param kwargs: TabularQ keywords, e.g. from ``sb3_tabq.presets.get_preset``
    """
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key in _SCHEDULE_KEYS:
            out[key] = encode_schedule(value)
        elif key in _ARRAY_LIST_KEYS:
            out[key] = [_to_list(e) for e in value]
        elif key in _ARRAY_KEYS:
            out[key] = _to_list(value)
        elif isinstance(value, np.generic):
            out[key] = value.item()
        else:
            out[key] = value
    json.dumps(out)  # fail here, naming nothing half-written, if something is not JSON-able
    return out


def decode_tabularq_kwargs(data: Mapping[str, Any]) -> dict[str, Any]:
    """TabularQ keywords from their JSON form (the inverse of :func:`encode_tabularq_kwargs`)."""
    out = dict(data)
    for key in _SCHEDULE_KEYS:
        if key in out:
            out[key] = decode_schedule(out[key], key)
    if out.get("obs_edges") is not None:
        out["obs_edges"] = [None if e is None else np.asarray(e, dtype=np.float64)
                            for e in out["obs_edges"]]
    if out.get("action_levels") is not None:
        out["action_levels"] = np.asarray(out["action_levels"], dtype=np.float64)
    return out


def _clean_score(score: float | None) -> float | None:
    if score is None:
        return None
    score = float(score)
    return score if math.isfinite(score) else None


def save_params(
    path: str | os.PathLike[str],
    task_kwargs: Mapping[str, Any],
    tabularq_kwargs: Mapping[str, Any],
    faa: Mapping[str, Any] | None = None,
    training: Mapping[str, Any] | None = None,
    score: float | None = None,
    study: Mapping[str, Any] | None = None,
) -> pathlib.Path:
    """Write a parameter file atomically (temp file + ``os.replace``).

    :param path: target JSON file (parent folders are created)
    :param task_kwargs: JSON-able task keywords
    :param tabularq_kwargs: TabularQ keywords (encoded with :func:`encode_tabularq_kwargs`)
    :param faa: FAA settings, ``{"sigma_scale": ...}``
    :param training: ``{"total_timesteps", "n_envs"}``
    :param score: the objective value of these parameters
    :param study: where they came from (study name, storage, trial number, metric)
    :return: the path written
    """
    path = pathlib.Path(path)
    doc = {
        "schema": SCHEMA,
        "task_kwargs": dict(task_kwargs),
        "tabularq_kwargs": encode_tabularq_kwargs(tabularq_kwargs),
        "faa": {"sigma_scale": 1.0, **(faa or {})},
        "training": dict(training or {}),
        "score": _clean_score(score),
        "study": dict(study or {}),
    }
    text = json.dumps(doc, indent=2, sort_keys=False) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)
    return path


def load_param_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The whole parameter file, validated, with ``tabularq_kwargs`` decoded.

    :param path: a file written by :func:`save_params` (``--best-out``)
    :raises ValueError: if the file is not a parameter file of this schema
    """
    with open(path) as fh:
        doc = json.load(fh)
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise ValueError(f"{path}: not a tuning parameter file (expected schema {SCHEMA!r})")
    missing = [k for k in _REQUIRED if not isinstance(doc.get(k), dict)]
    if missing:
        raise ValueError(f"{path}: missing or non-object entries {missing}")
    doc["tabularq_kwargs"] = decode_tabularq_kwargs(doc["tabularq_kwargs"])
    doc.setdefault("faa", {"sigma_scale": 1.0})
    doc.setdefault("training", {})
    return doc


def load_params(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(task_kwargs, tabularq_kwargs)`` of a parameter file, ready to use::

        task_kwargs, tq_kwargs = load_params("best.json")
        model = TabularQ(env=ChakaPitchVecEnv(4096, seed=0, **task_kwargs), **tq_kwargs)

    :param path: a file written by ``tuning/optimize.py --best-out``
    """
    doc = load_param_file(path)
    return dict(doc["task_kwargs"]), dict(doc["tabularq_kwargs"])
