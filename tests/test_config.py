"""Configuration files: every line and pantograph loads; the standard's data copy is unchanged."""
import pathlib

import pytest
import yaml

from panto_testing import REPO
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
