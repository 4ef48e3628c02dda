"""Flight-time shaping of any controller's output: hold each decision, then low-pass it.

:class:`HeldFilteredPolicy` wraps anything with SB3's ``predict`` (a TabularQ model, its
FAA policy) and, per env,

1. **holds** each decision for ``hold_steps`` control steps (a table trained at 10 Hz,
   ``dt_s = 0.1``, flown at 100 Hz with ``hold_steps=10`` decides exactly as often as in
   training; ``1`` decides every step), then
2. **low-passes** it with a first-order filter of time constant ``lowpass_tau_s``
   (``y += (u - y) (1 - exp(-dt / tau))``, exact for a held input; 0: no filter), starting
   each episode from ``initial_action`` (0 for trim-offset actions: the filter starts at the
   trim elevator the task starts from).

Both are part of the controller, not of the aircraft: what they cost in lag the controller
must have learned to live with (train it with the elevator servo on). ``episode_start``
restarts the hold counter and the filter of the envs it marks, as SB3 passes it.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from .evaluation import action_rows

__all__ = ["HeldFilteredPolicy", "flown_with"]


class HeldFilteredPolicy:
    """Hold and low-pass the actions of a wrapped predictor (see the module docstring).

    :param predictor: object with SB3's ``predict``; its actions are ``(N, 1)``.
    :param hold_steps: control steps each decision is held (>= 1).
    :param lowpass_tau_s: time constant of the output filter (s, >= 0; 0: none).
    :param dt_s: control step (s, > 0): the evaluation's 0.01 s.
    :param initial_action: filter state at the start of an episode.
    """

    def __init__(self, predictor: Any, hold_steps: int = 1, lowpass_tau_s: float = 0.0,
                 dt_s: float = 0.01, initial_action: float = 0.0) -> None:
        if isinstance(hold_steps, bool) or int(hold_steps) != hold_steps or hold_steps < 1:
            raise ValueError(f"hold_steps must be an integer >= 1, got {hold_steps!r}")
        for name, value, low in (("lowpass_tau_s", lowpass_tau_s, 0.0), ("dt_s", dt_s, None),
                                 ("initial_action", initial_action, -math.inf)):
            # numpy scalars (np.float32(0.05)) are numbers; strings and bools are not
            if not (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
                    and math.isfinite(value)
                    and (value > 0.0 if low is None else value >= low)):
                need = {None: " > 0", 0.0: " >= 0"}.get(low, "")
                raise ValueError(f"{name} must be a finite number{need}, got {value!r}")
        self.predictor = predictor
        self.hold_steps = int(hold_steps)
        self.lowpass_tau_s = float(lowpass_tau_s)
        self.dt_s = float(dt_s)
        self.initial_action = float(initial_action)
        self._gain = 1.0 - math.exp(-dt_s / lowpass_tau_s) if lowpass_tau_s > 0 else 1.0
        self._count: np.ndarray | None = None  # (N,) steps since the episode started
        self._held: np.ndarray | None = None  # (N, 1) the decision being held
        self._out: np.ndarray | None = None  # (N, 1) filter output

    def reset(self) -> None:
        """Forget every env's hold and filter state."""
        self._count = self._held = self._out = None

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """SB3-style: ``(actions (N, 1), state)``; ``state`` is passed through.

        :param observation: ``(N, d)`` observations.
        :param episode_start: ``(N,)`` bools; True restarts that env's hold and filter.
        """
        obs = np.asarray(observation)
        if obs.ndim != 2:
            raise ValueError(f"observations must have shape (N, d), got {obs.shape}")
        n = obs.shape[0]
        start = (np.zeros(n, dtype=bool) if episode_start is None
                 else np.asarray(episode_start, dtype=bool).reshape(-1))
        if start.shape[0] != n:
            raise ValueError(f"episode_start has {start.shape[0]} entries for {n} observations")
        if self._count is None or self._count.shape[0] != n:
            self._count = np.zeros(n, dtype=np.int64)
            self._held = np.zeros((n, 1))
            self._out = np.full((n, 1), self.initial_action)
            start = np.ones(n, dtype=bool)
        if start.any():
            self._count[start] = 0
            self._out[start] = self.initial_action
        # every env decides every step without a hold: no per-env mask to build
        decide = None if self.hold_steps == 1 else self._count % self.hold_steps == 0
        if decide is None or decide.any():
            actions, state = self.predictor.predict(obs, state=state, episode_start=start,
                                                    deterministic=deterministic)
            rows = action_rows(actions, n, self.predictor)
            if decide is None:
                self._held[:] = rows
            else:
                self._held[decide] = rows[decide]
        self._count += 1
        if self._gain == 1.0:
            self._out[:] = self._held
        else:
            self._out += (self._held - self._out) * self._gain
        return self._out.copy(), state


def flown_with(predictor: Any, flight: Mapping[str, Any] | None) -> Any:
    """``predictor`` as a formulation flies it: wrapped in :class:`HeldFilteredPolicy` with
    the ``flight`` keywords (hold, output low-pass), or as it is when there are none.

    The one place a controller gets its flight-time shaping: the benchmarks, the SAC
    baseline, the tuning objective and the parameter-file check all come here.

    :param predictor: object with SB3's ``predict`` (None: only check ``flight``).
    :param flight: :class:`HeldFilteredPolicy` keywords, or None / empty for none.
    :raises ValueError: for a bad keyword value (the message names it).
    """
    if not flight:
        return predictor
    return HeldFilteredPolicy(predictor, **flight)
