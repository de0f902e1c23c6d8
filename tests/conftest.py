import pytest

from panto_testing import run_tool


@pytest.fixture
def tool():
    return run_tool
