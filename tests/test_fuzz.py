"""Property-based fuzzing of the offline tools (hypothesis): random line and pantograph files, random
``panto simulate`` arguments and random MCAP bytes for ``panto report``.

The property, for every example: the command ends with exit status 0, 1 or 2 (argparse's own exit
included), prints at most three lines on stderr and never a traceback (an exception escaping
``main`` fails the example), and writes nothing outside the example's own folder. Runs are kept
short (3 spans, a few metres) so the examples are seconds, not minutes; ``deadline`` bounds each.
In-process calls of ``panto_sim.workbench.cli.main`` (the console script is that function), so an
example costs the work, not the interpreter start-up.
"""
import contextlib
import hashlib
import io
import os
import pathlib
import random

import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from panto_sim.workbench import Scenario, cli
from panto_sim.workbench.mcap_run import run_to_mcap
from panto_testing import REPO

LINE_TEXT = (REPO / 'config' / 'lines' / 'beijing_tianjin.yaml').read_text()
PANTOGRAPH_TEXT = (REPO / 'config' / 'pantographs' / 'dsa380.yaml').read_text()
SHORT = ['--spans', '3', '--distance', '3', '--no-plot', '--catenary-stiffness', '4000']
TOKENS = ['1e5', '2.7e4', 'true', 'yes', 'abc', '-1', '0', '.nan', '.inf', '1e400', '[1, 2]', '{a: 1}', '~', "''",
          '!!binary aGVsbG8=', '&x 3', '*x', '0x10', '1_000', '"5"', '1e-300', '-0.0']
NUMBERS = ['0', '-1', '3', '1e9', 'nan', 'inf', '-inf', '1e-12', '2.5', 'abc', '', ' ', '1,2', '0x1f', '3.0e2']
FLAGS = {'--speed': NUMBERS + ['280', '499', '500.5'], '--spans': ['3', '4', '2', '-3', '3.5', 'x', '401'],
         '--dt': ['0.001', '1e-5', '0.02', '0', 'nan'], '--element-length': ['0.5', '1', '0.01', '11', 'nan'],
         '--seed': ['0', '7', '-1', '1.5', '99999999999999999999'], '--control': ['on', 'off', 'maybe', ''],
         '--threshold': ['on', 'off', 'x'], '--control-period-steps': ['1', '4', '0', '1001', 'x'],
         '--actuator': ['none', 'delay:2', 'lag:0.01', 'lag:x', 'delay:-1', 'spring', 'lag:0'],
         '--unevenness': ['0.002,10', '10,0.002', '0.01', 'a,b', '-1,5', '0.6,10'],
         '--analysis-spans': ['1', '2', '3', '0', '9'], '--distance': ['1', '3', '0', '-5', '1e7', 'x'],
         '--presag-per-mille': ['0', '0.5', '5', '-1', '30'], '--catenary-stiffness': ['4000', '0', '-5', 'x'],
         '--gain': ['missing.yaml', ''], '--line': ['nope', '../lines/beijing_tianjin', ''],
         '--pantograph': ['dsa380_case1', 'nope', '/dev/null']}
FUZZ_SETTINGS = dict(deadline=60_000, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                             HealthCheck.too_slow], derandomize=True)


def _tree_digest(folder):
    digest = hashlib.sha256()
    for path in sorted(folder.rglob('*')):
        if path.is_file():
            digest.update(str(path).encode() + path.read_bytes())
    return digest.hexdigest()


@pytest.fixture(scope='module')
def untouched():
    """config/ before the module; checked after it (no example may write there)."""
    before = _tree_digest(REPO / 'config')
    yield
    assert _tree_digest(REPO / 'config') == before


def _panto(argv, folder):
    """``panto ARGV`` in-process in ``folder``: (status, stderr lines)."""
    stderr, stdout = io.StringIO(), io.StringIO()
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
            try:
                status = cli.main([str(a) for a in argv])
            except SystemExit as exit_:          # argparse: usage errors (2) and --help (0)
                status = exit_.code
    finally:
        os.chdir(cwd)
    lines = stderr.getvalue().strip().splitlines()
    event(f'exit {status}')
    assert status in (0, 1, 2), (argv, status, lines)
    assert len(lines) <= 3 and 'Traceback' not in stderr.getvalue(), (argv, lines)
    return status, lines


@st.composite
def mutated_yaml(draw, text):
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(['value', 'delete', 'duplicate', 'anchors', 'deep', 'bytes']))
        index = draw(st.integers(0, len(lines) - 1))
        if kind == 'value' and ':' in lines[index]:
            key = lines[index].split(':', 1)[0]
            lines[index] = f'{key}: {draw(st.sampled_from(TOKENS))}'
        elif kind == 'delete':
            del lines[index]
        elif kind == 'duplicate':
            lines.insert(index, lines[index])
        elif kind == 'anchors':   # the nested-alias expansion ("billion laughs")
            lines[:0] = ['a: &a [x, x, x, x, x, x, x, x, x]'] + [
                f'{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]'
                for i in range(6)]
        elif kind == 'deep':
            lines.append('deep: ' + '[' * 2000 + ']' * 2000)
        elif kind == 'bytes':
            return ('\n'.join(lines) + '\n').encode() + draw(st.binary(min_size=1, max_size=64))
        if not lines:
            break
    return ('\n'.join(lines) + '\n').encode()


@settings(max_examples=40, **FUZZ_SETTINGS)
@given(st.lists(st.sampled_from(sorted(FLAGS)), min_size=1, max_size=4, unique=True), st.data())
def test_random_simulate_arguments(untouched, tmp_path_factory, flags, data):
    folder = tmp_path_factory.mktemp('args')
    argv = ['simulate', *SHORT]
    for flag in flags:
        argv += [flag, data.draw(st.sampled_from(FLAGS[flag]), label=flag)]
    _panto(argv, folder)


@settings(max_examples=55, **FUZZ_SETTINGS)
@given(st.sampled_from([('--line', LINE_TEXT), ('--pantograph', PANTOGRAPH_TEXT)]).flatmap(
    lambda pair: st.tuples(st.just(pair[0]), mutated_yaml(pair[1]))))
def test_random_line_and_pantograph_files(untouched, tmp_path_factory, flag_and_content):
    flag, content = flag_and_content
    folder = tmp_path_factory.mktemp('file')
    path = folder / 'fuzzed.yaml'
    path.write_bytes(content)
    _panto(['simulate', *SHORT, flag, path], folder)


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp('recording') / 'run.mcap'
    run_to_mcap(Scenario(spans=3, control=True, distance_m=8.0), path)
    return path


@settings(max_examples=60, **FUZZ_SETTINGS)
@given(st.sampled_from(['truncate', 'flip', 'insert', 'random', 'empty']), st.integers(0, 2 ** 32 - 1))
def test_random_recording_bytes(untouched, recording, tmp_path_factory, kind, seed):
    rng = random.Random(seed)
    data = bytearray(recording.read_bytes())
    if kind == 'truncate':
        data = data[:rng.randrange(len(data))]
    elif kind == 'flip':
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    elif kind == 'insert':
        at = rng.randrange(len(data))
        data[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 32)))
    elif kind == 'random':
        data = bytearray(b'\x89MCAP0\r\n' + bytes(rng.randrange(256) for _ in range(rng.randint(0, 4096))))
    else:
        data = bytearray()
    folder = tmp_path_factory.mktemp('mcap')
    path = folder / 'fuzzed.mcap'
    path.write_bytes(bytes(data))
    status, _ = _panto(['report', path, '--no-figures', '--json', '--out-dir', folder], folder)
    assert status in (0, 2)
