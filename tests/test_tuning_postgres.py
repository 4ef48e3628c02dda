"""Two tuning workers on a real PostgreSQL server: a throwaway cluster started by a fixture
(Debian's ``postgresql`` package: initdb and pg_ctl; ``.ci/run`` installs it in CI)."""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile

import optuna
import pytest

from tuning import optimize
from tuning import study as study_lib


def _pg_bin(name: str) -> str | None:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return found[-1] if found else shutil.which(name)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url():
    """``postgresql://`` URL (the form the docs show: SQLAlchemy picks the driver) of a fresh
    cluster on a free localhost port."""
    initdb, pg_ctl = _pg_bin("initdb"), _pg_bin("pg_ctl")
    if initdb is None or pg_ctl is None:
        pytest.skip("PostgreSQL server binaries (initdb, pg_ctl) not found: "
                    "apt-get install postgresql")
    try:
        study_lib.check_storage("postgresql://postgres@127.0.0.1/postgres")
    except ValueError as exc:  # the driver SQLAlchemy picks for the plain URL is missing
        pytest.skip(str(exc))
    run_as: list[str] = []
    root = tempfile.mkdtemp(prefix="tabq_pg_")
    if os.geteuid() == 0:  # initdb refuses root: run the server as the postgres user
        try:
            user = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user for the server")
        os.chown(root, user.pw_uid, user.pw_gid)
        run_as = ["runuser", "-u", "postgres", "--"]
    data, port = os.path.join(root, "data"), _free_port()
    subprocess.run([*run_as, initdb, "-D", data, "-U", "postgres", "--auth=trust", "-E",
                    "UTF8"], check=True, capture_output=True, timeout=120)
    opts = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
    subprocess.run([*run_as, pg_ctl, "-D", data, "-o", opts, "-l",
                    os.path.join(root, "log"), "-w", "start"], check=True,
                   capture_output=True, timeout=120)
    try:
        yield f"postgresql://postgres@127.0.0.1:{port}/postgres"
    finally:
        subprocess.run([*run_as, pg_ctl, "-D", data, "-m", "immediate", "stop"],
                       capture_output=True, timeout=60)
        shutil.rmtree(root, ignore_errors=True)


def test_two_workers_share_a_postgresql_study(tmp_path, postgres_url):
    argv = ["--timesteps", "2048", "--n-envs", "64", "--n-evals", "2", "--train-seeds", "1",
            "--eval-sets", "nominal", "--no-tensorboard", "--run-dir", str(tmp_path / "runs"),
            "--study-name", "pg", "--storage", postgres_url, "--workers", "2",
            "--n-trials", "2", "--sampler", "random", "--pruner", "none"]
    summary = optimize.main(argv)
    trials = optuna.load_study(study_name="pg", storage=postgres_url).trials
    assert sorted(t.number for t in trials) == [0, 1]  # each trial recorded once
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert len({t.user_attrs["worker"]["pid"] for t in trials}) == 2  # two processes
    assert len({str(t.params) for t in trials}) == 2
    assert summary["storage"] == postgres_url and summary["n_trials"] == 2
    assert (tmp_path / "runs" / "pg" / "best.json").is_file()
