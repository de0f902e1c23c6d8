"""Actuator dynamics between the commanded and the applied force, against analytic responses."""
import numpy as np
import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim.actuator import ActuatorModel, DelayActuator, FirstOrderLag

DT = 1e-3


def test_delay_step_response():
    delay = DelayActuator(delay_steps=3)
    state = delay.initial_state(0.0)
    outputs = []
    for k in range(8):
        out, state = delay.step(state, 1.0 if k >= 1 else 0.0)
        outputs.append(out)
    assert outputs == [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]   # the step at k = 1 appears at k = 4
    passthrough = DelayActuator(0)
    assert passthrough.step(passthrough.initial_state(), 2.5)[0] == 2.5


def test_first_order_lag_step_response():
    lag = FirstOrderLag(time_constant_s=0.02)
    y = lag.initial_state(0.0)
    values = []
    for _ in range(100):
        out, y = lag.step(y, 1.0, DT)
        values.append(out)
    t = DT * np.arange(1, 101)
    # Exact discretisation: y(t_k) = 1 - exp(-t_k/tau) to rounding.
    assert np.max(np.abs(np.array(values) - (1.0 - np.exp(-t / 0.02)))) < 1e-13


@pytest.mark.parametrize('build, match', [
    (lambda: DelayActuator(1.5), 'actuator.delay_steps=1.5'),
    (lambda: FirstOrderLag(0.0), 'actuator.time_constant=0 s'),
    (lambda: ActuatorModel('spring'), "actuator_model='spring' is not allowed"),
])
def test_bad_parameters_one_line(build, match):
    with pytest.raises(PantoInputError, match=match) as error:
        build()
    assert '\n' not in str(error.value)


def test_actuator_model_by_name_matches_the_models():
    delayed = ActuatorModel('delay', DT, delay_steps=2)
    assert [delayed.apply(u) for u in (1.0, 2.0, 3.0, 4.0)] == [0.0, 0.0, 1.0, 2.0]
    lagged = ActuatorModel('lag', DT, time_constant_s=0.01)
    assert lagged.apply(1.0) == pytest.approx(1.0 - np.exp(-0.1), rel=1e-15)
    assert ActuatorModel('none').apply(7.5) == 7.5
