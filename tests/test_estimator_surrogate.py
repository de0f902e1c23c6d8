"""The estimator on the span-periodic surrogate plant (tests/surrogate_plant.py) with the sim's sensors."""
import numpy as np
import pytest

import surrogate_plant
from panto_estimator.fading_kalman import FadingKalmanFilter, pantograph_filter_model
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.sensors import DisplacementSensors

DT = 1e-3


@pytest.fixture(scope='module')
def dsa380():
    return load_pantograph('dsa380')


def test_surrogate_rmse_and_disturbance_state(dsa380):
    """Estimator RMSE on the span-periodic surrogate at 360 km/h, sigma = 0.01 m (compare Sec. IV-A)."""
    surrogate = surrogate_plant.SpanSpringSurrogate(dsa380, speed_kmh=360.0, uplift_N=127.0)
    results = {}
    for label, q_d in (('augmented', 100.0), ('paper 6-state', 0.0)):
        model = pantograph_filter_model(dsa380, DT, surrogate.mean_stiffness, uplift_force_N=surrogate.uplift_N,
                                        disturbance_variance_N2=q_d)
        run = surrogate_plant.run(surrogate, 4.0, DT, sensors=DisplacementSensors(0.01, np.random.default_rng(1)),
                                   estimator=FadingKalmanFilter(model))
        settled = run['t'] >= 1.0
        results[label] = np.sqrt(np.mean((run['x_hat'][settled] - run['x'][settled]) ** 2, axis=0))
    augmented, plain = results['augmented'], results['paper 6-state']
    # Regression limits ~1.5x the measured values (augmented: 2.6/1.2/1.2 mm, 0.12/0.07/0.05 m/s).
    assert np.all(augmented[0::2] < np.array([0.004, 0.002, 0.002]))
    assert np.all(augmented[1::2] < np.array([0.18, 0.11, 0.08]))
    # Every displacement is estimated better than the 0.01 m sensor, and the force state helps everywhere.
    assert np.all(plain[0::2] < 0.01)
    assert np.all(augmented < plain)
