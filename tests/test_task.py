"""The batched pitch-tracking task: configuration errors, physics conventions, noise, and the
N = 1 scalar path against the batched path."""

import math

import numpy as np
import pytest

from envs.aircraft import ELEVATOR_LIMIT_RAD
from envs.dynamics import THETA, Q
from envs.task import PitchTrackingTask, inside_envelope, make_task_config

DEG = math.radians(1.0)


def make_task(num_envs=1, seed=0, **kwargs):
    return PitchTrackingTask(num_envs, make_task_config(**kwargs), seed=seed)


@pytest.mark.parametrize("kwargs, valid_name", [
    ({"phase": "cruize"}, "cruise"),
    ({"reward": "papr"}, "paper"),
    ({"reference": "stepz"}, "constant"),
    ({"observation": "full"}, "pomdp"),
    ({"action_mode": "rate"}, "trim_offset"),
    ({"turbulance": True}, "turbulence"),
])
def test_unknown_names_list_the_valid_ones(kwargs, valid_name):
    with pytest.raises(ValueError, match=valid_name):
        make_task(**kwargs)


@pytest.mark.parametrize("kwargs", [
    {"sensor_noise": -0.1}, {"dt_s": 0.0}, {"episode_seconds": float("nan")},
    {"theta0_range_deg": (2.0, 1.0)}, {"action_limit_rad": 2.0}, {"sensor_noise": "high"},
])
def test_bad_numbers_raise_value_error(kwargs):
    with pytest.raises(ValueError):
        make_task(**kwargs)


def test_keyword_shortcuts():
    cfg = make_task_config(turbulence=True, sensor_noise=True)
    assert (cfg.turbulence_sigma_mps, cfg.sensor_noise) == (10.0, 0.1)
    cfg = make_task_config(turbulence=3.5, sensor_noise=False)
    assert (cfg.turbulence_sigma_mps, cfg.sensor_noise) == (3.5, 0.0)


def test_envelope_is_one_function_for_floats_and_arrays():
    rows = np.array([[160.0, 1.0, 0.0, 0.1, -4000.0],    # inside
                     [160.0, 100.0, 0.0, 0.1, -4000.0],  # alpha 32 deg
                     [160.0, 91.0, 0.0, 0.1, -4000.0],   # alpha 29.6 deg: inside
                     [-160.0, 1.0, 0.0, 0.1, -4000.0],   # flying backwards
                     [160.0, 1.0, 0.0, 1.1, -4000.0],    # theta 63 deg
                     [160.0, 1.0, 6.0, 0.1, -4000.0],    # q > 5 rad/s
                     [30.0, 1.0, 0.0, 0.1, -4000.0],     # too slow
                     [160.0, 1.0, 0.0, 0.1, 10.0],       # below ground
                     [np.nan, 1.0, 0.0, 0.1, -4000.0]])  # not finite
    batched = inside_envelope(*rows.T)
    np.testing.assert_array_equal(batched, [True, False, True] + [False] * 6)
    for row, expect in zip(rows.tolist(), batched, strict=True):
        assert inside_envelope(*row) == expect


_TAN_29_9, _TAN_30_1 = math.tan(math.radians(29.9)), math.tan(math.radians(30.1))
# every bound of the envelope, from just inside and just outside, both signs:
# (u, w, q, theta, z) -> inside (z is down: altitude -z)
ENVELOPE_EDGES = [
    pytest.param((160.0, 160.0 * _TAN_29_9, 0.0, 0.1, -4000.0), True, id="alpha +29.9 deg"),
    pytest.param((160.0, 160.0 * _TAN_30_1, 0.0, 0.1, -4000.0), False, id="alpha +30.1 deg"),
    pytest.param((160.0, -160.0 * _TAN_29_9, 0.0, 0.1, -4000.0), True, id="alpha -29.9 deg"),
    pytest.param((160.0, -160.0 * _TAN_30_1, 0.0, 0.1, -4000.0), False, id="alpha -30.1 deg"),
    pytest.param((-160.0, 0.0, 0.0, 0.1, -4000.0), False, id="backwards"),
    pytest.param((0.0, 50.0, 0.0, 0.1, -4000.0), False, id="alpha 90 deg"),
    pytest.param((160.0, 0.0, 0.0, math.radians(59.9), -4000.0), True, id="theta +59.9 deg"),
    pytest.param((160.0, 0.0, 0.0, math.radians(60.1), -4000.0), False, id="theta +60.1 deg"),
    pytest.param((160.0, 0.0, 0.0, math.radians(-59.9), -4000.0), True, id="theta -59.9 deg"),
    pytest.param((160.0, 0.0, 0.0, math.radians(-60.1), -4000.0), False, id="theta -60.1 deg"),
    pytest.param((160.0, 0.0, 4.99, 0.1, -4000.0), True, id="q +4.99"),
    pytest.param((160.0, 0.0, 5.01, 0.1, -4000.0), False, id="q +5.01"),
    pytest.param((160.0, 0.0, -4.99, 0.1, -4000.0), True, id="q -4.99"),
    pytest.param((160.0, 0.0, -5.01, 0.1, -4000.0), False, id="q -5.01"),
    pytest.param((40.1, 0.0, 0.0, 0.1, -4000.0), True, id="V 40.1"),
    pytest.param((39.9, 0.0, 0.0, 0.1, -4000.0), False, id="V 39.9"),
    pytest.param((399.9, 0.0, 0.0, 0.1, -4000.0), True, id="V 399.9"),
    pytest.param((400.1, 0.0, 0.0, 0.1, -4000.0), False, id="V 400.1"),
    pytest.param((399.0, 30.0, 0.0, 0.1, -4000.0), False, id="V 400.1 with u 399"),
    pytest.param((160.0, 0.0, 0.0, 0.1, -1.0), True, id="altitude 1 m"),
    pytest.param((160.0, 0.0, 0.0, 0.1, 1.0), False, id="altitude -1 m"),
    pytest.param((160.0, 0.0, 0.0, 0.1, -19999.0), True, id="altitude 19999 m"),
    pytest.param((160.0, 0.0, 0.0, 0.1, -20001.0), False, id="altitude 20001 m"),
    pytest.param((160.0, 0.0, 0.0, 0.1, -30000.0), False, id="altitude 30 km"),
]


@pytest.mark.parametrize("state, inside", ENVELOPE_EDGES)
def test_every_envelope_bound_from_both_sides(state, inside):
    assert bool(inside_envelope(*state)) is inside
    assert bool(inside_envelope(*np.array(state)[:, None])[0]) is inside
    for k in range(5):  # any non-finite component is outside
        for bad in (np.nan, np.inf, -np.inf):
            broken = list(state)
            broken[k] = bad
            assert not inside_envelope(*broken), (k, bad)


@pytest.mark.parametrize("num_envs", [1, 4])  # the scalar path and the batched one
def test_task_terminates_beyond_the_ceiling_and_the_speed_limit(num_envs):
    from envs.dynamics import U, W, Z

    # (u, z) just inside or well outside: one step cannot cross back
    cases = [((160.0, -19_990.0), False), ((160.0, -20_050.0), True),
             ((395.0, -4000.0), False), ((405.0, -4000.0), True),
             ((160.0, -20.0), False), ((160.0, 20.0), True)]
    for start in range(0, len(cases), num_envs):
        batch = cases[start:start + num_envs]
        task = make_task(len(batch))
        task.reset(theta0_rad=0.0)
        for i, ((u, z), _) in enumerate(batch):
            task.state[i, U], task.state[i, W], task.state[i, Z] = u, 0.0, z
        _, _, terminated, _, info = task.step(np.full((len(batch), 1), -0.02))
        np.testing.assert_array_equal(terminated, [out for _, out in batch])
        np.testing.assert_array_equal(info["diverged"], terminated)


def test_positive_elevator_pitches_the_nose_down():
    task = make_task(2, action_mode="trim_offset")
    task.reset(theta0_rad=1.0 * DEG)
    for _ in range(100):
        _, _, _, _, info = task.step(np.array([[0.0], [0.02]]))  # trim hold vs +0.02 rad
    theta = info["state"][:, THETA]
    assert theta[1] < theta[0] - 0.2 * DEG  # about -0.33 deg after 1 s
    assert info["state"][1, Q] < info["state"][0, Q]
    np.testing.assert_allclose(info["delta_e_rad"], task.trim_point.delta_e_rad + np.array(
        [0.0, 0.02]))


def test_trim_hold_stays_near_theta0():
    task = make_task(1, action_mode="trim_offset")
    task.reset(theta0_rad=1.0 * DEG)
    for _ in range(100):
        obs, reward, *_ = task.step(np.zeros((1, 1)))
    # theta0 = theta_des: after 1 s of trimmed flight the error is still tiny (phugoid)
    assert abs(obs[0, 0]) < 0.01 * DEG


def test_action_modes_give_the_documented_elevator():
    trim_de = make_task().trim_point.delta_e_rad
    task = make_task(1, action_mode="incremental")
    assert task.action_space.high[0] == pytest.approx(0.01)
    task.reset()
    expected = trim_de
    for a in (0.01, 0.01, -0.004, 0.5):
        _, _, _, _, info = task.step(np.array([a]))
        expected += min(a, 0.01)
        assert info["delta_e_rad"][0] == pytest.approx(expected, abs=1e-15)
    assert info["action_clipped"][0]  # 0.5 is outside +-0.01
    task = make_task(1, action_mode="trim_offset")
    task.reset()
    _, _, _, _, info = task.step(np.array([0.1]))
    assert info["delta_e_rad"][0] == pytest.approx(trim_de + 0.1)
    _, _, _, _, info = task.step(np.array([-0.25]))  # trim - 0.25 is beyond the travel
    assert info["delta_e_rad"][0] == -ELEVATOR_LIMIT_RAD and info["action_clipped"][0]


def test_out_of_bounds_action_is_clipped_and_reported():
    task = make_task(3)
    task.reset()
    _, _, _, _, info = task.step(np.array([[0.5], [-1.0], [0.1]]))
    np.testing.assert_array_equal(info["delta_e_rad"], [0.25, -0.25, 0.1])
    np.testing.assert_array_equal(info["action_clipped"], [True, True, False])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("num_envs", [1, 3])
def test_non_finite_action_raises(bad, num_envs):
    task = make_task(num_envs)
    task.reset()
    action = np.zeros((num_envs, 1))
    action[-1] = bad
    with pytest.raises(ValueError, match="finite"):
        task.step(action)


def test_wrong_number_of_actions_raises():
    task = make_task(2)
    task.reset()
    with pytest.raises(ValueError, match="expected 2 actions"):
        task.step(np.zeros(3))


def test_observation_is_the_tracking_error_and_extensions():
    task = make_task(1, observe_error_integral=True, observe_previous_action=True)
    assert task.observation_space.shape == (4,)
    obs = task.reset(theta0_rad=0.5 * DEG)
    np.testing.assert_allclose(obs[0], [-0.5 * DEG, 0.0, 0.0, task.trim_point.delta_e_rad])
    integral = 0.0
    for a in (0.0, -0.05, 0.02):
        obs, _, _, _, info = task.step(np.array([a]))
        integral += info["error_rad"][0] * task.dt_s
        assert obs[0, 0] == info["state"][0, THETA] - info["theta_des_rad"][0]
        assert obs[0, 1] == info["state"][0, Q]
        assert obs[0, 2] == pytest.approx(integral, rel=1e-12)
        assert obs[0, 3] == info["delta_e_rad"][0] == a
    assert make_task(1, observation="pomdp").observation_space.shape == (1,)


@pytest.mark.parametrize("kwargs, fields", [
    ({}, ("error", "q")),
    ({"observation": "pomdp"}, ("error",)),
    ({"observation": "pomdp", "observe_previous_action": True}, ("error", "previous_action")),
    ({"observe_error_integral": True, "observe_previous_action": True},
     ("error", "q", "error_integral", "previous_action")),
])
def test_the_config_names_the_observation_columns_the_task_produces(kwargs, fields):
    """``TaskConfig.observed_fields`` is the rule the task builds its observation by (and
    the SAC scaling reads): the named columns are those the step fills, in that order."""
    cfg = make_task_config(**kwargs)
    assert cfg.observed_fields == fields
    task = make_task(1, **kwargs)
    task.reset(theta0_rad=0.5 * DEG)
    obs, _, _, _, info = task.step(np.array([-0.03]))
    expected = {"error": info["state"][0, THETA] - info["theta_des_rad"][0],
                "q": info["state"][0, Q], "error_integral": info["error_rad"][0] * task.dt_s,
                "previous_action": -0.03}
    assert task.observation_space.shape == (len(fields),)
    np.testing.assert_allclose(obs[0], [expected[f] for f in fields], rtol=1e-12)


def test_error_integral_is_limited():
    task = make_task(1, observe_error_integral=True, error_integral_limit_rads=0.001)
    task.reset(theta0_rad=2.0 * DEG)  # error +1 deg: the integral grows 1.7e-4 rad s a step
    for _ in range(20):
        obs, *_ = task.step(np.array([task.trim_point.delta_e_rad]))
    assert obs[0, 2] == pytest.approx(0.001)


def test_sensor_noise_is_multiplicative_with_the_configured_std():
    task = make_task(64, seed=3, sensor_noise=0.1)
    task.reset()
    rel_theta, rel_q = [], []
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, _, _, _, info = task.step(rng.uniform(-0.05, 0.0, (64, 1)))
        theta, q = info["state"][:, THETA], info["state"][:, Q]
        rel_theta.append((obs[:, 0] + info["theta_des_rad"]) / theta - 1.0)
        rel_q.append(obs[:, 1] / q - 1.0)
    for rel in (np.concatenate(rel_theta), np.concatenate(rel_q)):
        assert rel.size == 3840
        assert abs(rel.std() - 0.1) < 0.006  # ~5 standard errors of the std estimate
        assert abs(rel.mean()) < 0.006


def _relative_sensor_noise(num_envs, n_steps, **kwargs):
    """``(theta, q)`` relative measurement errors ``measured / true - 1`` of every step."""
    task = make_task(num_envs, seed=3, **kwargs)
    task.reset()
    trim_de = task.trim_point.delta_e_rad
    rng = np.random.default_rng(0)
    rel_theta, rel_q = [], []
    for _ in range(n_steps):
        action = trim_de + rng.uniform(-0.02, 0.02, (num_envs, 1))  # keeps q off zero
        obs, _, terminated, truncated, info = task.step(action)
        theta, q = info["state"][:, THETA], info["state"][:, Q]
        rel_theta.append((obs[:, 0] + info["theta_des_rad"]) / theta - 1.0)
        rel_q.append(obs[:, 1] / q - 1.0)
        if (terminated | truncated).any():
            task.reset(terminated | truncated)
    return np.concatenate(rel_theta), np.concatenate(rel_q)


@pytest.mark.parametrize("num_envs, n_steps", [(64, 60), (1, 3840)])  # batched, scalar path
@pytest.mark.parametrize("turbulence", [False, True])
def test_theta_and_q_sensor_noise_are_independent(num_envs, n_steps, turbulence):
    n_theta, n_q = _relative_sensor_noise(num_envs, n_steps, sensor_noise=0.1,
                                          turbulence=turbulence, episode_seconds=10.0)
    assert n_theta.size == n_q.size == 3840
    for rel in (n_theta, n_q):
        assert abs(rel.std() - 0.1) < 0.006 and abs(rel.mean()) < 0.006
    # uncorrelated (|r| < 5 / sqrt(3840)), also in their magnitudes
    assert abs(np.corrcoef(n_theta, n_q)[0, 1]) < 0.08
    assert abs(np.corrcoef(n_theta**2, n_q**2)[0, 1]) < 0.08
    # and the q noise is no function of the theta noise: given the theta noise (16
    # quantile bins), the q noise still spreads with its full std
    order = np.argsort(n_theta)
    for chunk in np.array_split(n_q[order], 16):
        assert 0.08 < chunk.std() < 0.12
    # successive samples of one channel are independent too
    assert abs(np.corrcoef(n_q[:-num_envs], n_q[num_envs:])[0, 1]) < 0.08


def test_diverging_aircraft_terminates_without_nan():
    task = make_task(2, episode_seconds=10.0)
    task.reset(theta0_rad=1.0 * DEG)
    done_at = [None, None]
    for k in range(1000):
        obs, reward, terminated, truncated, info = task.step(np.array([[0.25], [-0.25]]))
        assert np.isfinite(obs).all() and np.isfinite(reward).all()
        assert np.isfinite(info["state"]).all()
        np.testing.assert_array_equal(terminated, info["diverged"])
        for i in np.flatnonzero(terminated):
            done_at[i] = done_at[i] or k
        if all(done_at):
            break
    assert all(done_at), done_at  # full elevator either way leaves the envelope in 10 s
    assert task.observation_space.contains(obs[0].astype(np.float32))


def test_absurd_initial_theta_terminates_at_once():
    task = make_task(1)
    obs = task.reset(theta0_rad=math.radians(80.0))
    obs, reward, terminated, truncated, info = task.step(np.array([0.0]))
    assert terminated[0] and info["diverged"][0] and not truncated[0]
    assert np.isfinite(obs).all() and np.isfinite(reward).all()


def test_truncation_after_episode_steps():
    task = make_task(2, episode_seconds=0.5)
    task.reset()
    for k in range(1, 51):
        _, _, terminated, truncated, _ = task.step(np.full((2, 1), task.trim_point.delta_e_rad))
        assert truncated.all() == (k == 50) and not terminated.any()


def test_noise_off_runs_are_deterministic_and_seeds_differ():
    def run(seed):
        task = make_task(4, seed=seed)
        out = [task.reset()]
        for _ in range(30):
            out.append(task.step(np.full((4, 1), -0.03))[0])
        return np.array(out)

    np.testing.assert_array_equal(run(5), run(5))
    assert not np.array_equal(run(5), run(6))


def test_step_single_needs_one_env():
    with pytest.raises(ValueError, match="num_envs == 1"):
        make_task(2).step_single(np.zeros(1))


def test_noise_blocks_give_each_env_its_own_stream():
    from gymnasium.utils import seeding

    from envs.random_streams import NoiseBlocks, make_generators

    seeds = [1, 2, 3]
    blocks = NoiseBlocks(make_generators(seeds), 2, block_steps=4)
    blocks.restart(np.arange(3))
    streams = [seeding.np_random(s)[0].standard_normal((40, 2)) for s in seeds]
    for k in range(6):  # lockstep, across a refill
        np.testing.assert_array_equal(blocks.draw(), [s[k] for s in streams])
    blocks.restart(np.array([1]))  # env 1 restarts: a new block from its generator
    restarted = streams[1][8:]
    for k in range(6):  # cursors differ now
        row = blocks.draw()
        np.testing.assert_array_equal(row[[0, 2]], [streams[0][6 + k], streams[2][6 + k]])
        np.testing.assert_array_equal(row[1], restarted[k])
