"""The one evaluation score: what the PID tuning and the TabularQ tuning both minimise."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.pid.gain_tuning import pid_objective
from envs.evaluation import (
    TERMINATED_PENALTY,
    NoControl,
    batch_metrics,
    evaluation_score,
    rollout,
)
from envs.pid import PIDController
from tuning.objective import score_controller


def test_a_held_elevator_scores_its_itae():
    """No elevator motion and no termination: the score is the mean ITAE, nothing else."""
    trajs = rollout(NoControl(), "nominal")
    got = evaluation_score(trajs, effort_weight=3.0)
    itae = batch_metrics(trajs)["itae_deg_s2"]
    assert got["control_effort_rad"][0] == 0.0 and got["terminated_fraction"][0] == 0.0
    assert got["score"][0] == pytest.approx(itae.mean())
    # groups of consecutive envs are scored apart: 20 ICs as 4 groups of 5
    groups = evaluation_score(trajs, 3.0, group_size=5)
    np.testing.assert_allclose(groups["itae_deg_s2"], itae.reshape(4, 5).mean(axis=1))
    with pytest.raises(ValueError, match="group_size"):
        evaluation_score(trajs, 3.0, group_size=3)


def test_the_pid_tuning_and_the_tabularq_tuning_score_alike():
    gains = np.array([[4.0, 0.01, 2.5], [1.0, 0.1, 0.5]])
    costs = pid_objective(gains, "nominal", effort_weight=3.0)
    for (kp, ki, kd), cost in zip(gains, costs, strict=True):
        pid = PIDController(kp, ki, kd)
        direct = evaluation_score(rollout(pid, "nominal"), 3.0)["score"][0]
        tuned, _ = score_controller(PIDController(kp, ki, kd), ["nominal"], None, 3.0)
        assert cost == pytest.approx(direct, rel=1e-12) and tuned == pytest.approx(direct)
    # the parts add up to the score
    m = evaluation_score(rollout(PIDController(*gains[0]), "nominal"), 3.0)
    assert m["score"][0] == pytest.approx(m["itae_deg_s2"][0] + 3.0 * m["control_effort_rad"][0]
                                          + TERMINATED_PENALTY * m["terminated_fraction"][0])
