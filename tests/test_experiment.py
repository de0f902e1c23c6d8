"""``panto experiment paper`` end to end on a short line (the full run is the README's, ~2 min)."""
import json

import pytest

KEYS = ('contact_force_std_reduction_percent', 'collector_acceleration_std_reduction_percent', 'mean_force_change_N',
        'control_force_rms_N', 'estimator_rmse')


@pytest.mark.slow
def test_experiment_paper_json_has_every_figure_of_merit(tool, tmp_path):
    completed = tool('panto', 'experiment', 'paper', '--spans', '4', '--seeds', '2', '--json', '--out-dir', tmp_path)
    assert completed.returncode == 0, completed.stderr[-2000:]
    report = json.loads(completed.stdout)
    for speed in ('280', '320', '360'):
        entry = report[speed]
        assert set(KEYS) <= set(entry)
        assert len(entry['estimator_rmse']) == 6 and all(value > 0 for value in entry['estimator_rmse'])
        assert entry['contact_force_std_reduction_percent_spread'] >= 0.0
        # Bounded force: the RMS cannot exceed the saturation bound u_max.
        assert 0.0 < entry['control_force_rms_N'] <= report['design']['u_max_N']
    assert report['estimator_rmse_order'] == ['x1_m', 'x2_m', 'x3_m', 'x1_dot_m_per_s', 'x2_dot_m_per_s', 'x3_dot_m_per_s']
    threshold = report['threshold_280']
    assert threshold['actuator_actions'] >= 1 and threshold['longest_interval_s'] > 0.0
    assert set(report['perturbation_280']) == {'dsa380_case1', 'dsa380_case2'}
    assert len(report['unevenness_280']) == 3
    assert (tmp_path / 'experiment_paper.md').read_text().startswith('| quantity')
    for figure in report['figures']:
        assert (tmp_path / figure.split('/')[-1]).stat().st_size > 10_000
