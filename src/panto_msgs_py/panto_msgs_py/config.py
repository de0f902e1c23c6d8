"""Where panto's configuration lives, and strict YAML loading.

``config/`` is found, in order, from ``$PANTO_CONFIG_DIR``, the source checkout (``<repo>/config``)
and the installed share directory of this package (``share/panto_msgs_py/config`` after colcon).
A YAML key that the schema does not know is an error, never silently ignored.
"""
import os
import pathlib

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.strict_yaml import load_strict_yaml


def config_dir():
    """Return the directory that holds ``lines/``, ``pantographs/`` and the node parameter files."""
    explicit = os.environ.get('PANTO_CONFIG_DIR')
    if explicit:
        return pathlib.Path(explicit)
    here = pathlib.Path(__file__).resolve()
    # Source checkout or editable install: <repo>/src/panto_msgs_py/panto_msgs_py/config.py
    checkout = here.parents[3] / 'config'
    if (checkout / 'lines').is_dir():
        return checkout
    # colcon install: <prefix>/lib/python3.X/site-packages/panto_msgs_py/config.py
    installed = here.parents[4] / 'share' / 'panto_msgs_py' / 'config'
    if installed.is_dir():
        return installed
    raise PantoInputError('cannot find panto config/: set PANTO_CONFIG_DIR to the folder holding lines/ and pantographs/')


def resolve_named_file(kind, name_or_path):
    """Resolve ``NAME`` (a file in ``config/<kind>/NAME.yaml``) or a path to a YAML file."""
    candidate = pathlib.Path(str(name_or_path))
    if candidate.suffix in ('.yaml', '.yml') or os.sep in str(name_or_path):
        if not candidate.is_file():
            raise PantoInputError(f'{kind[:-1]} file {str(name_or_path)!r} does not exist')
        return candidate
    folder = config_dir() / kind
    path = folder / f'{name_or_path}.yaml'
    if not path.is_file():
        known = sorted(p.stem for p in folder.glob('*.yaml'))
        raise PantoInputError(f'unknown {kind[:-1]} {str(name_or_path)!r}: choose one of {", ".join(known)} or give a path to a YAML file')
    return path


def load_yaml_mapping(path):
    """Load a YAML file whose top level is a mapping (strict YAML 1.2, :mod:`panto_msgs_py.strict_yaml`)."""
    data = load_strict_yaml(path)
    if not isinstance(data, dict):
        raise PantoInputError(f'{path}: expected a mapping of keys to values at the top level')
    return data


def reject_unknown_keys(where, data, allowed):
    """Raise naming the first key of ``data`` that is not in ``allowed``."""
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise PantoInputError(f'{where}: unknown key {unknown[0]!r}; allowed keys are {", ".join(sorted(allowed))}')
