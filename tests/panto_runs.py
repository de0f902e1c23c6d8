"""Small recorded runs shared by the recording, report and replay tests (on sys.path via pytest.ini).

One scenario (Beijing-Tianjin, 4 spans, 280 km/h, dt 1 ms: 1851 steps, about 1 s each run), run
passive and closed by the paper's gain (Zhang et al. 2019, Sec. IV-B), each written to MCAP by the
offline writer. Session-scoped (registered in conftest.py): built once per pytest session.
"""
import dataclasses

from panto_controller.hinf_lmi import paper_gain
from panto_sim.workbench import Scenario
from panto_sim.workbench.design import build_plant
from panto_sim.workbench.mcap_run import run_to_mcap

SCENARIO = Scenario(spans=4, speed_kmh=280.0, seed=7, control=True, gain_K=tuple(float(v) for v in paper_gain()))


@dataclasses.dataclass
class OfflineRuns:
    plant: object
    scenario: object          # the active run's Scenario (the passive one: control=False)
    gain: object              # panto_controller.control_law.Gain of the active run
    passive_path: object
    active_path: object
    passive: object           # RunResult
    active: object
    passive_statistics: dict  # what `panto simulate --json` prints for each
    active_statistics: dict


def make_offline_runs(directory):
    plant = build_plant(SCENARIO)
    passive_path, active_path = directory / 'passive.mcap', directory / 'active.mcap'
    passive = run_to_mcap(SCENARIO.replace(control=False), passive_path, plant=plant)
    active = run_to_mcap(SCENARIO, active_path, plant=plant)
    return OfflineRuns(plant, SCENARIO, active.gain, passive_path, active_path, passive.series, active.series,
                       passive.statistics, active.statistics)
