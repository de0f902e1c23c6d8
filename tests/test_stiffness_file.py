"""config/stiffness/*.yaml is what `panto design stiffness` computes for the line it names (design data, k_bar)."""
import pytest

from panto_controller.stiffness_fit import load_stiffness_yaml
from panto_msgs_py.config import config_dir
from panto_sim.params import load_line
from panto_sim.workbench import Scenario
from panto_sim.workbench.design import (STIFFNESS_FIT_SPANS, catenary_stiffness, fit_catenary_stiffness,
                                        line_digest, stiffness_fit_plant, stored_stiffness)


@pytest.mark.parametrize('path', sorted((config_dir() / 'stiffness').glob('*.yaml')), ids=lambda p: p.stem)
def test_committed_fit_equals_the_computed_one(path):
    stored = load_stiffness_yaml(path)
    line = load_line(stored.line_name)
    assert stored.meta['line_digest'] == line_digest(line) and stored.meta['spans'] == STIFFNESS_FIT_SPANS
    computed = fit_catenary_stiffness(stiffness_fit_plant(line))
    # Levenberg-Marquardt ends within its tolerance, not on the same last bit from one process to
    # the next (the fit's mean moved by 3e-12 relative between runs): 1e-9 relative is far below that.
    assert computed.mean_stiffness == pytest.approx(stored.fit.mean_stiffness, rel=1e-9)
    assert catenary_stiffness(Scenario(line=stored.line_name)) == stored.fit.mean_stiffness   # what the runs use


def test_a_changed_line_does_not_use_the_stored_fit(tmp_path):
    line = load_line('beijing_tianjin')
    edited = line.replace(dropper_stiffness_N_per_m=line.dropper_stiffness_N_per_m * 0.5)
    assert line_digest(edited) != line_digest(line)
    assert stored_stiffness(line) is not None and stored_stiffness(edited) is None
