"""EN 50318:2002 validation of the plant, through the user's command."""
import json

import pytest
import yaml

from panto_testing import REPO

STATISTICS = ('mean_force_N', 'std_N', 'stat_max_N', 'stat_min_N', 'actual_max_N', 'actual_min_N',
              'max_uplift_at_support_mm', 'loss_of_contact_percent')

# The one known deviation, explained in README "EN 50318 validation": at 250 km/h the model's
# sigma sits at the bottom of its range, so mean - 3 sigma lands just above the stat_min range.
KNOWN_DEVIATIONS = {('250', 'stat_min_N'): 2.0}     # allowed distance outside the range, N


@pytest.mark.slow
def test_validate_en50318_json_matches_the_standard_ranges(tool):
    completed = tool('panto', 'validate', 'en50318', '--json')
    report = json.loads(completed.stdout)
    reference = yaml.safe_load((REPO / 'config' / 'en50318_2002_acceptance.yaml').read_text())['acceptance_ranges']
    for speed in ('250', '300'):
        assert set(report[speed]) == set(STATISTICS)
        for key in STATISTICS:
            entry = report[speed][key]
            low, high = reference['ranges'][speed][key]
            assert entry['range'] == [low, high]
            value = entry['value']
            if high > low:
                assert entry['normalized'] == pytest.approx((value - low) / (high - low), rel=1e-12)
            inside = low <= value <= high
            assert entry['pass'] == inside
            if (speed, key) in KNOWN_DEVIATIONS:
                assert low - KNOWN_DEVIATIONS[speed, key] <= value <= high + KNOWN_DEVIATIONS[speed, key]
            else:
                assert inside, f'{speed} km/h {key} = {value:.2f} outside [{low}, {high}]'
    assert report['pass'] == all(report[s][k]['pass'] for s in ('250', '300') for k in STATISTICS)
    assert completed.returncode == (0 if report['pass'] else 1)
