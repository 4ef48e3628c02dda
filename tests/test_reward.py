"""Reward: the paper's Eqs. 11-13 with hand-derived numbers, presets, config errors."""

import dataclasses
import math

import numpy as np
import pytest

from envs.reward import (
    REWARD_PRESETS,
    RewardConfig,
    compute_reward,
    get_reward_config,
    reward_single,
)

D = math.radians(1.0)
PAPER = get_reward_config("paper")


def one(cfg, err_deg, q_degps, de=0.0, prev=0.0, **kw):
    r, terms = compute_reward(cfg, np.array([err_deg * D]), np.array([q_degps * D]),
                              np.array([de]), np.array([prev]), **kw)
    assert r.shape == (1,)
    return r[0], {k: v[0] for k, v in terms.items()}


def test_paper_preset_is_default_config():
    assert PAPER == RewardConfig()
    assert PAPER.rate_limit_rad == 0.1 and PAPER.rate_penalty == -10000.0
    assert PAPER.err_bonuses == (300.0, 300.0) and PAPER.q_bonuses == (400.0, 600.0, 800.0)


def test_all_bonuses():
    r, terms = one(PAPER, 0.01, 0.001)
    assert r == 300 + 300 + 400 + 600 + 800 == 2400
    assert terms["bonus"] == 2400 and terms["quadratic"] == 0 and terms["rate_penalty"] == 0


def test_q_bonus_alone_counts_as_near_target():
    r, terms = one(PAPER, 1.0, 0.0)
    assert r == 400 + 600 + 800 == 1800
    assert terms["quadratic"] == 0


def test_partial_bonuses():
    assert one(PAPER, 0.03, 0.03)[0] == 300 + 400  # err < 0.05, q < 0.04 only
    assert one(PAPER, -0.01, -0.01)[0] == 300 + 300 + 400 + 600


def test_quadratic_branch():
    r, terms = one(PAPER, 1.0, 1.0)
    expected = -(100 * 0.017453292519943295) ** 2 - (40 * 0.017453292519943295) ** 2
    assert expected == pytest.approx(-3.0461742 - 0.4873879, abs=1e-6)
    assert r == pytest.approx(expected, rel=1e-12)
    assert terms["quadratic"] == pytest.approx(expected) and terms["bonus"] == 0


def test_rate_penalty_dominates():
    r, terms = one(PAPER, 0.0, 0.0, de=0.15, prev=0.0)
    assert r == -10000 and terms["rate_penalty"] == -10000 and terms["bonus"] == 0
    assert one(PAPER, 0.0, 0.0, de=0.09, prev=0.0)[0] == 2400  # below the limit
    assert one(PAPER, 0.0, 0.0, de=0.0, prev=0.2)[0] == 2400  # magnitude decreased


def test_reversal_magnitude_vs_absolute():
    assert one(PAPER, 1.0, 1.0, de=0.2, prev=-0.2)[0] == pytest.approx(-3.533562, abs=1e-5)
    absolute = get_reward_config({"rate_mode": "absolute"})
    assert one(absolute, 1.0, 1.0, de=0.2, prev=-0.2)[0] == -10000
    assert REWARD_PRESETS["paper_absolute_rate"] == absolute


def test_terms_sum_to_reward_and_vectorised_matches_scalar():
    rng = np.random.default_rng(0)
    n = 500
    err = rng.normal(0, 0.03, n) * D * rng.choice([1, 100], n)
    q = rng.normal(0, 0.03, n) * D * rng.choice([1, 100], n)
    de = rng.uniform(-0.25, 0.25, n)
    prev = np.where(rng.random(n) < 0.5, de + rng.normal(0, 0.05, n), rng.uniform(-.25, .25, n))
    integ = rng.normal(0, 0.01, n)
    cfgs = list(REWARD_PRESETS.values()) + [
        dataclasses.replace(PAPER, delta_e_change_weight=3.0, error_integral_weight=2.0,
                            alive_bonus=0.5, bonus_scale=0.1)]
    for cfg in cfgs:
        r, terms = compute_reward(cfg, err, q, de, prev, error_integral_rads=integ)
        assert r.shape == (n,) and all(v.shape == (n,) for v in terms.values())
        np.testing.assert_allclose(sum(terms.values()), r, rtol=1e-12, atol=1e-12)
        for i in range(0, n, 7):  # the Python-float path agrees exactly
            ri, ti = compute_reward(cfg, err[i:i + 1], q[i:i + 1], de[i:i + 1],
                                    prev[i:i + 1], error_integral_rads=integ[i:i + 1])
            assert ri[0] == r[i], (cfg, i)
            assert all(ti[k][0] == terms[k][i] for k in terms)
            rf, _ = compute_reward(cfg, float(err[i]), float(q[i]), float(de[i]),
                                   float(prev[i]), error_integral_rads=float(integ[i]))
            assert rf[0] == r[i]


def test_general_fields():
    cfg = dataclasses.replace(PAPER, bonus_scale=0.5)
    assert one(cfg, 0.01, 0.001)[0] == 1200
    cfg = dataclasses.replace(PAPER, quadratic_always=True)
    assert one(cfg, 0.01, 0.0)[0] == pytest.approx(2400 - (100 * 0.01 * D) ** 2)
    cfg = dataclasses.replace(PAPER, delta_e_change_weight=10.0, alive_bonus=2.0)
    r, terms = one(cfg, 1.0, 1.0, de=0.05, prev=0.0)
    assert terms["quadratic"] == pytest.approx(-3.533562 - (10 * 0.05) ** 2, abs=1e-5)
    assert terms["alive"] == 2.0 and r == pytest.approx(terms["quadratic"] + 2.0)
    cfg = dataclasses.replace(PAPER, error_integral_weight=10.0)
    r, _ = one(cfg, 1.0, 1.0, error_integral_rads=np.array([0.1]))
    assert r == pytest.approx(-3.533562 - 1.0, abs=1e-5)
    with pytest.raises(ValueError, match="error_integral"):
        one(cfg, 1.0, 1.0)


def test_tracking_preset_orders_by_closeness():
    cfg = get_reward_config("tracking")
    errs = [0.0, 0.01, 0.04, 0.1, 0.5, 1.0, 2.0, 5.0]
    rewards = [one(cfg, e, 0.0)[0] for e in errs]
    assert all(a > b for a, b in zip(rewards, rewards[1:], strict=False)), rewards
    # the pitch rate and the elevator change cost, and small q earns nothing by itself
    assert one(cfg, 1.0, 0.0)[0] > one(cfg, 1.0, 2.0)[0]
    assert one(cfg, 0.5, 0.0, de=0.05, prev=0.0)[0] < one(cfg, 0.5, 0.0)[0]
    assert one(cfg, 2.0, 0.0)[0] < one(cfg, 0.1, 0.5)[0]
    # O(1) per step: 1.5 on target, about 0 at 1 deg error
    assert one(cfg, 0.0, 0.0)[0] == pytest.approx(1.5)
    assert one(cfg, 1.0, 0.0)[0] == pytest.approx(0.0, abs=1e-12)
    assert one(cfg, 0.0, 0.0, de=0.2, prev=-0.2)[0] < one(cfg, 1.0, 0.0)[0]


def test_get_reward_config_specs():
    assert get_reward_config("tracking") is REWARD_PRESETS["tracking"]
    cfg = RewardConfig(q_weight=1.0)
    assert get_reward_config(cfg) is cfg
    assert get_reward_config({"err_weight": 50.0}) == dataclasses.replace(PAPER, err_weight=50.0)
    c = get_reward_config({"preset": "tracking", "alive_bonus": 0.0, "q_bonuses": [1.0],
                           "q_thresholds_degps": [0.1]})
    assert c.alive_bonus == 0.0 and c.q_bonuses == (1.0,) and c.err_weight == pytest.approx(1 / D)


def test_config_errors():
    with pytest.raises(ValueError, match="paper"):
        get_reward_config("nope")
    with pytest.raises(ValueError, match="err_wieght"):
        get_reward_config({"err_wieght": 1.0})
    with pytest.raises(ValueError, match="tracking"):
        get_reward_config({"preset": "nope"})
    for bad in ({"rate_penalty": np.nan}, {"err_weight": np.inf}, {"err_bonuses": (1.0, np.inf)},
                {"rate_mode": "signed"}, {"err_bonuses": (1.0,)}, {"q_weight": -1.0},
                {"alive_bonus": "1"}, {"quadratic_always": 1}, {"q_bonuses": 3.0}):
        with pytest.raises(ValueError):
            get_reward_config(bad)
    with pytest.raises(ValueError):
        get_reward_config(3)


def test_scalar_inputs_broadcast_against_arrays():
    err = np.array([0.01, 1.0, 1.0]) * D
    r, terms = compute_reward(PAPER, err, 1.0 * D, 0.0, 0.0)
    np.testing.assert_allclose(r, [300 + 300, -3.533562, -3.533562], atol=1e-5)
    assert all(v.shape == (3,) for v in terms.values())
    r, terms = compute_reward(PAPER, err, 0.0, np.array([0.0, 0.2, 0.0]), 0.0)
    np.testing.assert_array_equal(terms["rate_penalty"], [0.0, -10000.0, 0.0])


def test_elevator_offset_cost_measured_from_trim():
    cfg = get_reward_config({"preset": "tracking_tight", "elevator_offset_weight": 10.0})
    trim = -0.0235
    base, _ = compute_reward(cfg, 0.0, 0.0, trim, trim, trim_delta_e_rad=trim)
    off, terms = compute_reward(cfg, 0.0, 0.0, trim + 0.05, trim + 0.05, trim_delta_e_rad=trim)
    assert off[0] == pytest.approx(base[0] - (10.0 * 0.05) ** 2)
    # the float path agrees with the array path
    r, _, _, quad = reward_single(cfg, 0.0, 0.0, trim + 0.05, trim + 0.05, 0.0, trim)
    assert r == pytest.approx(off[0]) and quad == pytest.approx(terms["quadratic"][0])
    # zero weight (every preset but this override): trim plays no part
    plain = get_reward_config("tracking_tight")
    a, _ = compute_reward(plain, 0.0, 0.0, 0.1, 0.1, trim_delta_e_rad=trim)
    b, _ = compute_reward(plain, 0.0, 0.0, 0.1, 0.1)
    assert a[0] == b[0]


def test_every_place_reports_the_terms_of_the_one_list():
    """reward_one returns the reward then COMPUTED_TERM_NAMES; the batch, the compiled step's
    rows and the step's info are built from that list and pay the same numbers."""
    from envs import step_kernel
    from envs.reward import COMPUTED_TERM_NAMES, N_REWARD_OUTPUTS, TERM_NAMES
    from envs.task import PitchTrackingTask, make_task_config

    cfg = dataclasses.replace(PAPER, quadratic_always=True, alive_bonus=0.5)
    outputs = reward_single(cfg, 0.3 * D, 0.2 * D, 0.05, 0.0)
    assert len(outputs) == N_REWARD_OUTPUTS == 1 + len(COMPUTED_TERM_NAMES)
    r, terms = compute_reward(cfg, 0.3 * D, 0.2 * D, 0.05, 0.0)
    assert tuple(terms) == TERM_NAMES
    assert [terms[k][0] for k in COMPUTED_TERM_NAMES] == list(outputs[1:])
    rows = [step_kernel.ROW_OF_TERM[k] for k in COMPUTED_TERM_NAMES]
    assert rows == list(range(step_kernel.ROW_REWARD + 1, step_kernel.N_FLOAT_ROWS))

    task = PitchTrackingTask(3, make_task_config(reward="tracking"), seed=0)
    task.reset()
    _, reward, _, _, info = task.step(np.array([0.02, -0.05, 0.1]))
    assert set(TERM_NAMES) <= set(info)
    np.testing.assert_allclose(sum(info[k] for k in TERM_NAMES), reward, rtol=1e-12)
    assert any(np.any(info[k] != 0.0) for k in COMPUTED_TERM_NAMES)
