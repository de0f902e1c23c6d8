"""Configuration files: every line and pantograph loads; the standard's data copy is unchanged."""
import pathlib

import pytest
import yaml

from panto_testing import REPO
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.pantograph import load_pantograph
from panto_sim.params import load_line

SHARED = REPO.parent / 'shared' / 'data' / 'en50318_2002_reference.yaml'


@pytest.mark.parametrize('path', sorted((REPO / 'config' / 'lines').glob('*.yaml')), ids=lambda p: p.stem)
def test_line_files_load(path):
    line = load_line(path.stem)
    assert line.name == path.stem


@pytest.mark.parametrize('path', sorted((REPO / 'config' / 'pantographs').glob('*.yaml')), ids=lambda p: p.stem)
def test_pantograph_files_load(path):
    assert load_pantograph(path.stem).name == path.stem


def test_table1_parameters_are_the_papers():
    nominal = load_pantograph('dsa380')
    assert nominal.masses_kg == (7.12, 6.0, 5.8)
    assert nominal.stiffnesses_N_per_m == (9430.0, 14100.0, 0.1)
    assert nominal.dampings_Ns_per_m == (0.0, 0.0, 70.0)
    assert load_pantograph('dsa380_case2').masses_kg == (8.544, 4.8, 6.96)


@pytest.mark.skipif(not SHARED.exists(), reason='shared/ is not beside the checkout')
def test_acceptance_ranges_copy_equals_shared_data():
    copy = yaml.safe_load((REPO / 'config' / 'en50318_2002_acceptance.yaml').read_text())
    assert copy == yaml.safe_load(SHARED.read_text())


def _edited_line(tmp_path, old, new):
    text = (REPO / 'config' / 'lines' / 'beijing_tianjin.yaml').read_text()
    assert old in text
    path = tmp_path / 'edited.yaml'
    path.write_text(text.replace(old, new))
    return path


def test_yaml_1_2_exponent_numbers_are_read_as_numbers(tmp_path):
    line = load_line(_edited_line(tmp_path, 'tension_N: 27000.0 ', 'tension_N: 2.7e4 '))
    assert line.contact_wire.tension_N == 27000.0
    assert line == load_line('beijing_tianjin')


def test_a_boolean_where_a_number_goes_is_refused(tmp_path):
    path = _edited_line(tmp_path, 'tension_N: 27000.0 ', 'tension_N: true ')
    with pytest.raises(PantoInputError) as caught:
        load_line(path)
    assert str(caught.value) == 'line beijing_tianjin: contact_wire.tension_N=true is a boolean; a number is expected'


def test_a_line_name_that_is_a_path_is_refused(tmp_path):
    path = _edited_line(tmp_path, 'name: beijing_tianjin', 'name: ../lines/beijing_tianjin')
    with pytest.raises(PantoInputError) as caught:
        load_line(path)
    assert str(caught.value) == (f"{path}: name '../lines/beijing_tianjin' contains a path separator ('/' or '\\'); "
                                 'it must be a plain file name (letters, digits, _ - .)')


def test_an_anchor_in_a_line_file_is_refused(tmp_path):
    path = _edited_line(tmp_path, 'positions_m: [', 'positions_m: &p [')
    with pytest.raises(PantoInputError) as caught:
        load_line(path)
    assert str(caught.value).startswith(f'{path}: aliases are not allowed (anchor &p) at line ')
