"""``panto report``: numbers equal the runner's, comparisons, figures, JSON, one-line errors."""
import json
import subprocess
import sys

import numpy as np
import pytest

from panto_runs import offline_runs  # noqa: F401  (session fixture)
from panto_sim import report


def _main(capsys, *argv):
    code = report.main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_statistics_equal_the_offline_run(offline_runs, tmp_path, capsys):
    code, out, err = _main(capsys, offline_runs.passive_path, offline_runs.active_path, '--out-dir', tmp_path, '--json')
    assert code == 0, err
    data = json.loads(out)
    passive, active = data['runs']
    assert (passive['role'], active['role']) == ('passive', 'active')
    for entry, result in ((passive, offline_runs.passive), (active, offline_runs.active)):
        expected = result.statistics()
        assert set(entry['statistics']) == set(expected)
        for key, value in expected.items():
            assert entry['statistics'][key] == pytest.approx(value, rel=1e-9, abs=1e-9), key
        assert entry['steps'] == result.steps
        assert entry['analysis_section_m'] == list(result.section_m)
    # Reduction, control force, actions, estimator RMSE against the runner's arrays.
    comparison = data['comparisons'][0]
    p_std, a_std = offline_runs.passive.statistics()['std_N'], offline_runs.active.statistics()['std_N']
    assert comparison['contact_force_std_reduction_percent'] == pytest.approx(100 * (p_std - a_std) / p_std, rel=1e-9)
    assert comparison['contact_force_std_reduction_percent'] > 10.0
    assert comparison['collector_acceleration_std_reduction_percent'] is not None
    command = offline_runs.active.commanded_force_N
    assert active['control_force']['rms_N'] == pytest.approx(np.sqrt(np.mean(command ** 2)), rel=1e-12)
    assert 0.1 < active['control_force']['dominant_frequency_Hz'] < 30.0
    assert passive['control_force']['rms_N'] == 0.0 and passive['control_force']['dominant_frequency_Hz'] is None
    assert passive['actuator_actions'] == {'switches': 0, 'longest_interval_s': pytest.approx(1.852)}
    truth = offline_runs.active.pantograph_displacement_m[:, 0]
    estimate = offline_runs.active.estimated_state[:, 0]
    assert active['estimator_rmse']['collector.position_m'] == pytest.approx(np.sqrt(np.mean((estimate - truth) ** 2)),
                                                                             rel=1e-12)
    assert len(active['estimator_rmse']) == 6 and passive['estimator_rmse'] is None
    # Files.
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
    from panto_msgs_py.mcap_writer import RunRecorder
    from panto_msgs_py.recording import read_run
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
    run = report.Run(bare)
    assert run.is_passive and run.section_m == tuple(offline_runs.passive.section_m)
    expected = offline_runs.passive.statistics()
    for key, value in run.statistics().items():
        assert value == pytest.approx(expected[key], rel=1e-9, abs=1e-9), key


def test_bad_input_is_one_line_and_exit_2(offline_runs, tmp_path, capsys):
    from panto_msgs_py.mcap_writer import RunRecorder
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


def test_module_entry_point_as_a_user_runs_it(offline_runs, tmp_path):
    completed = subprocess.run([sys.executable, '-m', 'panto_sim.report', str(tmp_path / 'nothing.mcap')],
                               capture_output=True, text=True, timeout=60)
    assert completed.returncode == 2
    assert completed.stderr.strip() == f'panto report: error: {tmp_path / "nothing.mcap"}: no such file'


def test_panto_report_console_script_when_wired(offline_runs, tmp_path, tool):
    from panto_sim import cli
    if 'report' not in cli.make_parser().format_help():
        pytest.skip('panto report is not wired into panto_sim.cli yet')
    completed = tool('panto', 'report', offline_runs.passive_path, '--out-dir', tmp_path, '--json', '--no-figures')
    assert completed.returncode == 0, completed.stderr
    entry = json.loads(completed.stdout)['runs'][0]
    assert entry['statistics']['std_N'] == pytest.approx(offline_runs.passive.statistics()['std_N'], rel=1e-9)
    completed = tool('panto', 'report', tmp_path / 'missing.mcap')
    assert completed.returncode == 2 and len(completed.stderr.strip().splitlines()) == 1
