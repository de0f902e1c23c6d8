"""``scripts/run_sil.sh --deploy composed``: the four loop nodes in one process (panto-graph), recorded
from outside by the recorder's own process.

* The golden property in the composed deployment: the recording of the lock-step run equals
  :func:`panto_sim.workbench.run` of the same parameters bit for bit (contact force, pantograph
  state, measurements, estimates, commands, applied force), by step counts, not wall time.
* The composed process refuses a bad or unknown parameter of any one node's block exactly as that
  node refuses it alone: one line, exit status 2, nothing recorded.
"""
import json
import os
import subprocess

import numpy as np
import pytest
import yaml

from graph_testing import SCENARIO
from panto_msgs_py import topics
from panto_msgs_py.recording import read_run
from panto_sim.loop_latency import BATCH_INSTANTS
from panto_sim.workbench import Scenario, run
from panto_msgs_py.scheduling import apply_scheduling
from panto_testing import REPO

SCRIPT = REPO / 'scripts' / 'run_sil.sh'
DISTANCE_M = 40.0


def _run_sil(*flags, timeout=240):
    env = dict(os.environ)
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_composed')
    process = subprocess.run(['bash', str(SCRIPT), *flags], capture_output=True, text=True, env=env, cwd=REPO,
                             timeout=timeout)
    return process.returncode, process.stdout, process.stderr


def _scenario_flags():
    return ['--line', SCENARIO['line'], '--speed', repr(SCENARIO['speed']), '--spans', str(SCENARIO['spans']),
            '--seed', str(SCENARIO['seed']), '--catenary-stiffness', repr(SCENARIO['catenary_stiffness']),
            '--distance', repr(DISTANCE_M)]


def _offline():
    """The offline loop of what run_sil.sh gives the nodes: config/sil.yaml's blocks, then its flags."""
    config = yaml.safe_load((REPO / 'config' / 'sil.yaml').read_text())
    merged = {}
    for block in config.values():
        merged.update(block['ros__parameters'])
    merged.update(SCENARIO, distance_m=DISTANCE_M)
    return run(Scenario.from_node_parameters(merged))


def _by_stamp(entry, dt_ns):
    steps = entry['t_ns'] // dt_ns
    assert np.all(entry['t_ns'] == steps * dt_ns) and len(np.unique(steps)) == len(steps)
    return steps


def test_composed_lockstep_recording_equals_offline_loop(tmp_path):
    out = tmp_path / 'composed.mcap'
    rc, stdout, stderr = _run_sil('--deploy', 'composed', *_scenario_flags(), '--out', str(out), '--json')
    assert rc == 0, stderr[-3000:]
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary['steps'] == summary['requested_steps']
    assert all(value == 0 for value in summary['diagnostics'].values()), summary['diagnostics']
    offline = _offline().series
    n = summary['steps'] + 1
    assert len(offline.contact_force_N) == n
    recorded = read_run(out)
    assert recorded.complete
    dt_ns = int(round(summary['dt_s'] * 1e9))
    force = recorded[topics.CONTACT_FORCE]
    assert list(_by_stamp(force, dt_ns)) == list(range(n))       # every step 0..N, once
    np.testing.assert_array_equal(force['z'], offline.contact_force_N)
    state = recorded[topics.PANTOGRAPH_STATE]
    np.testing.assert_array_equal(state['position'], offline.pantograph_displacement_m)
    np.testing.assert_array_equal(state['velocity'], offline.pantograph_velocity_m_per_s)
    np.testing.assert_array_equal(recorded[topics.APPLIED_FORCE]['z'], offline.applied_force_N)
    control_steps = np.arange(n)                                   # control_period_steps 1
    measured = recorded[topics.DISPLACEMENT]
    assert list(_by_stamp(measured, dt_ns)) == list(control_steps)
    np.testing.assert_array_equal(measured['position'], offline.measured_displacement_m[control_steps])
    estimate = recorded[topics.ESTIMATOR_STATE]
    np.testing.assert_array_equal(estimate['position'], offline.estimated_state[control_steps][:, 0::2])
    np.testing.assert_array_equal(estimate['velocity'], offline.estimated_state[control_steps][:, 1::2])
    command = recorded[topics.ACTUATOR_FORCE]
    assert list(_by_stamp(command, dt_ns)) == list(control_steps)
    np.testing.assert_array_equal(command['z'], offline.commanded_force_N[control_steps])
    assert np.any(command['z'] != 0.0)
    # the loop latency: recorded for every control instant, the same samples as the plant's summary
    latency = recorded[topics.LOOP_LATENCY]
    batches = -(-n // BATCH_INSTANTS)
    assert list(latency['t_ns']) == [min((b + 1) * BATCH_INSTANTS, n) * dt_ns - dt_ns for b in range(batches)]
    assert latency['names'] == [f'k_{k}' for k in range(BATCH_INSTANTS)]          # the first batch's
    values = latency['position'].reshape(-1)[:n]           # batch rows in order; the last one NaN-padded
    assert np.all(np.isfinite(values)) and np.all(values > 0.0) and np.isnan(latency['position']).sum() == \
        batches * BATCH_INSTANTS - n
    assert summary['loop_latency']['samples'] == n == sum(summary['loop_latency']['histogram']['counts'])
    assert summary['loop_latency']['max_ms'] == values.max() * 1e3
    # panto report: the latency table and figure of a SIL recording
    report = subprocess.run([str(REPO / '.venv' / 'bin' / 'panto'), 'report', str(out), '--out-dir', str(tmp_path)],
                            capture_output=True, text=True, timeout=240)
    assert report.returncode == 0, report.stderr[-2000:]
    assert '## loop latency' in report.stdout
    assert (tmp_path / 'report_composed_loop_latency.png').stat().st_size > 0


@pytest.mark.parametrize('override,line', [
    ('controller:\n  ros__parameters:\n    stale_after_periods: 1\n', 'stale_after_periods'),
    ('estimator:\n  ros__parameters:\n    filter_alfa: 1.01\n', 'filter_alfa'),
    ('sensors:\n  ros__parameters:\n    sensor_noise_std: -1.0\n', 'sensor_noise_std'),
], ids=['controller_range', 'estimator_unknown', 'sensors_range'])
def test_composed_refuses_a_bad_node_parameter_like_the_node_alone(override, line, tmp_path):
    """The same params file given to panto-graph and to the node alone: the same one line, status 2."""
    params = tmp_path / 'bad.yaml'
    params.write_text(override)
    node = {'controller': 'panto_controller.controller_node', 'estimator': 'panto_estimator.estimator_node',
            'sensors': 'panto_sim.sensor_node'}[override.split(':')[0]]
    base = ['--ros-args', '--params-file', str(REPO / 'config' / 'sil.yaml'), '--params-file', str(params)]
    env = dict(os.environ, ROS_LOG_DIR='/tmp/roslog_composed')
    python = str(REPO / '.venv' / 'bin' / 'python')
    composed = subprocess.run([python, '-m', 'panto_sim.workbench.composed_node', *base], capture_output=True,
                              text=True, env=env, timeout=240)
    alone = subprocess.run([python, '-m', node, *base], capture_output=True, text=True, env=env, timeout=240)
    assert composed.returncode == alone.returncode == 2, (composed.stderr[-2000:], alone.stderr[-2000:])
    composed_error = [row for row in composed.stderr.splitlines() if ': error: ' in row]
    alone_error = [row for row in alone.stderr.splitlines() if ': error: ' in row]
    assert len(composed_error) == len(alone_error) == 1 and line in composed_error[0]
    assert composed_error[0].split(': error: ', 1)[1] == alone_error[0].split(': error: ', 1)[1]
    assert composed_error[0].startswith('panto-graph: error: ') and composed.stdout == ''


def test_scheduling_hints_are_applied_where_the_os_allows_and_never_required():
    """PANTO_CPU pins (os.sched_setaffinity), PANTO_NICE renices; a bad value is one warning, no failure."""
    before = os.sched_getaffinity(0)
    warnings = []
    try:
        cpu = min(before)
        assert apply_scheduling({'PANTO_CPU': str(cpu)}, warnings.append) == {'cpus': [cpu]}
        assert os.sched_getaffinity(0) == {cpu} and warnings == []
        assert apply_scheduling({'PANTO_CPU': 'first', 'PANTO_NICE': 'high'}, warnings.append) == {}
        assert len(warnings) == 2 and "PANTO_CPU='first' not applied" in warnings[0]
        assert "PANTO_NICE='high' not applied" in warnings[1]
        assert apply_scheduling({}, warnings.append) == {} and len(warnings) == 2
        assert apply_scheduling({'PANTO_RT_PRIORITY': '0'}, warnings.append) == {}
        assert "PANTO_RT_PRIORITY='0' not applied (allowed range is 1..99)" in warnings[2]
    finally:
        os.sched_setaffinity(0, before)
