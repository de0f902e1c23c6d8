"""``panto experiment paper`` end to end on a short line (the full run is the README's, ~2 min).

Its cases are those of config/campaigns/paper.yaml, run and stored by the campaign engine; its
numbers are those of the recordings: each controlled case, re-run as a Scenario, written to
MCAP and read back by ``panto report``'s reader, gives the same figures (one metrics module).
"""
import json

import numpy as np
import pyarrow.parquet
import pytest

from panto_sim.metrics import compare_runs
from panto_sim.workbench import Scenario
from panto_sim.workbench.mcap_run import run_to_mcap
from panto_sim.workbench.report import Run, analyse

KEYS = ('contact_force_std_reduction_percent', 'collector_acceleration_std_reduction_percent', 'mean_force_change_N',
        'section_mean_force_change_N', 'control_force_rms_N', 'estimator_rmse', 'dominant_frequency_Hz')
SPANS, SEEDS = 4, 2


@pytest.mark.slow
def test_experiment_paper_agrees_with_the_report_of_its_runs(tool, tmp_path):
    completed = tool('panto', 'experiment', 'paper', '--spans', str(SPANS), '--seeds', str(SEEDS), '--json',
                     '--out-dir', tmp_path, '--campaign-out', tmp_path / 'campaign', '--workers', '2')
    assert completed.returncode == 0, completed.stderr[-2000:]
    report = json.loads(completed.stdout)
    # 12 case variants of paper.yaml x 2 seeds, every one run (nothing stored before) and stored once
    assert {key: report['campaign'][key] for key in ('cases', 'ran', 'cached', 'failed')} == {
        'cases': 12 * SEEDS, 'ran': 12 * SEEDS, 'cached': 0, 'failed': 0}
    assert pyarrow.parquet.read_metadata(tmp_path / 'campaign' / 'results.parquet').num_rows == 12 * SEEDS
    assert report['estimator_rmse_order'] == ['x1_m', 'x2_m', 'x3_m', 'x1_dot_m_per_s', 'x2_dot_m_per_s', 'x3_dot_m_per_s']
    for speed in ('280', '320', '360'):
        assert set(KEYS) <= set(report[speed])
    # 280 km/h, every seed: the recording of the same scenario, read back, gives the experiment's numbers
    base = Scenario(spans=SPANS, speed_kmh=280.0, control=True)
    run_to_mcap(base.replace(control=False), tmp_path / 'p.mcap')
    passive = analyse(Run(tmp_path / 'p.mcap'))
    entries, rmse = [], []
    for seed in range(SEEDS):
        path = tmp_path / f'a{seed}.mcap'
        run_to_mcap(base.replace(seed=seed), path)
        active = analyse(Run(path))['statistics']
        entries.append(compare_runs(passive['statistics'], active))
        rmse.append([active['estimator_rmse'][key] for key in report['estimator_rmse_order']])
    entry = report['280']
    for key in entries[0]:
        values = np.array([e[key] for e in entries])
        assert entry[key] == pytest.approx(values.mean(), rel=1e-9, abs=1e-12), key
        assert entry[key + '_spread'] == pytest.approx(values.std(ddof=1), rel=1e-6, abs=1e-12), key
    np.testing.assert_allclose(entry['estimator_rmse'], np.mean(rmse, axis=0), rtol=1e-9)
    assert 0.0 < entry['control_force_rms_N'] <= report['design']['u_max']
    threshold = report['threshold_280']
    assert threshold['actuator_actions'] >= 1 and 0.0 < threshold['longest_interval_s'] <= 0.5 * SPANS * 48 / (280 / 3.6)
    assert set(report['perturbation_280']) == {'dsa380_case1', 'dsa380_case2'}
    assert [(e['amplitude_m'], e['wavelength_m']) for e in report['unevenness_280']] == [
        (0.002, 10.0), (0.005, 10.0), (0.010, 10.0)]
    # a larger unevenness disturbs the passive pantograph more (Eq. 26: amplitude in m, wavelength in m)
    passive_sigmas = [e['passive_std_N'] for e in report['unevenness_280']]
    assert passive_sigmas == sorted(passive_sigmas)
    assert (tmp_path / 'experiment_paper.md').read_text().startswith('| quantity')
    for figure in report['figures']:
        assert (tmp_path / figure.split('/')[-1]).stat().st_size > 10_000
