"""Tabular policies: greedy (``TabularQPolicy``) and fuzzy action assignment (``FAAPolicy``).

The Q-table is a float64 torch buffer ``q_table`` of shape ``(n_cells, n_actions)``, so SB3's
own ``save``/``load`` carry it in the policy's state dict. ``q_np`` is a numpy view of the very
same memory (``Tensor.numpy()`` on a CPU tensor shares storage), cached only while the buffer
is the same tensor and never copied: training and prediction work on numpy only, and a copy
(``copy.deepcopy``, pickle, cloudpickle) or a replaced buffer never leaves a stale view.
Tables whose entries would not fit in the available memory are refused at construction, and a
saved table with non-finite entries is refused by ``load`` (here and in ``TabularQ.load``).

``predict`` is pure numpy: observation -> cell -> action. It checks the observation first
(shape as SB3 does, numeric, finite for a ``Box``, integer and inside the space otherwise).
For a ``Box`` action space the action is the action-grid level; for ``Discrete`` it is the
index (plus ``start``), as an ``np.ndarray`` like DQN's (shape ``()`` for one observation).
Greedy ties are broken by the lowest index here, so ``predict`` is a fixed function of the
table; training breaks them at random (see ``sb3_tabq.tabular_q``).

How FAA flies a table is one validated frozen dataclass, :class:`FAAConfig`: ``FAAPolicy``
takes it, ``TabularQ(faa=...)`` keeps the model's, and the parameter files, the rl-zoo3
files and the tuning's search space write and read its fields, so an FAA setting is added
here only.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import warnings
from collections.abc import Mapping
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import is_vectorized_observation

from sb3_tabq.discretize import ActionGrid, BoxDiscretizer, Indexer, check_count
from sb3_tabq.faa_blend import MembershipLayout
from sb3_tabq.memory import check_fits_in_memory

SelfTabularQPolicy = TypeVar("SelfTabularQPolicy", bound="TabularQPolicy")
#: bytes per table entry: the float64 value, the bool visited flag and the int64 update count
BYTES_PER_ENTRY = 8 + 1 + 8


class TabularQPolicy(BasePolicy):
    """Greedy policy over a Q-table: ``a = argmax_a Q(cell(obs), a)`` (ties: lowest index).

    :param observation_space: observation space
    :param action_space: action space (``Discrete`` or ``Box``)
    :param lr_schedule: unused (SB3 signature); the algorithm applies the learning rate
    :param indexer: maps observations to table rows (see ``sb3_tabq.discretize``)
    :param action_grid: levels of a ``Box`` action space (``None`` for ``Discrete``)
    :param q_init: initial value of every table entry
    :param normalize_images: unused (SB3 signature: ``BasePolicy.save`` stores it)
    """

    q_table: th.Tensor
    visited: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule | None = None,
        indexer: Indexer | None = None,
        action_grid: ActionGrid | None = None,
        q_init: float = 0.0,
        normalize_images: bool = True,
    ) -> None:
        super().__init__(observation_space, action_space, normalize_images=normalize_images)
        if indexer is None:
            raise ValueError("TabularQPolicy needs an observation indexer")
        if isinstance(action_space, spaces.Box) and action_grid is None:
            raise ValueError("a Box action space needs an action grid")
        self.indexer = indexer
        self.action_grid = action_grid
        self.q_init = float(q_init)
        self.n_actions = action_grid.n_actions if action_grid is not None else int(action_space.n)
        self._action_start = int(getattr(action_space, "start", 0))
        check_fits_in_memory(indexer.n_cells * self.n_actions, BYTES_PER_ENTRY, "Q-table")
        self.register_buffer(
            "q_table", th.full((indexer.n_cells, self.n_actions), self.q_init, dtype=th.float64)
        )
        # which (cell, action) entries were ever updated: for the table-coverage statistic
        self.register_buffer("visited", th.zeros(indexer.n_cells * self.n_actions, dtype=th.bool))
        self._obs_ndim = len(observation_space.shape) if observation_space.shape else 0

    @property
    def q_np(self) -> np.ndarray:
        """The Q-table ``(n_cells, n_actions)`` as a numpy view of the ``q_table`` buffer."""
        return self._view("q_table")

    @property
    def visited_np(self) -> np.ndarray:
        """The flat ``visited`` flags as a numpy view of their buffer."""
        return self._view("visited")

    def _view(self, name: str) -> np.ndarray:
        """The numpy view of buffer ``name``, cached while the buffer is the same tensor
        (``.to()`` or an assignment replaces it; copies drop the cache in ``__setstate__``)."""
        tensor = self._buffers[name]
        cached = self.__dict__.get("_np_views", {}).get(name)
        if cached is None or cached[0] is not tensor:
            cached = (tensor, tensor.numpy())
            self.__dict__.setdefault("_np_views", {})[name] = cached
        return cached[1]

    def __getstate__(self) -> dict[str, Any]:
        state = dict(super().__getstate__())
        state.pop("_np_views", None)  # views of this object's memory: rebuilt on access
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        state.pop("_np_views", None)  # copy.deepcopy passes the copied (detached) views here
        super().__setstate__(state)

    @classmethod
    def load(
        cls: type[SelfTabularQPolicy], path: str, device: th.device | str = "cpu"
    ) -> SelfTabularQPolicy:
        """SB3 ``BasePolicy.load``, always onto the CPU (the table is numpy's memory).

        A file saved before the FAA settings became :class:`FAAConfig` (constructor keywords
        ``faa_sigma_scale``, ``faa_window``) loads with those values as its ``faa``.

        :param path: file written by ``BasePolicy.save``
        :param device: ignored (a warning if neither ``"cpu"`` nor ``"auto"``)
        :raises ValueError: if the saved table holds NaN or infinite entries
        """
        warn_if_not_cpu(device)
        # BasePolicy.load, with the saved constructor keywords of earlier versions folded
        saved = th.load(path, map_location="cpu", weights_only=False)
        data = fold_legacy_faa_keywords(saved["data"])
        if not issubclass(cls, FAAPolicy):
            data.pop("faa", None)  # a greedy policy does not fly FAA
        policy = cls(**data)
        policy.load_state_dict(saved["state_dict"])
        check_finite_table(policy.q_np)
        return policy

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            indexer=self.indexer,
            action_grid=self.action_grid,
            q_init=self.q_init,
        )
        return data

    # --- numpy core -----------------------------------------------------------------------
    def greedy_indices(self, cells: np.ndarray) -> np.ndarray:
        """:param cells: ``(N,)`` table rows
        :return: ``(N,)`` greedy action indices"""
        return self.q_np[cells].argmax(axis=1)

    def index_to_action(self, idx: np.ndarray) -> np.ndarray:
        """Env actions for action indices: grid levels ``(N, *shape)`` (Box) or ``(N,)`` ints."""
        if self.action_grid is None:
            return idx + self._action_start if self._action_start else idx
        acts = self.action_grid.levels[idx].astype(self.action_space.dtype, copy=False)
        return acts.reshape((-1, *self.action_space.shape))

    def action_to_index(self, actions: np.ndarray) -> np.ndarray:
        """Action indices for env actions (nearest grid level for a Box)."""
        if self.action_grid is None:
            return np.asarray(actions, dtype=np.int64).reshape(-1) - self._action_start
        return self.action_grid.nearest(np.asarray(actions).reshape(len(actions), -1))

    def _batch(self, observation: Any) -> tuple[np.ndarray, bool]:
        """Return checked ``(N, ...)`` observations and whether the input was already batched.

        :raises ValueError: for a shape that is neither the space's nor a batch of it (SB3's
            message), a non-numeric observation, NaN or inf, or a discrete value outside the
            space
        """
        obs = np.asarray(observation)
        if obs.dtype.kind not in "biuf":
            raise ValueError(f"the observation must be numeric, got dtype {obs.dtype} ({obs!r})")
        vectorized = is_vectorized_observation(obs, self.observation_space)
        if not vectorized:
            obs = obs[None]
        check_observations(obs, self.observation_space)
        return obs, vectorized

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Policy on a batch: ``(env actions, action indices)``. FAA overrides this."""
        idx = self.greedy_indices(self.indexer.index(obs))
        return self.index_to_action(idx), idx

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3 ``predict``: the policy's action for one observation or a batch.

        The policy itself is deterministic; ``TabularQ.predict(deterministic=False)`` adds
        epsilon-greedy exploration.

        :param observation: one observation or a batch ``(N, ...)``
        :param state: unused (no recurrent state), returned as is
        :param episode_start: unused
        :param deterministic: unused here
        :return: ``(action, state)``; the action has no batch dimension for one observation
        """
        if isinstance(observation, tuple) and len(observation) == 2 and isinstance(
            observation[1], dict
        ):
            super().predict(observation)  # SB3's own "mixing Gym API" ValueError
        obs, vectorized = self._batch(observation)
        actions, _ = self.act(obs)
        actions = np.asarray(actions).reshape((-1, *self.action_space.shape))
        if not vectorized:
            actions = actions.squeeze(axis=0)  # as SB3: an array, () for a Discrete action
        return actions, state

    def _predict(self, observation: th.Tensor, deterministic: bool = False) -> th.Tensor:
        actions, _ = self.act(observation.cpu().numpy())
        return th.as_tensor(actions)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)

    # --- tables for inspection ----------------------------------------------------------------
    def greedy_action_values(self) -> np.ndarray:
        """Greedy action per cell as the value sent to the env: ``(n_cells, act_dim)`` for a
        Box (grid level), ``(n_cells, 1)`` action index for Discrete."""
        idx = self.q_np.argmax(axis=1)
        if self.action_grid is None:
            return (idx + self._action_start)[:, None].astype(np.float64)
        return self.action_grid.levels[idx]

    def value_table(self) -> np.ndarray:
        """``max_a Q`` per cell, shaped like the observation grid."""
        return self.q_np.max(axis=1).reshape(self.indexer.shape)


def check_finite_table(q: np.ndarray) -> None:
    """Raise ``ValueError`` naming the first non-finite entry of a ``(n_cells, k)`` table."""
    if np.isfinite(q).all():
        return
    bad = np.argwhere(~np.isfinite(q))
    cell, action = (int(v) for v in bad[0])
    raise ValueError(
        f"the Q-table holds {len(bad)} non-finite entries (first: {q[cell, action]} at cell "
        f"{cell}, action {action}); the file is corrupt or was saved from a diverged run"
    )


def check_observations(obs: np.ndarray, space: spaces.Space) -> None:
    """Raise ``ValueError`` unless a batch ``(N, ...)`` of observations lies in ``space``'s
    domain: finite for a ``Box``, integers inside the space for ``Discrete``/``MultiDiscrete``.
    """
    if isinstance(space, spaces.Box):
        if not np.isfinite(obs).all():
            raise ValueError(f"the observation must be finite, got {obs.tolist()}")
        return
    if isinstance(space, spaces.Discrete):
        low, high = int(space.start), int(space.start) + int(space.n) - 1
    else:  # MultiDiscrete
        low = np.asarray(space.start)
        high = low + space.nvec - 1
    if obs.dtype.kind == "f" and not (np.isfinite(obs).all() and (obs == np.round(obs)).all()):
        raise ValueError(f"a discrete observation must be an integer, got {obs.tolist()}")
    if ((obs < low) | (obs > high)).any():
        raise ValueError(
            f"observation {obs.tolist()} lies outside the observation space {space}"
        )


def warn_if_not_cpu(device: th.device | str) -> None:
    """Warn that the tabular method ignores ``device`` unless it is ``"cpu"`` or ``"auto"``."""
    name = device.type if isinstance(device, th.device) else str(device)
    if name not in ("cpu", "auto"):
        warnings.warn(
            f"device={device!r} is ignored: the tabular method runs on the CPU (numpy)",
            UserWarning,
            stacklevel=3,
        )


@dataclasses.dataclass(frozen=True)
class FAAConfig:
    """How fuzzy action assignment flies a table: the settings of :class:`FAAPolicy`.

    ``TabularQ(faa=...)`` takes one (or a dict of its fields) and uses it wherever FAA acts:
    the ``"FAAPolicy"`` policy, ``TabularQ.faa_policy()`` and ``train_with_faa``. Every field
    is checked here, at construction.

    :param sigma_scale: membership sigma as a fraction of the cell width (the paper's 0.5,
        "half the cell width"; larger blends more neighbours, smoother output)
    :param window: consider only cells within this many cells of the observation's cell in
        each dimension (``None``: all cells)
    :raises ValueError: naming the field (a string for a number, a width <= 0, a window < 0)
    """

    sigma_scale: float = 0.5
    window: int | None = None

    def __post_init__(self) -> None:
        scale = self.sigma_scale
        if isinstance(scale, (bool, np.bool_)) or not isinstance(scale, numbers.Real):
            raise ValueError(f"FAAConfig.sigma_scale must be a number, got {scale!r}")
        if not (math.isfinite(scale) and scale > 0.0):
            raise ValueError(f"FAAConfig.sigma_scale must be finite and > 0, got {scale}")
        object.__setattr__(self, "sigma_scale", float(scale))
        if self.window is not None:
            window = check_count(self.window, "FAAConfig.window (cells, or None: all)", 0)
            object.__setattr__(self, "window", window)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The settings, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_value(cls, value: FAAConfig | Mapping[str, Any] | None) -> FAAConfig:
        """An ``FAAConfig`` from itself, a dict of its fields (a parameter or rl-zoo3 file's
        form) or ``None`` (the defaults).

        :raises ValueError: for another type or an unknown field (the message lists them)
        """
        if value is None:
            return cls()
        if isinstance(value, cls):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"faa must be an FAAConfig, a dict of its fields "
                             f"{list(cls.field_names())} or None, got {value!r}")
        return cls().replace(**value)

    def replace(self, **changes: Any) -> FAAConfig:
        """A copy with ``changes`` (field values) applied, checked like a new one.

        :raises ValueError: for an unknown field (the message lists the valid ones)
        """
        unknown = sorted(set(changes) - set(self.field_names()))
        if unknown:
            raise ValueError(f"unknown FAA setting(s) {unknown}; valid: "
                             f"{list(self.field_names())}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain data (JSON, YAML); :meth:`from_value` reads it back."""
        return dataclasses.asdict(self)


#: constructor keywords of earlier versions -> the ``FAAConfig`` field that replaced each
LEGACY_FAA_KEYWORDS = {"faa_sigma_scale": "sigma_scale", "faa_window": "window"}


def fold_legacy_faa_keywords(kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """``kwargs`` with the FAA keywords of earlier versions folded into ``faa``: what a zip,
    a policy file or a parameter file saved before :class:`FAAConfig` holds. Fields given
    in ``faa`` win over the old keywords.

    :param kwargs: saved keywords or attributes
    :return: a new dict without the old keywords (unchanged when it has none)
    """
    out = dict(kwargs)
    old = {LEGACY_FAA_KEYWORDS[k]: out.pop(k) for k in LEGACY_FAA_KEYWORDS if k in out}
    if old:
        given = out.get("faa")
        given = given.to_dict() if isinstance(given, FAAConfig) else dict(given or {})
        out["faa"] = FAAConfig.from_value({**old, **given})
    return out


def check_no_legacy_faa_keywords(kwargs: Mapping[str, Any], where: str) -> None:
    """Refuse the FAA keywords of earlier versions, naming their new place.

    :param kwargs: the keywords given
    :param where: the call they were given to (for the message)
    :raises ValueError: if one is present
    """
    old = [k for k in LEGACY_FAA_KEYWORDS if k in kwargs]
    if old:
        new = ", ".join(f"{LEGACY_FAA_KEYWORDS[k]}=..." for k in old)
        raise ValueError(f"{where} no longer takes {old}: the FAA settings are one object, "
                         f"faa=FAAConfig({new}) (or faa={{...}} with those fields)")


class FAAPolicy(TabularQPolicy):
    """Fuzzy action assignment (paper Eqs. 15-16).

    For a ``Box`` observation the action is the membership-weighted mean of the greedy action
    values of the cells: ``a = sum_c MF_c a*(c) / sum_c MF_c``, with the separable Gaussian
    ``MF_c = prod_d exp(-0.5 ((x_d - centre_cd) / sigma_cd)^2)`` and ``sigma = half the cell
    width`` (``faa.sigma_scale`` times the width; 0.5 is the paper's). Centres and widths
    come from ``BoxDiscretizer.membership_params`` (outer catch-all
    cells take their neighbour's width, see there).

    Cost: per dimension an ``(N, n_bins_d)`` membership matrix, then contraction with the
    greedy-value table one dimension at a time (``N * n_cells * act_dim`` flops). Memberships
    are normalised per dimension by their maximum in log space before ``exp``; the factor
    cancels in the ratio, and far from every centre the nearest cell keeps weight 1 instead of
    underflowing to 0/0.

    For a ``Discrete`` action space the membership-weighted vote over the greedy actions picks
    the action. For ``Discrete``/``MultiDiscrete`` observations there are no neighbours to blend:
    FAA equals the greedy policy.

    :param args: as :class:`TabularQPolicy`
    :param faa: the FAA settings (:class:`FAAConfig` or a dict of its fields; ``None``: the
        paper's)
    :param kwargs: as :class:`TabularQPolicy`
    """

    def __init__(
        self, *args: Any, faa: FAAConfig | Mapping[str, Any] | None = None, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        self.faa = FAAConfig.from_value(faa)
        if isinstance(self.indexer, BoxDiscretizer):
            self._centres, widths = self.indexer.membership_params()
            self._sigmas = [self.faa.sigma_scale * w for w in widths]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "faa": self.faa}

    def memberships(self, obs: np.ndarray) -> list[np.ndarray]:
        """Per-dimension memberships ``(N, n_bins_d)`` of a batch of Box observations,
        each scaled so that its largest entry is 1."""
        obs = np.asarray(obs, dtype=np.float64).reshape(-1, self.indexer.obs_dim)
        window = self.faa.window
        near = self.indexer.index_per_dim(obs) if window is not None else None
        out = []
        for d, (c, s) in enumerate(zip(self._centres, self._sigmas, strict=True)):
            logm = -0.5 * ((obs[:, d, None] - c[None, :]) / s[None, :]) ** 2
            if near is not None:
                far = np.abs(np.arange(len(c))[None, :] - near[d][:, None]) > window
                logm[far] = -np.inf
            logm -= logm.max(axis=1, keepdims=True)
            out.append(np.exp(logm))
        return out

    def blend(self, obs: np.ndarray, table: np.ndarray) -> np.ndarray:
        """Membership-weighted mean over cells of a per-cell table (compiled:
        :func:`sb3_tabq.faa_blend.blend_box`, the maths of :meth:`memberships` and a
        contraction one dimension at a time).

        :param obs: ``(N, d)`` Box observations
        :param table: ``(n_cells, m)`` values per cell, or ``(k, n_cells, m)``: one table per
            ``N // k`` consecutive rows
        :return: ``(N, m)``
        """
        table = np.asarray(table)
        rows = None if table.ndim == 2 else np.asarray(obs).shape[0] // max(len(table), 1)
        return self.membership_layout().blend(obs, table, self.faa.window, rows)

    def membership_layout(self) -> MembershipLayout:
        """The memberships' centres, sigmas and inner edges as the compiled blend reads them
        (built once)."""
        cached = self.__dict__.get("_membership_layout")
        if cached is None or cached[0] is not self._sigmas:  # rebuilt for new sigmas
            cached = (self._sigmas, MembershipLayout(self._centres, self._sigmas,
                                                     self.indexer._inner))
            self.__dict__["_membership_layout"] = cached
        return cached[1]

    def act(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(self.indexer, BoxDiscretizer):
            return super().act(obs)
        greedy = self.q_np.argmax(axis=1)
        if self.action_grid is None:
            votes = self.blend(obs, np.eye(self.n_actions)[greedy])
            idx = votes.argmax(axis=1)
            return self.index_to_action(idx), idx
        acts = self.blend(obs, self.action_grid.levels[greedy])
        low = self.action_space.low.reshape(-1)
        high = self.action_space.high.reshape(-1)
        acts = np.clip(acts, low, high)  # a convex mean stays inside; clip float round-off
        idx = self.action_grid.nearest(acts)
        acts = acts.astype(self.action_space.dtype, copy=False)
        return acts.reshape((-1, *self.action_space.shape)), idx
