"""``panto report``: the same numbers as ``panto simulate`` (one metrics module), comparisons, files, errors."""
import json

import numpy as np
import pytest

from panto_msgs_py.mcap_writer import RunRecorder
from panto_msgs_py.recording import read_run
from panto_sim.metrics import compare_runs
from panto_sim.workbench import cli
from panto_sim.workbench.report import Run, analyse, json_clean


def _main(capsys, *argv):
    code = cli.main(['report', *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _assert_same_figures(reported, printed, where):
    """Every quantity both print is equal to 1e-9 (relative), None where the other is None (NaN in JSON)."""
    shared = set(reported) & set(printed)
    assert {'std_N', 'std_N_window_range', 'control_force_rms_N', 'control_force_dominant_frequency_Hz',
            'collector_acceleration_std_m_per_s2', 'estimator_rmse', 'actuator_switches'} <= shared, where
    for key in shared:
        a, b = reported[key], printed[key]
        if isinstance(b, dict):
            assert set(a) == set(b), (where, key)
            for sub in b:
                assert a[sub] == pytest.approx(b[sub], rel=1e-9, abs=1e-12), (where, key, sub)
        elif b is None or a is None:
            assert a is None and b is None, (where, key, a, b)
        else:
            assert a == pytest.approx(b, rel=1e-9, abs=1e-12), (where, key, a, b)


def test_report_of_a_recording_equals_what_simulate_printed(tmp_path, tool):
    """A controlled run with ``panto simulate --out x.mcap --json``, then ``panto report x.mcap --json``."""
    out = tmp_path / 'x.mcap'
    simulated = tool('panto', 'simulate', '--spans', '4', '--speed', '300', '--control', 'on', '--seed', '3',
                     '--out', out, '--json', '--no-plot')
    assert simulated.returncode == 0, simulated.stderr
    printed = json.loads(simulated.stdout)
    reported = tool('panto', 'report', out, '--json', '--no-figures', '--out-dir', tmp_path)
    assert reported.returncode == 0, reported.stderr
    entry = json.loads(reported.stdout)['runs'][0]
    assert entry['role'] == 'active' and entry['analysis_section_m'] == printed['analysis_section_m']
    _assert_same_figures(entry['statistics'], printed, 'simulate vs report')


def test_comparison_equals_the_offline_runs(offline_runs, tmp_path, capsys):
    code, out, err = _main(capsys, offline_runs.passive_path, offline_runs.active_path, '--out-dir', tmp_path, '--json')
    assert code == 0, err
    data = json.loads(out)
    passive, active = data['runs']
    assert (passive['role'], active['role']) == ('passive', 'active')
    for entry, printed in ((passive, offline_runs.passive_statistics), (active, offline_runs.active_statistics)):
        _assert_same_figures(entry['statistics'], json_clean(printed), entry['name'])
    comparison = data['comparisons'][0]
    expected = compare_runs(offline_runs.passive_statistics, offline_runs.active_statistics)
    for key, value in expected.items():
        assert comparison[key] == pytest.approx(value, rel=1e-9), key
    # independent of the metrics module: sigma reduction from the two sigmas, against the PASSIVE one
    p_std, a_std = offline_runs.passive.statistics()['std_N'], offline_runs.active.statistics()['std_N']
    assert comparison['contact_force_std_reduction_percent'] == pytest.approx(100 * (p_std - a_std) / p_std, rel=1e-9)
    assert comparison['contact_force_std_reduction_percent'] > 10.0
    # the control force RMS over the section, from the runner's arrays
    series = offline_runs.active
    inside = (series.position_m >= series.section_m[0]) & (series.position_m <= series.section_m[1])
    assert active['statistics']['control_force_rms_N'] == pytest.approx(
        np.sqrt(np.mean(series.commanded_force_N[inside] ** 2)), rel=1e-12)
    assert passive['statistics']['control_force_rms_N'] == 0.0
    assert passive['statistics']['control_force_dominant_frequency_Hz'] is None
    assert passive['statistics']['actuator_switches'] == 0
    # files
    assert [p.rsplit('_', 1)[-1] for p in data['figures']] == ['force.png', 'spectra.png', 'estimates.png']
    assert all((tmp_path / p.split('/')[-1]).stat().st_size > 10_000 for p in data['figures'])
    summary = (tmp_path / 'report_passive_vs_active.md').read_text()
    assert '## EN 50318 statistics' in summary and 'active against passive' in summary


def test_text_output_and_single_run(offline_runs, tmp_path, capsys):
    code, out, err = _main(capsys, offline_runs.active_path, '--out-dir', tmp_path, '--no-figures', '--name', 'one')
    assert code == 0, err
    assert '| std_N ' in out and 'estimator RMSE' in out and 'against' not in out
    assert (tmp_path / 'one.md').exists() and not list(tmp_path.glob('*.png'))


def test_role_from_command_rms_without_metadata(offline_runs, tmp_path):
    source = read_run(offline_runs.passive_path)
    bare = tmp_path / 'bare.mcap'
    with RunRecorder(bare) as recorder:          # the same messages, no panto_run metadata
        for k, t in enumerate(source['plant/contact_force']['t_ns']):
            t = int(t)
            recorder.write_wrench_z('plant/contact_force', t, source['plant/contact_force']['z'][k])
            recorder.write_point('plant/contact_point', t, source['plant/contact_point']['x'][k])
            recorder.write_joint_state('plant/support_uplift', t, source['plant/support_uplift']['names'],
                                       source['plant/support_uplift']['position'][k])
            recorder.write_wrench_z('controller/actuator_force', t, 0.0)
    run = Run(bare)
    assert run.is_passive and run.section_m == tuple(offline_runs.passive.section_m)
    reported = analyse(run)['statistics']
    expected = offline_runs.passive.statistics()
    for key, value in expected.items():
        assert reported[key] == pytest.approx(value, rel=1e-9, abs=1e-9), key


def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    text = tmp_path / 'notes.mcap'
    text.write_text('not a recording\n')
    clock_only = tmp_path / 'clock_only.mcap'
    with RunRecorder(clock_only) as recorder:
        recorder.write_clock(0)
    cases = [(tmp_path / 'missing.mcap', 'no such file'), (text, 'not an MCAP file'),
             (clock_only, 'no plant/contact_force messages')]
    for path, reason in cases:
        code, out, err = _main(capsys, path, '--out-dir', tmp_path)
        assert code == 2
        assert err.strip() == f'panto report: error: {path}: {reason}' + (
            ', so no panto run to report on' if 'contact_force' in reason else '')
        assert len(err.strip().splitlines()) == 1 and out == ''


def test_panto_report_console_script(offline_runs, tmp_path, tool):
    completed = tool('panto', 'report', offline_runs.passive_path, '--out-dir', tmp_path, '--json', '--no-figures')
    assert completed.returncode == 0, completed.stderr
    entry = json.loads(completed.stdout)['runs'][0]
    assert entry['statistics']['std_N'] == pytest.approx(offline_runs.passive.statistics()['std_N'], rel=1e-9)
    completed = tool('panto', 'report', tmp_path / 'missing.mcap')
    assert completed.returncode == 2 and len(completed.stderr.strip().splitlines()) == 1
