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

__all__ = [
    "RATE_MODES",
    "TERM_NAMES",
    "REWARD_PRESETS",
    "RewardConfig",
    "compute_reward",
    "reward_single",
    "get_reward_config",
]

RATE_MODES = ("magnitude", "absolute")
TERM_NAMES = ("rate_penalty", "bonus", "quadratic", "alive")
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
        # (threshold in rad, scaled bonus) pairs, kept off the fields (asdict, eq, repr)
        s = self.bonus_scale
        compiled = (
            tuple((math.radians(t), s * b)
                  for t, b in zip(self.err_thresholds_deg, self.err_bonuses, strict=True)),
            tuple((math.radians(t), s * b)
                  for t, b in zip(self.q_thresholds_degps, self.q_bonuses, strict=True)),
        )
        object.__setattr__(self, "_compiled", compiled)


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


def _is_single(x) -> bool:
    return x.size == 1 if isinstance(x, np.ndarray) else isinstance(x, (float, int))


def _item(x) -> float:
    return x.item() if isinstance(x, np.ndarray) else float(x)


def _where_scalar(cond, a, b):
    return a if cond else b


def _reward_core(cfg: RewardConfig, err, q, de, prev, integ, where, trim=0.0):
    """The reward, written once for numpy arrays (where=np.where) and Python floats."""
    err_bonus, q_bonus = cfg._compiled
    abs_err = abs(err)
    abs_q = abs(q)
    du = de - prev
    rate = abs(de) - abs(prev) if cfg.rate_mode == "magnitude" else abs(du)
    violated = rate > cfg.rate_limit_rad
    bonus = 0.0
    near = False
    for thr, b in err_bonus:
        hit = abs_err < thr
        bonus = bonus + hit * b
        near = near | hit
    for thr, b in q_bonus:
        hit = abs_q < thr
        bonus = bonus + hit * b
        near = near | hit
    quad = (cfg.err_weight * err) ** 2 + (cfg.q_weight * q) ** 2
    if cfg.delta_e_change_weight:
        quad = quad + (cfg.delta_e_change_weight * du) ** 2
    if cfg.error_integral_weight:
        quad = quad + (cfg.error_integral_weight * integ) ** 2
    if cfg.elevator_offset_weight:
        quad = quad + (cfg.elevator_offset_weight * (de - trim)) ** 2
    quad = -quad
    rate_term = where(violated, cfg.rate_penalty, 0.0)
    bonus = where(violated, 0.0, bonus)
    if not cfg.quadratic_always:
        quad = where(violated | near, 0.0, quad)
    reward = rate_term + bonus + quad
    if cfg.alive_bonus:
        reward = reward + cfg.alive_bonus
    return reward, rate_term, bonus, quad


def reward_single(cfg: RewardConfig, err_rad: float, q_radps: float, delta_e_rad: float,
                  prev_delta_e_rad: float, error_integral_rads: float = 0.0,
                  trim_delta_e_rad: float = 0.0) -> tuple[float, float, float, float]:
    """The reward of one aircraft on plain floats (the single env's fast path).

    Same source and arguments as :func:`compute_reward` (``_reward_core``).

    :return: ``(reward, rate_penalty, bonus, quadratic)``; the alive term is
        ``cfg.alive_bonus``.
    """
    return _reward_core(cfg, err_rad, q_radps, delta_e_rad, prev_delta_e_rad,
                        error_integral_rads, _where_scalar, trim_delta_e_rad)


def compute_reward(cfg: RewardConfig, err_rad, q_radps, delta_e_rad, prev_delta_e_rad,
                   error_integral_rads=None, trim_delta_e_rad: float = 0.0,
                   ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Reward (N,) and its paid terms {rate_penalty, bonus, quadratic, alive} (N,).

    ``err_rad`` = theta - theta_des [rad], ``q_radps`` [rad/s], elevator now and at the
    previous step [rad], optional ``error_integral_rads`` (needed when
    ``cfg.error_integral_weight`` is nonzero) and the trim elevator that
    ``cfg.elevator_offset_weight`` measures the elevator from. Arrays of shape (N,), or scalars
    broadcast. When every input holds one value (N = 1, or plain floats) a Python-float
    path written from the same source (``_reward_core``) returns (1,) arrays.
    """
    if cfg.error_integral_weight and error_integral_rads is None:
        raise ValueError("error_integral_weight is nonzero but error_integral_rads is None")
    if (_is_single(err_rad) and _is_single(q_radps) and _is_single(delta_e_rad)
            and _is_single(prev_delta_e_rad)
            and (error_integral_rads is None or _is_single(error_integral_rads))):
        integ = 0.0 if error_integral_rads is None else _item(error_integral_rads)
        r, rt, b, qd = _reward_core(cfg, _item(err_rad), _item(q_radps), _item(delta_e_rad),
                                    _item(prev_delta_e_rad), integ, _where_scalar,
                                    trim_delta_e_rad)
        out = np.array((r, rt, b, qd, cfg.alive_bonus))
        return out[0:1], {TERM_NAMES[0]: out[1:2], TERM_NAMES[1]: out[2:3],
                          TERM_NAMES[2]: out[3:4], TERM_NAMES[3]: out[4:5]}
    err = np.asarray(err_rad, dtype=float)
    q = np.asarray(q_radps, dtype=float)
    de = np.asarray(delta_e_rad, dtype=float)
    prev = np.asarray(prev_delta_e_rad, dtype=float)
    integ = 0.0 if error_integral_rads is None else np.asarray(error_integral_rads, dtype=float)
    r, rt, b, qd = _reward_core(cfg, err, q, de, prev, integ, np.where, trim_delta_e_rad)
    parts = (rt, b, qd, np.full(r.shape, cfg.alive_bonus))
    terms = {name: v if v.shape == r.shape else np.broadcast_to(v, r.shape).copy()
             for name, v in zip(TERM_NAMES, parts, strict=True)}
    return r, terms
