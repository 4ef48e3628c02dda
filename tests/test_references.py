"""Reference signals: values at known times, batching, per-seed draws, errors."""

import math

import numpy as np
import pytest

from envs.references import (
    REFERENCE_KINDS,
    TRACKING_EPISODE_SECONDS,
    TRACKING_REFERENCE,
    ConstantReference,
    RampReference,
    RandomStepsReference,
    Reference,
    SineReference,
    StepsReference,
    SumReference,
    make_reference,
)

D = math.radians(1.0)


def deg(ref, t, params=None):
    return np.degrees(ref.value(np.asarray(t, dtype=float), params))


def test_constant_default_is_one_degree():
    ref = ConstantReference()
    out = ref.value(np.zeros(4))
    assert out.shape == (4,)
    np.testing.assert_allclose(out, D)
    assert ref.n_params == 0 and ref.sample(np.random.default_rng(0), 4).shape == (4, 0)
    assert make_reference("constant") == ref
    assert make_reference(2.5) == ConstantReference(2.5)


def test_steps_values_at_known_times():
    ref = StepsReference(times_s=(1.0, 2.0, 4.0), values_deg=(0.5, -1.0, 2.0))
    t = [0.0, 0.99, 1.0, 1.5, 2.0, 3.99, 4.0, 100.0]
    np.testing.assert_allclose(deg(ref, t), [0.5, 0.5, 0.5, 0.5, -1.0, -1.0, 2.0, 2.0])


def test_ramp_values():
    ref = RampReference(start_deg=1.0, rate_degps=0.5, t_start_s=1.0, t_end_s=3.0)
    np.testing.assert_allclose(deg(ref, [0.0, 1.0, 2.0, 3.0, 10.0]), [1.0, 1.0, 1.5, 2.0, 2.0])
    open_ended = RampReference(rate_degps=-1.0)
    np.testing.assert_allclose(deg(open_ended, [0.0, 5.0]), [0.0, -5.0])


def test_sine_values():
    ref = SineReference(offset_deg=1.0, amplitude_deg=2.0, period_s=4.0, t_start_s=1.0)
    np.testing.assert_allclose(deg(ref, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]),
                               [1.0, 1.0, 3.0, 1.0, -1.0, 1.0], atol=1e-12)
    shifted = SineReference(offset_deg=0.0, amplitude_deg=1.0, period_s=4.0, phase_deg=90.0)
    np.testing.assert_allclose(deg(shifted, [0.0, 2.0]), [1.0, -1.0], atol=1e-12)


def test_sine_random_phase_is_drawn_per_episode():
    ref = SineReference(offset_deg=0.0, amplitude_deg=1.0, period_s=2.0, random_phase=True)
    assert ref.n_params == 1
    p = ref.sample(np.random.default_rng(0), 5)
    out = ref.value(np.zeros(5), p)
    np.testing.assert_allclose(out, D * np.sin(p[:, 0]))
    with pytest.raises(ValueError):
        ref.value(np.zeros(5))


def test_vectorised_over_envs_with_different_times():
    t = np.array([0.0, 3.5, 7.0, 10.0, 13.0, 16.0])
    out = TRACKING_REFERENCE.value(t, TRACKING_REFERENCE.sample(np.random.default_rng(0), 6))
    assert out.shape == (6,)
    for i, ti in enumerate(t):  # each env sees its own time
        assert out[i] == TRACKING_REFERENCE.value(np.array([ti]))[0]


def test_tracking_sequence():
    ref = make_reference("tracking")
    assert ref is TRACKING_REFERENCE and TRACKING_EPISODE_SECONDS == 20.0
    t = [0.0, 2.9, 3.0, 6.0, 9.0, 11.9, 12.0, 14.0, 16.0, 18.0, 20.0]
    np.testing.assert_allclose(deg(ref, t), [1, 1, 2, 0, -1, -1, 0, 1, 0, -1, 0], atol=1e-12)
    grid = np.arange(0.0, 20.0, 0.01)
    values = deg(ref, grid)
    assert values.min() == pytest.approx(-1.0) and values.max() == pytest.approx(2.0)


def test_random_steps_reproducible_per_seed():
    ref = RandomStepsReference(low_deg=-2.0, high_deg=3.0, hold_s=2.0, max_time_s=10.0)
    assert ref.n_params == 5
    a = ref.sample(np.random.default_rng(7), 4)
    b = ref.sample(np.random.default_rng(7), 4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, ref.sample(np.random.default_rng(8), 4))
    assert np.all((a >= -2 * D) & (a <= 3 * D))
    t = np.array([0.0, 1.99, 2.0, 9.99, 50.0])
    p = np.repeat(a[:1], 5, axis=0)
    np.testing.assert_array_equal(ref.value(t, p), a[0, [0, 0, 1, 4, 4]])
    # different envs hold different levels at the same time
    assert len(set(ref.value(np.zeros(4), a))) == 4


def test_random_steps_first_level():
    ref = RandomStepsReference(first_deg=1.0)
    p = ref.sample(np.random.default_rng(0), 3)
    np.testing.assert_allclose(ref.value(np.full(3, 0.5), p), D)
    with pytest.raises(ValueError):
        ref.value(np.zeros(3))


def test_sum_reference_concatenates_params():
    ref = SumReference((ConstantReference(1.0), RandomStepsReference(hold_s=5.0, max_time_s=10.0),
                        {"kind": "sine", "offset_deg": 0.0, "random_phase": True}))
    assert ref.n_params == 3
    p = ref.sample(np.random.default_rng(1), 2)
    expected = D + p[:, 0] + D * np.sin(p[:, 2])
    np.testing.assert_allclose(ref.value(np.zeros(2), p), expected)


def test_make_reference_specs():
    for name in ("constant", "steps", "ramp", "sine", "random_steps"):
        assert isinstance(make_reference(name), REFERENCE_KINDS[name])
    ref = make_reference({"kind": "steps", "times_s": [0, 1], "values_deg": [0, 2]})
    assert ref == StepsReference((0.0, 1.0), (0.0, 2.0))
    assert make_reference({"kind": "tracking"}) is TRACKING_REFERENCE
    assert make_reference(ref) is ref
    assert isinstance(ref, Reference)


def test_make_reference_errors():
    with pytest.raises(ValueError, match="random_steps"):
        make_reference("nope")
    with pytest.raises(ValueError, match="constant"):
        make_reference({"kind": "nope"})
    with pytest.raises(ValueError, match="amplitude"):
        make_reference({"kind": "sine", "amplitud_deg": 1.0})
    with pytest.raises(ValueError, match="no parameters"):
        make_reference({"kind": "tracking", "period_s": 2.0})
    for bad in (None, True, [1.0]):
        with pytest.raises(ValueError):
            make_reference(bad)


@pytest.mark.parametrize("build", [
    lambda: StepsReference((0.0, 0.0), (1.0, 2.0)),
    lambda: StepsReference((0.0, 1.0), (1.0,)),
    lambda: StepsReference((), ()),
    lambda: ConstantReference(np.nan),
    lambda: SineReference(period_s=0.0),
    lambda: RampReference(t_start_s=2.0, t_end_s=1.0),
    lambda: RandomStepsReference(low_deg=2.0, high_deg=1.0),
    lambda: RandomStepsReference(hold_s=-1.0),
    lambda: SumReference(()),
])
def test_invalid_parameters_raise(build):
    with pytest.raises(ValueError):
        build()
