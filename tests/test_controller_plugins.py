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
    with pytest.raises(PantoInputError, match=r"^threshold=on: controller='pid' does not apply Eq. \(25\)"):
        Scenario(control=True, threshold=True, controller='pid')
    assert Scenario(control=True, threshold=True, controller='lqr').controller == 'lqr'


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
    result = run(scenario, on_step=keep, estimator=True)    # passive: the estimator runs when asked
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


def test_a_load_cell_on_the_contact_force_sharpens_the_collector_estimate():
    """The second sensor set: with the contact force measured (sigma 5 N) the filter's force model
    (k_bar x1 + d) is observed directly, so the collector's displacement and velocity errors drop
    (measured at 360 km/h: 2.8 -> 0.8 mm, 0.13 -> 0.03 m/s); the load cell's noise has its own
    generator, so the displacement measurements are the same draws."""
    base = Scenario(spans=6, speed_kmh=360.0, control=True)
    plain, loaded = run(base).statistics['estimator_rmse'], run(base.replace(load_cell_noise_N=5.0))
    assert loaded.statistics['estimator_rmse']['x1_m'] < 0.5 * plain['x1_m']
    assert loaded.statistics['estimator_rmse']['x1_dot_m_per_s'] < 0.5 * plain['x1_dot_m_per_s']
    # the same displacement noise draws: measurement minus truth identical for the passive twin
    a, b = (run(base.replace(control=False), estimator=True).series,
            run(base.replace(control=False, load_cell_noise_N=5.0), estimator=True).series)
    np.testing.assert_array_equal(a.measured_displacement_m - a.pantograph_displacement_m,
                                  b.measured_displacement_m - b.pantograph_displacement_m)
    with pytest.raises(PantoInputError, match='load_cell_noise_N'):
        Scenario(load_cell_noise_N=-1.0)


def test_the_load_cell_row_is_the_filters_contact_force():
    from panto_estimator.estimator import EstimatorSettings, PantographEstimator
    from panto_msgs_py.pantograph import load_pantograph
    estimator = PantographEstimator(EstimatorSettings(), load_pantograph('dsa380'), uplift_force_N=150.0,
                                    control_dt_s=1e-3, catenary_stiffness_N_per_m=4000.0, load_cell_variance_N2=25.0)
    model = estimator.filter.model
    rng = np.random.default_rng(1)
    for _ in range(20):
        estimator.step(np.append(0.01 * rng.standard_normal(3), 150.0 + 10 * rng.standard_normal()), 0.0)
    x = estimator.filter.state.x
    assert model.C_d[3] @ x + model.y_op[3] == pytest.approx(estimator.contact_force_estimate_N, rel=1e-14)
    assert model.R[3, 3] == 25.0 and model.C_d.shape == (4, 7)
