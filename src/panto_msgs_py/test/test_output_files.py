"""Outputs are never lost: existing targets refused, temporaries beside the target, names from files checked."""
import os
import signal
import subprocess
import sys

import pytest

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.output_files import atomic_output, partial_path, prepare_output, safe_file_stem


def _one_line(call, *args, **kwargs):
    with pytest.raises(PantoInputError) as caught:
        call(*args, **kwargs)
    assert '\n' not in str(caught.value)
    return str(caught.value)


def test_prepare_output_refuses_an_existing_file_unless_overwrite(tmp_path):
    target = tmp_path / 'run.mcap'
    target.write_bytes(b'old')
    assert _one_line(prepare_output, target, overwrite=False, what='recording') == \
        f'recording {target} already exists; pass --overwrite to replace it'
    assert prepare_output(target, overwrite=True) == target
    assert target.read_bytes() == b'old'          # checking never touches the file


def test_prepare_output_refuses_a_directory_and_an_uncreatable_folder(tmp_path):
    assert _one_line(prepare_output, tmp_path, overwrite=True, what='out') == f'out {tmp_path} is a directory; give a file name'
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    target = blocker / 'sub' / 'run.mcap'
    assert _one_line(prepare_output, target, overwrite=False, what='out') == \
        f'out {target}: cannot create the folder {target.parent} (Not a directory)'


def test_prepare_output_creates_a_missing_folder(tmp_path):
    target = tmp_path / 'a' / 'b' / 'run.npz'
    assert prepare_output(target, overwrite=False) == target
    assert target.parent.is_dir() and not target.exists()


def test_partial_name_keeps_the_suffix():
    assert str(partial_path('runs/a.mcap')) == 'runs/a.partial.mcap'
    assert str(partial_path('gains/k.yaml')) == 'gains/k.partial.yaml'
    assert str(partial_path('out')) == 'out.partial'


def test_atomic_output_writes_beside_and_renames_on_success(tmp_path):
    target = tmp_path / 'runs' / 'a.mcap'
    with atomic_output(target) as temporary:
        assert temporary == tmp_path / 'runs' / 'a.partial.mcap'
        temporary.write_bytes(b'new data')
        assert not target.exists()                # nothing at the target until the write is complete
    assert target.read_bytes() == b'new data'
    assert sorted(p.name for p in target.parent.iterdir()) == ['a.mcap']


def test_atomic_output_on_an_exception_removes_the_temporary_and_keeps_the_old_file(tmp_path):
    target = tmp_path / 'a.mcap'
    target.write_bytes(b'precious')
    with pytest.raises(RuntimeError, match='diverged'):
        with atomic_output(target, overwrite=True) as temporary:
            temporary.write_bytes(b'half')
            raise RuntimeError('diverged')
    assert target.read_bytes() == b'precious'
    assert sorted(p.name for p in tmp_path.iterdir()) == ['a.mcap']


def test_atomic_output_refuses_an_existing_target_before_yielding(tmp_path):
    target = tmp_path / 'a.mcap'
    target.write_bytes(b'precious')
    entered = []
    with pytest.raises(PantoInputError, match='already exists; pass --overwrite'):
        with atomic_output(target):
            entered.append(True)
    assert not entered and target.read_bytes() == b'precious'
    with atomic_output(target, overwrite=True) as temporary:
        temporary.write_bytes(b'replaced')
    assert target.read_bytes() == b'replaced'


def test_a_target_that_appears_while_writing_is_not_replaced(tmp_path):
    target = tmp_path / 'a.yaml'
    with pytest.raises(PantoInputError) as caught:
        with atomic_output(target) as temporary:
            temporary.write_text('mine')
            target.write_text('theirs')
    assert str(caught.value) == f'output {target} appeared while writing; the new data is kept in {temporary}'
    assert target.read_text() == 'theirs' and temporary.read_text() == 'mine'


def test_sigkill_leaves_a_partial_file_named_so(tmp_path):
    """A writer killed with SIGKILL cannot clean up: what it wrote stays, under the .partial name."""
    target = tmp_path / 'rec.mcap'
    code = ('import sys, time\n'
            'from panto_msgs_py.output_files import atomic_output\n'
            'with atomic_output(sys.argv[1]) as t:\n'
            '    f = open(t, "wb"); f.write(b"x" * 1000); f.flush()\n'
            '    print("written", flush=True); time.sleep(60)\n')
    child = subprocess.Popen([sys.executable, '-c', code, str(target)], stdout=subprocess.PIPE, text=True,
                             env=dict(os.environ))
    assert child.stdout.readline().strip() == 'written'
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=10)
    assert not target.exists()
    assert (tmp_path / 'rec.partial.mcap').read_bytes() == b'x' * 1000


@pytest.mark.parametrize('name', ['beijing_tianjin', 'en50318_2002', 'line-2.v3', 'a' * 100])
def test_plain_stems_are_accepted(name):
    assert safe_file_stem(name, 'line name') == name


@pytest.mark.parametrize('name,problem', [
    ('../lines/beijing_tianjin', "contains a path separator ('/' or '\\')"),
    ('../../..', "contains a path separator ('/' or '\\')"),
    ('a\\b', "contains a path separator ('/' or '\\')"),
    ('..', "contains '..'"),
    ('a..b', "contains '..'"),
    ('.hidden', "starts with '.'"),
    ('a\x00b', 'contains a control character'),
    ('a\nb', 'contains a control character'),
    ('', 'is empty'),
    ('a' * 101, 'is longer than 100 characters'),
    (' a', 'starts or ends with white space'),
])
def test_unsafe_names_are_refused_in_one_line(name, problem):
    message = _one_line(safe_file_stem, name, 'line name')
    assert message.startswith('line name ') and problem in message, message
