"""Tuning: study runs, resumes, survives failing trials, shares a storage between workers;
parameter files round-trip; the search families are valid by construction."""

from __future__ import annotations

import json

import numpy as np
import optuna
import pytest

from experiments.params import TrialSpec, load_param_file, load_params, save_params
from experiments.presets import geometric_edges, get_preset
from sb3_tabq import FAAConfig
from tuning import objective as objective_module
from tuning import optimize
from tuning.search_space import parse_groups, suggest, trim_centred_levels

TINY = ["--timesteps", "2048", "--n-envs", "64", "--n-evals", "2", "--train-seeds", "1",
        "--eval-sets", "nominal"]


def _argv(tmp_path, name="s", *extra):
    return [*TINY, "--run-dir", str(tmp_path / "runs"), "--study-name", name, *extra]


def _study(tmp_path, name="s", storage=None):
    url = storage or f"sqlite:///{tmp_path / 'runs' / 'studies.db'}"
    if url.startswith("journal:"):
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        url = JournalStorage(JournalFileBackend(url[len("journal:"):]))
    return optuna.load_study(study_name=name, storage=url)


# --------------------------------------------------------------------------- studies
def test_three_trial_study_writes_loadable_best_params_and_resumes(tmp_path):
    summary = optimize.main(_argv(tmp_path, "s", "--n-trials", "3"))
    assert summary["n_trials"] == 3
    study = _study(tmp_path)
    assert all(t.state.is_finished() for t in study.trials)
    doc = load_param_file(summary["best_params"])
    # lower is better: the best trial is the completed trial with the smallest score
    completed = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = min(completed, key=lambda t: t.value)
    assert study.direction == optuna.study.StudyDirection.MINIMIZE
    assert doc["score"] == pytest.approx(best.value)
    assert doc["study"]["trial"] == best.number
    assert doc["study"]["optuna_params"] == best.params
    from tuning import study as study_lib

    config = optimize.objective_config(optimize.build_parser().parse_args(_argv(tmp_path, "s")))
    spec = study_lib.trial_spec(best, config)  # the spec, rebuilt from the trial's parameters
    assert doc["task_kwargs"] == json.loads(json.dumps(spec.task_kwargs))
    assert doc["training"] == {"total_timesteps": 2048, "n_envs": 64, "seed": 0, "seeds": [0]}
    # each trial reported after each of its training chunks, at env-step counts, the same
    # score as it returns (the pruner compares these, in the study's direction)
    steps = sorted(study.best_trial.intermediate_values)
    assert steps == [1024, 2048]
    assert all(t.intermediate_values[2048] == t.value for t in completed)
    assert (tmp_path / "runs" / "s" / "trial_0").is_dir()  # TensorBoard logs
    assert (tmp_path / "runs" / "s" / "history.png").is_file()

    # the file is usable as is by a training script, and it is the best trial's spec
    import envs
    from sb3_tabq import TabularQ

    task_kwargs, tq_kwargs = load_params(summary["best_params"])
    model = TabularQ(env=envs.ChakaPitchVecEnv(4, seed=0, **task_kwargs), **tq_kwargs)
    assert model.q_table.shape[0] == np.prod([len(e) - 1 for e in tq_kwargs["obs_edges"]])
    stored = spec.to_json()["tabularq_kwargs"]
    for got, want in zip(tq_kwargs["obs_edges"], stored["obs_edges"], strict=True):
        np.testing.assert_array_equal(got, want)
    assert tq_kwargs["faa"] == FAAConfig.from_value(stored["faa"]) == spec.tabularq_kwargs["faa"]
    assert tq_kwargs["learning_rate"](1.0) == pytest.approx(stored["learning_rate"]["start"])

    # same name again: the same study continues
    resumed = optimize.main(_argv(tmp_path, "s", "--n-trials", "2"))
    again = _study(tmp_path)
    assert again._study_id == study._study_id
    assert [t.number for t in again.trials] == [0, 1, 2, 3, 4]
    # a continued study explores on: it does not replay the parameters of its first trials
    first = [t.params for t in again.trials[:3]]
    assert all(t.params not in first for t in again.trials[3:])
    # and its best-parameter file is the best of all five trials
    redone = load_param_file(resumed["best_params"])
    finished = [t for t in again.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert redone["score"] == pytest.approx(min(t.value for t in finished))


def test_rerun_with_another_budget_is_refused(tmp_path):
    optimize.main(_argv(tmp_path, "s", "--n-trials", "1", "--pruner", "none"))
    argv = _argv(tmp_path, "s", "--n-trials", "1")
    argv[argv.index("2048")] = "4096"
    with pytest.raises(ValueError, match="total_timesteps"):
        optimize.main(argv)


def test_failing_trial_is_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    real = objective_module.train_and_score
    calls = []

    def flaky(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("injected failure")
        return real(*args, **kwargs)

    monkeypatch.setattr(objective_module, "train_and_score", flaky)
    summary = optimize.main(_argv(tmp_path, "f", "--n-trials", "3", "--no-tensorboard"))
    states = [t.state for t in _study(tmp_path, "f").trials]
    assert states[1] == optuna.trial.TrialState.FAIL
    assert states.count(optuna.trial.TrialState.FAIL) == 1 and len(states) == 3
    assert summary["best_params"] is not None


def test_best_trial_is_the_smallest_completed_score(tmp_path):
    from tuning import study as study_lib
    from tuning.objective import ObjectiveConfig

    config = ObjectiveConfig(total_timesteps=64, n_envs=64, n_evals=1, groups=("gamma",),
                             base=optimize.base_spec("paper", "paper_mdp", {}))
    study = study_lib.open_study("m", None, config)  # in-memory storage
    dist = optuna.distributions.FloatDistribution(0.001, 0.1, log=True)
    trials = [(3.0, "COMPLETE"), (1.5, "COMPLETE"), (0.5, "PRUNED"), (None, "FAIL"),
              (7.0, "COMPLETE"), (2.0, "COMPLETE")]
    for number, (value, state) in enumerate(trials):
        study.add_trial(optuna.trial.create_trial(
            state=optuna.trial.TrialState[state], value=value if state == "COMPLETE" else None,
            params={"gamma.one_minus_gamma": 0.001 * (number + 1)},
            distributions={"gamma.one_minus_gamma": dist},
            intermediate_values={1: value} if value is not None else {}))
    # the pruned trial's 0.5 is an intermediate value, not a score
    assert study.best_trial.number == 1 and study.best_value == 1.5
    path = study_lib.export_best(study, tmp_path / "best.json", config, "memory")
    doc = load_param_file(path)
    assert doc["score"] == 1.5 and doc["study"]["trial"] == 1
    assert doc["study"]["optuna_params"] == {"gamma.one_minus_gamma": 0.002}
    assert doc["tabularq_kwargs"]["gamma"] == pytest.approx(0.998)  # the trial's own spec
    assert (doc["study"]["n_complete"], doc["study"]["n_pruned"], doc["study"]["n_failed"]) == (
        4, 1, 1)


def test_two_workers_share_one_journal_storage(tmp_path):
    journal = f"journal:{tmp_path / 'study.log'}"
    summary = optimize.main(_argv(tmp_path, "w", "--n-trials", "4", "--workers", "2",
                                  "--storage", journal, "--no-tensorboard"))
    trials = _study(tmp_path, "w", journal).trials
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]  # each trial recorded once
    assert all(t.state.is_finished() for t in trials)
    assert summary["n_trials"] == 4


def test_bad_options_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown tuning group"):
        optimize.main(_argv(tmp_path, "b", "--groups", "reward,colour"))
    with pytest.raises(ValueError, match="unknown evaluation set"):
        optimize.main(_argv(tmp_path, "b", "--eval-sets", "nominal,moon"))
    assert optimize.split_trials(5, 2) == [3, 2]
    assert parse_groups("all") == ("reward", "bins", "schedules", "faa", "gamma", "actions",
                                   "training", "elevator_cost", "state")
    # canonical order: the order on the command line does not make another configuration
    assert parse_groups("training, faa,training") == ("faa", "training")
    assert parse_groups("bins,reward") == parse_groups("reward,bins")


# --------------------------------------------------------------------------- families
def test_geometric_edges_hand_derived():
    # widths 1, 2 per side, edge at 0, catch-all to 10
    assert geometric_edges(2, 2.0, smallest_width=1.0, outer_limit=10).tolist() == [
        -10, -3, -1, 0, 1, 3, 10]
    # uniform (growth 1), central cell: span 0.04 in 4 widths of 0.01
    np.testing.assert_allclose(geometric_edges(4, 1.0, span=0.04, zero_edge=False),
                               [-10, -0.04, -0.03, -0.02, -0.01, 0.01, 0.02, 0.03, 0.04, 10])
    with pytest.raises(ValueError, match="outer_limit"):
        geometric_edges(3, 2.0, span=20.0)
    with pytest.raises(ValueError, match="exactly one"):
        geometric_edges(3, 2.0)


def test_every_sampled_spec_is_valid():
    from envs.reward import get_reward_config
    from envs.task import make_task_config
    base = TrialSpec({"reward": "paper"}, get_preset("paper_mdp"))
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    for _ in range(40):
        trial = study.ask()
        spec = suggest(trial, base, parse_groups("all"))
        for e in spec.tabularq_kwargs["obs_edges"]:
            assert np.all(np.diff(e) > 0) and e[0] == -10 and e[-1] == 10
        levels = spec.tabularq_kwargs["action_levels"]
        assert np.all(np.diff(levels) > 0) and levels[0] == -0.25 and levels[-1] == 0.25
        get_reward_config(spec.task_kwargs["reward"])
        # the training group: a valid task, a decision step of the family, a wider start
        cfg = make_task_config(**spec.task_kwargs)
        assert cfg.dt_s in (0.01, 0.05, 0.1) and 0.0 <= cfg.turbulence_sigma_mps <= 10.0
        low, high = cfg.theta0_range_deg
        assert low <= 0.0 and high >= 2.0 and high - low <= 6.0
        offset = get_reward_config(spec.task_kwargs["reward"]).elevator_offset_weight
        assert offset == 0.0 or offset >= 0.1  # off, or on inside its range
        study.tell(trial, 0.0)
    assert base.task_kwargs == {"reward": "paper"}  # the base is never modified


# Every parameter a trial samples, with the range the search-space docstring documents:
# (low, high, log) for numbers, a list for choices.
DOCUMENTED_RANGES = {
    "reward.err_weight": (1.0, 1000.0, True),
    "reward.q_weight": (0.5, 500.0, True),
    "reward.delta_e_change_on": [False, True],
    "reward.delta_e_change_weight": (0.01, 100.0, True),
    "reward.bonus_scale": (1e-4, 1.0, True),
    "reward.err_threshold_scale": (0.5, 20.0, True),
    "reward.q_threshold_scale": (0.5, 20.0, True),
    "reward.quadratic_always": [False, True],
    "bins.theta_n_per_side": (3, 14, False),
    "bins.theta_growth": (1.1, 3.0, False),
    "bins.theta_span_rad": (0.004, 0.1, True),
    "bins.q_n_per_side": (2, 12, False),
    "bins.q_growth": (1.1, 3.0, False),
    "bins.q_span_radps": (0.01, 0.5, True),
    "schedules.epsilon_start": (0.02, 0.5, True),
    "schedules.epsilon_end_fraction": (0.02, 1.0, True),
    "schedules.learning_rate_start": (0.002, 0.5, True),
    "schedules.learning_rate_end_fraction": (0.01, 1.0, True),
    "faa.faa_sigma_scale": (0.125, 2.0, True),
    "faa.window": [None, 1, 2, 4],
    "faa.lowpass_tau_s": (0.0, 0.2, False),
    "gamma.one_minus_gamma": (0.001, 0.1, True),
    "actions.n_levels": [11, 21, 31, 41],
    "actions.trim_centred": [False, True],
    "training.dt_s": [0.01, 0.05, 0.1],
    "training.turbulence_sigma_mps": (0.0, 10.0, False),
    "training.theta0_margin_deg": (0.0, 2.0, False),
    "elevator_cost.on": [False, True],
    "reward.elevator_offset_weight": (0.1, 100.0, True),
    "actions.spacing": ["uniform", "geometric"],
    "actions.geometric_growth": (1.3, 3.0, False),
    "training.sensor_noise": (0.0, 0.1, False),
    "training.servo": [False, True],
    "state.observe_previous_action": [False, True],
    "state.observe_error_integral": [False, True],
    "bins.integral_n_per_side": (2, 6, False),
    "bins.integral_growth": (1.1, 3.0, False),
    "bins.integral_span_rads": (0.002, 0.05, True),
    "bins.previous_action_n_per_side": (2, 6, False),
    "bins.previous_action_growth": (1.1, 3.0, False),
    "bins.previous_action_span_rad": (0.01, 0.2, True),
}
# sampled only in some branches (uniform absolute levels; the costs when on; the state's
# extra dimensions)
CONDITIONAL = {"actions.trim_centred", "reward.delta_e_change_weight",
               "reward.elevator_offset_weight", "bins.integral_n_per_side", "bins.integral_growth",
               "bins.integral_span_rads", "bins.previous_action_n_per_side",
               "bins.previous_action_growth", "bins.previous_action_span_rad"}


def test_sampled_values_stay_inside_the_documented_ranges():
    from envs.reward import get_reward_config
    base = TrialSpec({"reward": "paper"}, get_preset("paper_mdp"))
    paper = get_reward_config("paper")
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=5))
    seen = {name: set() for name in DOCUMENTED_RANGES}
    sampled: set[str] = set()
    for _ in range(80):
        trial = study.ask()
        spec = suggest(trial, base, parse_groups("all"))
        # nothing undocumented is tuned, and every unconditional parameter every time
        assert set(DOCUMENTED_RANGES) - CONDITIONAL <= set(trial.params) <= set(
            DOCUMENTED_RANGES)
        sampled |= set(trial.params)
        for name, value in trial.params.items():
            doc, dist = DOCUMENTED_RANGES[name], trial.distributions[name]
            if isinstance(doc, list):
                assert list(dist.choices) == doc and value in doc, name
                seen[name].add(value)
                continue
            low, high, log = doc
            assert (dist.low, dist.high, dist.log) == (low, high, log), name
            assert low <= value <= high, (name, value)
        # and what the values turn into
        p = trial.params
        tq, task = spec.tabularq_kwargs, spec.task_kwargs
        assert tq["gamma"] == pytest.approx(1.0 - p["gamma.one_minus_gamma"])
        assert 0.9 <= tq["gamma"] <= 0.999
        assert tq["epsilon"](1.0) == pytest.approx(p["schedules.epsilon_start"])
        assert tq["epsilon"](0.0) == pytest.approx(
            p["schedules.epsilon_start"] * p["schedules.epsilon_end_fraction"])
        assert 0.002 * 0.01 <= tq["learning_rate"](0.0) <= tq["learning_rate"](1.0) <= 0.5
        assert tq["faa"] == FAAConfig(p["faa.faa_sigma_scale"], p["faa.window"])
        assert spec.flight == {"lowpass_tau_s": p["faa.lowpass_tau_s"]}
        assert len(tq["action_levels"]) <= p["actions.n_levels"] + 1
        theta_edges, q_edges = tq["obs_edges"][:2]
        # one edge list per observed dimension, the state's own dimensions binned as documented
        dims = 2 + p["state.observe_error_integral"] + p["state.observe_previous_action"]
        assert len(tq["obs_edges"]) == dims
        if p["state.observe_previous_action"]:
            prev = tq["obs_edges"][-1]
            assert len(prev) == 2 * p["bins.previous_action_n_per_side"] + 2
            assert prev[0] == -10 and prev[-1] == 10 and np.all(np.diff(prev) > 0)
        assert task["sensor_noise"] == p["training.sensor_noise"]
        assert (task["servo_time_constant_s"], task["servo_rate_limit_dps"]) == (
            (0.05, 40.0) if p["training.servo"] else (None, None))
        assert len(theta_edges) == 2 * p["bins.theta_n_per_side"] + 3
        assert theta_edges[-2] == pytest.approx(p["bins.theta_span_rad"])
        assert len(q_edges) == 2 * p["bins.q_n_per_side"] + 2
        assert q_edges[-2] == pytest.approx(p["bins.q_span_radps"])
        reward = get_reward_config(task["reward"])
        np.testing.assert_allclose(
            reward.err_thresholds_deg,
            np.array(paper.err_thresholds_deg) * p["reward.err_threshold_scale"])
        assert reward.err_weight == p["reward.err_weight"]
        assert reward.elevator_offset_weight == (
            p["reward.elevator_offset_weight"] if p["elevator_cost.on"] else 0.0)
        assert reward.delta_e_change_weight == (
            p["reward.delta_e_change_weight"] if p["reward.delta_e_change_on"] else 0.0)
        assert task["turbulence_sigma_mps"] == p["training.turbulence_sigma_mps"]
        margin = p["training.theta0_margin_deg"]
        assert task["theta0_range_deg"] == pytest.approx((-margin, 2.0 + margin))
        study.tell(trial, 0.0)
    assert sampled == set(DOCUMENTED_RANGES)  # every documented parameter is reachable
    for name, values in seen.items():  # every documented choice is reachable
        if isinstance(DOCUMENTED_RANGES[name], list):
            assert values == set(DOCUMENTED_RANGES[name]), name


def test_trim_centred_levels_hold_the_trim():
    levels = trim_centred_levels(21, -0.0235)
    assert np.min(np.abs(levels + 0.0235)) < 1e-12
    assert levels[0] == -0.25 and levels[-1] == 0.25 and np.all(np.diff(levels) > 0)
    np.testing.assert_allclose(np.diff(levels)[1:-1], 0.025)


# --------------------------------------------------------------------------- files, FAA
def test_params_file_round_trip(tmp_path):
    preset = {**get_preset("paper_mdp"), "faa": FAAConfig(sigma_scale=1.0)}
    path = save_params(tmp_path / "p.json", {"reward": "paper"}, preset, score=float("nan"))
    doc = json.loads(path.read_text())
    assert doc["tabularq_kwargs"]["epsilon"] == {"schedule": "linear", "start": 0.1,
                                                 "end": 0.04, "end_fraction": 1.0}
    assert doc["score"] is None  # NaN is not JSON
    assert doc["tabularq_kwargs"]["faa"] == {"sigma_scale": 1.0, "window": None}
    task_kwargs, kw = load_params(path)
    assert task_kwargs == {"reward": "paper"}
    assert kw["learning_rate"](0.5) == pytest.approx(0.011)
    assert kw["faa"] == FAAConfig(sigma_scale=1.0)  # read back as the object TabularQ takes
    for a, b in zip(kw["obs_edges"], preset["obs_edges"], strict=True):
        np.testing.assert_array_equal(a, b)
    (tmp_path / "bad.json").write_text('{"task_kwargs": {}}')
    with pytest.raises(ValueError, match="schema"):
        load_params(tmp_path / "bad.json")
    # a file with the FAA settings outside tabularq_kwargs is refused, naming where they belong
    misplaced = {**doc, "faa": {"sigma_scale": 2.0}}
    (tmp_path / "misplaced.json").write_text(json.dumps(misplaced))
    with pytest.raises(ValueError, match="tabularq_kwargs.faa"):
        load_params(tmp_path / "misplaced.json")
    # an unknown FAA field is refused naming the file and the valid fields
    typo = {**doc, "tabularq_kwargs": {**doc["tabularq_kwargs"], "faa": {"sigma": 2.0}}}
    (tmp_path / "typo.json").write_text(json.dumps(typo))
    with pytest.raises(ValueError, match=r"typo.json: tabularq_kwargs.faa: .*'sigma'.*valid"):
        load_params(tmp_path / "typo.json")


def test_a_params_file_written_before_faa_config_reads_the_same(tmp_path):
    """Files written with the FAA keywords of earlier versions (``faa_sigma_scale``,
    ``faa_window`` among the TabularQ keywords) give the same FAA settings."""
    doc = json.loads(save_params(tmp_path / "new.json", {"reward": "paper"},
                                 get_preset("paper_mdp")).read_text())
    old_tq = {**doc["tabularq_kwargs"], "faa_sigma_scale": 0.7, "faa_window": 2}
    (tmp_path / "old.json").write_text(json.dumps({**doc, "tabularq_kwargs": old_tq}))
    _, kw = load_params(tmp_path / "old.json")
    assert kw["faa"] == FAAConfig(sigma_scale=0.7, window=2)
    assert "faa_sigma_scale" not in kw and "faa_window" not in kw


def test_flight_settings_round_trip_and_bad_ones_are_refused(tmp_path):
    from experiments.formulations import formulation_from_params

    path = save_params(tmp_path / "p.json", {"reward": "paper"}, get_preset("paper_mdp"),
                       flight={"lowpass_tau_s": 0.05})
    doc = load_param_file(path)
    assert doc["flight"] == {"lowpass_tau_s": 0.05}
    assert formulation_from_params(path)[1].flight == {"lowpass_tau_s": 0.05}
    # the default formulation's flight settings are the values of an untuned faa group
    from experiments.formulations import DEFAULT_FORMULATION, get_formulation

    base = optimize.formulation_spec(DEFAULT_FORMULATION, {})
    assert base.flight == dict(get_formulation(DEFAULT_FORMULATION).flight)
    assert base.copy().flight == base.flight and base.copy().flight is not base.flight
    with pytest.raises(ValueError, match="unknown flight keywords.*lowpass_tau_s"):
        TrialSpec({}, {}, {"lowpass_tau": 0.05})
    with pytest.raises(ValueError, match="lowpass_tau_s"):
        TrialSpec({}, {}, {"lowpass_tau_s": -1.0})
    bad = {**json.loads(path.read_text()), "flight": {"hold_steps": 0}}
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    with pytest.raises(ValueError, match="bad.json.*hold_steps"):
        load_param_file(tmp_path / "bad.json")


def test_a_trial_is_scored_as_its_flight_settings_fly_it():
    from envs.flight_policy import HeldFilteredPolicy, flown_with
    from tuning.objective import ObjectiveConfig, score_controller, train_and_score

    plain = TrialSpec({"reward": "paper"}, get_preset("paper_mdp"))
    filtered = TrialSpec({"reward": "paper"}, get_preset("paper_mdp"), {"lowpass_tau_s": 0.1})
    config = ObjectiveConfig(total_timesteps=2048, n_envs=64, n_evals=1, eval_sets=("nominal",))
    _, info, model = train_and_score(filtered, config)
    assert not isinstance(flown_with(model.faa_policy(), plain.flight), HeldFilteredPolicy)
    # the trial's score is the table flown through its low-pass, not the bare FAA policy
    _, through_filter = score_controller(
        HeldFilteredPolicy(model.faa_policy(), lowpass_tau_s=0.1), ("nominal",),
        filtered.task_kwargs)
    _, bare = score_controller(model.faa_policy(), ("nominal",), plain.task_kwargs)
    assert info["parts"] == through_filter
    assert info["parts"]["nominal"]["itae_deg_s2"] != bare["nominal"]["itae_deg_s2"]


def test_faa_group_width_reaches_the_faa_policy():
    import envs
    from sb3_tabq import TabularQ

    spec = TrialSpec({"reward": "paper"}, get_preset("paper_mdp"))
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    drawn = suggest(study.ask(), spec, ("faa",)).tabularq_kwargs["faa"].sigma_scale
    assert 0.125 <= drawn <= 2.0

    def model_with(width: float | None) -> TabularQ:
        kw = get_preset("paper_mdp") if width is None else {
            **get_preset("paper_mdp"), "faa": FAAConfig(sigma_scale=width)}
        m = TabularQ(env=envs.ChakaPitchVecEnv(2, seed=0), seed=0, **kw)
        m.q_table[:] = np.random.default_rng(0).normal(size=m.q_table.shape)
        return m

    paper, narrow = model_with(None), model_with(5e-4)
    centres, _ = paper.policy.indexer.membership_params()
    obs = np.array([[centres[0][i], centres[1][j]] for i in (3, 14, 20) for j in (1, 4)])
    greedy, _ = paper.policy.predict(obs)
    np.testing.assert_allclose(narrow.faa_policy().predict(obs)[0], greedy, atol=1e-6)
    assert not np.allclose(paper.faa_policy().predict(obs)[0], greedy)  # the paper blends


def _itae_deg_s2(trajs):
    """ITAE of each trajectory written out: int (t - t0) |e| dt, e in deg, trapezoidal."""
    out = []
    for i in range(trajs.num_envs):
        v = trajs.valid[i]
        t = trajs.time_s[i, v] - trajs.time_s[i, v][0]
        e = np.abs(np.rad2deg(trajs.theta_rad[i, v] - trajs.theta_des_rad[i, v]))
        out.append(np.sum(0.5 * (t[1:] * e[1:] + t[:-1] * e[:-1]) * np.diff(t)))
    return np.array(out)


class _Constant:
    """Holds one absolute elevator (rad) for every observation."""

    def __init__(self, delta_e_rad):
        self.delta_e_rad = delta_e_rad

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.full((len(obs), 1), self.delta_e_rad), state


def test_score_of_a_constant_elevator_is_its_itae():
    from envs.evaluation import NoControl, rollout

    # the trim elevator: no effort, no termination, so the score is the mean ITAE (deg s^2)
    score, parts = objective_module.score_controller(NoControl(), ["nominal"])
    itae = _itae_deg_s2(rollout(NoControl(), "nominal"))
    assert itae.mean() > 1.0  # the untracked step leaves a real error
    assert parts["nominal"]["control_effort_rad"] == 0.0
    assert parts["nominal"]["terminated_fraction"] == 0.0
    assert parts["nominal"]["itae_deg_s2"] == pytest.approx(itae.mean(), rel=1e-12)
    assert score == pytest.approx(itae.mean(), rel=1e-12)
    # 0.01 rad off trim: the one move away from trim is the effort, weighted
    held = _Constant(NoControl().action_value + 0.01)
    score, parts = objective_module.score_controller(held, ["nominal"], effort_weight=3.0)
    itae = _itae_deg_s2(rollout(held, "nominal"))
    assert parts["nominal"]["control_effort_rad"] == pytest.approx(0.01)
    assert score == pytest.approx(itae.mean() + 3.0 * 0.01, rel=1e-12)


class _DivergeTwo:
    """Holds the trim elevator, except on the first two rows: full elevator against the
    pitch rate, which leaves the envelope in the tracking set."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        from envs.evaluation import NoControl

        action = np.full((len(obs), 1), NoControl().action_value)
        action[:2] = -0.25 * np.sign(obs[:2, 1:2] + 1e-12)
        return action, state


def test_a_terminated_episode_makes_the_score_worse():
    from envs.evaluation import TERMINATED_PENALTY, rollout

    trajs = rollout(_DivergeTwo(), "tracking")
    np.testing.assert_array_equal(trajs.terminated, [True, True, False, False, False])
    score, parts = objective_module.score_controller(_DivergeTwo(), ["tracking"])
    part = parts["tracking"]
    assert part["terminated_fraction"] == pytest.approx(2 / 5)
    assert part["itae_deg_s2"] == pytest.approx(_itae_deg_s2(trajs).mean(), rel=1e-12)
    # each terminated initial condition adds the penalty: 1000 * 2/5 on top of ITAE + effort
    penalty = score - part["itae_deg_s2"] - part["control_effort_rad"]
    assert penalty == pytest.approx(TERMINATED_PENALTY * 2 / 5)
    assert TERMINATED_PENALTY > 0.0
    assert score == part["score"] > part["itae_deg_s2"] + part["control_effort_rad"]


def test_readme_block_is_rendered_from_the_results():
    from tuning.report import render_markdown

    row = {"scores": [4.25, 4.75], "score_mean": 4.5, "score_std": 0.25,
           "parts_mean": {"nominal": {"itae_deg_s2": 3.125, "control_effort_rad": 0.0625}}}
    results = {
        "metric": "M",
        "study": {"name": "s", "n_trials": 7, "n_complete": 5, "n_pruned": 1, "n_failed": 1,
                  "wall_s": 90.0, "sampler": "tpe", "pruner": "median", "groups": ["faa"],
                  "total_timesteps": 1000, "n_envs": 8, "seed": 0, "eval_sets": ["nominal"],
                  "best_trial": 3, "best_value": 2.5},
        "comparison": {"seeds": [1, 2], "eval_sets": ["nominal"], "rows": {"tuned": row}},
        "best_params_file": "b.json", "plots": {},
    }
    text = render_markdown(results)
    assert "| tuned | 4.5 ± 0.25 | 3.12 / 0.0625 |" in text
    assert "7 trials (5 complete, 1 pruned, 1 failed) in 1.5 min" in text


def test_episodes_count_the_tasks_own_steps():
    """--episodes is episodes of the base task: 5 s at dt 0.01 s is 500 steps, at 0.1 s (the
    default formulation's training step) 50."""
    paper = optimize.objective_config(optimize.build_parser().parse_args(
        ["--episodes", "10", "--n-envs", "8", "--reward-base", "paper"]))
    fast = optimize.objective_config(optimize.build_parser().parse_args(
        ["--episodes", "10", "--n-envs", "8"]))
    assert (paper.total_timesteps, fast.total_timesteps) == (5_000, 500)
    with pytest.raises(ValueError, match="episodes"):
        optimize.objective_config(optimize.build_parser().parse_args(["--episodes", "0"]))


def test_the_enqueued_first_trial_is_the_base_formulation_itself():
    from experiments.formulations import DEFAULT_FORMULATION
    from tuning.search_space import base_params

    base = optimize.formulation_spec(DEFAULT_FORMULATION, {})
    groups = ("faa", "gamma", "schedules")
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    study.enqueue_trial(base_params(base, groups))
    spec = suggest(study.ask(), base, groups)
    tq, want = spec.tabularq_kwargs, base.tabularq_kwargs
    assert tq["gamma"] == pytest.approx(want["gamma"])
    for key in ("epsilon", "learning_rate"):
        for t in (1.0, 0.5, 0.0):
            assert tq[key](t) == pytest.approx(want[key](t))
    assert tq["faa"] == FAAConfig.from_value(want.get("faa"))
    assert spec.flight == base.flight
    # the next trial is drawn by the sampler again
    assert suggest(study.ask(), base, groups).flight != base.flight
    # a base value outside its group's range is left to the sampler, not forced on it
    odd = TrialSpec(base.task_kwargs, {**want, "gamma": 0.5}, base.flight)
    assert "gamma.one_minus_gamma" not in base_params(odd, groups)


def test_enqueue_base_makes_a_new_studys_first_trial_the_base(tmp_path):
    from tuning.search_space import base_params

    argv = _argv(tmp_path, "q", "--formulation", "flyable", "--groups", "faa,gamma",
                 "--objectives", "itae,effort", "--enqueue-base", "--n-trials", "2",
                 "--no-tensorboard")
    optimize.main(argv)
    trials = _study(tmp_path, "q").trials
    want = base_params(optimize.formulation_spec("flyable", {}), ("faa", "gamma"))
    assert trials[0].params == pytest.approx(want)
    assert trials[1].params != trials[0].params
    pareto = json.loads((tmp_path / "runs" / "q" / "pareto.json").read_text())
    assert pareto["base_trial"] == {"trial": 0, "values": dict(zip(
        ("itae", "effort"), trials[0].values, strict=True))}
    optimize.main(argv)  # a resumed study is not given the base again
    assert [t.params == trials[0].params for t in _study(tmp_path, "q").trials] == [
        True, False, False, False]
