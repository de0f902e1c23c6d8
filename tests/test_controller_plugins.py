"""Controller plug-ins in the offline loop: the Scenario key, refusal without a crash, the default
unchanged, and the estimated contact force they observe against the plant's."""
import numpy as np
import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim.metrics import inside, long_window, lowpass
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.cli import main

REFUSING = '''
import numpy as np


class Refusing:
    def __init__(self, context):
        pass

    def reset(self):
        self.calls = 0

    def command(self, observation):
        self.calls += 1
        if self.calls % 3 == 0:
            raise ValueError('planted')
        if self.calls % 3 == 1:
            return np.array([1.0, 2.0, 3.0])
        return float('nan')
'''


def test_an_unknown_controller_is_one_line_before_any_run():
    with pytest.raises(PantoInputError, match=r"^controller='lqrr': unknown; give a built-in") as error:
        Scenario(control=True, controller='lqrr')
    assert '\n' not in str(error.value)
    assert Scenario.from_node_parameters({'controller': 'skyhook'}).controller == 'skyhook'
    assert Scenario().controller == 'hinf'


def test_a_plugin_that_only_misbehaves_runs_passive_and_is_counted(tmp_path, capsys):
    path = tmp_path / 'refusing.py'
    path.write_text(REFUSING)
    scenario = Scenario(spans=3, control=True, controller=f'{path}:Refusing', distance_m=20.0)
    result = run(scenario)
    passive = run(scenario.replace(control=False))
    steps = result.series.steps + 1
    assert result.statistics['controller_refusals'] == steps
    assert not np.any(result.series.commanded_force_N)
    np.testing.assert_array_equal(result.series.contact_force_N, passive.series.contact_force_N)
    warnings = [line for line in capsys.readouterr().err.splitlines() if 'Refusing' in line]
    assert len(warnings) == 1 and 'returned ndarray' in warnings[0]


def test_the_default_is_the_stock_law_and_named_hinf_gives_the_same_numbers():
    default = run(Scenario(spans=3, control=True, distance_m=30.0))
    named = run(Scenario(spans=3, control=True, controller='hinf', distance_m=30.0))
    np.testing.assert_array_equal(default.series.commanded_force_N, named.series.commanded_force_N)
    assert default.statistics['gain_K'] == list(default.gain.K) and default.statistics['controller_refusals'] == 0


def test_the_estimated_contact_force_follows_the_plant():
    """F_hat = F_l + k_bar x1 + d against the plant's contact force, both low-passed at 5 Hz (the span
    passing and the bounce mode): unbiased, and its error well under the force's own variation (the
    filter knows neither the wire nor k(s); measured 0.49 of it, correlation 0.87)."""
    scenario = Scenario(spans=6, speed_kmh=320.0)
    estimates = {}

    def keep(outputs, commanded, loop):
        if loop.last_contact_force_N is not None:
            estimates[outputs.step] = loop.last_contact_force_N
    result = run(scenario, on_step=keep)
    series = result.series
    mask = inside(series.position_m, long_window(series.position_m, series.span_m))
    estimate = lowpass(np.array([estimates[k] for k in range(series.steps + 1)]), 1.0 / series.dt_s, 5.0)[mask]
    force = lowpass(series.contact_force_N, 1.0 / series.dt_s, 5.0)[mask]
    error = estimate - force
    assert abs(np.mean(error)) < 0.1 * np.std(force)
    assert np.std(error) < 0.6 * np.std(force)
    assert np.corrcoef(estimate, force)[0, 1] > 0.8


def test_simulate_takes_controller(capsys):
    assert main(['simulate', '--spans', '3', '--control', 'on', '--controller', 'nope', '--no-plot']) == 2
    assert "controller='nope': unknown" in capsys.readouterr().err
