import pytest

from panto_runs import make_offline_runs
from panto_testing import run_tool


@pytest.fixture
def tool():
    return run_tool


@pytest.fixture(scope='session')
def offline_runs(tmp_path_factory):
    """A passive and a controlled 4-span run written to MCAP by the offline writer (tests/panto_runs.py)."""
    return make_offline_runs(tmp_path_factory.mktemp('offline_runs'))
