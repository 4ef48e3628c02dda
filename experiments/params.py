"""The parameter schema tuning reads and writes: :class:`TrialSpec` and its JSON file.

A :class:`TrialSpec` is one point of the tuning's search space: task keywords and resolved
``TabularQ`` keywords (a formulation without a budget). A parameter file (``best.json``)
is a spec written as plain JSON, schema ``"sb3_tabq-tuning-params/2"``::

    {
      "schema": "sb3_tabq-tuning-params/2",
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
        "faa": {"sigma_scale": 0.5, "window": null},  # sb3_tabq.FAAConfig fields
        "q_init": 0.0, ...                          # any other TabularQ keyword
      },
      "flight": {"lowpass_tau_s": 0.05},   # how the FAA policy is flown (optional:
                                           # envs.flight_policy.HeldFilteredPolicy keywords)
      "training": {"total_timesteps": 10000000, "n_envs": 4096},
      "score": 3.21,               # the tuning objective of this trial (lower is better)
      "study": {"name": ..., "storage": ..., "trial": ..., "metric": ..., ...}
    }

The FAA settings are the ``TabularQ`` keyword ``faa``, written as the fields of
:class:`sb3_tabq.FAAConfig` (``sigma_scale``: sigma as a fraction of the cell width, 0.5 is
the paper's half a cell; ``window``) and read back as an ``FAAConfig``. A file written before
``FAAConfig`` (``faa_sigma_scale``, ``faa_window`` among the keywords) reads the same.

:func:`load_params` returns ``(task_kwargs, tabularq_kwargs)`` ready for
``TabularQ(env=ChakaPitchVecEnv(n, **task_kwargs), **tabularq_kwargs)``; schedules come back
as SB3 ``LinearSchedule`` objects and edges as numpy arrays. :func:`load_param_file` returns
the whole decoded file (``training`` included);
:func:`experiments.formulations.formulation_from_params` makes a formulation of it, to train
beside the registered ones.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sb3_tabq.persistence import atomic_write_text
from sb3_tabq.policies import FAAConfig, fold_legacy_faa_keywords
from sb3_tabq.schedules import constant_schedule, linear_schedule

SCHEMA = "sb3_tabq-tuning-params/2"
#: episodes of a parameter file that records no training budget (the paper's)
DEFAULT_EPISODES = 20_000
_SCHEDULE_KEYS = ("learning_rate", "epsilon")
_ARRAY_LIST_KEYS = ("obs_edges",)
_ARRAY_KEYS = ("action_levels",)
_REQUIRED = ("task_kwargs", "tabularq_kwargs")
#: every top-level entry of a parameter file (a misspelt one would drop its settings)
_TOP_LEVEL_KEYS = ("schema", *_REQUIRED, "flight", "training", "score", "study")
#: ``training`` entries that are counts (>= 1)
_TRAINING_COUNTS = ("total_timesteps", "n_envs")
#: keywords of envs.flight_policy.HeldFilteredPolicy a spec may set (the rest is the flight's)
FLIGHT_KEYS = ("hold_steps", "lowpass_tau_s")

__all__ = [
    "SCHEMA",
    "FLIGHT_KEYS",
    "TrialSpec",
    "check_flight",
    "decode_tabularq_kwargs",
    "encode_schedule",
    "encode_tabularq_kwargs",
    "load_param_file",
    "load_params",
    "save_params",
]


@dataclass
class TrialSpec:
    """The parameters of one trial: task keywords and ``TabularQ`` keywords.

    :param task_kwargs: keywords of ``envs.ChakaPitchVecEnv`` (``reward`` a preset or dict)
    :param tabularq_kwargs: keywords of ``sb3_tabq.TabularQ`` (presets resolved; the FAA
        settings are ``faa``, an ``sb3_tabq.FAAConfig``)
    :param flight: how the FAA policy is flown: keywords of
        :class:`envs.flight_policy.HeldFilteredPolicy` (:data:`FLIGHT_KEYS`; empty: as it is)
    :raises ValueError: for a flight keyword outside :data:`FLIGHT_KEYS`
    """

    task_kwargs: dict[str, Any]
    tabularq_kwargs: dict[str, Any]
    flight: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.flight = check_flight(self.flight)

    def copy(self) -> TrialSpec:
        return TrialSpec(dict(self.task_kwargs), dict(self.tabularq_kwargs), dict(self.flight))

    def to_json(self) -> dict[str, Any]:
        """The spec as the ``task_kwargs`` / ``tabularq_kwargs`` / ``flight`` entries of a
        parameter file."""
        return {"task_kwargs": dict(self.task_kwargs),
                "tabularq_kwargs": encode_tabularq_kwargs(self.tabularq_kwargs),
                "flight": dict(self.flight)}


def check_flight(flight: Mapping[str, Any] | None) -> dict[str, Any]:
    """Flight keywords as a plain dict, checked by building the policy they configure.

    :param flight: ``HeldFilteredPolicy`` keywords (:data:`FLIGHT_KEYS`) or None
    :raises ValueError: for another key or a bad value (the message names it)
    """
    from envs.flight_policy import flown_with

    flight = dict(flight or {})
    unknown = sorted(set(flight) - set(FLIGHT_KEYS))
    if unknown:
        raise ValueError(f"unknown flight keywords {unknown}; valid: {list(FLIGHT_KEYS)}")
    flown_with(None, flight)  # builds the policy: a ValueError names a bad value
    return flight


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
    fields = {"linear": (("start", "end"), ("end_fraction",)), "constant": (("value",), ())}
    kind = value.get("schedule") if isinstance(value, Mapping) else None
    if kind in fields:
        required, optional = fields[kind]
        given = {k: v for k, v in value.items() if k != "schedule"}
        missing = [k for k in required if k not in given]
        unknown = sorted(set(given) - set(required) - set(optional))
        numbers_ok = all(isinstance(v, (int, float)) and not isinstance(v, bool)
                         for v in given.values())
        if missing or unknown or not numbers_ok:
            raise ValueError(f"{name}: a {kind} schedule needs the numbers {list(required)}"
                             f"{f' (optional: {list(optional)})' if optional else ''}; got "
                             f"{dict(value)!r}")
        if kind == "constant":
            return constant_schedule(given["value"])
        return linear_schedule(given["start"], given["end"], given.get("end_fraction", 1.0))
    raise ValueError(f"{name}: expected a number or {{'schedule': 'linear', 'start', 'end'}}, "
                     f"got {value!r}")


def _to_list(x: Any) -> Any:
    return None if x is None else np.asarray(x, dtype=np.float64).tolist()


def encode_tabularq_kwargs(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """JSON-able TabularQ keywords (schedules as dicts, arrays as lists, ``faa`` as the
    fields of its ``FAAConfig``).

    :param kwargs: TabularQ keywords, e.g. from ``experiments.presets.get_preset``
    """
    out: dict[str, Any] = {}
    for key, value in kwargs.items():
        if key in _SCHEDULE_KEYS:
            out[key] = encode_schedule(value)
        elif key in _ARRAY_LIST_KEYS:
            out[key] = [_to_list(e) for e in value]
        elif key in _ARRAY_KEYS:
            out[key] = _to_list(value)
        elif key == "faa":
            out[key] = FAAConfig.from_value(value).to_dict()
        elif isinstance(value, np.generic):
            out[key] = value.item()
        else:
            out[key] = value
    json.dumps(out)  # fail here, naming nothing half-written, if something is not JSON-able
    return out


def decode_tabularq_kwargs(data: Mapping[str, Any]) -> dict[str, Any]:
    """TabularQ keywords from their JSON form (the inverse of :func:`encode_tabularq_kwargs`;
    the FAA keywords of files written before ``FAAConfig`` are folded into ``faa``).

    :raises ValueError: naming the keyword (a bad schedule, an unknown FAA field, ...)
    """
    out = fold_legacy_faa_keywords(data)
    if "faa" in out:
        try:
            out["faa"] = FAAConfig.from_value(out["faa"])
        except ValueError as exc:
            raise ValueError(f"faa: {exc}") from None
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
    *,
    training: Mapping[str, Any] | None = None,
    score: float | None = None,
    study: Mapping[str, Any] | None = None,
    flight: Mapping[str, Any] | None = None,
) -> pathlib.Path:
    """Write a parameter file atomically (:func:`sb3_tabq.persistence.atomic_write_text`).

    :param path: target JSON file (parent folders are created)
    :param task_kwargs: JSON-able task keywords
    :param tabularq_kwargs: TabularQ keywords (encoded with :func:`encode_tabularq_kwargs`)
    :param training: ``{"total_timesteps", "n_envs"}``
    :param score: the objective value of these parameters
    :param study: where they came from (study name, storage, trial number, metric)
    :param flight: how the FAA policy is flown (:data:`FLIGHT_KEYS`)
    :return: the path written
    """
    path = pathlib.Path(path)
    doc = {
        "schema": SCHEMA,
        "task_kwargs": dict(task_kwargs),
        "tabularq_kwargs": encode_tabularq_kwargs(tabularq_kwargs),
        "flight": check_flight(flight),
        "training": dict(training or {}),
        "score": _clean_score(score),
        "study": dict(study or {}),
    }
    text = json.dumps(doc, indent=2, sort_keys=False) + "\n"
    return atomic_write_text(path, text)


def load_param_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The whole parameter file, validated, with ``tabularq_kwargs`` decoded.

    :param path: a file written by :func:`save_params` (``--best-out``)
    :raises ValueError: if the file is not a parameter file of this schema
    """
    with open(path) as fh:
        try:
            doc = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not a tuning parameter file: not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        found = doc.get("schema") if isinstance(doc, dict) else None
        raise ValueError(f"{path}: not a tuning parameter file (expected schema {SCHEMA!r}, "
                         f"found {found!r})")
    if "faa" in doc:
        raise ValueError(f"{path}: a top-level 'faa' entry is not part of schema {SCHEMA!r}; "
                         "the FAA settings are the TabularQ keyword tabularq_kwargs.faa")
    unknown = sorted(set(doc) - set(_TOP_LEVEL_KEYS))
    if unknown:
        raise ValueError(f"{path}: unknown top-level entries {unknown}; valid: "
                         f"{list(_TOP_LEVEL_KEYS)}")
    missing = [k for k in _REQUIRED if not isinstance(doc.get(k), dict)]
    if missing:
        raise ValueError(f"{path}: missing or non-object entries {missing}")
    try:
        doc["tabularq_kwargs"] = decode_tabularq_kwargs(doc["tabularq_kwargs"])
    except ValueError as exc:
        raise ValueError(f"{path}: tabularq_kwargs.{exc}") from None
    if not isinstance(doc.setdefault("flight", {}), dict):
        raise ValueError(f"{path}: 'flight' must be an object, got {doc['flight']!r}")
    try:
        doc["flight"] = check_flight(doc["flight"])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    _check_training(doc.setdefault("training", {}), path)
    return doc


def _check_training(training: Any, path: Any) -> None:
    """The ``training`` entry: an object whose counts are integers >= 1."""
    if not isinstance(training, dict):
        raise ValueError(f"{path}: 'training' must be an object, got {training!r}")
    for key in _TRAINING_COUNTS:
        value = training.get(key)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                  or value < 1):
            raise ValueError(f"{path}: training.{key} must be an integer >= 1, got {value!r}")


def load_params(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(task_kwargs, tabularq_kwargs)`` of a parameter file, ready to use::

        task_kwargs, tq_kwargs = load_params("best.json")
        model = TabularQ(env=ChakaPitchVecEnv(4096, seed=0, **task_kwargs), **tq_kwargs)

    :param path: a file written by ``tuning/optimize.py --best-out``
    """
    doc = load_param_file(path)
    return dict(doc["task_kwargs"]), dict(doc["tabularq_kwargs"])
