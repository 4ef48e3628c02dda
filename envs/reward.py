"""Reward of the pitch task: the paper's Eqs. 11-13 as data, plus improved formulations.

The paper's reward (preset ``"paper"``), evaluated per step in this order:

1. Eq. 11, rate penalty: ``-10,000`` if ``|dE_t| - |dE_{t-1}| > 0.1 rad``;
2. else Eq. 12, bonuses, when the aircraft is "near the target", which the paper leaves
   undefined and is taken as "at least one bonus condition holds": the SUM of
   300 if |err| < 0.05 deg, 300 if |err| < 0.02 deg, 400 if |q| < 0.04 deg/s,
   600 if |q| < 0.02 deg/s, 800 if |q| < 0.005 deg/s;
3. else Eq. 13: ``-(100 |err|)^2 - (40 |q|)^2`` with err = theta - theta_des [rad] and
   q [rad/s].

Every number is a field of :class:`RewardConfig`. The general form adds fields that are
zero / off in the paper preset::

    rate      = |dE_t| - |dE_{t-1}|  (rate_mode "magnitude", the paper's)
              | |dE_t - dE_{t-1}|    (rate_mode "absolute")
    violated  = rate > rate_limit_rad
    bonus     = bonus_scale * (sum of the err and q bonuses whose condition holds)
    quadratic = -(err_weight err)^2 - (q_weight q)^2 - (delta_e_change_weight dDE)^2
                - (error_integral_weight int_err)^2 - (elevator_offset_weight (dE_t - dE_trim))^2,
                dDE = dE_t - dE_{t-1}
    quadratic_always False (paper):  r = rate_penalty if violated
                                         else bonus if any bonus condition holds
                                         else quadratic
    quadratic_always True:           r = (rate_penalty if violated else bonus) + quadratic
    r += alive_bonus

The returned terms ``rate_penalty``, ``bonus``, ``quadratic``, ``alive`` are the parts
actually paid; they sum to the reward.

Why improved presets: the paper's reward pays for sitting still. The
q bonuses (up to 1,800 a step) dwarf the error bonuses (600) and the quadratic error
cost is only paid when *no* bonus condition holds, so a policy that keeps q tiny while
far from theta_des earns 1,800 a step: a do-nothing policy earns about 709,000 per
episode against about 804,000 for a gentle PID. The "magnitude" rate test also misses
elevator reversals (-0.2 -> +0.2 rad is not penalised) and depends on the previous
action, which the observation does not hold.

Presets:

``"paper"``
    Eqs. 11-13 exactly as written.
``"paper_absolute_rate"``
    The paper, with the rate penalty on ``|dE_t - dE_{t-1}|`` (reversals count).
``"tracking"``
    Pays for tracking. Every step costs ``(err / 1 deg)^2 + (q / 5 deg/s)^2 +
    (dDE / 0.1 rad)^2``, always; small bonuses (0.25 + 0.25) for |err| below 0.05 deg and
    0.02 deg, none for small q; a moderate ``-5`` for |dDE| > 0.1 rad; and an alive
    bonus of 1 so that leaving the flight envelope early never pays (a constant per
    step does not change the ranking of policies that survive). Per-step rewards are
    O(1): 1.5 on target and still, about 0 at 1 deg error.
``"tracking_tight"``
    ``"tracking"`` with the cost scales that made the tabular controller track (the
    formulation study): ``(err / 0.2 deg)^2 + (q / 1 deg/s)^2``, no elevator-change cost
    (the FAA policy smooths the elevator; an absolute-action table cannot see the previous
    action the cost would depend on). At 1 deg error a step costs 25, so the error term, not
    the bonuses, decides the policy; 0.05 deg and 0.02 deg still earn the small bonuses.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "RATE_MODES",
    "TERM_NAMES",
    "COMPUTED_TERM_NAMES",
    "N_REWARD_OUTPUTS",
    "REWARD_PRESETS",
    "RewardConfig",
    "compute_reward",
    "reward_one",
    "reward_single",
    "get_reward_config",
]

RATE_MODES = ("magnitude", "absolute")
#: the terms :func:`reward_one` computes, in the order it returns them after the reward;
#: the one list the batch kernels, the compiled step and the step's info are built from
#: (``reward_one`` itself returns a fixed tuple: numba; a test checks it agrees)
COMPUTED_TERM_NAMES = ("rate_penalty", "bonus", "quadratic")
#: every paid term: the computed ones and ``alive`` (a constant of the config)
TERM_NAMES = COMPUTED_TERM_NAMES + ("alive",)
#: the length of :func:`reward_one`'s result: the reward, then the computed terms
N_REWARD_OUTPUTS = 1 + len(COMPUTED_TERM_NAMES)
_TUPLE_FIELDS = ("err_thresholds_deg", "err_bonuses", "q_thresholds_degps", "q_bonuses")
_NONNEGATIVE = ("rate_limit_rad", "err_weight", "q_weight", "delta_e_change_weight",
                "elevator_offset_weight",
                "error_integral_weight", "bonus_scale")


@dataclass(frozen=True)
class RewardConfig:
    """All numbers of Eqs. 11-13 (defaults = the paper) and the improved-form fields."""

    rate_limit_rad: float = 0.1
    rate_penalty: float = -10000.0
    rate_mode: str = "magnitude"
    err_thresholds_deg: tuple[float, ...] = (0.05, 0.02)
    err_bonuses: tuple[float, ...] = (300.0, 300.0)
    q_thresholds_degps: tuple[float, ...] = (0.04, 0.02, 0.005)
    q_bonuses: tuple[float, ...] = (400.0, 600.0, 800.0)
    bonus_scale: float = 1.0
    err_weight: float = 100.0  # 1/rad
    q_weight: float = 40.0  # s/rad
    delta_e_change_weight: float = 0.0  # 1/rad
    elevator_offset_weight: float = 0.0  # 1/rad, on delta_e - trim delta_e
    error_integral_weight: float = 0.0  # 1/(rad s)
    quadratic_always: bool = False
    alive_bonus: float = 0.0

    def __post_init__(self) -> None:
        for name in _TUPLE_FIELDS:
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise ValueError(f"{name} must be a sequence of numbers, got {value!r}")
            object.__setattr__(self, name, tuple(float(v) for v in value))
        for f in dataclasses.fields(self):
            if f.name in _TUPLE_FIELDS or f.name == "rate_mode":
                continue
            value = getattr(self, f.name)
            if f.name == "quadratic_always":
                if not isinstance(value, (bool, np.bool_)):
                    raise ValueError(f"quadratic_always must be a bool, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise ValueError(f"{f.name} must be a number, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        numbers = [getattr(self, n) for n in _NONNEGATIVE + ("rate_penalty", "alive_bonus")]
        numbers += [v for n in _TUPLE_FIELDS for v in getattr(self, n)]
        if not all(math.isfinite(v) for v in numbers):
            raise ValueError(f"RewardConfig numbers must be finite: {self!r}")
        for name in _NONNEGATIVE:
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if any(t < 0 for t in self.err_thresholds_deg + self.q_thresholds_degps):
            raise ValueError("bonus thresholds must be >= 0")
        if self.rate_mode not in RATE_MODES:
            raise ValueError(f"rate_mode must be one of {RATE_MODES}, got {self.rate_mode!r}")
        for t, b in (("err_thresholds_deg", "err_bonuses"), ("q_thresholds_degps", "q_bonuses")):
            if len(getattr(self, t)) != len(getattr(self, b)):
                raise ValueError(f"{t} and {b} must have the same length")
        # (threshold in rad, scaled bonus) pairs and the numbers as arrays for reward_one,
        # kept off the fields (asdict, eq, repr)
        s = self.bonus_scale
        compiled = (
            tuple((math.radians(t), s * b)
                  for t, b in zip(self.err_thresholds_deg, self.err_bonuses, strict=True)),
            tuple((math.radians(t), s * b)
                  for t, b in zip(self.q_thresholds_degps, self.q_bonuses, strict=True)),
        )
        params = np.array([self.rate_limit_rad, self.rate_penalty,
                           float(self.rate_mode == "magnitude"), self.err_weight, self.q_weight,
                           self.delta_e_change_weight, self.error_integral_weight,
                           self.elevator_offset_weight, float(self.quadratic_always),
                           self.alive_bonus])
        tables = tuple(np.array(pairs, dtype=np.float64).reshape(-1, 2) for pairs in compiled)
        for arr in (params, *tables):
            arr.flags.writeable = False
        object.__setattr__(self, "_kernel_arrays", (params, *tables))

    @property
    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(params, err_bonuses, q_bonuses)``: this config as the arrays :func:`reward_one`
        reads (bonus tables: rows of threshold in rad and scaled bonus)."""
        return self._kernel_arrays


_DEG = math.radians(1.0)
REWARD_PRESETS: dict[str, RewardConfig] = {
    "paper": RewardConfig(),
    "paper_absolute_rate": RewardConfig(rate_mode="absolute"),
    "tracking": RewardConfig(
        rate_limit_rad=0.1,
        rate_penalty=-5.0,
        rate_mode="absolute",
        err_thresholds_deg=(0.05, 0.02),
        err_bonuses=(0.25, 0.25),
        q_thresholds_degps=(),
        q_bonuses=(),
        err_weight=1.0 / _DEG,  # cost 1 at 1 deg error
        q_weight=1.0 / (5.0 * _DEG),  # cost 1 at 5 deg/s
        delta_e_change_weight=1.0 / 0.1,  # cost 1 at a 0.1 rad elevator jump
        quadratic_always=True,
        alive_bonus=1.0,
    ),
}

# The scales that made the tabular controller track (the formulation study), on top of "tracking".
REWARD_PRESETS["tracking_tight"] = dataclasses.replace(
    REWARD_PRESETS["tracking"],
    err_weight=1.0 / (0.2 * _DEG),  # cost 1 at 0.2 deg error
    q_weight=1.0 / _DEG,  # cost 1 at 1 deg/s
    delta_e_change_weight=0.0,
)


def get_reward_config(spec: str | RewardConfig | dict[str, Any]) -> RewardConfig:
    """A RewardConfig from a preset name, a config, or a dict of overrides.

    A dict overrides fields of the paper preset, or of ``spec["preset"]`` if given.
    """
    if isinstance(spec, RewardConfig):
        return spec
    if isinstance(spec, str):
        if spec not in REWARD_PRESETS:
            raise ValueError(f"unknown reward preset {spec!r}; valid: {sorted(REWARD_PRESETS)}")
        return REWARD_PRESETS[spec]
    if isinstance(spec, dict):
        overrides = dict(spec)
        base = get_reward_config(overrides.pop("preset", "paper"))
        valid = {f.name for f in dataclasses.fields(RewardConfig)}
        unknown = sorted(set(overrides) - valid)
        if unknown:
            raise ValueError(f"unknown RewardConfig field(s) {unknown}; valid: {sorted(valid)}")
        return dataclasses.replace(base, **overrides)
    raise ValueError(f"reward spec must be a preset name, RewardConfig or dict, got {spec!r}")


@njit(cache=True)
def reward_one(err: float, q: float, de: float, prev: float, integ: float, trim: float,
               params: np.ndarray, err_bonuses: np.ndarray, q_bonuses: np.ndarray
               ) -> tuple[float, float, float, float]:
    """The reward of one aircraft (module docstring), written once.

    :param err: theta - theta_des (rad)
    :param q: pitch rate (rad/s)
    :param de: elevator command now (rad)
    :param prev: elevator command at the previous step (rad)
    :param integ: error integral (rad s)
    :param trim: trim elevator that ``elevator_offset_weight`` measures from (rad)
    :param params: ``RewardConfig.kernel_arrays[0]``
    :param err_bonuses: ``(m, 2)`` thresholds (rad) and bonuses of the error
    :param q_bonuses: ``(p, 2)`` thresholds (rad/s) and bonuses of the pitch rate
    :return: ``(reward, rate_penalty, bonus, quadratic)``; the alive term is ``params[9]``
    """
    (rate_limit, rate_penalty, magnitude, err_w, q_w, de_w, integ_w, offset_w,
     quadratic_always, alive) = params[:10]
    abs_err = abs(err)
    abs_q = abs(q)
    du = de - prev
    rate = abs(de) - abs(prev) if magnitude != 0.0 else abs(du)
    violated = rate > rate_limit
    bonus = 0.0
    near = False
    for j in range(err_bonuses.shape[0]):
        if abs_err < err_bonuses[j, 0]:
            bonus = bonus + err_bonuses[j, 1]
            near = True
    for j in range(q_bonuses.shape[0]):
        if abs_q < q_bonuses[j, 0]:
            bonus = bonus + q_bonuses[j, 1]
            near = True
    quad = (err_w * err) ** 2 + (q_w * q) ** 2
    if de_w != 0.0:
        quad = quad + (de_w * du) ** 2
    if integ_w != 0.0:
        quad = quad + (integ_w * integ) ** 2
    if offset_w != 0.0:
        quad = quad + (offset_w * (de - trim)) ** 2
    quad = -quad
    rate_term = rate_penalty if violated else 0.0
    if violated:
        bonus = 0.0
    if quadratic_always == 0.0 and (violated or near):
        quad = 0.0
    reward = rate_term + bonus + quad
    if alive != 0.0:
        reward = reward + alive
    return reward, rate_term, bonus, quad


@njit(cache=True)
def _reward_batch(err, q, de, prev, integ, trim, params, err_bonuses, q_bonuses, out):
    for i in range(err.shape[0]):
        outputs = reward_one(err[i], q[i], de[i], prev[i], integ[i], trim, params,
                             err_bonuses, q_bonuses)
        for j in range(N_REWARD_OUTPUTS):
            out[j, i] = outputs[j]


def reward_single(cfg: RewardConfig, err_rad: float, q_radps: float, delta_e_rad: float,
                  prev_delta_e_rad: float, error_integral_rads: float = 0.0,
                  trim_delta_e_rad: float = 0.0) -> tuple[float, float, float, float]:
    """The reward of one aircraft on plain floats (:func:`reward_one` for ``cfg``).

    :return: ``(reward, rate_penalty, bonus, quadratic)``; the alive term is
        ``cfg.alive_bonus``.
    """
    return reward_one(float(err_rad), float(q_radps), float(delta_e_rad),
                      float(prev_delta_e_rad), float(error_integral_rads),
                      float(trim_delta_e_rad), *cfg.kernel_arrays)


def compute_reward(cfg: RewardConfig, err_rad, q_radps, delta_e_rad, prev_delta_e_rad,
                   error_integral_rads=None, trim_delta_e_rad: float = 0.0,
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Reward (N,) and its paid terms {rate_penalty, bonus, quadratic, alive} (N,).

    ``err_rad`` = theta - theta_des [rad], ``q_radps`` [rad/s], elevator now and at the
    previous step [rad], optional ``error_integral_rads`` (needed when
    ``cfg.error_integral_weight`` is nonzero) and the trim elevator that
    ``cfg.elevator_offset_weight`` measures the elevator from. Arrays of shape (N,), or scalars
    broadcast (all scalars: (1,) arrays).
    """
    if cfg.error_integral_weight and error_integral_rads is None:
        raise ValueError("error_integral_weight is nonzero but error_integral_rads is None")
    integ = 0.0 if error_integral_rads is None else error_integral_rads
    arrays = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=np.float64))
                                   for v in (err_rad, q_radps, delta_e_rad, prev_delta_e_rad,
                                             integ)))
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(a).reshape(-1) for a in arrays]
    out = np.empty((N_REWARD_OUTPUTS, flat[0].size))
    _reward_batch(*flat, float(trim_delta_e_rad), *cfg.kernel_arrays, out)
    r, *parts = (row.reshape(shape) for row in out)
    parts.append(np.full(shape, cfg.alive_bonus))
    return r, dict(zip(TERM_NAMES, parts, strict=True))
