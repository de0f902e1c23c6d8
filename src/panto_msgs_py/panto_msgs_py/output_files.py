"""Outputs are never lost: refuse an existing target, write beside it, rename on success.

Every writer (recorder, ``simulate --out``, report outputs, design files) goes through
:func:`atomic_output`: the data goes to ``NAME.partial.SUFFIX`` in the target's folder (same file
system, so the final ``os.replace`` is atomic, POSIX rename(2)); the target appears only complete,
a failed run removes its temporary and never touches an existing file, and a run killed with
SIGKILL leaves a readable partial file that says what it is. An existing target is refused unless
``overwrite`` (as ``ros2 bag record`` refuses an existing output folder).

:func:`safe_file_stem` checks a name read from a file (a line's ``name``) before it becomes part
of a path, so ``name: ../lines/beijing_tianjin`` cannot write over a shipped file.
"""
import contextlib
import os
import pathlib

from panto_msgs_py.errors import PantoInputError

#: Longest name accepted as a file-name stem.
MAX_STEM_LENGTH = 100


def prepare_output(path, *, overwrite, what='output'):
    """Check that ``path`` may be written and create its folder; returns it as a :class:`pathlib.Path`.

    Refused, in one line: an existing file unless ``overwrite``, a directory, a folder that cannot
    be created.
    """
    path = pathlib.Path(path)
    if path.is_dir():
        raise PantoInputError(f'{what} {path} is a directory; give a file name')
    if path.exists() and not overwrite:
        raise PantoInputError(f'{what} {path} already exists; pass --overwrite to replace it')
    parent = path.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PantoInputError(f'{what} {path}: cannot create the folder {parent} ({error.strerror})') from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PantoInputError(f'{what} {path}: the folder {parent} is not writable')
    return path


def partial_path(path):
    """The temporary beside ``path``: ``runs/a.mcap`` -> ``runs/a.partial.mcap`` (``a`` -> ``a.partial``)."""
    path = pathlib.Path(path)
    return path.with_name(f'{path.stem}.partial{path.suffix}')


@contextlib.contextmanager
def atomic_output(path, overwrite=False, *, what='output', keep_partial=False):
    """Yield the temporary path to write; on success move it onto ``path``, on an exception remove it
    (or, with ``keep_partial``, leave it: the recording of a run that diverged or was interrupted).

    A stale ``NAME.partial.SUFFIX`` left by a killed run is replaced. Without ``overwrite`` a
    target that appeared while writing is not replaced: the error names the kept temporary.
    """
    target = prepare_output(path, overwrite=overwrite, what=what)
    temporary = partial_path(target)
    temporary.unlink(missing_ok=True)
    try:
        yield temporary
        if not temporary.exists():
            raise PantoInputError(f'{what} {target}: nothing was written')
        _fsync(temporary)
        if overwrite:
            os.replace(temporary, target)
        else:
            try:
                os.link(temporary, target)      # fails if the target exists: never replaces one
            except FileExistsError:
                raise PantoInputError(
                    f'{what} {target} appeared while writing; the new data is kept in {temporary}') from None
            temporary.unlink()
    except BaseException as error:
        appeared = isinstance(error, PantoInputError) and 'appeared while writing' in str(error)
        if not (appeared or (keep_partial and temporary.exists())):
            temporary.unlink(missing_ok=True)
        raise
    _fsync_folder(target.parent)


def _fsync(path):
    # The data reaches the disk before the rename makes it the target (ext4 data=ordered is not enough
    # on every file system).
    with open(path, 'rb') as stream:
        os.fsync(stream.fileno())


def _fsync_folder(folder):
    try:
        descriptor = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(descriptor)
    except OSError:
        pass
    finally:
        os.close(descriptor)


def safe_file_stem(name, what='name'):
    """Return ``name`` if it is a plain file-name stem, else raise one line naming ``what``.

    Refused: empty, longer than :data:`MAX_STEM_LENGTH`, a '/', '\\\\' or '..', a NUL or other
    control character, a leading '.' (hidden file, '.' and '..').
    """
    text = str(name)
    problem = None
    if not text:
        problem = 'is empty'
    elif len(text) > MAX_STEM_LENGTH:
        problem = f'is longer than {MAX_STEM_LENGTH} characters'
    elif '/' in text or '\\' in text:
        problem = "contains a path separator ('/' or '\\')"
    elif '..' in text:
        problem = "contains '..'"
    elif any(ord(ch) < 32 or ord(ch) == 127 for ch in text):
        problem = 'contains a control character'
    elif text.startswith('.'):
        problem = "starts with '.'"
    elif text != text.strip():
        problem = 'starts or ends with white space'
    if problem:
        shown = text if len(text) <= 40 else text[:40] + '...'
        raise PantoInputError(f'{what} {shown!r} {problem}; it must be a plain file name (letters, digits, _ - .)')
    return text
