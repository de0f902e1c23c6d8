"""Every ``panto`` subcommand answers bad input with one line and exit status 2 (issue: faults)."""
import pytest

CASES = [
    (['validate', 'en5'], "panto validate: error: argument standard: invalid choice: 'en5' (choose from 'en50318')"),
    (['design', 'stiffness', '--line', 'nope'],
     "panto design: error: unknown line 'nope': choose one of beijing_tianjin, en50318_2002 or give a path to a YAML file"),
    (['design', 'controller', '--spans', '3', '--rho', '1e6'], None),   # infeasible LMI: checked below
    (['design', 'controller', '--spans', '3', '--u-max', '-5'],
     'panto design: error: u_max=-5.0 N is outside the allowed range (0, 100000] N'),
    (['experiment', 'paper', '--seeds', '0'], 'panto experiment: error: argument --seeds: 0 is outside the allowed range [1, 50]'),
    (['simulate', '--speed', 'nan', '--no-plot'], 'panto simulate: error: speed=nan must be a finite number'),
    (['simulate', '--threshold', 'on', '--spans', '3', '--no-plot'],
     'panto simulate: error: threshold=on needs control=on (Eq. 25 processes the controller force)'),
    (['simulate', '--seed', '-1', '--spans', '3', '--no-plot'],
     'panto simulate: error: seed=-1 must be a whole number in [0, 2^63)'),
    (['simulate', '--actuator', 'lag:x', '--no-plot'],
     "panto simulate: error: actuator='lag:x' must be none, delay:STEPS or lag:SECONDS, e.g. lag:0.01"),
    (['simulate', '--presag-per-mille', '5', '--spans', '3', '--no-plot'],
     'panto simulate: error: line beijing_tianjin: the dropper at 33.5 m in the span would push rather than hold the '
     'contact wire (static tension -111.0 N); check droppers.positions_m and contact_wire.presag_per_mille'),
    (['report', 'missing.mcap'], 'panto report: error: missing.mcap: no such file'),
]


@pytest.mark.parametrize('args, line', CASES, ids=[' '.join(c[0][:2]) + f' #{i}' for i, c in enumerate(CASES)])
def test_one_line_exit_2(tool, tmp_path, args, line):
    completed = tool('panto', *args, cwd=tmp_path)
    assert completed.returncode == 2, completed.stderr
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1 and 'Traceback' not in completed.stderr, completed.stderr
    if line is None:
        assert lines[0].startswith('panto design: error: H-infinity synthesis found no solution for u_max=100 N, '
                                   'rho=1e+06 N^2 s, dx_max=0.01 m')
        assert lines[0].endswith('lower rho or raise u_max or dx_max')
    else:
        assert lines[0] == line
