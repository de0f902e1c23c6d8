"""Hostile input to the offline tools (issue 10): each case one line and the documented exit status,
no traceback, and no existing file touched by a refused or failed run."""
import json

import pytest

from panto_testing import REPO

WEAK_LINE = (REPO / 'config' / 'lines' / 'beijing_tianjin.yaml').read_text().replace(
    'tension_N: 27000.0', 'tension_N: 1.0', 1)      # a contact wire with (almost) no tension: the run diverges


def _one_line(completed, code):
    lines = completed.stderr.strip().splitlines()
    assert completed.returncode == code, completed.stderr[-2000:]
    assert 'Traceback' not in completed.stderr
    return lines


def test_an_existing_output_is_refused_unless_overwrite(tool, tmp_path):
    out = tmp_path / 'run.mcap'
    out.write_bytes(b'an earlier recording')
    args = ('panto', 'simulate', '--spans', '3')
    refused = tool(*args, '--out', out, '--no-plot', '--json')
    assert _one_line(refused, 2) == [f'panto simulate: error: --out {out} already exists; pass --overwrite to replace it']
    assert out.read_bytes() == b'an earlier recording'
    replaced = tool(*args, '--out', out, '--no-plot', '--json', '--overwrite')
    assert replaced.returncode == 0, replaced.stderr
    assert out.read_bytes()[:8] == b'\x89MCAP0\r\n' and not (tmp_path / 'run.partial.mcap').exists()
    wrong = tool(*args, '--out', tmp_path / 'x.txt', '--no-plot')
    assert _one_line(wrong, 2) == [f'panto simulate: error: --out {tmp_path / "x.txt"}: the run is written as '
                                   'NAME.mcap (recording) or NAME.npz (arrays)']
    assert not (tmp_path / 'x.txt').exists() and not list(tmp_path.glob('x.txt*'))


def test_a_diverging_run_is_one_line_exit_1_and_keeps_the_old_file(tool, tmp_path):
    line = tmp_path / 'weak.yaml'
    line.write_text(WEAK_LINE)
    out = tmp_path / 'run.mcap'
    out.write_bytes(b'an earlier recording')
    # 280 km/h is far above this wire's wave speed (3.5 km/h): the research override runs it anyway
    completed = tool('panto', 'simulate', '--line', line, '--spans', '3', '--catenary-stiffness', '4000',
                     '--allow-supercritical', '--out', out, '--overwrite', '--no-plot', '--json')
    warning, kept, error = _one_line(completed, 1)
    assert warning.startswith("panto simulate: warning: speed=280 km/h is 8094 % of the contact wire's wave speed")
    assert kept == f'panto simulate: the recording of the unfinished run is kept in {tmp_path / "run.partial.mcap"}'
    assert error.startswith('panto simulate: error: the plant diverged at step ')
    assert out.read_bytes() == b'an earlier recording'            # a failed run never replaces a recording
    partial = tmp_path / 'run.partial.mcap'
    report = tool('panto', 'report', partial, '--json', '--no-figures', '--out-dir', tmp_path)
    assert report.returncode == 0, report.stderr
    entry = json.loads(report.stdout)['runs'][0]
    assert entry['status'].startswith('diverged: the plant diverged at step ') and entry['statistics'] is None


def test_speed_at_the_wave_speed_is_refused_and_above_70_percent_warned(tool):
    # EN 50318 line: sqrt(T/rho) = sqrt(20000 / 1.35) m/s = 438.2 km/h; 70 % = 306.7 km/h
    refused = tool('panto', 'simulate', '--line', 'en50318_2002', '--pantograph', 'en50318_2002', '--spans', '3',
                   '--speed', '450', '--no-plot')
    [line] = _one_line(refused, 2)
    assert line.startswith("panto simulate: error: speed=450 km/h is at or above the contact wire's wave speed 438.")
    assert '--allow-supercritical' in line
    warned = tool('panto', 'simulate', '--line', 'en50318_2002', '--pantograph', 'en50318_2002', '--spans', '3',
                  '--speed', '320', '--no-plot', '--json', '--catenary-stiffness', '3000')
    assert warned.returncode == 0, warned.stderr
    assert [line for line in warned.stderr.splitlines() if 'warning' in line] == [
        "panto simulate: warning: speed=320 km/h is 73 % of the contact wire's wave speed 438.2 km/h (sqrt(T/rho)) "
        'of line en50318_2002; EN 50119 asks for at most 70 % (306.7 km/h)']


def test_a_run_too_large_for_the_machine_is_refused_before_allocating(tool):
    [line] = _one_line(tool('panto', 'simulate', '--speed', '1', '--spans', '400', '--dt', '1e-5', '--no-plot'), 2)
    assert line.startswith('panto simulate: error: ') and 'speed=1 km/h, spans=400, dt=1e-05 s' in line


def test_report_compares_only_active_runs_against_the_passive_one(offline_runs, tool, tmp_path):
    passive_other = tmp_path / 'other_line.mcap'
    line = tmp_path / 'stiff.yaml'
    line.write_text((REPO / 'config' / 'lines' / 'beijing_tianjin.yaml').read_text().replace(
        'name: beijing_tianjin', 'name: stiff'))
    made = tool('panto', 'simulate', '--line', line, '--spans', '4', '--out', passive_other, '--no-plot', '--json',
                '--catenary-stiffness', '4274.0')
    assert made.returncode == 0, made.stderr
    two_passive = tool('panto', 'report', offline_runs.passive_path, passive_other, '--json', '--no-figures',
                       '--out-dir', tmp_path)
    data = json.loads(two_passive.stdout)
    assert [run['role'] for run in data['runs']] == ['passive', 'passive'] and data['comparisons'] == []
    three = tool('panto', 'report', passive_other, offline_runs.active_path, '--json', '--no-figures',
                 '--out-dir', tmp_path, '--name', 'three')
    comparison = json.loads(three.stdout)['comparisons'][0]
    assert comparison['passive'] == 'other_line' and comparison['note'].startswith('different scenarios: line (stiff')


def test_report_names_foreign_channels_and_skipped_chunks(offline_runs, tool, tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import Writer
    source = offline_runs.active_path
    with open(source, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        chunk = sorted(summary.chunk_indexes, key=lambda index: index.chunk_start_offset)[1]
        # another tool's JSON channel in the same file: a valid recording, read without it
        foreign = tmp_path / 'foreign.mcap'
        with open(foreign, 'wb') as out:
            writer = Writer(out)
            writer.start(profile='ros2', library='test')
            schemas = {s.id: writer.register_schema(s.name, s.encoding, s.data) for s in summary.schemas.values()}
            channels = {c.id: writer.register_channel(c.topic, c.message_encoding, schemas[c.schema_id], c.metadata)
                        for c in summary.channels.values()}
            pose = writer.register_channel('/robot/pose', 'json', writer.register_schema('pose', 'jsonschema', b'{}'))
            writer.add_message(pose, 0, b'{"x": 1}', 0)
            for _, channel, message in reader.iter_messages():
                writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
            for record in reader.iter_metadata():
                writer.add_metadata(record.name, record.metadata)
            writer.finish()
    completed = tool('panto', 'report', foreign, '--json', '--no-figures', '--out-dir', tmp_path)
    assert completed.returncode == 0, completed.stderr
    data = json.loads(completed.stdout)
    assert data['runs'][0]['ignored_channels'] == ['/robot/pose (json)']
    assert data['runs'][0]['statistics']['std_N'] == offline_runs.active.statistics()['std_N']
    # one flipped bit inside the second chunk's compressed data: the rest is read, the chunk named
    damaged = tmp_path / 'damaged.mcap'
    data_bytes = bytearray(source.read_bytes())
    data_bytes[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0x04
    damaged.write_bytes(bytes(data_bytes))
    completed = tool('panto', 'report', damaged, '--json', '--no-figures', '--out-dir', tmp_path, '--name', 'damaged')
    assert completed.returncode == 0, completed.stderr
    entry = json.loads(completed.stdout)['runs'][0]
    [skipped] = entry['skipped_chunks']
    assert skipped.startswith(f'{damaged}: skipped {chunk.chunk_length} bytes at byte offset {chunk.chunk_start_offset}')
    assert 0 < entry['steps'] < offline_runs.active.steps
