"""scripts/run_sil.sh end to end: separate processes over DDS, two concurrent graphs on their own domains."""
import json
import os
import subprocess

import numpy as np
import pytest

from panto_sim.workbench import Scenario, run
from panto_testing import REPO, free_domain, run_tool

SCRIPT = REPO / 'scripts' / 'run_sil.sh'
FLAGS = ['--speed', '300', '--spans', '4', '--distance', '100', '--seed', '3']


def _start(*flags):
    env = dict(os.environ)
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    return subprocess.Popen(['bash', str(SCRIPT), *flags], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=REPO)


def _finish(process, timeout=120):
    out, err = process.communicate(timeout=timeout)
    return process.returncode, out, err


def test_two_concurrent_graphs_on_different_domains_are_isolated_and_correct():
    one = free_domain()
    first = _start(*FLAGS, '--domain-id', str(one), '--json')
    second = _start(*FLAGS, '--domain-id', str(free_domain(exclude=(one,))), '--json')
    results = [_finish(first), _finish(second)]
    summaries = []
    for rc, out, err in results:
        assert rc == 0, err[-2000:]
        summary = json.loads(out.strip().splitlines()[-1])
        assert summary['steps'] == summary['requested_steps'] == 1200
        assert all(value == 0 for value in summary['diagnostics'].values()), summary['diagnostics']
        summaries.append(summary)
    # same scenario and seed: the same trace, and the offline run of that scenario (k_bar is an input now,
    # the same float everywhere, so the synthesis gives the same gain in every process: bit for bit)
    offline = run(Scenario(speed_kmh=300.0, spans=4, distance_m=100.0, seed=3, control=True)).statistics
    for key, value in summaries[0]['statistics'].items():
        assert summaries[1]['statistics'][key] == value, key
        assert offline[key] == value, key


def test_table_output_and_passive_run():
    rc, out, err = _finish(_start(*FLAGS, '--control', 'off'))     # a free domain picked by the script
    assert rc == 0, err[-2000:]
    assert out.splitlines()[0].split() [0] == 'mean_force_N'
    assert any(line.split()[:2] == ['control', 'False'] for line in out.splitlines())


@pytest.mark.parametrize('flags,line', [
    (['--bogus'], "run_sil.sh: error: unknown flag '--bogus' (see --help)"),
    (['--control', 'maybe'], "run_sil.sh: error: --control 'maybe' must be on or off"),
    (['--speed', 'fast'], "run_sil.sh: error: --speed 'fast' is not a number (km/h)"),
    (['--domain-id', '150'], "run_sil.sh: error: --domain-id '150' must be a whole number in [0, 101]"),
    (['--kernel', 'fast'], "run_sil.sh: error: --kernel 'fast' must be blas or numba"),
])
def test_bad_flag_is_one_line_and_exit_2(flags, line):
    rc, out, err = _finish(_start(*flags), timeout=30)
    assert rc == 2 and err.strip() == line and out == ''


def test_refused_node_parameter_stops_the_run_with_status_2():
    rc, out, err = _finish(_start('--speed', '900', '--spans', '4'), timeout=60)
    assert (rc, out) == (2, '')
    # the plant refuses it before any other node starts: its line is all that is printed
    assert err == 'plant: error: speed=900.0 km/h is outside the allowed range [1, 500] km/h\n'


def test_recording_holds_every_step_and_the_report_equals_the_plant(tmp_path):
    """--out: the plant waits for the recorder, the recorder drains after the plant: steps 0..N everywhere."""
    from panto_msgs_py.recording import read_run
    from ros_helpers import DT_NS, LOOP_TOPICS
    out = tmp_path / 'sil.mcap'
    domain = os.environ.get('ROS_DOMAIN_ID', '44')
    rc, stdout, err = _finish(_start('--speed', '300', '--spans', '4', '--distance', '50', '--seed', '5',
                                     '--domain-id', domain, '--out', str(out), '--json'))
    assert rc == 0, err[-2000:]
    assert 'warning' not in err                     # the recorder stopped by itself (idle), not on a signal
    summary = json.loads(stdout.strip().splitlines()[-1])
    steps = summary['steps']
    assert steps == summary['requested_steps'] == 600
    run = read_run(out)
    assert run.complete
    for topic in LOOP_TOPICS:
        entry = run[topic]
        assert entry['count'] == steps + 1, (topic, entry['count'])
        np.testing.assert_array_equal(entry['log_time_ns'], np.arange(steps + 1) * DT_NS)
    report = run_tool('panto', 'report', str(out), '--json', '--no-figures', '--out-dir', str(tmp_path))
    assert report.returncode == 0, report.stderr
    recorded = json.loads(report.stdout)['runs'][0]
    assert recorded['steps'] == steps
    for key in ('std_N', 'mean_force_N', 'stat_max_N', 'actual_min_N'):
        assert recorded['statistics'][key] == pytest.approx(summary['statistics'][key], rel=0, abs=1e-9), key


PLUGIN = '''
class Damper:
    def __init__(self, context):
        self.c = 150.0
        self.u_max = context.settings.u_max
    def reset(self):
        pass
    def command(self, observation):
        u = -self.c * observation.state[1] - 0.1 * (observation.contact_force_N - 150.0)
        return max(-self.u_max, min(self.u_max, u))
'''


def test_controller_plugin_from_a_file_runs_in_the_graph_as_offline(tmp_path):
    """--controller FILE.py:Class: the controller node hosts the plug-in; the plant's statistics equal
    the offline run of the same scenario (k_bar may differ in the last ulp between processes)."""
    from panto_sim.workbench import Scenario, run
    path = tmp_path / 'damper.py'
    path.write_text(PLUGIN)
    rc, out, err = _finish(_start(*FLAGS, '--controller', f'{path}:Damper', '--json'))
    assert rc == 0, err[-2000:]
    summary = json.loads(out.strip().splitlines()[-1])
    offline = run(Scenario(speed_kmh=300.0, spans=4, distance_m=100.0, seed=3, control=True,
                           controller=f'{path}:Damper')).statistics
    for key in ('std_N', 'mean_force_N', 'actual_max_N', 'actual_min_N', 'stat_max_N'):
        assert summary['statistics'][key] == pytest.approx(offline[key], rel=1e-9, abs=1e-9), key
    rc, out, err = _finish(_start(*FLAGS, '--controller', 'nope'), timeout=60)
    assert (rc, out) == (2, '') and "controller: error: controller='nope': unknown" in err
