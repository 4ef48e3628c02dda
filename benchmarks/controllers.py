"""The controllers the studies compare, each with the task keywords it is flown with.

:class:`Controller` pairs anything with SB3's ``predict`` with the task keywords it needs at
evaluation (observation layout, action mode); :func:`pid_controller` and :func:`no_control`
build the baselines, offset by each set's trim elevator (:func:`trim_delta_e_rad`). The
controllers of a trained model are in :mod:`benchmarks.training`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Controller:
    """Something with SB3's ``predict`` and the task keywords it must be evaluated with.

    :param label: name in tables and plots.
    :param predictor: the object with ``predict``; or ``None`` with ``factory``.
    :param task_overrides: controller-interface task keywords
        (``envs.evaluation.CONTROLLER_KEYS``).
    :param factory: ``phase -> predictor`` for controllers that depend on the flight phase
        (the trim elevator of PID and no-control); used instead of ``predictor``.
    """

    label: str
    predictor: Any = None
    task_overrides: dict[str, Any] = field(default_factory=dict)
    factory: Any = None

    def for_phase(self, phase: str) -> Any:
        """The predictor to use on a set flown with the ``phase`` derivatives."""
        return self.factory(phase) if self.factory is not None else self.predictor


def controller_overrides(task_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """The controller-interface part of a formulation's task keywords."""
    from envs.evaluation import controller_interface

    return controller_interface(task_kwargs)


def trim_delta_e_rad(phase: str) -> float:
    """Trim elevator of a flight phase (rad)."""
    from envs.trim import trim

    return float(trim(phase=phase).delta_e_rad)


def pid_controller(label: str = "PID") -> Controller:
    """The tuned PID (``PIDController.tuned()``), offset by the set's own trim elevator."""
    from envs.pid import PIDController

    return Controller(
        label, factory=lambda phase: PIDController.tuned(trim_delta_e_rad=trim_delta_e_rad(phase))
    )


def no_control(label: str = "no control") -> Controller:
    """Trimmed flight: hold the set's trim elevator."""
    from envs.evaluation import NoControl

    return Controller(label, factory=lambda phase: NoControl(trim_delta_e_rad(phase)))
