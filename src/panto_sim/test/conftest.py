import pytest

from panto_msgs_py.pantograph import load_pantograph
from panto_sim.params import load_line


@pytest.fixture(scope='session')
def beijing_tianjin():
    return load_line('beijing_tianjin')


@pytest.fixture(scope='session')
def dsa380():
    return load_pantograph('dsa380')

