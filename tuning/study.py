"""Optuna plumbing: storages, samplers, pruners, the trial objective, workers, best export.

Storages (``--storage``):

- ``None`` -> ``sqlite:///<run_dir>/studies.db`` (one file, resumable, optuna-dashboard reads it);
- ``journal:<path>`` -> ``JournalStorage(JournalFileBackend(path))``, the safest choice for
  several processes on one machine (appends with a file lock, no database);
- any other string is an Optuna/SQLAlchemy URL (``postgresql://...`` for several machines),
  checked at start-up for the driver SQLAlchemy picks for it (:func:`check_storage`).

Several processes on one SQLite file: a study is opened under a file lock
(:func:`creation_lock`), every transaction is ``BEGIN IMMEDIATE`` (a queued trial goes to
one worker only), and :func:`optimize` skips a trial another worker finished first.

A study is opened with ``load_if_exists=True``: rerunning with the same name and storage
continues it. The trial configuration (groups, budget, base, evaluation sets) is stored as
study user attributes, and a rerun with another configuration is refused, because its
scores would not compare with the earlier trials'.

Crash safety. A trial whose process died is marked ``FAIL`` and retried once more (up to
``max_retry`` times) with the same parameters, through
``optuna.storages.RetryHeartbeatStaleTrialCallback``:

- on RDB storages (SQLite, PostgreSQL, ...) by Optuna's heartbeat: the storage is an
  ``RDBStorage(heartbeat_interval=..., grace_period=...)`` and every worker fails the
  trials whose heartbeat is older than the grace period when it starts a trial;
- on every storage (the journal file has no heartbeat in Optuna) by :func:`fail_stale_trials`:
  each running trial records its worker (host, pid, process start time) and, every
  ``heartbeat_interval`` seconds, a ``heartbeat_unix`` time; a trial is stale when its
  worker ran on this host and is gone, or its last heartbeat is older than the grace
  period. Every worker applies the rule when it opens the study and before each trial.

Two objectives. The study's metrics are named (``study.set_metric_names``); for the
scale-free ratio objectives the envelope exits are the trial constraint
:data:`EXIT_CONSTRAINT` (``Trial.set_constraint``), and the front (:func:`front_trials`)
holds feasible trials only; :class:`ParetoMedianPruner` prunes on intermediate points.
Trials that change only the flight group are flown from the table cache
(:mod:`tuning.table_cache`), and ``flight_variants`` such trials are queued after each
trial that trained.

No wasted trials. Each process gets its own sampler seed (:func:`process_sampler_seed`), and
a trial whose parameters equal those of a completed trial is not trained again: it
returns the stored value(s) and records ``duplicate_of``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib.util
import json
import logging
import math
import os
import pathlib
import socket
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np
import optuna

from experiments.params import save_params
from sb3_tabq.persistence import atomic_write_text
from sb3_tabq.processes import process_alive, process_start
from tuning import objective as objective_module
from tuning.search_space import base_params, is_flight_param, suggest

try:
    import fcntl
except ImportError:  # not POSIX: no creation lock (see creation_lock)
    fcntl = None

SAMPLERS = ("tpe", "random", "cmaes", "nsga2")
#: samplers that handle two objectives (TPE is Optuna's multi-objective TPE there)
MULTI_OBJECTIVE_SAMPLERS = ("tpe", "random", "nsga2")
PRUNERS = ("median", "none")
HEARTBEAT_INTERVAL_S = 60
SQLITE_BUSY_TIMEOUT_S = 60.0
MAX_RETRY = 2
_CONFIG_ATTR = "tuning_config"
_WORKER_ATTR = "worker"
_HEARTBEAT_ATTR = "heartbeat_unix"
_EXIT_ATTR = "exit_fraction"
#: the name of the envelope-exit constraint (``Trial.set_constraint``; feasible when <= 0)
EXIT_CONSTRAINT = "envelope_exit"
_INTERMEDIATE_ATTR = "intermediate"
_log = logging.getLogger(__name__)

__all__ = [
    "MULTI_OBJECTIVE_SAMPLERS",
    "PRUNERS",
    "SAMPLERS",
    "config_fingerprint",
    "EXIT_CONSTRAINT",
    "creation_lock",
    "exit_constraint",
    "export_best",
    "export_pareto",
    "fail_stale_trials",
    "front_trials",
    "is_feasible",
    "make_objective",
    "make_pruner",
    "make_sampler",
    "make_storage",
    "optimize",
    "open_study",
    "ParetoMedianPruner",
    "margin",
    "margin_applies",
    "pareto_choice",
    "process_sampler_seed",
    "retry_callback",
    "scalarised",
    "study_counts",
    "trial_spec",
]


def retry_callback(max_retry: int = MAX_RETRY) -> Callable[[optuna.Study, Any], None]:
    """Optuna's ``RetryHeartbeatStaleTrialCallback``: it enqueues a failed trial's
    parameters again (at most ``max_retry`` times per original trial)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=max_retry)


#: where pip gets the DB-API module of each SQLAlchemy driver a storage URL may name
DRIVER_PACKAGES = {
    "psycopg": "psycopg[binary]: pip install -e '.[postgres]'",
    "psycopg2": "psycopg2-binary: pip install -e '.[postgres]'",
    "mysqldb": "mysqlclient: pip install mysqlclient",
    "pymysql": "PyMySQL: pip install pymysql",
}


def check_storage(storage: str | None) -> None:
    """Check ``--storage`` without touching it: a journal file path, or a database URL whose
    driver is installed (SQLAlchemy's own choice of driver for a plain URL: psycopg 3 for
    ``postgresql://`` with SQLAlchemy 2.1, mysqlclient for ``mysql://``).

    :raises ValueError: naming what is wrong
    """
    if storage is None:
        return
    if storage.startswith("journal:"):
        if not pathlib.Path(storage[len("journal:"):]).name:
            raise ValueError(f"--storage journal: needs a file path, got {storage!r}")
        return
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        url = make_url(storage)
        dialect = url.get_dialect()
    except ArgumentError as exc:  # NoSuchModuleError (unknown dialect or driver) included
        raise ValueError(f"--storage {storage!r} is neither journal:<file> nor a database "
                         f"URL SQLAlchemy knows ({exc})") from None
    try:
        dialect.import_dbapi()
    except ImportError as exc:
        driver = url.get_driver_name()
        where = DRIVER_PACKAGES.get(driver, f"the {driver!r} package")
        raise ValueError(f"--storage {url.drivername}://... needs the {driver} driver, which "
                         f"is not installed ({exc}); install {where}") from None


@contextlib.contextmanager
def creation_lock(storage: str | None, run_dir: str | pathlib.Path) -> Iterator[None]:
    """Hold an exclusive lock on ``<database>.lock`` (SQLite storages; POSIX) while a study
    is opened: two processes creating the tables of a new SQLite file, or one new study, at
    the same time otherwise collide (``table studies already exists``,
    ``UNIQUE constraint failed: alembic_version``). Other storages: no lock (the journal
    file locks itself; a server database creates its tables once, see the docs)."""
    url = storage_label(storage, run_dir)
    if not url.startswith("sqlite:///") or fcntl is None:
        yield
        return
    lock_path = pathlib.Path(url[len("sqlite:///"):] + ".lock")
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _serialize_sqlite(storage: optuna.storages.RDBStorage) -> None:
    """Make every transaction on a SQLite storage ``BEGIN IMMEDIATE`` (SQLAlchemy's recipe
    for pysqlite): Optuna reads a trial's state, then writes it, and SQLite ignores
    ``SELECT ... FOR UPDATE``, so two processes could both move one ``WAITING`` trial (a
    retry) to ``RUNNING`` and train it twice, or both fail one stale trial and retry it
    twice. With the write lock taken at ``BEGIN`` the read and the write are one step."""
    from sqlalchemy import event

    engine = storage.engine

    @event.listens_for(engine, "connect")
    def _no_implicit_transactions(dbapi_connection: Any, _record: Any) -> None:
        dbapi_connection.isolation_level = None  # SQLAlchemy's "begin" below issues BEGIN

    @event.listens_for(engine, "begin")
    def _begin_immediate(connection: Any) -> None:
        connection.exec_driver_sql("BEGIN IMMEDIATE")

    engine.dispose()  # connections opened while the storage was built lack the listeners


def make_storage(storage: str | None, run_dir: str | pathlib.Path,
                 heartbeat_interval: int | None = HEARTBEAT_INTERVAL_S,
                 grace_period: int | None = None, max_retry: int = MAX_RETRY) -> Any:
    """An Optuna storage from ``--storage`` (see the module docstring).

    :param storage: None, ``journal:<path>`` or an Optuna storage URL
    :param run_dir: folder of the default SQLite file
    :param heartbeat_interval: seconds between heartbeats of a running trial (RDB: Optuna's);
        None: no heartbeat
    :param grace_period: seconds without heartbeat after which a running trial is failed
        (None: twice the interval)
    :param max_retry: retries of a failed (killed) trial
    """
    check_storage(storage)
    if storage is None:
        path = pathlib.Path(run_dir) / "studies.db"
        storage = f"sqlite:///{path}"
    if storage.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        path = pathlib.Path(storage[len("journal:"):])
        path.parent.mkdir(parents=True, exist_ok=True)
        return JournalStorage(JournalFileBackend(str(path)))
    if storage.startswith("sqlite:///"):
        pathlib.Path(storage[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    sqlite = storage.startswith("sqlite:")
    # several processes wait their turn for SQLite's write lock (pysqlite's default: 5 s)
    engine_kwargs = {"connect_args": {"timeout": SQLITE_BUSY_TIMEOUT_S}} if sqlite else None
    heartbeat = {} if heartbeat_interval is None else {
        "heartbeat_interval": heartbeat_interval, "grace_period": grace_period,
        "heartbeat_stale_trial_callback": retry_callback(max_retry)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        rdb = optuna.storages.RDBStorage(storage, engine_kwargs=engine_kwargs, **heartbeat)
    if sqlite:
        _serialize_sqlite(rdb)
    return rdb


# ------------------------------------------------------------------ crash safety
def worker_identity() -> dict[str, Any]:
    """What identifies this process across hosts and pid reuse."""
    pid = os.getpid()
    return {"host": socket.gethostname(), "pid": pid, "start": process_start(pid)}


def grace_period_s(heartbeat_interval: float | None, grace_period: float | None) -> float:
    """Seconds without a heartbeat after which a running trial is stale: ``grace_period``,
    by default twice the interval (Optuna's default too); without a heartbeat, never (only
    a dead worker on this host makes a trial stale then).

    :param heartbeat_interval: seconds between heartbeats (None: no heartbeat)
    :param grace_period: ``--grace-period`` (None: the default)
    """
    if heartbeat_interval is None:
        return math.inf
    return float(grace_period or 2 * heartbeat_interval)


def fail_stale_trials(study: optuna.Study, grace_period_s: float,
                      callback: Callable[[optuna.Study, Any], None] | None = None) -> list[int]:
    """Mark ``FAIL`` the running trials whose worker is gone (see the module docstring) and
    hand each to ``callback`` (the retry); returns their numbers.

    :param study: the study
    :param grace_period_s: seconds without a heartbeat after which a trial is stale
    :param callback: ``(study, failed frozen trial)``, e.g. :func:`retry_callback`'s
    """
    storage = study._storage
    host, now = socket.gethostname(), time.time()
    failed = []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        worker = t.user_attrs.get(_WORKER_ATTR)
        if not isinstance(worker, dict) or worker.get("trial") != t.number:
            worker = None  # a retried trial inherits its original's attributes
        last = t.user_attrs.get(_HEARTBEAT_ATTR) if worker else None
        if last is None:
            last = t.datetime_start.timestamp() if t.datetime_start else now
        gone = worker is not None and worker.get("host") == host and not process_alive(
            int(worker["pid"]), worker.get("start"))
        if not (gone or now - float(last) > grace_period_s):
            continue
        try:
            if storage.set_trial_state_values(t._trial_id, state=optuna.trial.TrialState.FAIL):
                failed.append(t.number)
        except optuna.exceptions.UpdateFinishedTrialError:
            continue  # another worker was first
        _log.warning("trial %d: its worker is gone; marked FAIL", t.number)
        if callback is not None:
            callback(study, storage.get_trial(t._trial_id))
    return failed


class _Heartbeat:
    """Records this worker on a trial and refreshes ``heartbeat_unix`` from a thread."""

    def __init__(self, trial: optuna.Trial, interval_s: float | None):
        self.trial, self.interval_s = trial, interval_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> _Heartbeat:
        self.trial.set_user_attr(_WORKER_ATTR, {**worker_identity(), "trial": self.trial.number})
        self.trial.set_user_attr(_HEARTBEAT_ATTR, time.time())
        if self.interval_s:
            self._thread = threading.Thread(target=self._beat, daemon=True)
            self._thread.start()
        return self

    def _beat(self) -> None:
        while not self._stop.wait(self.interval_s):
            try:
                self.trial.set_user_attr(_HEARTBEAT_ATTR, time.time())
            except Exception:  # the trial finished meanwhile, or the storage is busy
                return

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()


def process_sampler_seed(seed: int, worker_index: int, n_trials_before: int) -> int:
    """A sampler seed of its own for this process: from ``--seed``, the worker index, the
    trials already stored and a process-unique part (pid and time), so that N processes on
    one study, and every continuation of it, propose different points. (The sampler is
    therefore not reproducible from ``--seed``; the training seeds are.)"""
    entropy = [seed, worker_index, n_trials_before, os.getpid(), time.time_ns() % 2**63]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0])


def storage_label(storage: str | None, run_dir: str | pathlib.Path) -> str:
    """The storage as a string for reports (the default SQLite URL spelled out)."""
    return f"sqlite:///{pathlib.Path(run_dir) / 'studies.db'}" if storage is None else storage


def exit_constraint(trial: optuna.trial.FrozenTrial) -> float:
    """The trial's envelope-exit constraint (:data:`EXIT_CONSTRAINT`): the largest fraction
    of episodes that left the envelope on any set and training seed; feasible when 0.
    Studies of the ratio objectives set it; the ``score`` and ``itae`` objectives add the
    exits to their values instead, and their trials count as feasible (0)."""
    return float(trial.constraints.get(EXIT_CONSTRAINT, 0.0))


def is_feasible(trial: optuna.trial.FrozenTrial) -> bool:
    """No envelope exit (:func:`exit_constraint` <= 0)."""
    return exit_constraint(trial) <= 0.0


def make_sampler(name: str, seed: int | None = None) -> optuna.samplers.BaseSampler:
    """``tpe`` (default; multi-objective TPE for two objectives), ``random``, ``nsga2``
    (NSGA-II) or ``cmaes`` (single objective; needs the ``cmaes`` package). TPE and NSGA-II
    sample around the trials' constraint (:data:`EXIT_CONSTRAINT`, set by the objective with
    ``Trial.set_constraint``, Optuna 5's form of a ``constraints_func``).

    :raises ValueError: for an unknown name or a missing ``cmaes`` package
    """
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed)
    if name == "tpe":
        # multivariate TPE models the interactions of e.g. bin widths and reward weights
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.TPESampler(seed=seed, multivariate=True, group=True,
                                              n_startup_trials=8)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "cmaes":
        if importlib.util.find_spec("cmaes") is None:
            raise ValueError("the cmaes sampler needs the 'cmaes' package: pip install cmaes")
        # CMA-ES handles only numeric parameters; categorical ones fall back to random
        return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False)
    raise ValueError(f"unknown sampler {name!r}; valid: {list(SAMPLERS)}")


class ParetoMedianPruner(optuna.pruners.BasePruner):
    """rl-zoo3's median rule for two objectives: at an intermediate evaluation, a trial
    whose values are dominated by the per-objective median of the completed trials' values
    at the same step is stopped.

    Optuna cannot report or prune multi-objective trials, so the objective records each
    intermediate point (the ``intermediate`` user attribute, ``{step: values}``) and asks
    :meth:`should_prune_values`. A step is a position in the trial's whole run: seed ``k``
    (0-based) at ``e`` env steps is ``k * total_timesteps + e``, so the first seed's
    evaluations come first, then each further seed's end (the values there are the mean
    over the seeds flown so far). A point better than the median on either objective is
    kept, so the ends of the front survive.

    (Optuna's ``WilcoxonPruner`` compares a trial's per-seed values with the best trial's;
    with 3 to 5 seeds a one-sided signed-rank test cannot reach p < 0.1 (its smallest p is
    1 / 2^n, 0.125 for 3 seeds), so it would never prune, and it needs one objective.)

    :param n_startup_trials: completed trials with a value at the step before any pruning
    :param n_warmup_steps: steps before which a trial is never pruned
    """

    def __init__(self, n_startup_trials: int = 5, n_warmup_steps: int = 0):
        self.n_startup_trials = n_startup_trials
        self.n_warmup_steps = n_warmup_steps

    def prune(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> bool:
        return False  # Optuna never asks for multi-objective trials: see should_prune_values

    def should_prune_values(self, study: optuna.Study, trial_number: int, step: int,
                            values: Sequence[float]) -> bool:
        """Whether the trial ``trial_number`` at ``step`` with ``values`` is stopped."""
        if step < self.n_warmup_steps:
            return False
        others = [t.user_attrs[_INTERMEDIATE_ATTR][str(step)]
                  for t in study.get_trials(deepcopy=False,
                                            states=(optuna.trial.TrialState.COMPLETE,))
                  if t.number != trial_number
                  and str(step) in t.user_attrs.get(_INTERMEDIATE_ATTR, {})]
        if len(others) < max(1, self.n_startup_trials):
            return False
        median = np.median(np.asarray(others, dtype=float), axis=0)
        v = np.asarray(values, dtype=float)
        return bool(np.all(v >= median) and np.any(v > median))


def make_pruner(name: str, n_startup_trials: int = 5, n_warmup_steps: int = 0,
                multi_objective: bool = False) -> optuna.pruners.BasePruner:
    """``median`` (default) or ``none``.

    :param n_startup_trials: trials that are never pruned (the median needs a population)
    :param n_warmup_steps: env steps before which a trial is never pruned
    :param multi_objective: two objectives: the median rule is :class:`ParetoMedianPruner`
    """
    if name == "median" and multi_objective:
        return ParetoMedianPruner(n_startup_trials, n_warmup_steps)
    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials,
                                           n_warmup_steps=n_warmup_steps)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise ValueError(f"unknown pruner {name!r}; valid: {list(PRUNERS)}")


def config_fingerprint(config: objective_module.ObjectiveConfig) -> dict[str, Any]:
    """What must stay the same for the trials of one study to be comparable (JSON; the
    groups sorted, so their order never matters)."""
    data = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)
            if f.name not in ("base", "extra", "flight_variants")}  # no effect on a value
    data["eval_sets"] = list(data["eval_sets"])
    data["groups"] = sorted(data["groups"])
    data["objectives"] = list(data["objectives"])
    # the base as a content hash: one short attribute, not the whole spec on the study page
    base = None if config.base is None else json.dumps(config.base.to_json(), sort_keys=True)
    data["base_sha256"] = None if base is None else hashlib.sha256(base.encode()).hexdigest()
    return json.loads(json.dumps(data))


def open_study(name: str, storage: Any, config: objective_module.ObjectiveConfig,
               sampler: optuna.samplers.BaseSampler | None = None,
               pruner: optuna.pruners.BasePruner | None = None) -> optuna.Study:
    """Create or continue the study ``name`` (minimising the score, or both objectives).

    :raises ValueError: if the stored study was run with another configuration
    """
    directions = ["minimize"] * len(config.objectives)
    study = optuna.create_study(study_name=name, storage=storage, sampler=sampler,
                                pruner=pruner, directions=directions, load_if_exists=True)
    fingerprint = config_fingerprint(config)
    stored = study.user_attrs.get(_CONFIG_ATTR)
    if stored is not None and isinstance(stored.get("groups"), list):
        stored = {**stored, "groups": sorted(stored["groups"])}
    if stored is None:
        study.set_user_attr(_CONFIG_ATTR, fingerprint)
    elif stored != fingerprint:
        diff = sorted(k for k in set(stored) | set(fingerprint)
                      if stored.get(k) != fingerprint.get(k))
        raise ValueError(f"study {name!r} was run with another configuration (differs in "
                         f"{diff}); use a new --study-name")
    if study.metric_names != list(config.objectives):  # optuna-dashboard and plots show them
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            study.set_metric_names(list(config.objectives))
    return study


def _find_duplicate(trial: optuna.Trial) -> Any:
    """A completed trial of the study with exactly this trial's parameters, or None."""
    for t in trial.study.get_trials(deepcopy=False,
                                    states=(optuna.trial.TrialState.COMPLETE,)):
        if t.number != trial.number and t.params == trial.params:
            return t
    return None


#: the per-trial user attributes a duplicate takes over from its twin
_RESULT_ATTRS = ("sets", "values_mean", "values_worst", "values_per_seed", _EXIT_ATTR,
                 _INTERMEDIATE_ATTR)


def trial_spec(trial: optuna.trial.FrozenTrial, config: objective_module.ObjectiveConfig) -> Any:
    """The :class:`experiments.params.TrialSpec` a trial trained and flew, rebuilt from its
    Optuna parameters (the spec is not stored on the trial: its edges and levels would make
    one huge attribute)."""
    return suggest(optuna.trial.FixedTrial(trial.params, trial.number), config.base,
                   config.groups)


def _compact_sets(parts: dict[str, dict[str, float]]) -> dict[str, list[float]]:
    """Per set ``[ITAE deg s^2, effort rad, exit fraction]``, 4 significant digits."""
    return {name: [float(f"{p[k]:.4g}") for k in ("itae_deg_s2", "control_effort_rad",
                                                   "terminated_fraction")]
            for name, p in parts.items()}


def make_objective(config: objective_module.ObjectiveConfig,
                   trial_log_dir: str | pathlib.Path | None = None,
                   heartbeat_interval: float | None = HEARTBEAT_INTERVAL_S,
                   grace_period: float | None = None, max_retry: int = MAX_RETRY,
                   sampler_seed: int | None = None, cache: Any = None):
    """The Optuna objective: drop stale trials, suggest, skip a duplicate, train (or fly a
    cached table) on each training seed with intermediate reports, return the mean
    value(s); queue ``config.flight_variants`` flight-only trials after a trial that trained.

    :param config: budget, base, groups, evaluation sets, seeds, objectives
    :param trial_log_dir: TensorBoard logs go to ``<trial_log_dir>/trial_<n>[_seed<k>]``
        (None: none)
    :param heartbeat_interval: seconds between this worker's heartbeats (None: none)
    :param grace_period: seconds without a heartbeat that make a trial stale
    :param max_retry: retries of a trial whose worker died
    :param sampler_seed: recorded on each trial
    :param cache: a :class:`tuning.table_cache.TableCache` (None: every seed is trained)
    """
    grace = grace_period_s(heartbeat_interval, grace_period)
    retry = retry_callback(max_retry)
    total = config.total_timesteps

    def constrain(trial: optuna.Trial, exits: float) -> None:
        """The exits as Optuna's constraint, for the ratio objectives (the others add them
        to their values)."""
        if set(config.objectives) == set(objective_module.RATIO_OBJECTIVES):
            trial.set_constraint(EXIT_CONSTRAINT, exits)

    def reporter(trial: optuna.Trial, k: int, done: list[list[float]]) -> Callable:
        """The ``report`` of seed ``k``: the single objective through Optuna's pruner (first
        seed), two objectives through :class:`ParetoMedianPruner` (every seed)."""
        pruner = trial.study.pruner
        if not config.multi_objective:
            if k > 0:
                return None

            def report_score(score: float, parts: dict, step: int) -> bool:
                trial.report(score, step)
                return trial.should_prune()
            return report_score
        if not isinstance(pruner, ParetoMedianPruner):
            return None

        def report_values(score: float, parts: dict, step: int) -> bool:
            values = objective_module.objective_values(parts, config.objectives)
            point = np.mean([*done, values], axis=0).tolist()  # mean over seeds so far
            where = k * total + step
            history = dict(trial.user_attrs.get(_INTERMEDIATE_ATTR, {}))
            history[str(where)] = [float(f"{v:.6g}") for v in point]
            trial.set_user_attr(_INTERMEDIATE_ATTR, history)
            return pruner.should_prune_values(trial.study, trial.number, where, point)
        return report_values

    def train(trial: optuna.Trial, spec: Any) -> list[list[float]]:
        per_seed, parts_per_seed, exits, trained = [], [], [], 0
        # every seed's table cached (a flight-only trial): all seeds flown in one rollout
        flown = None if cache is None else objective_module.fly_cached_seeds(
            spec, config, config.train_seeds, cache)
        for k, seed in enumerate(config.train_seeds):
            first = k == 0
            run_config = config if first else dataclasses.replace(config, n_evals=1)
            if flown is not None:
                info = objective_module.report_flown(flown[k], run_config,
                                                     reporter(trial, k, per_seed))
            else:
                tb = None if trial_log_dir is None else str(
                    pathlib.Path(trial_log_dir)
                    / (f"trial_{trial.number}" if first else f"trial_{trial.number}_seed{seed}"))
                _, info, _ = objective_module.train_and_score(
                    spec, run_config, reporter(trial, k, per_seed), tb, seed=seed, cache=cache)
            trained += bool(info.get("trained", True))
            trial.set_user_attr("trainings", trained)
            trial.set_user_attr("trainings_saved", k + 1 - trained)
            exits.append(objective_module.exit_fraction(info["parts"]))
            trial.set_user_attr(_EXIT_ATTR, max(exits))
            if info["stopped"]:
                constrain(trial, max(exits))  # a pruned trial's too
                raise optuna.TrialPruned(f"pruned at {info['history'][-1][0]} env steps "
                                         f"of seed {seed}")
            per_seed.append(objective_module.objective_values(info["parts"],
                                                              config.objectives))
            parts_per_seed.append(info["parts"])
        trial.set_user_attr("sets", _compact_sets(_mean_parts(parts_per_seed)))
        constrain(trial, max(exits))
        return per_seed

    def queue_flight_variants(trial: optuna.Trial) -> None:
        """Queue trials with this trial's training and new flight parameters."""
        fixed = {k: v for k, v in trial.params.items() if not is_flight_param(k)}
        if len(fixed) == len(trial.params):
            return  # no flight group tuned
        for _ in range(config.flight_variants):
            trial.study.enqueue_trial(fixed, user_attrs={"flight_variant_of": trial.number})

    def objective(trial: optuna.Trial) -> float | list[float]:
        fail_stale_trials(trial.study, grace, retry)
        with _Heartbeat(trial, heartbeat_interval):
            spec = suggest(trial, config.base, config.groups)
            trial.set_user_attr("phase", "training")
            if sampler_seed is not None:
                trial.set_user_attr("sampler_seed", sampler_seed)
            twin = _find_duplicate(trial)
            if twin is not None:  # the same parameters were trained: their value holds
                trial.set_user_attr("duplicate_of", twin.number)
                trial.set_user_attr("trainings", 0)
                for key in _RESULT_ATTRS:
                    if key in twin.user_attrs:
                        trial.set_user_attr(key, twin.user_attrs[key])
                constrain(trial, exit_constraint(twin))
                return list(twin.values) if config.multi_objective else twin.value
            per_seed = train(trial, spec)
        arr = np.asarray(per_seed)
        mean, worst = arr.mean(axis=0).tolist(), arr.max(axis=0).tolist()
        trial.set_user_attr("values_per_seed", arr.tolist())
        trial.set_user_attr("values_mean", mean)
        trial.set_user_attr("values_worst", worst)
        if trial.user_attrs.get("trainings", 0) > 0 and "flight_variant_of" not in \
                trial.user_attrs:
            queue_flight_variants(trial)
        return mean if config.multi_objective else mean[0]

    return objective


def _finished_elsewhere(exc: BaseException) -> bool:
    """True for Optuna's refusal to tell a trial that is already finished: another worker
    (the stale-trial rule, a retry) finished it while this one was still running it."""
    if isinstance(exc, optuna.exceptions.UpdateFinishedTrialError):
        return True
    return isinstance(exc, ValueError) and str(exc).startswith("Cannot tell a ")


def optimize(study: optuna.Study, objective: Callable[[optuna.Trial], Any], n_trials: int,
             timeout: float | None = None) -> int:
    """``study.optimize`` one trial at a time, where a trial that another worker finished
    first (its state is what that worker stored) is logged and skipped instead of ending
    this worker with Optuna's ``Cannot tell a COMPLETE trial``. A failing objective is
    recorded as ``FAIL`` and the study goes on, as with ``catch=(Exception,)``.

    :param study: the study
    :param objective: the Optuna objective
    :param n_trials: trials to run
    :param timeout: seconds after which no new trial starts (None: no limit)
    :return: the trials this worker found finished by another
    """
    deadline = None if timeout is None else time.monotonic() + timeout
    skipped = 0
    for _ in range(n_trials):
        left = None if deadline is None else deadline - time.monotonic()
        if left is not None and left <= 0:
            break
        try:
            study.optimize(objective, n_trials=1, timeout=left, catch=(Exception,),
                           gc_after_trial=True)
        except (ValueError, optuna.exceptions.UpdateFinishedTrialError) as exc:
            if not _finished_elsewhere(exc):
                raise
            skipped += 1
            _log.warning("a trial of this worker was finished by another worker first (%s); "
                         "its stored result stands", exc)
    return skipped


def _mean_parts(runs: Sequence[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    return {s: {k: float(np.mean([r[s][k] for r in runs])) for k in runs[0][s]}
            for s in runs[0]}


def front_trials(study: optuna.Study) -> list[optuna.trial.FrozenTrial]:
    """The Pareto front of the feasible completed trials (:func:`is_feasible`), whatever
    the sampler recorded: an infeasible trial is never on it."""
    feasible = [t for t in study.get_trials(deepcopy=False,
                                            states=(optuna.trial.TrialState.COMPLETE,))
                if is_feasible(t)]
    values = [np.asarray(t.values, dtype=float) for t in feasible]
    return [t for t, v in zip(feasible, values, strict=True)
            if not any(np.all(w <= v) and np.any(w < v) for w in values)]


def scalarised(values: Sequence[float], objectives: Sequence[str], effort_weight: float) -> float:
    """The single number a front point is ranked by: ``itae + effort_weight * effort`` (the
    single objective's score), or for the scale-free ratios their product (the square of
    their geometric mean: a ratio halved counts as the other doubled)."""
    v = dict(zip(objectives, values, strict=True))
    if "itae_ratio" in v:
        return float(v["itae_ratio"] * v["effort_ratio"])
    return float(v["itae"] + effort_weight * v["effort"])


def margin(values: Sequence[float], reference: Sequence[float]) -> float:
    """How far ``values`` are from beating ``reference`` (both minimised, the reference
    positive): the largest ratio ``values[i] / reference[i]``. Below 1 the point dominates
    the reference; 1.05 means it is at most 5 % worse on its worse objective. Scale-free,
    and unlike a product it gains nothing from trading one objective away (a table that
    hardly moves the elevator has an effort ratio near 0, whatever its ITAE).

    :raises ValueError: when the lengths differ or a reference value is not positive
    """
    v, r = np.asarray(values, dtype=float), np.asarray(reference, dtype=float)
    if not margin_applies(reference) or v.shape != r.shape:
        raise ValueError(f"margin needs positive, finite reference values of the same length "
                         f"as the values, got values {v.tolist()}, reference {r.tolist()}")
    return float(np.max(v / r))


def margin_applies(reference: Sequence[float] | None) -> bool:
    """Whether :func:`margin` can rank against ``reference``: values, all positive, finite."""
    r = np.asarray([] if reference is None else reference, dtype=float)
    return bool(r.size and np.all(np.isfinite(r)) and np.all(r > 0.0))


def pareto_choice(study: optuna.Study, config: objective_module.ObjectiveConfig) -> Any:
    """The feasible front trial a single parameter file stands for. With the base's own
    feasible trial in the study (``--enqueue-base``, :func:`base_trial`) and positive
    values: the front trial of smallest :func:`margin` over it (the base itself when
    nothing beats it); otherwise the smallest :func:`scalarised` value on the front. None
    when no feasible trial completed."""
    front = front_trials(study)
    if not front:
        return None
    base = base_trial(study, config) if getattr(config, "base", None) is not None else None
    if base is not None and is_feasible(base) and margin_applies(base.values):
        return min(front, key=lambda t: margin(t.values, base.values))
    return min(front, key=lambda t: scalarised(t.values, config.objectives,
                                               config.effort_weight))


def study_counts(study: optuna.Study) -> dict[str, Any]:
    """Trials by state, retried, duplicates, infeasible, flight variants, trainings run and
    trainings saved by the table cache, and the span from first start to last end (s)."""
    trials = study.get_trials(deepcopy=False)
    states = [t.state.name for t in trials]
    retried = sum("failed_trial" in t.system_attrs for t in trials)
    starts = [t.datetime_start for t in trials if t.datetime_start is not None]
    ends = [t.datetime_complete for t in trials if t.datetime_complete is not None]
    # first trial started to last trial finished, over every run of the study
    span = (max(ends) - min(starts)).total_seconds() if starts and ends else None
    done = [t for t in trials if t.state in (optuna.trial.TrialState.COMPLETE,
                                             optuna.trial.TrialState.PRUNED)]
    return {"n_trials": len(states), "n_complete": states.count("COMPLETE"),
            "n_pruned": states.count("PRUNED"), "n_failed": states.count("FAIL"),
            "n_retried": retried,
            "n_duplicates": sum("duplicate_of" in t.user_attrs for t in trials),
            "n_infeasible": sum(not is_feasible(t) for t in done),
            "n_flight_variants": sum("flight_variant_of" in t.user_attrs for t in trials),
            "n_trainings": sum(int(t.user_attrs.get("trainings", 0)) for t in trials),
            "n_trainings_saved": sum(int(t.user_attrs.get("trainings_saved", 0))
                                     for t in trials),
            "span_s": span}


def export_best(study: optuna.Study, path: str | pathlib.Path,
                config: objective_module.ObjectiveConfig,
                storage_name: str) -> pathlib.Path | None:
    """Write the best trial's parameter file (``experiments.params`` schema), or None if no
    trial completed. With two objectives, the best trial is :func:`pareto_choice`'s."""
    completed = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if not completed:
        _log.warning("no completed trial: no best parameters written")
        return None
    if config.multi_objective:
        best = pareto_choice(study, config)
        if best is None:
            _log.warning("no feasible completed trial: no best parameters written")
            return None
        values = dict(zip(config.objectives, best.values, strict=True))
        score = scalarised(best.values, config.objectives, config.effort_weight)
    else:
        best, score, values = study.best_trial, study.best_trial.value, None
    spec = trial_spec(best, config)
    return save_params(
        path, spec.task_kwargs, spec.tabularq_kwargs, flight=spec.flight,
        training={"total_timesteps": config.total_timesteps, "n_envs": config.n_envs,
                  "seed": config.seed, "seeds": config.train_seeds},
        score=score,
        study={"name": study.study_name, "storage": storage_name, "trial": best.number,
               **study_counts(study), "groups": list(config.groups),
               "eval_sets": list(config.eval_sets), "objectives": list(config.objectives),
               "values": values,
               "metric": "; ".join(f"{o}: {objective_module.METRIC_NAMES[o]}"
                                   for o in config.objectives)
                         + " (means over training seeds, FAA policy)",
               "effort_weight": config.effort_weight,
               "values_worst_seed": best.user_attrs.get("values_worst"),
               "optuna_params": best.params},
    )


def base_trial(study: optuna.Study,
               config: objective_module.ObjectiveConfig) -> optuna.trial.FrozenTrial | None:
    """The first completed trial that is the base itself (``--enqueue-base``): its
    parameters are exactly :func:`tuning.search_space.base_params` and cover every tuned
    parameter. None when the study has no such trial."""
    point = base_params(config.base, config.groups)
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)):
        if t.params == point:
            return t
    return None


def export_pareto(study: optuna.Study, path: str | pathlib.Path,
                  config: objective_module.ObjectiveConfig) -> pathlib.Path | None:
    """Write the Pareto front of a two-objective study as JSON (None for one objective or
    no completed trial): per front trial its number, values, worst-seed values, Optuna
    parameters and parameter spec."""
    if not config.multi_objective or not front_trials(study):
        return None
    front = [{"trial": t.number, "values": dict(zip(config.objectives, t.values, strict=True)),
              "values_worst_seed": t.user_attrs.get("values_worst"),
              "optuna_params": t.params, "params": trial_spec(t, config).to_json()}
             for t in sorted(front_trials(study), key=lambda t: t.number)]
    chosen = pareto_choice(study, config).number
    base = base_trial(study, config)
    doc = {"study": study.study_name, "objectives": list(config.objectives),
           "eval_sets": list(config.eval_sets), "effort_weight": config.effort_weight,
           "chosen_trial": chosen, "front": front,
           "base_trial": None if base is None else {
               "trial": base.number,
               "values": dict(zip(config.objectives, base.values, strict=True))},
           **study_counts(study)}
    return atomic_write_text(path, json.dumps(doc, indent=2, default=_json_number) + "\n")


def _json_number(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"not JSON: {value!r}")
