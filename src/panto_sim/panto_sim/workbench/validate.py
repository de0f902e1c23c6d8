"""EN 50318:2002 validation: the reference catenary and pantograph against the acceptance ranges.

The reference model (``config/lines/en50318_2002.yaml``, ``config/pantographs/en50318_2002.yaml``)
runs passively over 10 spans at 250 and 300 km/h; its eight statistics over the two central spans
(panto_sim.metrics) are checked against the standard's ranges (clause 7, Table 4 of the data file)
and normalised to y* of Eq. (5) of the paper.
"""
from panto_msgs_py.config import config_dir, load_yaml_mapping
from panto_sim.metrics import STATISTIC_KEYS, normalized
from panto_sim.offline import simulate
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.scenario import Scenario

VALIDATION_SPANS = 10


def reference_ranges():
    """The acceptance ranges (copied from shared/data/en50318_2002_reference.yaml into config/)."""
    return load_yaml_mapping(config_dir() / 'en50318_2002_acceptance.yaml')['acceptance_ranges']


def validate_en50318(dt_s=1e-3, element_length_m=0.5):
    """``{speed: {statistic: {value, range, normalized, pass}}, 'pass': bool}`` of the reference model."""
    reference = reference_ranges()
    report = {}
    all_pass = True
    for speed in reference['speeds_kmh']:
        scenario = Scenario(line='en50318_2002', pantograph='en50318_2002', speed_kmh=float(speed),
                            spans=VALIDATION_SPANS, dt_s=dt_s, element_length_m=element_length_m)
        stats = simulate(build_plant(scenario), analysis_spans=scenario.analysis_spans).statistics()
        ranges = reference['ranges'][str(speed)]
        entry = {}
        for key in STATISTIC_KEYS:
            low, high = ranges[key]
            value = stats[key]
            ok = low <= round(value, 6) <= high if low != high else abs(value - low) < 1e-9
            entry[key] = {'value': value, 'range': [low, high], 'normalized': normalized(value, low, high), 'pass': ok}
            all_pass &= ok
        report[str(speed)] = entry
    report['pass'] = all_pass
    return report
