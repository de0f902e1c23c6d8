"""Noisy displacement sensors (Zhang et al. 2019, Sec. IV-A: R = 1e-4 m^2 per channel)."""
import numpy as np
import pytest
import scipy.stats

from panto_msgs_py.errors import PantoInputError
from panto_sim.sensors import DEFAULT_NOISE_STD_M, DisplacementSensors


def test_default_is_paper_noise():
    sensors = DisplacementSensors(rng=np.random.default_rng(0))
    assert DEFAULT_NOISE_STD_M == 0.01
    assert np.allclose(sensors.covariance(3), 1e-4 * np.eye(3), rtol=0, atol=1e-20)


def test_seeded_and_deterministic():
    truth = np.array([0.05, 0.06, 0.07])
    first = DisplacementSensors(0.01, np.random.default_rng(42))
    second = DisplacementSensors(0.01, np.random.default_rng(42))
    a = [first.measure(truth) for _ in range(5)]
    b = [second.measure(truth) for _ in range(5)]
    assert np.array_equal(a, b)
    # Same draws as the generator itself: y = x + sigma * standard_normal.
    expected = truth + 0.01 * np.random.default_rng(42).standard_normal(3)
    assert np.array_equal(a[0], expected)


def test_noise_statistics_per_channel():
    stds = np.array([0.01, 0.02, 0.005])
    sensors = DisplacementSensors(stds, np.random.default_rng(1))
    samples = np.array([sensors.measure(np.zeros(3)) for _ in range(4000)])
    n = samples.shape[0]
    # Mean: |mean| < 4 sigma/sqrt(n). Variance: (n-1) s^2/sigma^2 ~ chi^2(n-1), 99.9 % two-sided bounds.
    assert np.all(np.abs(samples.mean(axis=0)) < 4.0 * stds / np.sqrt(n))
    low, high = scipy.stats.chi2.ppf([0.0005, 0.9995], n - 1)
    statistic = (n - 1) * samples.var(axis=0, ddof=1) / stds ** 2
    assert np.all((low <= statistic) & (statistic <= high)), statistic


def test_zero_noise_is_exact():
    sensors = DisplacementSensors(0.0, np.random.default_rng(0))
    assert np.array_equal(sensors.measure([0.1, 0.2]), [0.1, 0.2])


@pytest.mark.parametrize('noise, rng, match', [
    (-0.01, np.random.default_rng(0), r'sensors.noise_std_m\[0\]=-0.01 m is outside'),
    ([0.01, 'a'], np.random.default_rng(0), r'sensors.noise_std_m\[1\]'),
    (0.01, 42, 'sensors.rng=int must be a numpy.random.Generator'),
    ([], np.random.default_rng(0), 'sensors.noise_std_m'),
])
def test_bad_parameters_one_line(noise, rng, match):
    with pytest.raises(PantoInputError, match=match) as error:
        DisplacementSensors(noise, rng)
    assert '\n' not in str(error.value)


def test_channel_count_must_match():
    sensors = DisplacementSensors([0.01, 0.01, 0.01], np.random.default_rng(0))
    with pytest.raises(PantoInputError, match='2 displacements given'):
        sensors.measure([0.0, 0.0])
    with pytest.raises(PantoInputError, match='finite'):
        sensors.measure([0.0, np.nan, 0.0])


def test_noise_drawn_ahead_is_the_same_stream():
    """prepare() draws the next measurement's noise early (the sensors node): the same measurements."""
    true = np.array([0.1, -0.2, 0.3])
    plain = DisplacementSensors(0.01, rng=np.random.default_rng(9))
    ahead = DisplacementSensors(0.01, rng=np.random.default_rng(9))
    for k in range(100):
        if k % 3:
            ahead.prepare(3)
            ahead.prepare(3)                     # once per measurement, however often asked
        assert np.array_equal(plain.measure(true), ahead.measure(true)), k
    ahead.prepare(3)
    with pytest.raises(PantoInputError, match='2 displacements given, the prepared noise has 3 channels'):
        ahead.measure(true[:2])
    with pytest.raises(PantoInputError, match='must be finite'):
        ahead.measure(np.array([0.0, np.nan, 0.0]))
    assert np.array_equal(plain.measure(true), ahead.measure(true))   # a refused call draws nothing
