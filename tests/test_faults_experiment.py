"""``panto experiment faults`` on one class, one seed, a short line: its rows are the runs they name."""
import json

from panto_controller.supervisor import SupervisorSettings
from panto_estimator.estimator import EstimatorSettings
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.faults_experiment import FAULT_CLASSES, FaultsOptions, degradation_table, run_faults_experiment

KEYS = {'fault', 'level', 'speed_kmh', 'gated', 'contact_force_std_reduction_percent', 'passive_time_percent',
        'loss_of_contact_percent', 'passive_loss_of_contact_percent'}


def test_faults_experiment_rows_equal_the_runs_they_describe(tmp_path):
    report = run_faults_experiment(FaultsOptions(spans=4, seeds=1, workers=1, classes=('link_delay',),
                                                 progress=False))
    rows = report['cases']
    assert len(rows) == 3 * 3 * 2 and all(KEYS <= set(row) for row in rows)
    json.dumps(report, allow_nan=False)
    row = next(r for r in rows if r['level'] == 3 and r['speed_kmh'] == 320.0 and r['gated'])
    # the same case by hand: its own faults file, the fault-free passive run of the same speed and seed
    path = tmp_path / 'delay.yaml'
    path.write_text(json.dumps(FAULT_CLASSES['link_delay'][2](3)))
    base = Scenario(spans=4, analysis_spans=2, speed_kmh=320.0, seed=0)
    passive = run(base).statistics['std_N']
    robust = run(base.replace(control=True, faults=str(path), estimator_settings=EstimatorSettings(filter_gating=True),
                              supervisor_settings=SupervisorSettings(supervisor=True))).statistics['std_N']
    assert row['contact_force_std_reduction_percent'] == 100.0 * (passive - robust) / passive
    worse = [r for r in rows if r['gated'] and r['contact_force_std_reduction_percent'] < -2.0]
    assert all(r in report['violations'] for r in worse)
    assert degradation_table(report).count('\n') == 1 + 3        # header rule + one line per level
