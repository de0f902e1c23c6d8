"""The stale watchdog on sim time, and the control law against the state-feedback and Eq. (25) pieces."""
import math

import numpy as np
import pytest

from panto_controller.actuation import StateFeedbackActuation
from panto_controller.control_law import ControlLaw, ControllerSettings, Gain
from panto_controller.hinf_lmi import paper_gain
from panto_controller.watchdog import StaleWatchdog
from panto_msgs_py.errors import PantoInputError

DT_NS = 1_000_000


def test_watchdog_answers_passively_after_the_stated_periods_and_resumes():
    watchdog = StaleWatchdog(DT_NS, stale_after_periods=5)
    assert watchdog.accept_estimate(0) == 'ok'
    watchdog.answered(0)
    for k in range(1, 5):                                    # 1..4 periods without an estimate: wait
        assert watchdog.on_clock(k * DT_NS) is None
    assert watchdog.on_clock(5 * DT_NS) == (5, True)         # the episode starts
    watchdog.answered(5 * DT_NS)
    assert watchdog.on_clock(6 * DT_NS) == (6, False)        # still stale, same episode
    watchdog.answered(6 * DT_NS)
    assert watchdog.on_clock(6 * DT_NS + 1) is None          # not a control instant
    assert watchdog.accept_estimate(6 * DT_NS) == 'late'     # its instant was answered passively
    assert watchdog.accept_estimate(7 * DT_NS) == 'resumed'
    assert not watchdog.stale


def _law(threshold=None, force_washout=0.0, decision=0.0, u_max=1e4):
    settings = ControllerSettings(washout_cutoff=0.0, force_washout_cutoff=force_washout,
                                  threshold_decision_cutoff=decision)
    gain = Gain(K=tuple(paper_gain()), gamma=0.3, u_max_N=u_max, source='test')
    return ControlLaw(gain, settings, 1e-3, thresholds=threshold)


def test_without_washouts_the_law_is_the_state_feedback():
    law, feedback = _law(), StateFeedbackActuation(tuple(paper_gain()), u_max_N=1e4, washout_cutoff_Hz=0.0)
    rng = np.random.default_rng(0)
    state, washout = law.initial_state(), None
    for _ in range(20):
        x_hat = rng.normal(scale=1e-3, size=6)
        washout = washout or feedback.initial_state(x_hat)
        expected, washout = feedback.step(washout, x_hat, 1e-3)
        u, state = law.command(state, x_hat)
        assert u == expected


def test_force_washout_removes_a_constant_force_exponentially():
    """A constant u0 from the feedback: after the washout u = u0 exp(-2 pi f_c t) (ZOH, exact per step)."""
    cutoff = 0.5
    law = _law(force_washout=cutoff)
    state = law.initial_state()
    x0 = np.zeros(6)
    offset = np.array([1e-3, 0, 0, 0, 0, 0])           # x_op frozen at x0 (washout 0): constant K (x - x0)
    state = law.command(state, x0)[1]
    u0 = float(np.dot(paper_gain(), offset))
    blend = 1.0 - math.exp(-2.0 * math.pi * cutoff * 1e-3)
    for k in range(1, 200):
        u, state = law.command(state, x0 + offset)
        assert u == pytest.approx(u0 * (1.0 - blend) ** (k - 1), rel=1e-9)


def test_thresholded_law_applies_only_the_two_levels_with_the_decision_low_pass():
    law = _law(threshold=(0.0, 15.0, -12.0), decision=0.0)
    state = law.initial_state()
    signs = []
    for value in (1e-3, -1e-3, 2e-3, -2e-3):
        x_hat = np.array([value, 0, 0, 0, 0, 0])
        u, state = law.command(state, x_hat)
        signs.append(u)
    raw = [float(np.dot(paper_gain(), [v, 0, 0, 0, 0, 0])) for v in (1e-3, -1e-3, 2e-3, -2e-3)]
    assert signs == [15.0 if r > 0 else -12.0 for r in raw]
    assert law.passive_force_N == -12.0 and _law().passive_force_N == 0.0


def test_settings_refuse_out_of_range_values_in_one_line():
    with pytest.raises(PantoInputError, match=r'rho=-1.0 N\^2 s is outside the allowed range') as error:
        ControllerSettings(rho=-1.0)
    assert '\n' not in str(error.value)
    assert ControllerSettings(rho=300).rho == 300.0 and isinstance(ControllerSettings(rho=300).rho, float)
