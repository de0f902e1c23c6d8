"""``panto simulate`` as a user runs it."""
import json

import numpy as np
import pytest

from panto_testing import REPO

REQUIRED = ('mean_force_N', 'std_N', 'stat_max_N', 'stat_min_N', 'actual_max_N', 'actual_min_N',
            'max_uplift_at_support_mm', 'loss_of_contact_percent', 'uplift_force_N', 'steps', 'dofs', 'wall_s',
            'real_time_factor')


def test_simulate_json_has_the_documented_keys_and_consistent_numbers(tool, tmp_path):
    out = tmp_path / 'run.npz'
    completed = tool('panto', 'simulate', '--line', 'beijing_tianjin', '--speed', '280', '--spans', '4', '--json',
                     '--out', out, '--plot', tmp_path / 'force.png')
    assert completed.returncode == 0, completed.stderr
    summary = json.loads(completed.stdout)
    assert set(REQUIRED) <= set(summary)
    assert summary['stat_max_N'] == pytest.approx(summary['mean_force_N'] + 3 * summary['std_N'])
    assert summary['uplift_force_N'] == pytest.approx(90.0 + 0.00047 * 280 ** 2)
    saved = np.load(out)
    assert len(saved['contact_force_N']) == summary['steps'] + 1
    assert (tmp_path / 'force.png').stat().st_size > 10_000
    assert summary['real_time_factor'] == pytest.approx(saved['time_s'][-1] / summary['wall_s'], rel=1e-9)


@pytest.mark.parametrize('args, message', [
    (['--speed', '900'], 'panto simulate: error: speed=900 km/h is outside the allowed range [1, 500] km/h'),
    (['--speed', 'fast'], "panto simulate: error: argument --speed: 'fast' is not a number"),
    (['--line', 'nowhere'], "panto simulate: error: unknown line 'nowhere': choose one of beijing_tianjin, en50318_2002 "
                            'or give a path to a YAML file'),
    (['--spans', '2'], 'panto simulate: error: spans=2 is outside the allowed range [3, 400]'),
    (['--element-length', '100'], 'panto simulate: error: element_length=100 m is outside the allowed range [0.05, 10] m'),
    (['--unevenness', '0.01'], "panto simulate: error: argument --unevenness: '0.01' must be AMPLITUDE_M,WAVELENGTH_M, "
                               'e.g. 0.01,24'),
    (['--pantograph', 'missing.yaml'], "panto simulate: error: pantograph file 'missing.yaml' does not exist"),
])
def test_bad_input_is_one_line_and_exit_2(tool, args, message):
    completed = tool('panto', 'simulate', '--spans', '3', '--no-plot', *args)
    assert completed.returncode == 2
    assert completed.stderr.strip() == message
    assert 'Traceback' not in completed.stderr


def test_malformed_line_file_is_one_line(tool, tmp_path):
    bad = tmp_path / 'bad.yaml'
    text = (REPO / 'config' / 'lines' / 'beijing_tianjin.yaml').read_text().replace('span_m: 48.0', 'span_lenght_m: 48.0')
    bad.write_text(text)
    completed = tool('panto', 'simulate', '--line', bad, '--no-plot')
    assert completed.returncode == 2
    assert completed.stderr.strip().startswith(f"panto simulate: error: {bad}: unknown key 'span_lenght_m'")
    bad.write_text('span_m: [1, 2\n')
    completed = tool('panto', 'simulate', '--line', bad, '--no-plot')
    assert completed.returncode == 2
    assert completed.stderr.strip() == f'panto simulate: error: {bad}: malformed YAML at line 2'
