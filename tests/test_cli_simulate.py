"""``panto simulate`` as a user runs it."""
import json
import subprocess
import sys

import numpy as np
import pytest

from panto_sim.workbench import Scenario, run
from panto_sim.workbench.report import json_clean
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
    # the same numbers as the Python API of the same scenario (one run(), one metrics module)
    expected = json_clean(run(Scenario(line='beijing_tianjin', speed_kmh=280.0, spans=4)).statistics)
    for key in set(expected) - {'wall_s', 'real_time_factor'}:
        assert summary[key] == expected[key], key
    # 4 spans: the central 2 spans are the only 2-span window of the long window
    assert summary['std_N_window_range'] == [summary['std_N'], summary['std_N']]


def test_python_api_prints_the_same_sigma_as_simulate(tool):
    """The issue's one-liner and `panto simulate --json` of the same scenario print the same sigma."""
    one_liner = ('from panto_sim.workbench import Scenario, run; '
                 "print(repr(run(Scenario(speed_kmh=320.0, spans=12)).statistics['std_N']))")
    api = subprocess.run([sys.executable, '-c', one_liner], capture_output=True, text=True, timeout=300)
    assert api.returncode == 0, api.stderr
    completed = tool('panto', 'simulate', '--speed', '320', '--spans', '12', '--json', '--no-plot')
    assert completed.returncode == 0, completed.stderr
    assert float(api.stdout) == json.loads(completed.stdout)['std_N']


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
    (['--kernel', 'fast'], "panto simulate: error: kernel='fast' must be one of blas, numba"),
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
