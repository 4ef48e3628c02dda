"""``TabularQ``: Watkins Q-learning as a Stable-Baselines3 algorithm.

One-step, off-policy Q-learning (Watkins 1992) on a table of ``(cell, action)`` values::

    td     = r + gamma * (1 - terminated) * max_a' Q(s', a') - Q(s, a)
    Q(s,a) += alpha * td

with epsilon-greedy exploration; epsilon and alpha are SB3 schedules of the training progress.
Truncated episodes (time limits) bootstrap from ``infos[i]["terminal_observation"]``; terminated
ones do not.

Batched update rule (any ``n_envs``): all TD errors of one vectorised step are computed from the
table as it was before the step. The ``n`` envs that hit the same ``(cell, action)`` in the same
step have their TD errors averaged, and the entry gets one update of that mean:

* ``duplicate_update="compound"`` (default): ``Q += (1 - (1 - alpha)^n) * mean(td)``, which is
  exactly what ``n`` sequential updates would do if the ``n`` targets were all equal to their
  mean. A batch of 4096 envs therefore learns about as much per env step as one env does;
* ``duplicate_update="mean"``: ``Q += alpha * mean(td)``, one plain update per step and entry,
  whatever ``n`` is (a batch then learns per *vectorised* step, which is slow for large ``n``).

Either way an entry never moves past the mean target (summing the ``n`` updates would multiply
the step by ``n`` and diverge for ``alpha * n > 2``), and with ``n_envs=1`` both rules are exactly
sequential Q-learning.

The training loop is a lean ``learn`` on ``BaseAlgorithm`` (as sb3-contrib's ARS does):
callbacks every vectorised step, episode statistics only for envs that are done. Its work per
vectorised step is compiled with numba (``@njit(cache=True)``): the cells of the observations
(:func:`sb3_tabq.discretize.box_cells`), epsilon-greedy (:mod:`sb3_tabq.exploration`) and the
TD errors with the update (:mod:`sb3_tabq.td_update`), one call each, whatever the env. With
one env and the greedy behaviour policy it runs on Python scalars instead
(``_learn_one_env``): the same draws, the same compiled one-env functions, so the same table
bit for bit.

The array protocol (optional): a VecEnv whose *class* defines
``step_arrays(actions) -> (obs, rewards, dones, infos, truncated, step_obs)`` is stepped
through it instead of ``step``: the same step, with ``truncated`` ``(N,)`` and the observations
before the auto-reset ``step_obs`` ``(N, d)`` as arrays (so nothing reads N info dicts), and
``infos`` any sequence of the N info dicts (``envs.ChakaPitchVecEnv`` makes them only when
read). It is looked up on the class, so a wrapper (``VecMonitor``, ``VecNormalize``) is
stepped through its own ``step``. Callbacks see the same ``dones``, ``rewards``, ``infos``
either way.

Greedy ties are broken uniformly at random during training (an untried state otherwise always
takes action 0, and with all-equal values, as in FrozenLake before the goal is first reached,
nothing is learned). No extra random number is drawn: the one uniform ``u`` per env that decides
exploration gives, when ``u >= epsilon``, ``(u - epsilon) / (1 - epsilon)``, itself uniform on
[0, 1), which picks among the maximal actions. Runs stay reproducible from the seed and a
resumed run continues bit for bit. ``predict`` breaks ties by the lowest index, so it is a
fixed function of the table.

Nothing non-finite enters the table: a NaN or infinite reward, a TD error that overflows, and
a learning rate or epsilon outside [0, 1] (schedules are checked at each use, not only at the
11 points probed at construction) raise ``ValueError`` naming the step and env. The check is
part of the compiled TD step: a non-finite TD error leaves the table untouched and is explained
in Python.
"""

from __future__ import annotations

import inspect
import math
import numbers
import pathlib
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm, maybe_make_env
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, safe_mean
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_wrapper

from sb3_tabq.discretize import (
    cell_function,
    check_count,
    check_spaces,
    make_action_grid,
    make_indexer,
)
from sb3_tabq.exploration import epsilon_greedy_actions, epsilon_greedy_one, row_max
from sb3_tabq.persistence import atomic_save, check_is_tabular_q_zip
from sb3_tabq.policies import (
    LEGACY_FAA_KEYWORDS,
    FAAConfig,
    FAAPolicy,
    TabularQPolicy,
    check_finite_table,
    check_no_legacy_faa_keywords,
    fold_legacy_faa_keywords,
    warn_if_not_cpu,
)
from sb3_tabq.schedules import (
    EXPLORATION_KEYWORDS,
    LEARNING_RATE_KEYWORDS,
    check_schedule,
    resolve_schedule_keywords,
    schedule_from_keywords,
)
from sb3_tabq.td_update import td_step

SelfTabularQ = TypeVar("SelfTabularQ", bound="TabularQ")
DUPLICATE_UPDATES = ("compound", "mean")


class TabularQ(BaseAlgorithm):
    """Tabular Q-learning (Watkins) with optional fuzzy action assignment (FAA).

    :param policy: ``"TabularQPolicy"`` (greedy, default), ``"FAAPolicy"`` or a policy class
    :param env: the environment (gymnasium Env, VecEnv or registered id)
    :param learning_rate: alpha, a float or a schedule of ``progress_remaining``; in [0, 1]
        (``None``: 0.1, or the ``learning_rate_*`` schedule below)
    :param gamma: discount factor in [0, 1]
    :param epsilon: exploration rate, a float or a schedule; in [0, 1] (``None``: 0.1, or the
        ``exploration_*`` schedule below)
    :param exploration_initial_eps: as in DQN: epsilon at the start of training; with
        ``exploration_final_eps`` (and optionally ``exploration_fraction``) it replaces ``epsilon``
    :param exploration_final_eps: epsilon from ``exploration_fraction`` of training on
    :param exploration_fraction: fraction of training in (0, 1] over which epsilon moves
        linearly from the initial to the final value (default 1.0: the whole training)
    :param learning_rate_initial: the same for alpha: its value at the start of training
    :param learning_rate_final: alpha from ``learning_rate_fraction`` of training on
    :param learning_rate_fraction: fraction of training over which alpha moves (default 1.0)
    :param obs_edges: Box observations: bin edges per dimension (an entry ``None`` means
        ``n_bins`` uniform bins between that dimension's finite bounds), or a ``BoxDiscretizer``
    :param n_bins: uniform bins per dimension where no edges are given
    :param action_levels: Box actions: the levels ``(K,)`` or ``(K, act_dim)``, or an ``ActionGrid``
    :param n_action_levels: uniform levels per action dimension when ``action_levels`` is None
    :param q_init: initial value of every table entry
    :param train_with_faa: choose the exploiting action with FAA during training (paper's
        pseudocode). For a Box action the FAA action is sent to the env and the TD update uses
        the nearest grid level.
    :param faa: how FAA flies the table, wherever it does (the ``"FAAPolicy"`` policy,
        :meth:`faa_policy`, ``train_with_faa``): an :class:`~sb3_tabq.policies.FAAConfig`
        or a dict of its fields (``{"sigma_scale": 0.5, "window": None}``); ``None``: the
        paper's. Saved with the model. (The keywords of earlier versions,
        ``faa_sigma_scale`` and ``faa_window``, are refused naming this one; zips saved
        with them load with their values.)
    :param duplicate_update: how envs that hit the same entry in one vectorised step combine:
        ``"compound"`` (default) or ``"mean"`` (see the module docstring)
    :param stats_window_size: episodes averaged for ``rollout/ep_rew_mean``
    :param tensorboard_log: TensorBoard log directory (None: no TensorBoard)
    :param policy_kwargs: extra keyword arguments of the policy (the FAA settings are
        ``faa``, not a policy keyword: they also shape :meth:`faa_policy`)
    :param verbose: 0 silent, 1 training logs to stdout
    :param seed: seed of the exploration RNG, the env and the action space
    :param device: ignored: the table always lives on the CPU (a warning unless "cpu"/"auto")
    :param _init_setup_model: build the table at construction (False only when loading)
    """

    policy_aliases: ClassVar[dict[str, type[TabularQPolicy]]] = {
        "TabularQPolicy": TabularQPolicy,
        "FAAPolicy": FAAPolicy,
    }
    policy: TabularQPolicy

    def __new__(cls, *args: Any, **kwargs: Any) -> TabularQ:
        # before __init__, whose TypeError would not say where the old keywords went
        check_no_legacy_faa_keywords(kwargs, "TabularQ")
        return super().__new__(cls)

    def __init__(
        self,
        policy: str | type[TabularQPolicy] = "TabularQPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule | None = None,
        gamma: float = 0.99,
        epsilon: float | Schedule | None = None,
        exploration_initial_eps: float | None = None,
        exploration_final_eps: float | None = None,
        exploration_fraction: float | None = None,
        learning_rate_initial: float | None = None,
        learning_rate_final: float | None = None,
        learning_rate_fraction: float | None = None,
        obs_edges: Sequence[Any] | None = None,
        n_bins: int | Sequence[int] = 10,
        action_levels: Any | None = None,
        n_action_levels: int = 11,
        q_init: float = 0.0,
        train_with_faa: bool = False,
        faa: FAAConfig | Mapping[str, Any] | None = None,
        duplicate_update: str = "compound",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "cpu",
        _init_setup_model: bool = True,
    ) -> None:
        warn_if_not_cpu(device)
        # DQN-style keywords, so that YAML files (rl-zoo3) can write linear schedules.
        learning_rate = schedule_from_keywords(
            learning_rate, learning_rate_initial, learning_rate_final, learning_rate_fraction,
            LEARNING_RATE_KEYWORDS, default=0.1,
        )
        epsilon = schedule_from_keywords(
            epsilon, exploration_initial_eps, exploration_final_eps, exploration_fraction,
            EXPLORATION_KEYWORDS, default=0.1,
        )
        check_keywords({"learning_rate": learning_rate, "epsilon": epsilon, "gamma": gamma,
                        "q_init": q_init, "faa": faa, "policy_kwargs": policy_kwargs,
                        "seed": seed, "duplicate_update": duplicate_update,
                        "n_action_levels": n_action_levels,
                        "stats_window_size": stats_window_size})
        seed = None if seed is None else int(seed)  # random.seed refuses numpy integers
        if _init_setup_model:
            if env is None:
                raise ValueError("TabularQ needs an env (use TabularQ.load to restore a model)")
            env = maybe_make_env(env, verbose)
            check_spaces(env.observation_space, env.action_space)
        super().__init__(
            policy,
            env,
            learning_rate,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device="cpu",
            support_multi_env=True,
            seed=seed,
        )
        self.gamma = float(gamma)
        self.epsilon = epsilon
        self.obs_edges = obs_edges
        self.n_bins = n_bins
        self.action_levels = action_levels
        self.n_action_levels = check_count(n_action_levels, "n_action_levels")
        self.q_init = float(q_init)
        self.train_with_faa = bool(train_with_faa)
        # None only while SB3's load builds the model: _setup_model takes the saved one
        self.faa = FAAConfig.from_value(faa) if faa is not None or _init_setup_model else None
        self.duplicate_update = duplicate_update
        self.exploration_rate = 0.0
        self._rng: np.random.Generator | None = None
        self._next_log_episode = 0
        self._td_abs_sum = 0.0
        self._td_count = 0
        if _init_setup_model:
            self._setup_model()

    # --- construction ---------------------------------------------------------------------
    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.exploration_schedule = FloatSchedule(self.epsilon)
        self.exploration_rate = self.exploration_schedule(self._current_progress_remaining)
        self._restore_faa()
        self.policy = self._make_policy(self.policy_class)
        if self._rng is None:  # fresh model; a loaded one keeps its saved RNG state
            self._rng = np.random.default_rng(self.seed)
            self.set_random_seed(self.seed)
        if getattr(self, "_predict_rng", None) is None:  # separate: predict() never shifts training
            self._predict_rng = np.random.default_rng(None if self.seed is None else self.seed + 1)
        self._faa_helper = self.policy if isinstance(self.policy, FAAPolicy) else self.faa_policy()

    def _restore_faa(self) -> None:
        """The FAA settings of a loaded model: those given to ``load``, else the saved ones
        (a zip saved before ``FAAConfig`` holds them as ``faa_sigma_scale``/``faa_window``)."""
        saved = fold_legacy_faa_keywords(
            {k: self.__dict__.pop(k) for k in LEGACY_FAA_KEYWORDS if k in self.__dict__})
        self.faa = FAAConfig.from_value(self.faa if self.faa is not None else saved.get("faa"))

    def _make_policy(self, policy_class: type[TabularQPolicy], **overrides: Any) -> TabularQPolicy:
        """A fresh policy of ``policy_class`` on this model's spaces (``overrides``: its kwargs;
        an FAA policy gets the model's ``faa`` unless they give one)."""
        indexer = make_indexer(self.observation_space, self.obs_edges, self.n_bins)
        grid = make_action_grid(self.action_space, self.action_levels, self.n_action_levels)
        faa = {"faa": self.faa} if issubclass(policy_class, FAAPolicy) else {}
        return policy_class(
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            indexer=indexer,
            action_grid=grid,
            q_init=self.q_init,
            **{**faa, **self.policy_kwargs, **overrides},
        )

    def set_random_seed(self, seed: int | None = None) -> None:
        """Seed the exploration RNG, the action space and the env (SB3 semantics).

        :param seed: the seed (None: do nothing)
        """
        if seed is None:
            return
        super().set_random_seed(seed)
        self._rng = np.random.default_rng(seed)
        self._predict_rng = np.random.default_rng(seed + 1)

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, then a refusal of observation normalisation (see below)."""
        vec_env = BaseAlgorithm._wrap_env(env, verbose, monitor_wrapper)
        check_no_obs_normalization(vec_env)
        return vec_env

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_faa_helper", "_counts", "_action_table"]

    # --- policies --------------------------------------------------------------------------
    def _policy_class_of(self, policy: str | type[TabularQPolicy]) -> type[TabularQPolicy]:
        return self._get_policy_from_name(policy) if isinstance(policy, str) else policy

    def set_policy(self, policy: str | type[TabularQPolicy]) -> None:
        """Switch the prediction policy (e.g. to ``"FAAPolicy"``) keeping the learned table.

        :param policy: a policy alias or class
        """
        new = self._make_policy(self._policy_class_of(policy))
        new.load_state_dict(self.policy.state_dict())
        self.policy_class = type(new)
        self.policy = new
        self._faa_helper = new if isinstance(new, FAAPolicy) else self.faa_policy()

    def faa_policy(
        self, faa: FAAConfig | Mapping[str, Any] | None = None, **changes: Any
    ) -> FAAPolicy:
        """An ``FAAPolicy`` that shares this model's Q-table (no copy; later training shows),
        so a table trained greedy flies with FAA settings chosen now.

        :param faa: the settings (an ``FAAConfig`` or a dict of its fields; ``None``: the
            model's ``faa``)
        :param changes: fields to change on top of those, e.g. ``sigma_scale=1.0``
        :raises ValueError: for an unknown field or a bad value (the message names it)
        """
        config = self.faa if faa is None else FAAConfig.from_value(faa)
        helper = self._make_policy(FAAPolicy, faa=config.replace(**changes))
        helper.q_table = self.policy.q_table
        helper.visited = self.policy.visited
        return helper

    @property
    def q_table(self) -> np.ndarray:
        """The Q-table ``(n_cells, n_actions)`` as a numpy view of the policy's buffer."""
        return self.policy.q_np

    # --- acting --------------------------------------------------------------------------------
    def _explore(self, obs: np.ndarray, cells: np.ndarray, eps: float
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Epsilon-greedy over a batch: ``(env actions, action indices)``.

        One uniform draw per env decides all (:mod:`sb3_tabq.exploration`): ``u < eps``
        explores, and then ``u / eps`` is itself uniform on [0, 1), which picks the random
        action; otherwise ``(u - eps) / (1 - eps)`` is, which breaks a tie among the maximal
        actions (or, with ``train_with_faa``, the FAA policy chooses).
        """
        pol = self.policy
        k = pol.n_actions
        u = self._rng.random(len(cells))
        if self.train_with_faa:
            explore = u < eps
            acts, idx = self._faa_helper.act(obs)
            if explore.any():
                r = np.minimum((u[explore] * (k / eps)).astype(np.int64), k - 1)
                idx = idx.copy()
                idx[explore] = r
                acts = acts.copy()
                acts[explore] = pol.index_to_action(r)
            return acts, idx
        table = self._action_table
        idx = np.empty(len(cells), dtype=np.int64)
        acts = np.empty((len(cells), *table.shape[1:]), dtype=table.dtype)
        epsilon_greedy_actions(pol.q_np, cells, u, eps, table.reshape(len(table), -1), idx,
                               acts.reshape(len(cells), -1))
        return acts, idx

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The policy's action; with ``deterministic=False`` each observation independently
        takes a random grid action with probability ``exploration_rate`` (as DQN does).

        :param observation: one observation or a batch
        :param state: unused (returned as is)
        :param episode_start: unused
        :param deterministic: no exploration when True
        :return: ``(action, state)``
        """
        actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        if deterministic or self.exploration_rate <= 0.0:
            return actions, state
        batch = np.asarray(actions).reshape((-1, *self.action_space.shape))
        explore = self._predict_rng.random(len(batch)) < self.exploration_rate
        if explore.any():
            rand = self._predict_rng.integers(self.policy.n_actions, size=int(explore.sum()))
            batch = batch.copy()
            batch[explore] = self.policy.index_to_action(rand)
        return batch.reshape(np.shape(actions)), state

    # --- training ----------------------------------------------------------------------------
    def _bootstrap_cells(self, next_cells: np.ndarray, dones: np.ndarray,
                         infos: Sequence[dict[str, Any]], truncated: np.ndarray | None,
                         step_obs: np.ndarray | None) -> np.ndarray:
        """The cell each env bootstraps from: ``s'``, none (-1) where terminated, the last
        observation's where truncated; counts the finished episodes.

        :param truncated: ``(N,)`` truncations from the array protocol (None: read the infos)
        :param step_obs: ``(N, d)`` observations before the reset (array protocol), else None
        """
        if not dones.any():
            return next_cells
        cells = next_cells.copy()
        done_idx = np.flatnonzero(dones)
        cells[done_idx] = -1
        if truncated is None:
            trunc = [i for i in done_idx if infos[i].get("TimeLimit.truncated", False)]
            if trunc:
                term_obs = np.stack([infos[i]["terminal_observation"] for i in trunc])
                cells[trunc] = self.policy.indexer.index(term_obs)
        else:
            trunc = np.flatnonzero(truncated & dones)
            if len(trunc):
                cells[trunc] = self.policy.indexer.index(step_obs[trunc])
        self._episode_num += len(done_idx)
        self._update_info_buffer([infos[i] for i in done_idx], dones[done_idx])
        return cells

    # --- checks of what enters the table ---------------------------------------------------------
    def _schedule_values(self, progress: float) -> tuple[float, float]:
        """``(epsilon, learning rate)`` at ``progress``, checked to lie in [0, 1].

        :raises ValueError: naming the schedule, its value and ``progress_remaining``
        """
        eps = self.exploration_rate = self.exploration_schedule(progress)
        lr = self.lr_schedule(progress)
        if not (0.0 <= eps <= 1.0 and 0.0 <= lr <= 1.0):  # NaN fails both comparisons
            name, value = ("epsilon", eps) if not 0.0 <= eps <= 1.0 else ("learning_rate", lr)
            raise ValueError(
                f"{name} must stay in [0, 1], but its schedule gives {value} at "
                f"progress_remaining={progress:.6g} (num_timesteps={self.num_timesteps})"
            )
        return eps, lr

    def _raise_non_finite(self, rewards: np.ndarray, td: np.ndarray, flat: np.ndarray) -> None:
        """Explain a non-finite TD error of this vectorised step: the reward, or an overflow.

        :raises ValueError: always
        """
        n_envs = self.env.num_envs
        step = (self.num_timesteps - self._num_timesteps_at_start) // n_envs + 1
        where = f"at vectorised step {step} of this learn() (num_timesteps={self.num_timesteps})"
        rewards = np.asarray(rewards, dtype=np.float64).reshape(-1)
        bad = np.flatnonzero(~np.isfinite(rewards))
        if len(bad):
            i = int(bad[0])
            raise ValueError(
                f"non-finite reward {rewards[i]} from env {i} {where}; "
                f"{len(bad)} env(s) gave one: a Q-table cannot learn from NaN or inf"
            )
        i = int(np.flatnonzero(~np.isfinite(td))[0])
        cell, action = divmod(int(flat[i]), self.policy.n_actions)
        raise ValueError(
            f"the TD error of env {i} (cell {cell}, action {action}) {where} is {td[i]}: the "
            f"target r + gamma * max Q overflowed (reward {rewards[i]}); scale the rewards down"
        )

    # --- training loops --------------------------------------------------------------------------
    def learn(
        self: SelfTabularQ,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 4,
        tb_log_name: str = "TabularQ",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfTabularQ:
        """Train for ``total_timesteps`` env steps (summed over envs).

        :param total_timesteps: env steps to train for (a lower bound: whole vectorised steps);
            an integer >= 0 (an integral float such as ``1e5`` is accepted)
        :param callback: SB3 callback(s), called after every vectorised step
        :param log_interval: dump the logs every this many episodes (None: never)
        :param tb_log_name: TensorBoard run name
        :param reset_num_timesteps: False continues counters and schedules of a previous run
        :param progress_bar: show a tqdm/rich progress bar
        :return: this model
        """
        total_timesteps = check_total_timesteps(total_timesteps)
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if reset_num_timesteps or self._next_log_episode <= self._episode_num:
            self._next_log_episode = self._episode_num + (log_interval or 0)
        self._counts = np.zeros(self.policy.q_np.size, dtype=np.int64)
        callback.on_training_start(locals(), globals())
        callback.on_rollout_start()
        if self.env.num_envs == 1 and not self.train_with_faa:
            self._learn_one_env(total_timesteps, callback, log_interval)
        else:
            self._learn_batched(total_timesteps, callback, log_interval)
        callback.on_rollout_end()
        callback.on_training_end()
        return self

    def _learn_batched(
        self, total_timesteps: int, callback: BaseCallback, log_interval: int | None
    ) -> None:
        """The vectorised training loop (any ``n_envs``; see the module docstring).

        Per vectorised step: the schedules, one uniform per env, the compiled epsilon-greedy
        choice, the env step (through the array protocol where the env's class offers
        ``step_arrays``), the cells of the new observations, and one compiled call for the TD
        errors and the update.
        """
        env, n_envs, gamma = self.env, self.env.num_envs, self.gamma
        step_arrays = getattr(type(env), "step_arrays", None)  # optional, see module docstring
        pol = self.policy
        q, visited = pol.q_np, pol.visited_np
        index = pol.indexer.index
        compound = self.duplicate_update == "compound"
        self._action_table = pol.index_to_action(np.arange(pol.n_actions))
        truncated = step_obs = None
        obs = self._last_obs
        cells = index(obs)
        while self.num_timesteps < total_timesteps:
            progress = 1.0 - self.num_timesteps / total_timesteps
            self._current_progress_remaining = progress
            eps, lr = self._schedule_values(progress)
            actions, a_idx = self._explore(obs, cells, eps)
            if step_arrays is None:
                new_obs, rewards, dones, infos = env.step(actions)
            else:
                new_obs, rewards, dones, infos, truncated, step_obs = step_arrays(env, actions)
            next_cells = index(new_obs)
            bootstrap = self._bootstrap_cells(next_cells, dones, infos, truncated, step_obs)
            td, flat, td_abs = np.empty(n_envs), np.empty(n_envs, np.int64), np.empty(n_envs)
            bad = td_step(q, visited, self._counts, cells, a_idx, rewards, bootstrap, gamma, lr,
                          compound, td, flat, td_abs)
            if bad >= 0:  # one check covers rewards, targets and overflow
                self._raise_non_finite(rewards, td, flat)
            self._td_abs_sum += float(td_abs.sum())
            self._td_count += n_envs
            self._n_updates += 1
            obs, cells = new_obs, next_cells
            self._last_obs, self._last_episode_starts = new_obs, dones
            self.num_timesteps += n_envs
            callback.update_locals(locals())
            if not self._end_step(callback, log_interval):
                break

    def _learn_one_env(
        self, total_timesteps: int, callback: BaseCallback, log_interval: int | None
    ) -> None:
        """The ``learn`` loop for one env and the greedy behaviour policy, on Python scalars.

        Same draws, same arithmetic (float64) and same order as :meth:`_learn_batched` with
        ``n_envs=1``, so the same seed gives the same table bit for bit; about 10x cheaper
        (``bisect`` for the cell, no length-1 arrays: numpy's per-call overhead is the cost).

        :param total_timesteps: stop once ``num_timesteps`` reaches this
        :param callback: called after every step (``False`` stops)
        :param log_interval: dump the logs every this many episodes (None: never)
        """
        pol = self.policy
        env, gamma, k = self.env, self.gamma, pol.n_actions
        q = pol.q_np
        q_flat, visited = q.reshape(-1), pol.visited_np
        cell_of = cell_function(pol.indexer)
        action_table = pol.index_to_action(np.arange(k))
        rng = self._rng
        obs = self._last_obs
        cell = cell_of(obs[0])
        while self.num_timesteps < total_timesteps:
            progress = 1.0 - self.num_timesteps / total_timesteps
            self._current_progress_remaining = progress
            eps, lr = self._schedule_values(progress)
            u = rng.random()  # one draw: explore, the random action, or the tie-break
            a_idx = epsilon_greedy_one(q, cell, u, eps)
            actions = action_table[a_idx : a_idx + 1].copy()
            new_obs, rewards, dones, infos = env.step(actions)
            next_cell = cell_of(new_obs[0])
            if dones[0]:
                next_v = 0.0
                if infos[0].get("TimeLimit.truncated", False):
                    next_v = row_max(q, cell_of(infos[0]["terminal_observation"]))
                self._episode_num += 1
                self._update_info_buffer(infos, dones)
            else:
                next_v = row_max(q, next_cell)
            flat = cell * k + a_idx
            q_sa = q_flat.item(flat)
            # Python floats are IEEE doubles: the same float64 arithmetic as the batched update
            td = float(rewards[0]) + gamma * next_v - q_sa
            if not math.isfinite(td):
                self._raise_non_finite(rewards, np.array([td]), np.array([flat]))
            q_flat[flat] = q_sa + lr * td
            visited[flat] = True
            self._td_abs_sum += abs(td)
            self._td_count += 1
            self._n_updates += 1
            obs, cell = new_obs, next_cell
            self._last_obs, self._last_episode_starts = new_obs, dones
            self.num_timesteps += 1
            callback.update_locals(locals())
            if not self._end_step(callback, log_interval):
                break

    def _end_step(self, callback: MaybeCallback, log_interval: int | None) -> bool:
        """After one vectorised step: the callback, then the logs when an interval is due.

        :return: False when the callback asks to stop training
        """
        if not callback.on_step():
            return False
        if log_interval and self._episode_num >= self._next_log_episode:
            self.dump_logs()
            self._next_log_episode = (self._episode_num // log_interval + 1) * log_interval
        return True

    def dump_logs(self) -> None:
        """Record and write the rollout, train and time statistics (SB3 logger keys)."""
        elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / elapsed)
        log = self.logger.record
        log("time/episodes", self._episode_num, exclude="tensorboard")
        if self.ep_info_buffer and len(self.ep_info_buffer[0]) > 0:
            log("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in self.ep_info_buffer]))
            log("rollout/ep_len_mean", safe_mean([ep["l"] for ep in self.ep_info_buffer]))
        if self.ep_success_buffer:
            log("rollout/success_rate", safe_mean(self.ep_success_buffer))
        log("rollout/exploration_rate", self.exploration_rate)
        log("train/learning_rate", self.lr_schedule(self._current_progress_remaining))
        if self._td_count:
            log("train/td_error", self._td_abs_sum / self._td_count)
        log("train/table_coverage", float(self.policy.visited_np.mean()))
        log("train/n_updates", self._n_updates, exclude="tensorboard")
        log("time/fps", fps)
        log("time/time_elapsed", int(elapsed), exclude="tensorboard")
        log("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)
        self._td_abs_sum, self._td_count = 0.0, 0

    # --- persistence -------------------------------------------------------------------------
    def save(
        self, path: str | pathlib.Path | Any, exclude: Any = None, include: Any = None
    ) -> None:
        """SB3 ``save``, atomic for paths: write a temp file beside the target, then
        ``os.replace`` it, so a crash never leaves a half-written zip (and the temp file of a
        killed save is removed by the next save). ``.zip`` is appended to a path without
        suffix, and the file mode is ``0o666`` less the umask, as SB3 does.

        :param path: file path or a writable binary file object
        :param exclude: extra attributes not to save
        :param include: attributes to save although excluded by default
        """
        atomic_save(super().save, path, exclude, include)

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfTabularQ],
        path: str | pathlib.Path | Any,
        env: GymEnv | None = None,
        device: th.device | str = "cpu",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        policy: str | type[TabularQPolicy] | None = None,
        **kwargs: Any,
    ) -> SelfTabularQ:
        """SB3 ``load``; ``policy="FAAPolicy"`` loads a greedy-trained table for FAA use.

        A zip of another algorithm (DQN, PPO, ...) raises ``ValueError`` saying so, and so
        does a table with NaN or infinite entries.

        Counters, schedules' progress, the exploration RNG state and ``_last_obs`` are restored,
        so ``learn(n, reset_num_timesteps=False)`` continues where the saved run stopped.

        :param path: the saved zip
        :param env: env to continue training on (``force_reset=False`` keeps the saved last obs)
        :param device: ignored (CPU; a warning unless "cpu"/"auto")
        :param custom_objects: see SB3
        :param print_system_info: see SB3
        :param force_reset: reset ``env`` before the next ``learn`` (SB3 default True)
        :param policy: override the saved policy class (alias or class)
        :param kwargs: constructor keywords to override after loading, checked as the
            constructor checks them (``gamma=5.0`` is refused); the DQN-style schedule
            keywords (``exploration_initial_eps`` ...) replace the saved
            ``epsilon``/``learning_rate``. The keywords that shape the table (``obs_edges``,
            ``n_bins``, ``action_levels``, ``n_action_levels``) cannot change at load.
        """
        warn_if_not_cpu(device)
        check_is_tabular_q_zip(path)
        kwargs = resolve_schedule_keywords(kwargs)
        check_load_keywords(kwargs)
        if isinstance(policy, str):
            if policy not in cls.policy_aliases:
                raise ValueError(f"unknown policy {policy!r}; valid: {sorted(cls.policy_aliases)}")
            policy = cls.policy_aliases[policy]
        if policy is not None:
            kwargs["policy_class"] = policy
        model = super().load(
            path, env, "cpu", custom_objects, print_system_info, force_reset, **kwargs
        )
        check_finite_table(model.q_table)  # after: SB3's load turns a ValueError into others
        return model


#: keywords that decide the table's shape: a loaded table keeps the saved ones
TABLE_KEYWORDS = ("obs_edges", "n_bins", "action_levels", "n_action_levels")
#: constructor keywords that are not attributes to override at load
_NOT_LOAD_KEYWORDS = ("self", "policy", "env", "device", "_init_setup_model")


def _number(value: Any, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def check_keywords(values: dict[str, Any]) -> None:
    """Check the TabularQ keywords present in ``values``: the constructor passes its own,
    ``load`` its overrides, so both refuse the same values.

    :raises ValueError: naming the keyword (a string for a number, ``gamma=5.0``, ...)
    """
    for name in ("learning_rate", "epsilon"):
        if values.get(name) is not None:
            check_schedule(values[name], name, 0.0, 1.0)
    if "gamma" in values and not 0.0 <= _number(values["gamma"], "gamma") <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {values['gamma']}")
    if "q_init" in values and not math.isfinite(_number(values["q_init"], "q_init")):
        raise ValueError(f"q_init must be finite, got {values['q_init']}")
    if "faa" in values:
        FAAConfig.from_value(values["faa"])
    if "faa" in (values.get("policy_kwargs") or {}):
        raise ValueError("policy_kwargs['faa'] is not read: give the FAA settings as "
                         "TabularQ(faa=...), which also shapes faa_policy() and train_with_faa")
    if values.get("seed") is not None:
        check_count(values["seed"], "seed (or None)", 0)
    for name in ("n_action_levels", "stats_window_size"):
        if name in values:
            check_count(values[name], name)
    if "duplicate_update" in values and values["duplicate_update"] not in DUPLICATE_UPDATES:
        raise ValueError(f"unknown duplicate_update {values['duplicate_update']!r}; valid: "
                         f"{DUPLICATE_UPDATES}")


def check_load_keywords(kwargs: dict[str, Any]) -> None:
    """The overrides of ``TabularQ.load``: constructor keywords only (a misspelt one would
    set an attribute nothing reads), not those that shape the table, each value checked
    as the constructor checks it.

    :raises ValueError: naming the keyword
    """
    check_no_legacy_faa_keywords(kwargs, "TabularQ.load")
    valid = set(inspect.signature(TabularQ.__init__).parameters) - set(_NOT_LOAD_KEYWORDS)
    unknown = sorted(set(kwargs) - valid - {"policy_class"})
    if unknown:
        raise ValueError(f"unknown TabularQ.load keyword(s) {unknown}; valid: {sorted(valid)}")
    shaping = sorted(set(kwargs) & set(TABLE_KEYWORDS))
    if shaping:
        raise ValueError(f"{shaping} cannot change at load: the saved table's cells and "
                         "actions are those of the saved values (train a new model instead)")
    check_keywords(kwargs)


def check_total_timesteps(total_timesteps: Any) -> int:
    """``total_timesteps`` as an int, after checking it is a finite whole number >= 0.

    :raises ValueError: for -5, NaN, inf, 2.5 or a non-number
    """
    ok = isinstance(total_timesteps, numbers.Real) and not isinstance(total_timesteps, bool)
    if ok:
        ok = math.isfinite(total_timesteps) and total_timesteps >= 0
        ok = ok and float(total_timesteps).is_integer()
    if not ok:
        raise ValueError(
            f"total_timesteps must be a whole number of env steps >= 0, got {total_timesteps!r}"
        )
    return int(total_timesteps)


def check_no_obs_normalization(env: gym.Env | VecEnv) -> None:
    """Refuse a ``VecNormalize`` that normalises observations.

    The table's bins are fixed intervals of the raw observation; normalised observations are
    measured in running-statistics units that drift during training (and differ at test time),
    so the same cell would mean a different state from step to step. Reward normalisation
    alone is allowed: it moves no bin.

    :raises ValueError: naming the wrapper and the fix
    """
    if not isinstance(env, VecEnv):
        return
    normalize = unwrap_vec_wrapper(env, VecNormalize)
    if normalize is not None and normalize.norm_obs:
        raise ValueError(
            "TabularQ cannot train on VecNormalize(norm_obs=True): normalised observations "
            "move the bin edges as the running statistics change. Use "
            "VecNormalize(norm_obs=False) (reward normalisation only) and give obs_edges in "
            "the raw observation's units"
        )

