"""``panto experiment controllers`` on a short line: its numbers are those of run() of the same scenarios."""
import json

import numpy as np
import pytest

from panto_sim.metrics import filtered_std, long_window, span_windows, std_reduction_percent, window_stds
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.cli import main
from panto_sim.workbench.controllers_experiment import (ControllersOptions, controllers_table,
                                                        run_controllers_experiment, sensor_sets_table)

SPANS = 5


@pytest.fixture(scope='module')
def report():
    return run_controllers_experiment(ControllersOptions(spans=SPANS, seeds=2, controllers=('hinf', 'skyhook'),
                                                         speeds=(320.0,), figures=False, progress=False))


def test_reductions_are_those_of_the_runs_window_by_window(report):
    passive = run(Scenario(spans=SPANS, speed_kmh=320.0))
    s = passive.series
    rate = 1.0 / s.dt_s
    window = long_window(s.position_m, s.span_m)
    windows = span_windows(s.position_m, s.span_m)
    assert len(windows) == 2
    long, per_window = [], []
    for seed in (0, 1):
        active = run(Scenario(spans=SPANS, speed_kmh=320.0, control=True, controller='skyhook', seed=seed)).series
        long.append(std_reduction_percent(filtered_std(s.contact_force_N, s.position_m, rate, window),
                                          filtered_std(active.contact_force_N, active.position_m, rate, window)))
        per_window += [std_reduction_percent(p, a) for p, a in zip(
            window_stds(s.position_m, s.contact_force_N, rate, windows),
            window_stds(active.position_m, active.contact_force_N, rate, windows))]
    entry = report['speeds']['320']['skyhook']
    assert entry['contact_force_std_reduction_percent'] == pytest.approx(np.mean(long), rel=1e-12)
    assert entry['contact_force_std_reduction_windows_percent'] == pytest.approx(np.mean(per_window), rel=1e-12)
    assert entry['contact_force_std_reduction_spread'] == pytest.approx(np.std(per_window, ddof=1), rel=1e-12)
    assert entry['windows_per_seed'] == 2 and entry['controller_refusals'] == 0


def test_json_keys_and_table(report, tmp_path, capsys):
    entry = report['speeds']['320']['hinf']
    for key in ('contact_force_std_reduction_percent', 'contact_force_std_reduction_spread',
                'collector_acceleration_std_reduction_percent', 'control_force_rms_N', 'control_force_max_abs_N',
                'mean_force_change_N', 'max_force_N', 'min_force_N', 'estimator_rmse'):
        assert np.all(np.isfinite(entry[key])), key
    assert entry['contact_force_std_reduction_percent'] > 0.0        # the stock law reduces sigma(F)
    sets = report['speeds'] and report['sensor_sets']['320']
    assert sets['displacements']['estimator_rmse'] == entry['estimator_rmse']
    # the load cell makes the collector's estimate sharper (x1 and x1')
    assert sets['displacements_and_load_cell']['estimator_rmse'][0] < sets['displacements']['estimator_rmse'][0]
    assert sets['displacements_and_load_cell']['estimator_rmse'][3] < sets['displacements']['estimator_rmse'][3]
    assert 'load cell σ = 5 N' in sensor_sets_table(report)
    table = controllers_table(report)
    assert '| 320  | hinf ' in table and '25.26' in table              # the paper's number beside hinf
    # an unknown spec: one line and exit 2 before any run
    assert main(['experiment', 'controllers', '--controllers', 'hinf,nope', '--out-dir', str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("panto experiment: error: controller='nope': unknown")
