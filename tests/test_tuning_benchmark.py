"""The scale-free tuning study's mechanisms: the ratio objective, the envelope-exit
constraint, train once / fly many, the two-objective median pruner, the re-evaluation on
fresh seeds, and the registration of the tuned formulation."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import optuna
import pytest

from experiments import formulations
from sb3_tabq import FAAConfig
from tuning import objective as objective_module
from tuning import optimize, selection
from tuning import study as study_lib
from tuning.search_space import base_params, suggest
from tuning.table_cache import TableCache, training_key

RATIO = objective_module.RATIO_OBJECTIVES


def _part(itae, effort, terminated=0.0):
    return {"itae_deg_s2": itae, "control_effort_rad": effort,
            "terminated_fraction": terminated, "score": itae + effort + 1000.0 * terminated}


def _scaled(parts, set_name, factor):
    out = {k: dict(v) for k, v in parts.items()}
    out[set_name]["itae_deg_s2"] *= factor
    out[set_name]["control_effort_rad"] *= factor
    return out


# ------------------------------------------------------------------ the ratio objective
def test_a_set_scaled_by_100_leaves_the_ratio_ranking_unchanged():
    pid = {"step": _part(1.0, 1.0), "tracking": _part(100.0, 10.0)}
    a = {"step": _part(0.5, 2.0), "tracking": _part(120.0, 10.0)}
    b = {"step": _part(1.0, 1.0), "tracking": _part(90.0, 20.0)}
    va, vb = (objective_module.ratio_values(x, pid) for x in (a, b))
    # hand-derived: ITAE ratios A (0.5, 1.2), B (1.0, 0.9); effort A (2, 1), B (1, 2)
    assert va["itae_ratio"] == pytest.approx(np.sqrt(0.6))
    assert vb["itae_ratio"] == pytest.approx(np.sqrt(0.9))
    assert va["effort_ratio"] == pytest.approx(np.sqrt(2.0)) == vb["effort_ratio"]
    assert va["itae_ratio"] < vb["itae_ratio"]
    for name in ("step", "tracking"):  # every controller's and the PID's numbers x 100
        sa, sb = (objective_module.ratio_values(_scaled(x, name, 100.0), _scaled(pid, name, 100.0))
                  for x in (a, b))
        assert sa == pytest.approx(va) and sb == pytest.approx(vb)
    # the raw mean over sets, which the ratios replace, flips its ranking under that scaling
    raw = [objective_module.objective_values(x, ["itae"])[0] for x in (a, b)]
    raw_scaled = [objective_module.objective_values(_scaled(x, "step", 100.0), ["itae"])[0]
                  for x in (a, b)]
    assert raw[0] > raw[1] and raw_scaled[0] < raw_scaled[1]


def test_non_finite_numbers_and_exits_are_caught():
    pid = {"step": _part(1.0, 1.0)}
    diverged = {"step": _part(float("nan"), 1.0)}
    assert objective_module.ratio_values(diverged, pid)["itae_ratio"] == pytest.approx(
        objective_module.RATIO_OF_NON_FINITE)
    assert objective_module.exit_fraction(diverged) == 1.0
    assert objective_module.exit_fraction({"a": _part(1, 1, 0.25), "b": _part(1, 1)}) == 0.25
    with pytest.raises(ValueError, match="reference has no positive"):
        objective_module.ratio_values({"other": _part(1, 1)}, pid)
    assert objective_module.parse_objectives("ratio") == RATIO


# ------------------------------------------------------------------ fakes
BASE = optimize.formulation_spec("flyable", {})


def _config(**kw):
    kw = {"total_timesteps": 64, "n_envs": 64, "n_evals": 1, "eval_sets": ("nominal",),
          "n_seeds": 1, "objectives": RATIO, "base": BASE, "groups": ("faa",), **kw}
    return objective_module.ObjectiveConfig(**kw)


def _faa(sigma):
    return {"faa.faa_sigma_scale": sigma, "faa.window": None, "faa.lowpass_tau_s": 0.05}


def _fake_train(table, calls=None):
    """``table[(sigma, seed)] = (itae ratio, effort ratio, exits)`` on the nominal set."""
    pid = objective_module.reference_parts(("nominal",))["nominal"]

    def train(spec, config, report=None, tb=None, seed=None, cache=None):
        if calls is not None:
            calls.append(seed)
        faa = FAAConfig.from_value(spec.tabularq_kwargs.get("faa"))
        itae, effort, exits = table[(faa.sigma_scale, seed)]
        parts = {"nominal": _part(itae * pid["itae_deg_s2"],
                                  effort * pid["control_effort_rad"], exits)}
        if report is not None:
            report(0.0, parts, config.total_timesteps)
        return None, {"parts": parts, "history": [(config.total_timesteps, 0.0)],
                      "stopped": False, "trained": True}, None
    return train


def _study_of(points, config, monkeypatch, table):
    monkeypatch.setattr(objective_module, "train_and_score", _fake_train(table))
    study = study_lib.open_study("s", None, config, optuna.samplers.RandomSampler(seed=0))
    for sigma in points:
        study.enqueue_trial(_faa(sigma))
    study.optimize(study_lib.make_objective(config, heartbeat_interval=None),
                   n_trials=len(points))
    return study


# ------------------------------------------------------------------ the constraint
def test_an_exiting_trial_is_infeasible_and_never_chosen(tmp_path, monkeypatch):
    # sigma 0.2 has the best values of all, but 10 % of its episodes leave the envelope
    table = {(0.2, 0): (0.1, 0.1, 0.1), (0.5, 0): (1.0, 1.0, 0.0), (1.0, 0): (2.0, 0.5, 0.0)}
    config = _config()
    study = _study_of([0.2, 0.5, 1.0], config, monkeypatch, table)
    exiting, ok, _ = study.trials
    assert exiting.constraints == {study_lib.EXIT_CONSTRAINT: pytest.approx(0.1)}
    assert ok.constraints == {study_lib.EXIT_CONSTRAINT: 0.0}
    assert not study_lib.is_feasible(exiting) and study_lib.is_feasible(ok)
    assert exiting.values == pytest.approx([0.1, 0.1])  # exits are not added to the values
    # Optuna's own front, the study's front, the parameter file and the candidates skip it
    assert exiting.number not in {t.number for t in study.best_trials}
    assert {t.number for t in study_lib.front_trials(study)} == {1, 2}
    assert study_lib.pareto_choice(study, config).number != exiting.number
    path = study_lib.export_best(study, tmp_path / "best.json", config, "memory")
    assert json.loads(path.read_text())["study"]["trial"] in (1, 2)
    assert exiting.number not in [t.number for t in selection.top_candidates(study, config)]
    # and on fresh seeds a candidate that exits is never the choice, however good
    rows = {"exits": {"mean": [0.1, 0.1], "exit_fraction": 0.05},
            "flies": {"mean": [0.9, 0.9], "exit_fraction": 0.0}}
    ref = {"mean": [1.0, 1.0], "exit_fraction": 0.0}
    assert selection.choose(rows, ref, RATIO)[:2] == ("flies", True)
    assert selection.choose({"exits": rows["exits"]}, ref, RATIO)[0] is None


# ------------------------------------------------------------------ train once, fly many
def test_a_flight_only_trial_trains_nothing(tmp_path, monkeypatch):
    from sb3_tabq import TabularQ

    learned = []
    real_learn = TabularQ.learn

    def counting(self, *args, **kwargs):
        learned.append(self.seed)
        return real_learn(self, *args, **kwargs)

    monkeypatch.setattr(TabularQ, "learn", counting)
    run_dir = tmp_path / "runs"
    argv = ["--timesteps", "2048", "--n-envs", "64", "--n-evals", "2", "--train-seeds", "2",
            "--eval-sets", "nominal", "--objectives", "ratio", "--groups", "faa",
            "--enqueue-base", "--flight-variants", "2", "--n-trials", "3",
            "--run-dir", str(run_dir), "--study-name", "c", "--no-tensorboard"]
    summary = optimize.main(argv)
    study = optuna.load_study(study_name="c", storage=f"sqlite:///{run_dir / 'studies.db'}")
    first, *variants = study.trials
    assert len(learned) == 2  # the base trial's two seeds, nothing else
    assert first.user_attrs["trainings"] == 2 and first.user_attrs["trainings_saved"] == 0
    for t in variants:
        assert t.user_attrs["flight_variant_of"] == 0
        assert t.user_attrs["trainings"] == 0 and t.user_attrs["trainings_saved"] == 2
        assert t.params != first.params  # new flight parameters, the same table
    assert summary["n_trainings"] == 2 and summary["n_trainings_saved"] == 4
    # what the dashboard shows: named objectives, short attributes, outputs 0666 - umask
    assert study.metric_names == list(RATIO)
    assert all(len(json.dumps(t.user_attrs)) < 2000 for t in study.trials)
    mask = os.umask(0)
    os.umask(mask)
    best = run_dir / "c" / "best.json"
    assert stat.S_IMODE(best.stat().st_mode) == 0o666 & ~mask


def test_a_cached_table_flies_as_the_trained_one_and_keys_follow_the_training(tmp_path):
    config = _config(total_timesteps=2048)
    cache = TableCache(tmp_path / "tables")
    _, trained, _ = objective_module.train_and_score(BASE, config, seed=3, cache=cache)
    _, flown, _ = objective_module.train_and_score(BASE, config, seed=3, cache=cache)
    assert trained["trained"] and not flown["trained"]
    assert flown["parts"]["nominal"] == pytest.approx(trained["parts"]["nominal"])
    other_flight = BASE.copy()
    other_flight.flight["lowpass_tau_s"] = 0.1
    other_flight.tabularq_kwargs["faa"] = FAAConfig(sigma_scale=1.0, window=2)
    key = training_key(BASE, 3, 2048, 64)
    assert training_key(other_flight, 3, 2048, 64) == key
    other_reward = BASE.copy()
    other_reward.task_kwargs["reward"] = {"preset": "tracking_tight", "err_weight": 10.0}
    assert len({key, training_key(other_reward, 3, 2048, 64), training_key(BASE, 4, 2048, 64),
                training_key(BASE, 3, 4096, 64), training_key(BASE, 3, 2048, 128)}) == 5


def test_every_seeds_cached_table_flown_together_scores_as_each_alone(tmp_path):
    # a disturbed set too: the batched rollout must give each seed the set's own streams
    config = _config(total_timesteps=4096, n_seeds=2,
                     eval_sets=("nominal", "servo_turbulence_noise"))
    cache = TableCache(tmp_path / "tables")
    assert objective_module.fly_cached_seeds(BASE, config, config.train_seeds, cache) is None
    alone = [objective_module.train_and_score(BASE, config, seed=s, cache=cache)[1]["parts"]
             for s in config.train_seeds]
    flown = objective_module.fly_cached_seeds(BASE, config, config.train_seeds, cache)
    assert [parts for _, parts in flown] == alone  # the same numbers, bit for bit
    assert alone[0] != alone[1]  # two different tables, not one flown twice


# ------------------------------------------------------------------ pruning
def test_the_pareto_median_pruner_stops_only_points_dominated_by_the_median():
    study = optuna.create_study(directions=["minimize", "minimize"])
    for v in ([1.0, 1.0], [2.0, 2.0], [3.0, 3.0]):
        study.add_trial(optuna.trial.create_trial(
            values=v, user_attrs={"intermediate": {"100": v}}))
    pruner = study_lib.ParetoMedianPruner(n_startup_trials=3, n_warmup_steps=50)
    assert pruner.should_prune_values(study, 99, 100, [2.5, 2.5])
    assert not pruner.should_prune_values(study, 99, 100, [2.5, 1.5])  # better effort
    assert not pruner.should_prune_values(study, 99, 100, [2.0, 2.0])  # equal to the median
    assert not pruner.should_prune_values(study, 99, 40, [9.0, 9.0])   # warm-up
    assert not pruner.should_prune_values(study, 99, 200, [9.0, 9.0])  # no one at that step
    assert not study_lib.ParetoMedianPruner(4).should_prune_values(study, 99, 100, [9, 9])


# ------------------------------------------------------------------ re-evaluation
def test_the_choice_uses_only_fresh_seed_numbers(monkeypatch):
    # in the study (seed 0) sigma 0.3 beats sigma 0.8 on both objectives; on the fresh
    # seeds 100 and 101 it is the other way round, and both beat the base (sigma 0.5)
    table = {(0.3, 0): (0.5, 0.5, 0.0), (0.8, 0): (0.9, 0.9, 0.0)}
    for seed in (100, 101):
        table.update({(0.3, seed): (1.2, 1.1, 0.0), (0.8, seed): (0.8, 0.8, 0.0),
                      (0.5, seed): (1.0, 1.0, 0.0)})
    config = _config()
    study = _study_of([0.3, 0.8], config, monkeypatch, table)
    assert study.trials[0].values == pytest.approx([0.5, 0.5])
    calls = []
    monkeypatch.setattr(objective_module, "train_and_score", _fake_train(table, calls))
    got = selection.reevaluate_front(study, config, [100, 101], BASE, n_points=2)
    assert set(calls) == {100, 101}  # never a study seed
    assert got["chosen_trial"] == 1 and got["dominates_reference"]
    chosen = next(c for c in got["candidates"] if c["trial"] == 1)
    assert chosen["fresh"]["mean"] == pytest.approx([0.8, 0.8])
    assert chosen["study_values"] == pytest.approx([0.9, 0.9])  # recorded, not used
    with pytest.raises(ValueError, match="training seeds"):
        selection.check_fresh_seeds([0, 100], config)
    with pytest.raises(ValueError, match="distinct"):
        selection.check_fresh_seeds([100, 100], config)


def test_candidates_and_choice_go_by_the_margin_over_the_base_not_by_a_product(monkeypatch):
    # study values (seed 0): the base (sigma 0.5) at (1, 1); sigma 0.2 hardly moves the
    # elevator (5, 0.01): the smallest product (0.05) but 5x the base's ITAE; sigma 0.45 is
    # 5 % worse on ITAE (1.05, 0.98); sigma 0.3 dominates the base (0.95, 0.97)
    table = {(0.5, 0): (1.0, 1.0, 0.0), (0.2, 0): (5.0, 0.01, 0.0),
             (0.45, 0): (1.05, 0.98, 0.0), (0.3, 0): (0.95, 0.97, 0.0)}
    config = _config()
    assert _faa(0.5) == base_params(BASE, ("faa",))
    study = _study_of([0.5, 0.2, 0.45, 0.3], config, monkeypatch, table)
    base = study_lib.base_trial(study, config)
    assert base.number == 0
    # hand-derived margins (largest ratio to the base's values): 5.0, 1.05, 0.97
    assert [study_lib.margin(t.values, base.values) for t in study.trials[1:]] == \
        pytest.approx([5.0, 1.05, 0.97])
    assert [t.number for t in selection.top_candidates(study, config, 2, reference=base)] == \
        [3, 2]  # the base itself is the reference, never a candidate
    assert selection.top_candidates(study, config, 1)[0].number == 1  # the product's pick
    assert study_lib.pareto_choice(study, config).number == 3
    # with nothing that beats it, best.json is the base itself, not the smallest product
    nothing_better = _study_of([0.5, 0.2, 0.45], config, monkeypatch, table)
    assert study_lib.pareto_choice(nothing_better, config).number == 0
    # on fresh seeds with nothing dominating, the choice is the closest to it
    rows = {"degenerate": {"mean": [5.0, 0.01], "exit_fraction": 0.0},
            "near": {"mean": [1.02, 0.99], "exit_fraction": 0.0}}
    ref = {"mean": [1.0, 1.0], "exit_fraction": 0.0}
    assert selection.choose(rows, ref, RATIO)[:2] == ("near", False)
    with pytest.raises(ValueError, match="positive"):
        study_lib.margin([1.0, 1.0], [0.0, 1.0])


def test_a_race_on_validation_seeds_picks_which_points_reach_the_fresh_seeds(monkeypatch):
    # in the study (seed 0) sigma 0.3 looks best; on the validation seed 10 it loses to
    # sigma 0.8, so with one candidate kept only 0.8 is flown on the fresh seed 100
    table = {(0.5, 0): (1.0, 1.0, 0.0), (0.3, 0): (0.8, 0.8, 0.0), (0.8, 0): (0.9, 0.9, 0.0),
             (0.5, 10): (1.0, 1.0, 0.0), (0.3, 10): (1.3, 1.2, 0.0), (0.8, 10): (0.95, 0.9, 0.0),
             (0.5, 100): (1.0, 1.0, 0.0), (0.8, 100): (0.97, 0.96, 0.0)}
    config = _config()
    study = _study_of([0.5, 0.3, 0.8], config, monkeypatch, table)
    calls = []
    monkeypatch.setattr(objective_module, "train_and_score", _fake_train(table, calls))
    got = selection.reevaluate_front(study, config, [100], BASE, n_points=1,
                                     validation_seeds=[10], n_validate=2)
    assert [(r["trial"], r["kept"]) for r in got["raced"]] == [(2, True), (1, False)]
    assert [c["trial"] for c in got["candidates"]] == [2]
    assert calls.count(100) == 2  # the reference and the one kept point, nothing else
    assert got["chosen_trial"] == 2 and got["dominates_reference"]
    assert got["validation_reference"]["mean"] == pytest.approx([1.0, 1.0])
    with pytest.raises(ValueError, match="also fresh seeds"):
        selection.check_validation_seeds([10, 100], [100], config, 2, 1)
    with pytest.raises(ValueError, match="training seeds"):
        selection.check_validation_seeds([0], [100], config, 2, 1)
    with pytest.raises(ValueError, match="at least n_points"):
        selection.check_validation_seeds([10], [100], config, 1, 2)


# ------------------------------------------------------------------ the tuned formulation
def _result(dominates):
    spec = BASE.copy()
    spec.tabularq_kwargs["faa"] = FAAConfig(sigma_scale=0.7)
    fresh = {"mean": [0.9, 0.8] if dominates else [1.1, 0.8], "worst": [1.0, 0.9],
             "exit_fraction": 0.0}
    return {"dominates_reference": dominates, "fresh_seeds": [100, 101],
            "objectives": list(RATIO), "reason": "test", "chosen_trial": 7,
            "reference": {"mean": [1.0, 1.0], "worst": [1.1, 1.1], "exit_fraction": 0.0},
            "candidates": [{"trial": 7, "study_values": [0.5, 0.5], "fresh": fresh,
                            "optuna_params": {"faa.faa_sigma_scale": 0.7},
                            "params": spec.to_json()}]}


@pytest.mark.parametrize("dominates", [True, False])
def test_the_chosen_point_is_registered_and_becomes_the_default_only_if_it_dominates(
        tmp_path, monkeypatch, dominates):
    from benchmarks.tuning_study import tuning_benchmark
    from envs import ChakaPitchVecEnv
    from sb3_tabq import TabularQ

    monkeypatch.setattr(formulations, "FORMULATIONS", dict(formulations.FORMULATIONS))
    path = tuning_benchmark.write_chosen(tmp_path / "tuned_params.json", _result(dominates),
                                         _config(), "s")
    want = "tuned" if dominates else formulations.HAND_MADE_DEFAULT
    assert formulations.default_formulation(path) == want
    tuned = formulations.get_formulation("tuned")  # registered either way
    tq = formulations.resolve_tabularq_kwargs(tuned.tabularq_kwargs)
    assert tq["faa"] == FAAConfig(sigma_scale=0.7) and tuned.flight == BASE.flight
    model = TabularQ("TabularQPolicy", ChakaPitchVecEnv(8, seed=0, **tuned.task_kwargs), **tq)
    model.learn(64)
    assert formulations.default_formulation(tmp_path / "none.json") == "flyable"
    with pytest.raises(SystemExit, match="smoke"):
        tuning_benchmark.main(["--smoke", "--register"])


# ------------------------------------------------------------------ the enqueued base
def test_the_enqueued_base_is_the_hand_design_in_every_group_it_covers():
    from envs.reward import get_reward_config

    groups = ("reward", "bins", "state", "elevator_cost", "faa", "gamma", "schedules")
    point = base_params(BASE, groups)
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    study.enqueue_trial(point)
    trial = study.ask()
    spec = suggest(trial, BASE, groups)
    assert set(trial.params) == set(point)  # nothing of the first trial was drawn
    assert get_reward_config(spec.task_kwargs["reward"]) == get_reward_config(
        BASE.task_kwargs["reward"])
    for got, want in zip(spec.tabularq_kwargs["obs_edges"], BASE.tabularq_kwargs["obs_edges"],
                         strict=True):
        np.testing.assert_array_equal(got, want)
    assert not spec.task_kwargs["observe_previous_action"]
    assert not spec.task_kwargs["observe_error_integral"]
    assert spec.flight == BASE.flight
