"""Estimator + H-infinity controller on the span-periodic surrogate (not the FE plant)."""
import numpy as np
import pytest

import surrogate_plant
from panto_controller.actuation import StateFeedbackActuation, ThresholdActuation, derive_thresholds
from panto_controller.hinf_lmi import design_controller
from panto_estimator.fading_kalman import FadingKalmanFilter, pantograph_filter_model
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.metrics import count_actions
from panto_sim.sensors import DisplacementSensors

DT = 1e-3
DURATION_S = 4.0
SETTLE_S = 1.5      # statistics after the start transient (the washout time constant is 1.06 s)


class _Thresholded:
    """State feedback followed by Eq. (25)."""

    def __init__(self, feedback, threshold):
        self.feedback, self.threshold = feedback, threshold

    def initial_state(self, x_hat):
        return self.feedback.initial_state(x_hat)

    def step(self, state, x_hat, dt):
        u, state = self.feedback.step(state, x_hat, dt)
        return self.threshold.apply(u), state


@pytest.fixture(scope='module')
def runs():
    surrogate_module = surrogate_plant
    pantograph = load_pantograph('dsa380')
    surrogate = surrogate_module.SpanSpringSurrogate(pantograph, speed_kmh=360.0, uplift_N=127.0)
    design = design_controller(pantograph, surrogate.mean_stiffness)
    feedback = StateFeedbackActuation(tuple(design.K), design.u_max_N)

    def simulate(actuation):
        estimator = FadingKalmanFilter(pantograph_filter_model(pantograph, DT, surrogate.mean_stiffness,
                                                               uplift_force_N=surrogate.uplift_N))
        sensors = DisplacementSensors(0.01, np.random.default_rng(3))        # same noise in every run
        return surrogate_module.run(surrogate, DURATION_S, DT, sensors=sensors, estimator=estimator,
                                    actuation=actuation)

    open_loop = simulate(None)
    controlled = simulate(feedback)
    settled = controlled['t'] >= SETTLE_S
    threshold = ThresholdActuation(*derive_thresholds(controlled['u'][settled]))
    thresholded = simulate(_Thresholded(feedback, threshold))
    return {'open': open_loop, 'controlled': controlled, 'thresholded': thresholded, 'design': design}


def _force_stats(run):
    settled = run['t'] >= SETTLE_S
    return float(np.mean(run['F'][settled])), float(np.std(run['F'][settled]))


def test_controller_with_estimator_reduces_contact_force_std(runs):
    mean_open, std_open = _force_stats(runs['open'])
    mean_cl, std_cl = _force_stats(runs['controlled'])
    reduction = 1.0 - std_cl / std_open
    print(f'\nsurrogate 360 km/h: sigma(F) open {std_open:.1f} N, controlled {std_cl:.1f} N ({100 * reduction:.1f} % less); '
          f'mean {mean_open:.1f} -> {mean_cl:.1f} N')
    # Measured: 81 N -> 46 N (43 %). 25 % is a regression floor with margin for solver and BLAS differences;
    # the paper reports 20.9 % at 360 km/h on its FE plant.
    assert reduction > 0.25
    # Mean force unchanged within 5 N (4 %): the window is 5.2 spans, not whole spans, and the washout settles.
    assert abs(mean_cl - mean_open) < 5.0
    u = runs['controlled']['u']
    assert np.max(np.abs(u)) <= runs['design'].u_max_N


def test_threshold_processing_still_reduces_std(runs):
    _, std_open = _force_stats(runs['open'])
    _, std_thr = _force_stats(runs['thresholded'])
    settled = runs['thresholded']['t'] >= SETTLE_S
    switches, longest = count_actions(runs['thresholded']['u'][settled], DT)
    print(f'\nEq. 25 processed: sigma(F) {std_thr:.1f} N ({100 * (1 - std_thr / std_open):.1f} % less), '
          f'{switches} switches, longest hold {longest:.3f} s')
    # Measured 28 % (paper: 24.5 % at 280 km/h). Two levels only.
    assert std_thr < 0.85 * std_open
    assert np.unique(runs['thresholded']['u'][settled]).size <= 2
