"""The tuning study as users run it: bad configurations stop at start-up, killed workers'
trials are failed and retried, processes sharing a study never train one parameter set
twice, two objectives keep a Pareto front, each trial is the mean over training seeds."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import optuna
import pytest

from tuning import objective as objective_module
from tuning import optimize
from tuning import study as study_lib

SCRIPT = optimize.__file__
TINY = ["--timesteps", "2048", "--n-envs", "64", "--n-evals", "2", "--train-seeds", "1",
        "--eval-sets", "nominal", "--no-tensorboard"]
#: a budget whose trials train for seconds, so that the 0.2 s poll sees one running before
#: it ends (with the compiled step a 40,960-step trial could start and end between polls)
KILLABLE = [*TINY[:1], "1024000", *TINY[2:]]
COMPLETE, FAIL, RUNNING = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL,
                           optuna.trial.TrialState.RUNNING)


def _argv(tmp_path, name, *extra, tiny=TINY):
    return [*tiny, "--run-dir", str(tmp_path / "runs"), "--study-name", name, *extra]


def _load(storage, name):
    if storage.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        storage = JournalStorage(JournalFileBackend(storage[len("journal:"):]))
    return optuna.load_study(study_name=name, storage=storage)


def _env():
    root = os.path.dirname(os.path.dirname(os.path.abspath(SCRIPT)))
    return {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}


def _wait_running(storage, name, n, timeout_s=120.0):
    """The ``n`` running trials once each has drawn its parameters (it is training)."""
    t0 = time.time()
    while time.time() - t0 < timeout_s:
        try:
            trials = _load(storage, name).get_trials(states=(RUNNING,))
        except KeyError:  # the study is not created yet
            trials = []
        busy = [t for t in trials if "phase" in t.user_attrs]  # suggested, training
        if len(busy) >= n:
            return busy
        time.sleep(0.2)
    raise AssertionError(f"no {n} running trials after {timeout_s} s")


def _dead(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as f:  # killed but not reaped by its new parent
        return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")


# ------------------------------------------------------------------ start-up validation
BAD = [
    (["--task", '{"foo": 1}'], "foo"),
    (["--task", '{"action_mode": "zzz"}'], "zzz"),
    (["--task", '{"reward": "nope"}'], "nope"),
    (["--task", "[1, 2]"], "--task"),
    (["--task", '{"observation": "pomdp"}'], "base configuration"),  # 2-D bins of paper_mdp
    (["--n-envs", "0"], "--n-envs"),
    (["--eval-sets", ","], "evaluation set"),
    (["--eval-sets", "nominal,moon"], "moon"),
    (["--effort-weight", "nan"], "--effort-weight"),
    (["--effort-weight", "-5"], "--effort-weight"),
    (["--effort-weight", "inf"], "--effort-weight"),
    (["--n-trials", "-3"], "--n-trials"),
    (["--n-trials", "0"], "--n-trials"),
    (["--timeout", "-1"], "--timeout"),
    (["--timeout", "nan"], "--timeout"),
    (["--groups", ","], "group"),
    (["--groups", "reward,colour"], "colour"),
    (["--objectives", "itae"], "objectives"),
    (["--objectives", "itae,effort", "--sampler", "cmaes"], "cmaes"),
    (["--train-seeds", "0"], "--train-seeds"),
    (["--workers", "0"], "--workers"),
    (["--seed", "-1"], "--seed"),
    (["--tabq-base", "zzz"], "zzz"),
    (["--formulation", "zzz"], "zzz"),
    (["--storage", "journal:"], "journal"),
    (["--storage", "not a url"], "--storage"),
    (["--grace-period", "1", "--heartbeat-interval", "5"], "--grace-period"),
]


@pytest.mark.parametrize(("extra", "match"), BAD, ids=[" ".join(b[0]) for b in BAD])
def test_bad_configuration_stops_at_start_up_and_stores_nothing(tmp_path, extra, match):
    with pytest.raises(ValueError, match=match):
        optimize.main(_argv(tmp_path, "bad", "--n-trials", "1", *extra))
    assert not (tmp_path / "runs").exists()  # no study, no database file, no logs
    # the name is still free for a good configuration
    optimize.check_args(optimize.build_parser().parse_args(_argv(tmp_path, "bad")))


def test_bad_configuration_exits_non_zero_naming_it(tmp_path):
    journal = tmp_path / "s.log"
    proc = subprocess.run(
        [sys.executable, SCRIPT, *_argv(tmp_path, "b", "--effort-weight", "nan",
                                        "--storage", f"journal:{journal}")],
        capture_output=True, text=True, env=_env(), timeout=120)
    assert proc.returncode == 2
    assert "--effort-weight must be finite and >= 0, got nan" in proc.stderr
    assert not journal.exists() and not (tmp_path / "runs").exists()


def test_group_order_does_not_make_another_configuration(tmp_path):
    parse = optimize.build_parser().parse_args
    a = optimize.objective_config(parse(_argv(tmp_path, "g", "--groups", "reward,bins")))
    b = optimize.objective_config(parse(_argv(tmp_path, "g", "--groups", "bins,reward")))
    assert study_lib.config_fingerprint(a) == study_lib.config_fingerprint(b)
    study_lib.open_study("g", None, a)
    storage = optuna.storages.InMemoryStorage()
    study_lib.open_study("g", storage, a)
    study_lib.open_study("g", storage, b)  # not refused
    # a study stored with the groups in the other order (as older versions wrote them)
    optuna.load_study(study_name="g", storage=storage).set_user_attr(
        "tuning_config", {**study_lib.config_fingerprint(a), "groups": ["reward", "bins"]})
    study_lib.open_study("g", storage, b)


# ------------------------------------------------------------------ crash safety
@pytest.mark.parametrize("kind", ["journal", "sqlite"])
def test_killed_worker_trial_is_failed_and_retried(tmp_path, kind):
    storage = (f"journal:{tmp_path / 's.log'}" if kind == "journal"
               else f"sqlite:///{tmp_path / 's.db'}")
    argv = _argv(tmp_path, "k", "--storage", storage, "--n-trials", "1",
                 "--heartbeat-interval", "1", "--pruner", "none",
                 tiny=KILLABLE)
    worker = subprocess.Popen([sys.executable, SCRIPT, *argv], env=_env(),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        (running,) = _wait_running(storage, "k", 1)
        assert running.user_attrs["worker"]["pid"] == worker.pid
        worker.send_signal(signal.SIGKILL)
        worker.wait(30)
    finally:
        worker.kill()
    assert _load(storage, "k").trials[0].state == RUNNING  # what a kill -9 leaves
    optimize.main(argv)  # the rerun
    trials = _load(storage, "k").trials
    assert trials[0].state == FAIL
    retry = trials[1]
    assert retry.state == COMPLETE and retry.system_attrs["failed_trial"] == 0
    assert retry.params == trials[0].params


def test_killing_the_workers_parent_stops_its_workers_and_the_rerun_writes_outputs(tmp_path):
    storage = f"journal:{tmp_path / 'p.log'}"
    argv = _argv(tmp_path, "p", "--storage", storage, "--workers", "2", "--n-trials", "2",
                 "--heartbeat-interval", "1", "--pruner", "none",
                 tiny=KILLABLE)
    parent = subprocess.Popen([sys.executable, SCRIPT, *argv], env=_env(),
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while True:  # the worker subprocess's trial, training
            child = [t for t in _wait_running(storage, "p", 1)
                     if t.user_attrs["worker"]["pid"] != parent.pid]
            if child or time.time() - t0 > 120:
                break
            time.sleep(0.1)
        (child,) = child
        child_pid = child.user_attrs["worker"]["pid"]
        parent.send_signal(signal.SIGKILL)
        parent.wait(30)
        t0 = time.time()
        while not _dead(child_pid) and time.time() - t0 < 10:
            time.sleep(0.1)
        assert _dead(child_pid), "the orphaned worker runs on"
    finally:
        parent.kill()
    out = tmp_path / "runs" / "p"
    assert not (out / "best.json").exists()
    assert _load(storage, "p").trials[child.number].state == RUNNING
    i = argv.index("--workers")
    rerun = argv[:i] + argv[i + 2:]
    rerun[rerun.index("--n-trials") + 1] = "1"
    summary = optimize.main(rerun)
    assert (out / "best.json").is_file() and summary["best_params"] == str(out / "best.json")
    assert (out / "history.png").is_file()
    trials = _load(storage, "p").trials
    assert trials[child.number].state == FAIL
    retries = [t for t in trials if t.system_attrs.get("failed_trial") == child.number]
    assert [t.state for t in retries] == [COMPLETE] and summary["n_retried"] >= 1


def test_a_trial_whose_heartbeat_stopped_is_stale_even_from_another_host():
    storage = optuna.storages.InMemoryStorage()
    study = optuna.create_study(storage=storage)
    trial = study.ask({"x": optuna.distributions.FloatDistribution(0, 1)})
    trial.set_user_attr("worker", {"host": "elsewhere", "pid": 1, "start": None,
                                   "trial": trial.number})
    trial.set_user_attr("heartbeat_unix", time.time() - 30.0)
    assert study_lib.fail_stale_trials(study, grace_period_s=60.0) == []  # within grace
    retried = []
    failed = study_lib.fail_stale_trials(study, 10.0, lambda s, t: retried.append(t.number))
    assert failed == [0] and retried == [0]
    assert study.trials[0].state == FAIL


# ------------------------------------------------------------------ no wasted trials
def test_two_processes_with_the_same_command_draw_different_points(tmp_path):
    storage = f"journal:{tmp_path / 'c.log'}"
    argv = _argv(tmp_path, "c", "--storage", storage, "--n-trials", "2",
                 "--sampler", "random", "--pruner", "none")
    procs = [subprocess.Popen([sys.executable, SCRIPT, *argv], env=_env(),
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    for p in procs:
        assert p.wait(300) == 0, p.stderr.read()
    trials = _load(storage, "c").trials
    assert len(trials) == 4
    params = [json.dumps(t.params, sort_keys=True) for t in trials]
    assert len(set(params)) == 4, "two processes evaluated the same parameters"
    assert len({t.user_attrs["sampler_seed"] for t in trials}) == 2


def test_a_resumed_random_study_does_not_replay_its_points(tmp_path):
    argv = _argv(tmp_path, "r", "--n-trials", "2", "--sampler", "random", "--pruner", "none")
    optimize.main(argv)
    optimize.main(argv)
    url = f"sqlite:///{tmp_path / 'runs' / 'studies.db'}"
    params = [json.dumps(t.params, sort_keys=True) for t in _load(url, "r").trials]
    assert len(params) == 4 and len(set(params)) == 4


def test_a_completed_parameter_set_is_not_trained_again(tmp_path, monkeypatch):
    # the state group alone has four points: eight trials over a resume must train each
    # one once and return the stored value for the rest
    real, trained = objective_module.train_and_score, []

    def counting(spec, *args, **kwargs):
        trained.append(json.dumps(spec.task_kwargs, sort_keys=True))
        return real(spec, *args, **kwargs)

    monkeypatch.setattr(objective_module, "train_and_score", counting)
    argv = _argv(tmp_path, "d", "--groups", "state", "--sampler", "random",
                 "--pruner", "none")
    optimize.main([*argv, "--n-trials", "4"])
    optimize.main([*argv, "--n-trials", "4"])  # a resume
    trials = _load(f"sqlite:///{tmp_path / 'runs' / 'studies.db'}", "d").trials
    assert len(trials) == 8 and all(t.state == COMPLETE for t in trials)
    assert len(trained) == len(set(trained)) == len({json.dumps(t.params, sort_keys=True)
                                                     for t in trials})
    duplicates = [t for t in trials if "duplicate_of" in t.user_attrs]
    assert len(duplicates) == 8 - len(trained) >= 4
    for t in duplicates:
        twin = trials[t.user_attrs["duplicate_of"]]
        assert twin.params == t.params and twin.value == t.value
        assert "duplicate_of" not in twin.user_attrs


# ------------------------------------------------------------------ objectives, seeds
def _fake_train(per_seed_parts):
    def train(spec, config, report=None, tb=None, seed=None, cache=None):
        parts = per_seed_parts[seed]
        if report is not None:
            report(float(np.mean([p["score"] for p in parts.values()])), parts,
                   config.total_timesteps)
        return None, {"parts": parts, "history": [(config.total_timesteps, 0.0)],
                      "stopped": False}, None
    return train


def _part(itae, effort, terminated=0.0, weight=3.0):
    return {"itae_deg_s2": itae, "control_effort_rad": effort,
            "terminated_fraction": terminated,
            "score": itae + weight * effort + 1000.0 * terminated}


def test_trial_value_is_the_mean_over_training_seeds_and_the_worst_is_kept(monkeypatch):
    # hand-computed: seed 0 scores (2 + 3*0.1 + 4 + 3*0.3) / 2 = 3.6, seed 1 (6 + 0.3 +
    # 8 + 0.3) / 2 = 7.3 (weight 3, no termination); the value is their mean 5.45
    parts = {0: {"nominal": _part(2.0, 0.1), "tracking": _part(4.0, 0.3)},
             1: {"nominal": _part(6.0, 0.1), "tracking": _part(8.0, 0.1)}}
    monkeypatch.setattr(objective_module, "train_and_score", _fake_train(parts))
    config = objective_module.ObjectiveConfig(
        total_timesteps=64, n_envs=64, n_evals=1, eval_sets=("nominal", "tracking"),
        effort_weight=3.0, n_seeds=2, base=optimize.base_spec("paper", "paper_mdp", {}),
        groups=("faa",))
    study = study_lib.open_study("m", None, config)
    study.optimize(study_lib.make_objective(config, heartbeat_interval=None), n_trials=1)
    t = study.trials[0]
    assert t.value == pytest.approx(5.45)
    np.testing.assert_allclose(t.user_attrs["values_per_seed"], [[3.6], [7.3]])
    assert t.user_attrs["values_worst"] == pytest.approx([7.3])
    assert t.user_attrs["sets"]["tracking"][0] == pytest.approx(6.0)  # [ITAE, effort, exits]
    # two objectives: itae (+ the termination penalty) and effort, each a mean over sets
    parts[1]["tracking"] = _part(8.0, 0.1, terminated=0.5)
    config2 = objective_module.ObjectiveConfig(
        total_timesteps=64, n_envs=64, n_evals=1, eval_sets=("nominal", "tracking"),
        n_seeds=2, objectives=("itae", "effort"),
        base=optimize.base_spec("paper", "paper_mdp", {}), groups=("faa",))
    study2 = study_lib.open_study("m2", None, config2)
    study2.optimize(study_lib.make_objective(config2, heartbeat_interval=None), n_trials=1)
    # itae: seed 0 (2 + 4)/2 = 3, seed 1 (6 + 8 + 500)/2 = 257; effort 0.2 and 0.1
    assert study2.trials[0].values == pytest.approx([130.0, 0.15])
    assert study2.trials[0].user_attrs["values_worst"] == pytest.approx([257.0, 0.2])


def test_robust_sets_are_the_default_and_follow_the_evaluation_sets():
    from envs.evaluation import EVALUATION_SETS

    config = optimize.objective_config(optimize.build_parser().parse_args([]))
    assert config.eval_sets == objective_module.ROBUST_SETS
    assert config.n_seeds == 3 and config.objectives == ("score",)
    assert {"nominal", "turbulence_noise", "tracking_disturbed"} <= set(config.eval_sets)
    want = [s for s in objective_module.ROBUST_SET_CANDIDATES if s in EVALUATION_SETS]
    assert list(config.eval_sets) == want
    assert objective_module.parse_eval_sets("robust,tracking") == (*want, "tracking")


def test_two_objective_study_keeps_the_pareto_front(tmp_path, monkeypatch):
    from tuning import report

    refs = tmp_path / "refs.json"
    refs.write_text(json.dumps({"eval_sets": ["nominal"], "points": {
        "PID front": [[0.3, 0.09], [0.25, 0.2]], "preset tracking": [[5.0, 0.7]]}}))
    monkeypatch.setattr(report, "REFERENCE_POINTS_FILE", refs)
    summary = optimize.main(_argv(tmp_path, "mo", "--objectives", "itae,effort",
                                  "--sampler", "nsga2", "--n-trials", "3", "--pruner", "none"))
    study = _load(f"sqlite:///{tmp_path / 'runs' / 'studies.db'}", "mo")
    assert len(study.directions) == 2 and summary["objectives"] == ["itae", "effort"]
    front = json.loads((tmp_path / "runs" / "mo" / "pareto.json").read_text())
    assert [p["trial"] for p in front["front"]] == sorted(t.number for t in study.best_trials)
    for p in front["front"]:  # nothing on the front is dominated by a completed trial
        v = np.array([p["values"]["itae"], p["values"]["effort"]])
        assert not any(np.all(np.array(t.values) <= v) and np.any(np.array(t.values) < v)
                       for t in study.trials if t.state == COMPLETE)
    # the one parameter file is the front point of smallest ITAE + weight * effort
    best = json.loads((tmp_path / "runs" / "mo" / "best.json").read_text())
    w = best["study"]["effort_weight"]
    chosen = min(study.best_trials, key=lambda t: t.values[0] + w * t.values[1])
    assert best["study"]["trial"] == chosen.number == front["chosen_trial"]
    assert best["score"] == pytest.approx(chosen.values[0] + w * chosen.values[1])
    assert (tmp_path / "runs" / "mo" / "pareto.png").is_file()
    assert (tmp_path / "runs" / "mo" / "history_effort.png").is_file()
    assert summary["plots"]["pareto"].endswith("pareto.png")
    assert study.metric_names == ["itae", "effort"]  # what optuna-dashboard shows
    assert report.load_reference_points(
        optimize.objective_config(optimize.build_parser().parse_args(
            _argv(tmp_path, "x", "--objectives", "itae,effort"))))["PID front"] == [
        (0.3, 0.09), (0.25, 0.2)]
    assert report.load_reference_points(optimize.objective_config(  # other objectives
        optimize.build_parser().parse_args(_argv(tmp_path, "x", "--objectives", "ratio")))) == {}
    with pytest.raises(ValueError, match="objectives"):  # a single-objective rerun is refused
        optimize.main(_argv(tmp_path, "mo", "--n-trials", "1"))


def test_help_shows_the_default_formulation_as_the_base():
    from experiments.formulations import DEFAULT_FORMULATION

    text = " ".join(optimize.build_parser().format_help().split())
    assert f"are the base of the untuned groups (default: {DEFAULT_FORMULATION})" in text
    assert "(default: paper" not in text  # no preset base unless asked for
    base = optimize.objective_config(optimize.build_parser().parse_args([])).base
    assert base.flight == optimize.formulation_spec(DEFAULT_FORMULATION, {}).flight
