"""The strict YAML loader: YAML 1.2 numbers and booleans, no aliases, bounded size and depth, one line."""
import math
import pathlib
import time

import pytest
import yaml

from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_msgs_py.strict_yaml import MAX_DEPTH, load_strict_yaml, parse_strict_yaml, refuse_bool

REPO = pathlib.Path(__file__).resolve().parents[3]
CONFIG = REPO / 'config'


def _one_line_error(call, *args):
    with pytest.raises(PantoInputError) as caught:
        call(*args)
    message = str(caught.value)
    assert '\n' not in message and len(message) < 300, message
    return message


def test_yaml_1_2_numbers_are_floats_and_ints():
    data = parse_strict_yaml('a: 1e5\nb: 2.7e4\nc: 1.0e10\nd: .5\ne: -1E-3\nf: 010\ng: 0x1F\nh: 0o17\ni: 7\nj: 3.\n')
    assert data == {'a': 100000.0, 'b': 27000.0, 'c': 1e10, 'd': 0.5, 'e': -0.001, 'f': 10, 'g': 31, 'h': 15,
                    'i': 7, 'j': 3.0}
    assert all(type(data[key]) is float for key in 'abcdej')
    assert all(type(data[key]) is int for key in 'fghi')
    assert yaml.safe_load('a: 1e5')['a'] == '1e5'       # what PyYAML's YAML 1.1 resolver does instead


def test_special_floats_null_and_booleans():
    data = parse_strict_yaml('a: .inf\nb: -.inf\nc: .nan\nd: ~\ne:\nf: true\ng: False\nh: yes\ni: on\nj: off\nk: no\n')
    assert data['a'] == math.inf and data['b'] == -math.inf and math.isnan(data['c'])
    assert data['d'] is None and data['e'] is None
    assert data['f'] is True and data['g'] is False
    assert [data[key] for key in 'hijk'] == ['yes', 'on', 'off', 'no']    # YAML 1.1 booleans stay strings


def test_dates_stay_strings():
    assert parse_strict_yaml('written: 2026-12-13\n') == {'written': '2026-12-13'}


def test_true_for_a_number_is_refused_naming_the_key(tmp_path):
    assert refuse_bool('x', 1.5) == 1.5 and refuse_bool('x', 0) == 0
    assert _one_line_error(refuse_bool, 'masses_kg[0]', True) == 'masses_kg[0]=true is a boolean; a number is expected'
    text = (CONFIG / 'pantographs' / 'dsa380.yaml').read_text()
    assert 'masses_kg: [7.12,' in text
    bad = tmp_path / 'p.yaml'
    bad.write_text(text.replace('masses_kg: [7.12,', 'masses_kg: [true,'))
    assert _one_line_error(load_pantograph, bad) == 'pantograph dsa380: masses_kg[0]=true is a boolean; a number is expected'


def test_alias_is_refused_in_one_line(tmp_path):
    path = tmp_path / 'my.yaml'
    path.write_text('a: 1\nb: &shared [1, 2]\nc: *shared\n')
    assert _one_line_error(load_strict_yaml, path) == f'{path}: aliases are not allowed (anchor &shared) at line 2'
    assert _one_line_error(parse_strict_yaml, 'a: 1\nb: 2\nc: *x\n', 'my.yaml').startswith('my.yaml: ')


def test_billion_laughs_is_refused_fast(tmp_path):
    rows = ['l0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]']
    rows += [f'l{i}: &l{i} [' + ', '.join([f'*l{i - 1}'] * 9) + ']' for i in range(1, 10)]
    path = tmp_path / 'laughs.yaml'
    path.write_text('\n'.join(rows) + '\n')
    assert path.stat().st_size < 4000            # 9^10 = 3.5e9 strings once expanded
    started = time.process_time()
    message = _one_line_error(load_strict_yaml, path)
    assert message == f'{path}: aliases are not allowed (anchor &l0) at line 1'
    assert time.process_time() - started < 1.0      # refused at the first anchor, long before any expansion


def test_depth_5000_is_refused_in_one_line(tmp_path):
    path = tmp_path / 'deep.yaml'
    path.write_text('a: ' + '[' * 5000 + ']' * 5000 + '\n')
    assert _one_line_error(load_strict_yaml, path) == f'{path}: nesting deeper than {MAX_DEPTH} levels at line 1'
    assert parse_strict_yaml('a: ' + '[' * (MAX_DEPTH - 1) + ']' * (MAX_DEPTH - 1))['a'] is not None


def test_binary_and_nul_files_are_refused(tmp_path):
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(bytes(range(256)) * 4)
    assert _one_line_error(load_strict_yaml, binary) == f'{binary}: is not UTF-8 text (undecodable byte at offset 128)'
    nul = tmp_path / 'nul.yaml'
    nul.write_bytes(b'a: 1\nb: \x00\n')
    assert _one_line_error(load_strict_yaml, nul) == f'{nul}: is not a text file (NUL byte at offset 8)'
    latin = tmp_path / 'latin.yaml'
    latin.write_bytes('name: caf\u00e9\n'.encode('latin-1'))
    assert 'is not UTF-8 text' in _one_line_error(load_strict_yaml, latin)


def test_a_file_above_the_size_limit_is_refused_before_parsing(tmp_path):
    path = tmp_path / 'big.yaml'
    path.write_text('a: [1, 2]\n# ' + 'x' * 1_100_000 + '\n')   # a comment: cheap to parse once allowed
    size = path.stat().st_size
    started = time.process_time()
    assert _one_line_error(load_strict_yaml, path) == \
        f'{path}: {size} bytes is larger than the 1048576 bytes allowed for a YAML file'
    assert time.process_time() - started < 0.5
    assert load_strict_yaml(path, max_bytes=2 * size) == {'a': [1, 2]}


def test_duplicate_keys_malformed_and_missing_files(tmp_path):
    assert _one_line_error(parse_strict_yaml, 'a: 1\nb: 2\na: 3\n', 'f.yaml') == "f.yaml: duplicate key 'a' at line 3"
    assert _one_line_error(parse_strict_yaml, 'span_m: [1, 2\n', 'f.yaml') == 'f.yaml: malformed YAML at line 2'
    missing = tmp_path / 'none.yaml'
    assert _one_line_error(load_strict_yaml, missing) == f'{missing}: cannot read (No such file or directory)'


def _all_config_yaml():
    return sorted(CONFIG.rglob('*.yaml'))


@pytest.mark.parametrize('path', _all_config_yaml(), ids=lambda p: str(p.relative_to(CONFIG)))
def test_every_shipped_config_file_loads_to_the_same_values(path):
    """The shipped files use no YAML 1.1-only forms, so both loaders must agree on every value."""
    strict = load_strict_yaml(path)
    assert strict == yaml.safe_load(path.read_text())
    assert strict        # not empty


def test_shipped_config_files_exist():
    names = {str(p.relative_to(CONFIG)) for p in _all_config_yaml()}
    assert {'lines/beijing_tianjin.yaml', 'pantographs/dsa380.yaml', 'gains/beijing_tianjin_dsa380.yaml',
            'stiffness/beijing_tianjin.yaml', 'sil.yaml'} <= names
