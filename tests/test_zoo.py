"""The rl-zoo3 plugin: ``python -m sb3_tabq.zoo`` end to end, its hyper-parameter files, and
the ``--optimize`` sampler and converter.

rl-zoo3 patches gymnasium's ``TimeLimit`` when imported, so everything that imports it runs
in a subprocess and the rest of the suite never sees the patch.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from optuna.trial import FixedTrial

import envs
from experiments import zoo_hyperparams as gen
from experiments.formulations import DEFAULT_FORMULATION, get_formulation, resolve_tabularq_kwargs
from sb3_tabq import TabularQ, zoo

REPO = Path(__file__).resolve().parents[1]
HAVE_ZOO = importlib.util.find_spec("rl_zoo3") is not None
needs_zoo = pytest.mark.skipif(
    not HAVE_ZOO, reason="rl-zoo3 is not installed (pip install -e '.[zoo]')"
)
#: keys of an rl-zoo3 entry that are not TabularQ keywords
ZOO_KEYS = ("n_timesteps", "n_envs", "policy", "env_kwargs")
PROBES = np.linspace(1.0, 0.0, 11)


def run_zoo(*args, cwd, check=True):
    env = {**os.environ, "PYTHONPATH": str(REPO), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-m", "sb3_tabq.zoo", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=300)
    if check:
        assert proc.returncode == 0, f"{args} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def tabq_kwargs(entry):
    return {k: v for k, v in entry.items() if k not in ZOO_KEYS}


# --------------------------------------------------------------------------- end to end
@needs_zoo
def test_train_then_enjoy_frozenlake(tmp_path):
    # deterministic lake, a random behaviour policy: the greedy one becomes optimal
    run_zoo("train", "--algo", "tabq", "--env", "FrozenLake-v1", "-f", "logs", "-n", 12_000,
            "--seed", 0, "--eval-freq", 6_000, "--eval-episodes", 1, "--log-interval", -2,
            "--env-kwargs", "is_slippery:False",
            "-params", "gamma:0.95", "learning_rate_initial:0.5", "learning_rate_final:0.5",
            "exploration_initial_eps:1.0", "exploration_final_eps:1.0", cwd=tmp_path)
    run_dir = tmp_path / "logs" / "tabq" / "FrozenLake-v1_1"
    model = TabularQ.load(run_dir / "FrozenLake-v1.zip")
    assert (run_dir / "best_model.zip").is_file()
    assert model.num_timesteps >= 12_000 and model.q_table.shape == (16, 4)
    assert model.gamma == 0.95  # the -params override reached TabularQ
    # the shortest path is 6 steps: Q(start) = gamma^5
    assert model.q_table[0].max() == pytest.approx(0.95**5, rel=1e-3)
    config = yaml.load((run_dir / "FrozenLake-v1" / "config.yml").read_text(),
                       Loader=yaml.UnsafeLoader)
    assert config["exploration_fraction"] == 0.5  # the rest came from sb3_tabq's file

    out = run_zoo("enjoy", "--algo", "tabq", "--env", "FrozenLake-v1", "-f", "logs",
                  "--no-render", "-n", 60, cwd=tmp_path).stdout
    assert "Mean reward: 1.00 +/- 0.00" in out  # every replayed episode reaches the goal


@needs_zoo
def test_schedule_conflict_fails_the_command(tmp_path):
    # the file gives learning_rate_initial/final; an explicit learning_rate conflicts
    proc = run_zoo("train", "--algo", "tabq", "--env", "FrozenLake-v1", "-f", "logs", "-n",
                   100, "-params", "learning_rate:0.5", cwd=tmp_path, check=False)
    assert proc.returncode != 0
    assert "give either learning_rate or learning_rate_initial" in proc.stderr


@needs_zoo
def test_optimize_two_trials_then_train_a_trial(tmp_path):
    run_zoo("train", "--algo", "tabq", "--env", "Taxi-v4", "-f", "logs", "-n", 1_000,
            "--optimize", "--n-trials", 2, "--n-evaluations", 1, "--sampler", "random",
            "--pruner", "none", "--no-optim-plots", "--eval-episodes", 2, "--seed", 0,
            "--study-name", "s", "--storage", "logs/s.log", cwd=tmp_path)
    import pandas as pd

    (report,) = (tmp_path / "logs" / "tabq").glob("report_Taxi-v4_2-trials-1000-*.csv")
    trials = pd.read_csv(report)
    assert list(trials["state"]) == ["COMPLETE", "COMPLETE"]
    assert {"params_one_minus_gamma", "params_learning_rate_initial",
            "params_exploration_fraction"} <= set(trials.columns)
    assert "params_n_bins" not in trials.columns  # Discrete observations: nothing to bin

    # --trial-id trains with trial 1's values through the converter
    run_zoo("train", "--algo", "tabq", "--env", "Taxi-v4", "-f", "logs", "-n", 500,
            "--study-name", "s", "--storage", "logs/s.log", "--trial-id", 1,
            "--eval-freq", -1, "--log-interval", -2, cwd=tmp_path)
    (model_path,) = (tmp_path / "logs" / "tabq").glob("Taxi-v4_*/Taxi-v4.zip")
    model = TabularQ.load(model_path)
    trial = trials.iloc[1]
    assert model.gamma == pytest.approx(1 - trial["params_one_minus_gamma"])
    initial = trial["params_learning_rate_initial"]
    final = initial * trial["params_learning_rate_final_ratio"]
    assert model.lr_schedule(1.0) == pytest.approx(initial)
    assert model.lr_schedule(0.0) == pytest.approx(final)


@needs_zoo
def test_chakapitch_train_evaluates_and_records_the_file_task(tmp_path):
    run_zoo("train", "--algo", "tabq", "--env", "ChakaPitch-v0", "--gym-packages", "envs",
            "-f", "logs", "-n", 1_000, "--seed", 0, "--eval-freq", 500, "--eval-episodes", 1,
            "--log-interval", -2, "--eval-env-kwargs", "episode_seconds:2.0", cwd=tmp_path)
    run_dir = tmp_path / "logs" / "tabq" / "ChakaPitch-v0_1"
    entry = yaml.safe_load((REPO / "envs" / "hyperparams" / "tabq.yml").read_text())[
        "ChakaPitch-v0"]
    steps = envs.make_task_config(**entry["env_kwargs"]).episode_steps
    # training ran the file's task (5 s at 10 Hz); evaluation the same task cut to 2 s by
    # --eval-env-kwargs: 20 steps at the file's dt (the env's default dt would give 200)
    monitor = np.loadtxt(run_dir / "0.monitor.csv", delimiter=",", skiprows=2, ndmin=2)
    assert (monitor[:, 1] == steps).all() and steps == 50
    lengths = np.load(run_dir / "evaluations.npz")["ep_lengths"]
    assert lengths.shape == (2, 1) and (lengths == 20).all()
    model = TabularQ.load(run_dir / "ChakaPitch-v0.zip")
    np.testing.assert_array_equal(model.policy.action_grid.levels.ravel(),
                                  entry["action_levels"])

    # record films the same task: it is given the saved env_kwargs
    code = ("from sb3_tabq import zoo\n"
            "print(zoo._saved_env_kwargs_args(['--env', 'ChakaPitch-v0', '-f', 'logs']))")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(REPO)})
    option, *pairs = eval(proc.stdout.strip().splitlines()[-1])
    assert option == "--env-kwargs"
    assert {p.split(":", 1)[0]: eval(p.split(":", 1)[1]) for p in pairs} == entry["env_kwargs"]
    run_zoo("record", "--algo", "tabq", "--env", "ChakaPitch-v0", "--gym-packages", "envs",
            "-f", "logs", "-n", 5, "-o", tmp_path / "videos", cwd=tmp_path)
    (video,) = (tmp_path / "videos").glob("*.mp4")
    assert video.stat().st_size > 0


@needs_zoo
def test_register_fills_every_rl_zoo3_table(tmp_path):
    code = (
        "from rl_zoo3.utils import ALGOS\n"
        "from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER, HYPERPARAMS_CONVERTER\n"
        "from sb3_tabq import TabularQ, zoo\n"
        "zoo.register('FrozenLake-v1')\n"
        "assert ALGOS['tabq'] is TabularQ\n"
        "assert HYPERPARAMS_CONVERTER['tabq'] is zoo.convert_tabq_params\n"
        "from optuna.trial import FixedTrial\n"
        "p = dict(one_minus_gamma=0.01, learning_rate_initial=0.5,"
        " learning_rate_final_ratio=0.1, learning_rate_fraction=0.5,"
        " exploration_initial_eps=0.8, exploration_final_eps_ratio=0.25,"
        " exploration_fraction=0.4, n_bins=7)\n"
        "assert 'n_bins' not in HYPERPARAMS_SAMPLER['tabq'](FixedTrial(p), 0, 1, {})\n"
        "zoo.register('CartPole-v1')\n"
        "assert HYPERPARAMS_SAMPLER['tabq'](FixedTrial(p), 0, 1, {})['n_bins'] == 7\n"
        "print('ok')\n"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_missing_rl_zoo3_says_how_to_install(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rl_zoo3", None)  # import rl_zoo3 -> ImportError
    with pytest.raises(SystemExit) as exc:
        zoo.main(["train", "--algo", "tabq", "--env", "FrozenLake-v1"])
    assert exc.value.code == 1
    assert "pip install -e '.[zoo]'" in capsys.readouterr().err


def test_unknown_command_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        zoo.main(["fly", "--env", "FrozenLake-v1"])
    assert exc.value.code == 2 and "unknown command 'fly'" in capsys.readouterr().err


# --------------------------------------------------------------------------- optimisation
SAMPLED = dict(one_minus_gamma=0.01, learning_rate_initial=0.5, learning_rate_final_ratio=0.1,
               learning_rate_fraction=0.5, exploration_initial_eps=0.8,
               exploration_final_eps_ratio=0.25, exploration_fraction=0.4, n_bins=7)


def test_sampler_gives_tabularq_keywords_for_a_box_env():
    kwargs = zoo.sample_tabq_params(FixedTrial(SAMPLED), 0, 1, {}, box_observations=True)
    # what --trial-id rebuilds from the stored values is the same, less the None that lets a
    # trial's schedules replace a file's learning_rate/epsilon
    assert kwargs["learning_rate"] is None and kwargs["epsilon"] is None
    assert zoo.convert_tabq_params(dict(SAMPLED)) == {
        k: v for k, v in kwargs.items() if k not in ("learning_rate", "epsilon")}
    # as rl-zoo3 does: the file's keywords updated by the sampled ones. CartPole: the two
    # velocity dims get edges, x and theta n_bins uniform bins
    file_kwargs = {"obs_edges": [None, [-3, 0, 3], None, [-3, 0, 3]], "learning_rate": 0.1,
                   "epsilon": 0.1, "exploration_initial_eps": 0.3}
    model = TabularQ(env=gym.make("CartPole-v1"), **{**file_kwargs, **kwargs})
    assert model.gamma == pytest.approx(0.99)
    assert model.q_table.shape == (7 * 2 * 7 * 2, 2)
    # alpha 0.5 -> 0.05 over half of training; epsilon 0.8 -> 0.2 over 40 %
    assert model.lr_schedule(0.75) == pytest.approx(0.5 - 0.25 / 0.5 * 0.45)
    assert model.lr_schedule(0.2) == pytest.approx(0.05)
    assert model.exploration_schedule(0.8) == pytest.approx(0.8 - 0.2 / 0.4 * 0.6)
    assert model.exploration_schedule(0.5) == pytest.approx(0.2)


def test_sampler_skips_bins_for_discrete_observations():
    params = {k: v for k, v in SAMPLED.items() if k != "n_bins"}
    kwargs = zoo.sample_tabq_params(FixedTrial(params), 0, 1, {})
    assert "n_bins" not in kwargs
    TabularQ(env="FrozenLake-v1", **kwargs)  # the sampled keywords are valid together


def test_box_env_detection():
    assert zoo._is_box_env("CartPole-v1") and not zoo._is_box_env("Taxi-v4")


# --------------------------------------------------------------------------- hyper-parameters
def test_shipped_entries_build_tabularq():
    entries = yaml.safe_load(zoo.default_hyperparams_path().read_text())
    assert {"FrozenLake-v1", "Taxi-v4", "CliffWalking-v1", "CartPole-v1"} <= set(entries)
    for env_id, entry in entries.items():
        assert env_id in gym.envs.registry, env_id
        env = gym.make(env_id, **entry.get("env_kwargs", {}))
        model = TabularQ(env=env, policy=entry["policy"], **tabq_kwargs(entry))
        assert entry["n_timesteps"] > 0 and model.q_table.size > 0


def test_cartpole_entry_bins_theta_uniformly_with_n_bins():
    entry = yaml.safe_load(zoo.default_hyperparams_path().read_text())["CartPole-v1"]
    model = TabularQ(env=gym.make("CartPole-v1"), **tabq_kwargs(entry))
    assert model.q_table.shape == (1 * 1 * 12 * 3, 2)
    theta_edges = model.policy.indexer.edges[2]
    # 12 cells of 2 * 0.419 / 12 = 0.070 rad: the n_bins that --optimize tunes applies here
    np.testing.assert_allclose(np.diff(theta_edges), 2 * 0.41887903 / 12, rtol=1e-6)


def test_chakapitch_files_are_generated_from_the_registry():
    for path, text in gen.rendered().items():
        assert path.read_text() == text, f"{path} is stale: python -m experiments.zoo_hyperparams"
    assert gen.main(["--check"]) == 0


@pytest.mark.parametrize("file, names", list(gen.FILES.items()))
def test_chakapitch_entries_train_what_the_registry_trains(file, names):
    entries = yaml.safe_load((gen.HYPERPARAMS_DIR / file).read_text())
    for name in names:
        formulation = get_formulation(name)
        entry = entries[gen.env_id(formulation)]
        config = envs.make_task_config(**formulation.task_kwargs)
        assert envs.make_task_config(**entry["env_kwargs"]) == config
        assert entry["n_timesteps"] == formulation.episodes * config.episode_steps
        env = gym.make(gen.env_id(formulation), **entry["env_kwargs"])
        ours = TabularQ(env=env, **tabq_kwargs(entry))
        theirs = TabularQ(env=env, **resolve_tabularq_kwargs(formulation.tabularq_kwargs))
        assert ours.gamma == theirs.gamma
        for p in PROBES:
            assert ours.lr_schedule(p) == pytest.approx(theirs.lr_schedule(p), abs=1e-15)
            assert ours.exploration_schedule(p) == pytest.approx(theirs.exploration_schedule(p),
                                                                 abs=1e-15)
        for a, b in zip(ours.policy.indexer.edges, theirs.policy.indexer.edges, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(ours.policy.action_grid.levels,
                                      theirs.policy.action_grid.levels)


def test_default_file_holds_the_default_formulation():
    entries = yaml.safe_load((gen.HYPERPARAMS_DIR / "tabq.yml").read_text())
    default = get_formulation(DEFAULT_FORMULATION)
    assert entries["ChakaPitch-v0"] == gen.zoo_entry(default)


def test_gym_package_entries_are_merged_and_duplicates_refused(tmp_path, monkeypatch):
    merged = zoo.collect_hyperparams(["envs"])
    assert {"FrozenLake-v1", "ChakaPitch-v0"} <= set(merged)
    pkg = tmp_path / "dup_envs_pkg"
    (pkg / "hyperparams").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "hyperparams" / "tabq.yml").write_text("FrozenLake-v1:\n  n_timesteps: 10\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match="'FrozenLake-v1' are given twice"):
        zoo.collect_hyperparams(["dup_envs_pkg"])


def test_both_envs_get_the_entry_env_kwargs_updated_by_the_command_line():
    entries = {"A-v0": {"env_kwargs": {"dt_s": 0.1, "theta0_range_deg": [-1.0, 3.0]}},
               "B-v0": {"n_timesteps": 5}}
    file_kwargs = ["dt_s:0.1", "theta0_range_deg:[-1.0, 3.0]"]
    assert zoo.env_kwargs_args(entries, "A-v0") == [
        "--env-kwargs", *file_kwargs, "--eval-env-kwargs", *file_kwargs]
    # later key:value pairs win in rl-zoo3's parser: the command line's come last
    assert zoo.env_kwargs_args(entries, "A-v0", ["dt_s:0.05"], ["reward:'paper'"]) == [
        "--env-kwargs", *file_kwargs, "dt_s:0.05",
        "--eval-env-kwargs", *file_kwargs, "dt_s:0.05", "reward:'paper'"]
    assert zoo.env_kwargs_args(entries, "B-v0", ["x:1"]) == []  # nothing to add


def test_strip_option():
    argv = ["--env", "E", "--gym-packages", "a", "b", "-f", "logs", "--gym-packages=c"]
    assert zoo._strip_option(argv, "--gym-packages") == ["--env", "E", "-f", "logs"]
