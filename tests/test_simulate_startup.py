"""``panto simulate`` pays only for what it uses (issue 11, item 6), checked by what runs and what is
imported, never by timing (bench/startup.py measures the time)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim.metrics import STATISTIC_KEYS
from panto_sim.workbench import Scenario, run
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.loop import ESTIMATOR_COUNT_KEYS

SHORT = Scenario(speed_kmh=320.0, spans=4, seed=4)


@pytest.fixture(scope='module')
def passive_runs():
    plant = build_plant(SHORT)
    return run(SHORT, plant=plant), run(SHORT, plant=plant, estimator=True)


def test_a_passive_run_skips_the_estimator_and_keeps_the_contact_force_bit_for_bit(passive_runs):
    skipped, asked = passive_runs
    for name in ('contact_force_N', 'pantograph_displacement_m', 'applied_force_N', 'support_uplift_max_m'):
        np.testing.assert_array_equal(getattr(skipped.series, name), getattr(asked.series, name), err_msg=name)
    for key in STATISTIC_KEYS + ('std_N_window_range', 'collector_acceleration_std_m_per_s2'):
        assert skipped.statistics[key] == asked.statistics[key], key
    # what did not run says so: no estimate, no measurement, and None (not 0) for its counts
    assert skipped.series.estimated_state is None and skipped.series.measured_displacement_m is None
    assert skipped.statistics['estimator'] is False and skipped.statistics['estimator_rmse'] is None
    assert all(skipped.statistics[key] is None for key in ESTIMATOR_COUNT_KEYS)
    # asked: the filter ran at every step (control period 1), its counts are counts
    assert asked.statistics['estimator'] is True
    assert np.isfinite(asked.series.estimated_state).all()
    assert asked.statistics['estimator_rmse']['x1_m'] > 0.0
    assert all(asked.statistics[key] == 0 for key in ESTIMATOR_COUNT_KEYS)


def test_the_controller_and_a_recording_need_the_estimator(tmp_path):
    with pytest.raises(PantoInputError, match='estimator=off: control=on'):
        run(SHORT.replace(control=True), estimator=False)
    active = run(SHORT.replace(control=True, distance_m=5.0, catenary_stiffness_N_per_m=4000.0))
    assert active.statistics['estimator'] is True and active.series.estimated_state is not None


@pytest.mark.parametrize('flags, message', [
    (['--control', 'on', '--estimator', 'off'],
     'panto simulate: error: estimator=off: control=on feeds the controller the estimate (use estimator=on)'),
    (['--estimator', 'off', '--out', 'x.mcap'],
     "panto simulate: error: estimator=off: a recording holds the graph's topics, the estimate among them "
     '(use estimator=on)'),
    (['--estimator', 'maybe'], "panto simulate: error: argument --estimator: 'maybe' must be on or off"),
])
def test_estimator_off_where_it_is_needed_is_one_line(tool, tmp_path, flags, message):
    completed = tool('panto', 'simulate', '--spans', '3', '--json', *flags, cwd=tmp_path)
    assert completed.returncode == 2 and completed.stderr.strip() == message
    assert not (tmp_path / 'x.mcap').exists()


QUICK = ['--spans', '4', '--speed', '320', '--distance', '60']


def test_json_writes_no_plot_unless_asked(tool, tmp_path):
    completed = tool('panto', 'simulate', *QUICK, '--json', cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert 'plot' not in json.loads(completed.stdout) and not (tmp_path / 'runs').exists()
    asked = tool('panto', 'simulate', *QUICK, '--json', '--plot', tmp_path / 'f.png', cwd=tmp_path)
    assert asked.returncode == 0, asked.stderr
    assert json.loads(asked.stdout)['plot'] == str(tmp_path / 'f.png') and (tmp_path / 'f.png').stat().st_size > 10_000


def test_the_table_comes_first_and_the_plot_at_the_end(tool, tmp_path):
    completed = tool('panto', 'simulate', *QUICK, cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    lines = completed.stdout.strip().splitlines()
    assert lines[0].startswith('| quantity') and lines[-1] == 'plot: runs/simulate_beijing_tianjin_320kmh.png'
    assert (tmp_path / 'runs' / 'simulate_beijing_tianjin_320kmh.png').stat().st_size > 10_000
    skipped = tool('panto', 'simulate', *QUICK, '--no-plot', cwd=tmp_path / 'runs')
    assert skipped.returncode == 0 and 'plot' not in skipped.stdout and not (tmp_path / 'runs' / 'runs').exists()


# every module a passive run must not load: the H-infinity synthesis (cvxpy), the figures
# (matplotlib), the stiffness fit (scipy.optimize: the stored fit is read) and scipy.signal (the
# 0-20 Hz band is panto_sim.butterworth; scipy.signal would load scipy.optimize and scipy.stats too)
# and numba (the compiled plant kernel, --kernel numba only)
HEAVY = ('cvxpy', 'matplotlib', 'scipy.optimize', 'scipy.signal', 'scipy.stats', 'numba')
PROBE = """
import contextlib, io, json, sys
import panto_sim.workbench.design as design
from panto_sim.workbench.cli import main
fits = []
original_fit = design.fit_catenary_stiffness
design.fit_catenary_stiffness = lambda *args, **kwargs: fits.append(args) or original_fit(*args, **kwargs)
with contextlib.redirect_stdout(io.StringIO()) as out:
    code = main(sys.argv[1:])
print(json.dumps({'code': code, 'loaded': [m for m in %r if m in sys.modules], 'fits': len(fits),
                  'statistics': json.loads(out.getvalue())}))
""" % (HEAVY,)


def _probe(*flags, cwd):
    completed = subprocess.run([sys.executable, '-c', PROBE, 'simulate', *flags], capture_output=True, text=True,
                               timeout=300, cwd=cwd)
    assert completed.returncode == 0, completed.stderr
    return json.loads(completed.stdout)


def test_a_passive_simulate_loads_no_synthesis_no_figures_no_fit(tmp_path):
    probe = _probe('--speed', '320', '--spans', '4', '--json', cwd=tmp_path)
    assert probe['code'] == 0 and probe['loaded'] == [] and probe['fits'] == 0
    assert probe['statistics']['estimator'] is False and probe['statistics']['std_N'] > 0.0
    # the stored Eq. (9) fit of the line (config/stiffness/, its digest matches): its k_bar, not a new fit
    assert probe['statistics']['catenary_stiffness_N_per_m'] == pytest.approx(4274.01, abs=0.01)


def test_kernel_numba_loads_numba_and_gives_the_blas_statistics_to_round_off(tmp_path):
    blas = _probe('--speed', '320', '--spans', '4', '--json', cwd=tmp_path)
    compiled = _probe('--speed', '320', '--spans', '4', '--json', '--kernel', 'numba', cwd=tmp_path)
    assert compiled['code'] == 0 and compiled['loaded'] == ['numba']
    # round-off of the compiled loops (test_compiled_kernel: 1e-13 of the peak force over a run)
    for key in ('mean_force_N', 'std_N', 'actual_max_N', 'actual_min_N', 'max_uplift_at_support_mm'):
        assert compiled['statistics'][key] == pytest.approx(blas['statistics'][key], rel=1e-9, abs=1e-9), key
