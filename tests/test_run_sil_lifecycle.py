"""scripts/run_sil.sh lifecycle with real processes and real DDS: signals, --out/--overwrite, domains.

Kept short (3 spans): each run costs ~10 s on two cores.
"""
import os
import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader

from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_testing import REPO, free_domain

SCRIPT = REPO / 'scripts' / 'run_sil.sh'
SHORT = ['--spans', '3', '--distance', '20']          # 257 steps
WHOLE_LINE = ['--spans', '3']                           # 1234 steps: long enough to be stopped mid-run


def _env():
    env = dict(os.environ)
    env.setdefault('ROS_LOG_DIR', '/tmp/roslog_c')
    return env


def _start(*flags, stderr_path):
    # Own session: the test signals only the script's PID (as a supervisor would), and can list its
    # process group afterwards.
    return subprocess.Popen(['bash', str(SCRIPT), *map(str, flags)], stdout=subprocess.PIPE,
                            stderr=open(stderr_path, 'w'), text=True, env=_env(), cwd=REPO,
                            start_new_session=True)


def _kill_group(process):
    """SIGKILL the script's whole process group: a failed test must not leave nodes running."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _run(*flags, timeout=120):
    process = subprocess.Popen(['bash', str(SCRIPT), *map(str, flags)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env=_env(), cwd=REPO, start_new_session=True)
    try:
        stdout, stderr = process.communicate(timeout=timeout)
    finally:
        _kill_group(process)
    return process.returncode, stdout, stderr


def _wait_for_text(path, text, process, timeout=90):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text():
            return
        assert process.poll() is None, f'run_sil.sh exited {process.returncode}: {path.read_text()[-2000:]}'
        time.sleep(0.1)
    raise AssertionError(f'{text!r} not seen in {timeout} s: {path.read_text()[-2000:]}')


def _group_members(pgid):
    """PIDs of live (non-zombie) processes in process group ``pgid``, from /proc/*/stat."""
    members = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as stream:
                fields = stream.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        state, group = fields[0], int(fields[2])
        if group == pgid and state != 'Z':
            members.append(int(entry))
    return members


def _wait_for_steps(domain, steps, process, timeout=90):
    """Subscribe to plant/pantograph_state on ``domain`` until ``steps`` messages came: the loop is running."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from panto_msgs_py import topics
    spec = topics.TOPICS[topics.PANTOGRAPH_STATE]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    received = []
    try:
        node = rclpy.create_node('lifecycle_watch', context=context)
        node.create_subscription(msg_class(spec), topics.PANTOGRAPH_STATE, received.append, qos_profile(spec))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + timeout
        while len(received) < steps:
            assert time.monotonic() < deadline, f'only {len(received)} states in {timeout} s'
            assert process.poll() is None, f'run_sil.sh exited {process.returncode}'
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return len(received)


@pytest.mark.parametrize('signal_number,status', [(signal.SIGTERM, 143), (signal.SIGINT, 130)], ids=['TERM', 'INT'])
def test_signal_to_the_script_stops_every_node_and_finalises_the_recording(tmp_path, signal_number, status):
    out = tmp_path / 'run.mcap'
    log = tmp_path / 'stderr.txt'
    domain = free_domain()
    process = _start(*WHOLE_LINE, '--out', out, '--domain-id', domain, stderr_path=log)
    try:
        _wait_for_steps(domain, 50, process)      # the loop runs: stopped mid-run, not during start-up
    except BaseException:
        _kill_group(process)
        raise
    children = [pid for pid in _group_members(process.pid) if pid != process.pid]
    assert len(children) >= 5, children          # plant, recorder, sensors, estimator, controller
    process.send_signal(signal_number)
    # The script SIGKILLs whatever is left 2.8 s after the signal (1.5-2.2 s to a clean stop measured on
    # an idle machine); the timeout leaves room for starting `sleep` and `kill` on a loaded one.
    process.wait(timeout=8)
    assert process.returncode == status
    assert _group_members(process.pid) == []     # every node it started is gone, the plant included
    err = log.read_text()
    assert 'Traceback' not in err                # no node was stopped inside a callback
    partial = tmp_path / 'run.partial.mcap'
    assert f'run_sil.sh: the recording of the unfinished run is kept in {partial}' in err
    assert not out.exists()                       # an unfinished run is never presented as the recording
    with open(partial, 'rb') as stream:
        summary = make_reader(stream).get_summary()   # finalised: summary and statistics written on SIGINT
    counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
    assert counts['/plant/pantograph_state'] >= 1
    assert counts['/plant/pantograph_state'] < 1235   # stopped before the end of the line


def test_existing_out_is_refused_untouched_and_overwrite_replaces_it(tmp_path):
    out = tmp_path / 'run.mcap'
    old = bytes(range(256)) * 40
    out.write_bytes(old)
    rc, stdout, err = _run(*SHORT, '--out', out, timeout=30)
    assert (rc, stdout) == (2, '')
    assert err == f"run_sil.sh: error: --out '{out}' already exists; pass --overwrite to replace it\n"
    assert out.read_bytes() == old
    # A run refused by a node (plant: real_time_factor) with --overwrite still leaves the file alone,
    # and prints the plant's one line only.
    rc, stdout, err = _run(*SHORT, '--rtf', '0', '--out', out, '--overwrite', timeout=60)
    assert (rc, stdout) == (2, '')
    assert err == 'plant: error: real_time_factor=0.0 is outside the allowed range [0.001, 100]\n'
    assert out.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run.mcap']
    rc, stdout, err = _run(*SHORT, '--out', out, '--overwrite', '--json')
    assert rc == 0, err[-2000:]
    with open(out, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
    steps = int(20.0 / (280.0 / 3.6 * 1e-3))                 # 20 m at 280 km/h, dt 1 ms: 257 steps
    assert counts['/plant/pantograph_state'] == steps + 1    # steps 0..257
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run.mcap']


@pytest.mark.parametrize('flags,line', [
    (['--distance', '0.0001'], 'plant: error: distance_m=0.0001 m / duration_s=0.0 s is less than one step'),
    (['--distance', '1e9'], 'plant: error: distance_m=1000000000.0 m is outside the allowed range [0, 1e+06] m'),
    (['--line', 'en50318_2002', '--pantograph', 'en50318_2002', '--speed', '450'],
     "plant: error: speed=450 km/h is at or above the contact wire's wave speed 438.2 km/h (sqrt(T/rho)) of line "
     'en50318_2002; pass --allow-supercritical to run it anyway'),
    (['--speed', '1', '--spans', '400', '--distance', '0'], None),      # memory: checked below
])
def test_a_refused_plant_parameter_is_the_only_line(flags, line):
    rc, stdout, err = _run('--spans', '3', *flags, timeout=60)
    if line is None:       # 400 spans at 1 km/h: 1.4e8 steps of histories, more than half the machine's memory
        assert (rc, stdout) == (2, '') and len(err.splitlines()) == 1, err
        assert err.startswith('plant: error: ') and 'speed=1 km/h, spans=400, dt=0.001 s' in err
        return
    assert (rc, stdout, err) == (2, '', line + '\n')


def test_a_second_run_on_a_taken_domain_is_refused_naming_it(tmp_path):
    domain = free_domain()
    log = tmp_path / 'first.txt'
    # paced at 1/20 of real time: the 1.2 s of simulated time keep the first graph up ~25 s
    first = _start(*WHOLE_LINE, '--mode', 'paced', '--rtf', '0.05', '--domain-id', domain, stderr_path=log)
    try:
        _wait_for_steps(domain, 5, first)
        rc, stdout, err = _run(*SHORT, '--domain-id', domain, timeout=60)
        assert (rc, stdout) == (2, '')
        lines = err.splitlines()
        assert len(lines) == 1, err
        # the probe answers at the first taken loop topic it discovers, naming its publisher
        assert lines[0].startswith(f'run_sil.sh: error: ROS domain {domain} is in use by another graph '
                                   '(already published: ')
        assert any(f'{topic} (by /{node})' in lines[0] for topic, node in [
            ('plant/pantograph_state', 'plant'), ('sensors/displacement', 'sensors'),
            ('estimator/state', 'estimator'), ('controller/actuator_force', 'controller')]), lines[0]
        assert lines[0].endswith('; pick another --domain-id or omit it')
    finally:
        first.send_signal(signal.SIGTERM)
        try:
            first.wait(timeout=10)
        finally:
            _kill_group(first)
    assert first.returncode == 143


def test_graph_probe_sees_a_real_publisher_and_names_it():
    import rclpy
    from panto_msgs_py import topics
    domain = free_domain()                      # the probe said 0: nobody publishes there
    spec = topics.TOPICS[topics.ACTUATOR_FORCE]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = rclpy.create_node('someone_else', context=context)
        node.create_publisher(msg_class(spec), topics.ACTUATOR_FORCE, qos_profile(spec))
        probe = subprocess.run([sys.executable, '-m', 'panto_msgs_py.ros_graph_probe', '--topics',
                                'plant/pantograph_state,controller/actuator_force', '--wait', '5.0'],
                               env={**_env(), 'ROS_DOMAIN_ID': str(domain)}, capture_output=True, text=True, timeout=30)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert probe.returncode == 1, probe.stderr
    assert probe.stdout == f'ROS_DOMAIN_ID={domain}: already published: controller/actuator_force (by /someone_else)\n'
