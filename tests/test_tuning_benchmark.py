"""The tuning benchmark's verdict logic: dominance and the front-point choice rule."""

from __future__ import annotations

import pytest

from benchmarks.tuning_study.tuning_benchmark import choose_front_point, dominance, spec_of
from experiments.params import encode_tabularq_kwargs
from experiments.presets import get_preset


def _entry(trial, itae, effort):
    return {"trial": trial, "values": {"itae": itae, "effort": effort},
            "optuna_params": {}, "params": {"task_kwargs": {"reward": "paper"},
                                            "tabularq_kwargs": encode_tabularq_kwargs(
                                                get_preset("paper_mdp")),
                                            "flight": {"lowpass_tau_s": 0.01 * trial}}}


def test_dominance_needs_one_strictly_better_and_none_worse():
    ref = {"itae": 2.0, "effort": 1.0}
    assert dominance({"itae": 1.0, "effort": 1.0}, ref)["dominates"]
    assert not dominance({"itae": 2.0, "effort": 1.0}, ref)["dominates"]  # equal is not
    got = dominance({"itae": 1.0, "effort": 1.5}, ref)
    assert not got["dominates"]
    assert got["ratio"] == pytest.approx({"itae": 0.5, "effort": 1.5})
    assert got["shortfall"] == pytest.approx({"itae": 0.0, "effort": 0.5})


def test_the_choice_prefers_a_dominating_point_over_a_better_weighted_score():
    ref = {"itae": 2.0, "effort": 1.0}
    front = [_entry(0, 0.1, 1.2),   # weighted 0.1 + 3 * 1.2 = 3.7, but more effort than ref
             _entry(1, 1.9, 0.99),  # weighted 4.87, dominates ref
             _entry(2, 1.5, 0.98)]  # weighted 4.44, dominates ref: the choice
    chosen, reason = choose_front_point(front, ref, effort_weight=3.0)
    assert chosen["trial"] == 2 and reason.startswith("dominates")
    # nothing dominates: the smallest weighted score of the whole front
    chosen, reason = choose_front_point(front[:1] + [_entry(3, 3.0, 0.5)], ref, 3.0)
    assert chosen["trial"] == 0 and reason.startswith("smallest weighted")
    with pytest.raises(ValueError, match="no completed trial"):
        choose_front_point([], ref, 3.0)


def test_a_front_entry_gives_back_the_spec_it_was_trained_with():
    spec = spec_of(_entry(5, 1.0, 1.0))
    assert spec.flight == {"lowpass_tau_s": 0.05}
    assert spec.tabularq_kwargs["epsilon"](1.0) == pytest.approx(0.1)  # schedules decoded
    assert spec.task_kwargs == {"reward": "paper"}
