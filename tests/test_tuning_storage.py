"""Tuning storages as the docs show them: the plain database URLs are checked for their
driver at start-up, several processes may create and share one new SQLite study, a trial
another worker finished first is not a crash, ``--outputs-only`` never creates a study, and
a ``--workers`` run whose worker died does not exit 0."""

from __future__ import annotations

import multiprocessing
import sys
import traceback

import optuna
import pytest

from tuning import optimize
from tuning import study as study_lib

TINY = ["--timesteps", "2048", "--n-envs", "64", "--n-evals", "2", "--train-seeds", "1",
        "--eval-sets", "nominal", "--no-tensorboard", "--sampler", "random", "--pruner",
        "none"]


def _argv(tmp_path, name, *extra):
    return [*TINY, "--run-dir", str(tmp_path / "runs"), "--study-name", name, *extra]


# ------------------------------------------------------------------ drivers
@pytest.mark.parametrize(("url", "module", "named"), [
    ("postgresql://tuner:PASSWORD@dbhost/optuna", "psycopg", "psycopg"),  # the docs' URL
    ("postgresql+psycopg2://tuner@dbhost/optuna", "psycopg2", "psycopg2-binary"),
    ("mysql://tuner@dbhost/optuna", "MySQLdb", "mysqlclient"),
    ("mysql+pymysql://tuner@dbhost/optuna", "pymysql", "PyMySQL"),
])
def test_a_database_url_without_its_driver_stops_at_start_up(monkeypatch, url, module, named):
    monkeypatch.setitem(sys.modules, module, None)  # import fails as if not installed
    with pytest.raises(ValueError, match=named):
        study_lib.check_storage(url)


def test_an_unknown_database_dialect_is_named():
    with pytest.raises(ValueError, match="nosuchdb"):
        study_lib.check_storage("nosuchdb://u@h/db")


def test_the_docs_postgresql_url_finds_its_driver():
    pytest.importorskip("psycopg", reason="the postgres extra is not installed")
    study_lib.check_storage("postgresql://tuner:PASSWORD@dbhost/optuna")  # no error


# ------------------------------------------------------------------ several processes
def _in_child(target, barrier, queue, *args):
    try:
        barrier.wait(timeout=60)
        target(*args)
        queue.put(None)
    except BaseException:  # noqa: BLE001 - the parent asserts on the text
        queue.put(traceback.format_exc())


def _at_once(target, n_procs, *args):
    """Run ``target(*args)`` in ``n_procs`` forked processes released together; the
    tracebacks of those that failed."""
    ctx = multiprocessing.get_context("fork")
    barrier, queue = ctx.Barrier(n_procs), ctx.Queue()
    procs = [ctx.Process(target=_in_child, args=(target, barrier, queue, *args))
             for _ in range(n_procs)]
    for p in procs:
        p.start()
    results = [queue.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    return [r for r in results if r is not None]


def _open_study(args, config):
    optimize._open(args, config)


def test_processes_creating_one_new_sqlite_study_at_once_all_open_it(tmp_path):
    """Without the creation lock 2 of 4 processes die, most rounds, with ``table studies
    already exists`` or ``UNIQUE constraint failed: alembic_version``."""
    for round_ in range(3):
        args = optimize.build_parser().parse_args(
            _argv(tmp_path / str(round_), "new", "--n-trials", "1"))
        config = optimize.check_args(args)
        failures = _at_once(_open_study, 4, args, config)
        assert failures == []
        storage = f"sqlite:///{tmp_path / str(round_) / 'runs' / 'studies.db'}"
        assert optuna.get_all_study_names(storage) == ["new"]


def _ask_some(url, n, out):
    storage = study_lib.make_storage(url, ".", heartbeat_interval=None)
    study = optuna.load_study(study_name="q", storage=storage)
    for _ in range(n):
        trial = study.ask()
        out.put(trial.number)


def test_processes_popping_queued_trials_never_get_the_same_one(tmp_path):
    """Queued (``WAITING``) trials, e.g. retries: each goes to one process only. Without
    ``BEGIN IMMEDIATE`` SQLite lets two processes read it ``WAITING`` and both run it."""
    url = f"sqlite:///{tmp_path / 'q.db'}"
    study = optuna.create_study(study_name="q", storage=study_lib.make_storage(
        url, ".", heartbeat_interval=None))
    for x in range(40):
        study.enqueue_trial({"x": float(x)})
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    assert _at_once(_ask_some, 4, url, 10, out) == []
    numbers = sorted(out.get(timeout=10) for _ in range(40))
    assert numbers == list(range(40))  # 40 asks, 40 different trials
    states = [t.state for t in optuna.load_study(study_name="q", storage=url).trials]
    assert states == [optuna.trial.TrialState.RUNNING] * 40  # none left queued, none added


def test_a_trial_another_worker_finished_first_does_not_end_this_worker(tmp_path):
    """What a live worker sees when another one failed its trial (the stale rule) and
    finished it: the stored state stands, the worker logs it and runs its next trial."""
    url = f"sqlite:///{tmp_path / 'race.db'}"
    study = optuna.create_study(study_name="r", storage=study_lib.make_storage(url, "."))
    other = optuna.load_study(study_name="r", storage=url)  # the other worker's handle

    def objective(trial):
        x = trial.suggest_float("x", 0.0, 1.0)
        if trial.number == 0:
            other.tell(trial.number, 7.0)  # finished elsewhere while this one ran it
        return x

    skipped = study_lib.optimize(study, objective, n_trials=3)
    trials = optuna.load_study(study_name="r", storage=url).trials
    assert skipped == 1
    assert [t.state for t in trials] == [optuna.trial.TrialState.COMPLETE] * 3
    assert trials[0].value == 7.0  # the other worker's result, not overwritten


def test_a_failing_objective_is_still_recorded_and_the_study_goes_on(tmp_path):
    study = optuna.create_study()

    def objective(trial):
        if trial.number == 0:
            raise RuntimeError("boom")
        return 1.0

    assert study_lib.optimize(study, objective, n_trials=2) == 0
    assert [t.state.name for t in study.trials] == ["FAIL", "COMPLETE"]


# ------------------------------------------------------------------ command line
def test_outputs_only_of_a_misspelt_study_is_an_error_and_creates_nothing(tmp_path, capsys):
    assert optimize.cli(_argv(tmp_path, "s", "--outputs-only")) == 2  # no database yet
    assert "no study 's'" in capsys.readouterr().err
    assert not (tmp_path / "runs" / "studies.db").exists()
    optimize.main(_argv(tmp_path, "s", "--n-trials", "1"))
    assert optimize.cli(_argv(tmp_path, "s_typo", "--outputs-only")) == 2
    err = capsys.readouterr().err
    assert "no study 's_typo'" in err and "['s']" in err
    url = f"sqlite:///{tmp_path / 'runs' / 'studies.db'}"
    assert optuna.get_all_study_names(url) == ["s"]
    assert optimize.cli(_argv(tmp_path, "s", "--outputs-only")) == 0


def test_a_workers_run_whose_worker_was_killed_exits_non_zero(tmp_path, monkeypatch, capsys):
    import subprocess

    def killed_worker(argv, shares):
        code = "import os, signal; os.kill(os.getpid(), signal.SIGKILL)"
        return [subprocess.Popen([sys.executable, "-c", code])]

    monkeypatch.setattr(optimize, "launch_workers", killed_worker)
    assert optimize.cli(_argv(tmp_path, "w", "--workers", "2", "--n-trials", "2")) == 1
    assert "codes [-9]" in capsys.readouterr().err
    assert (tmp_path / "runs" / "w" / "best.json").is_file()  # the finished trial's outputs
