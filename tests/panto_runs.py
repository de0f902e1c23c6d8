"""Small recorded runs shared by the recording, report and replay tests (on sys.path via pytest.ini).

One plant (Beijing-Tianjin, 4 spans, 280 km/h, dt 1 ms: 1851 steps, about 1 s each run), run
passive and closed by the paper's gain (Zhang et al. 2019, Sec. IV-B), each written to MCAP by the
offline writer. Session-scoped: built once per pytest session.
"""
import dataclasses

import pytest

SPANS = 4
SPEED_KMH = 280.0
SEED = 7


@dataclasses.dataclass
class OfflineRuns:
    plant: object
    settings: object
    passive_path: object
    active_path: object
    passive: object       # RunResult
    active: object


def build_plant(spans=SPANS, speed=SPEED_KMH):
    from panto_sim.cli import build_plant as cli_build_plant
    from panto_sim.cli import make_parser
    args = make_parser().parse_args(['simulate', '--spans', str(spans), '--speed', str(speed)])
    return cli_build_plant(args)


def loop_settings(plant, seed=SEED, control=True):
    from panto_controller.hinf_lmi import paper_gain
    from panto_sim.closed_loop import LoopSettings, default_catenary_stiffness
    return LoopSettings(catenary_stiffness_N_per_m=default_catenary_stiffness(plant), K=tuple(paper_gain()),
                        gamma=1.5, control=control, seed=seed)


@pytest.fixture(scope='session')
def offline_runs(tmp_path_factory):
    from panto_sim.mcap_offline import simulate_to_mcap
    directory = tmp_path_factory.mktemp('offline_runs')
    plant = build_plant()
    settings = loop_settings(plant)
    passive_path, active_path = directory / 'passive.mcap', directory / 'active.mcap'
    passive = simulate_to_mcap(passive_path, plant)
    active = simulate_to_mcap(active_path, plant, settings)
    return OfflineRuns(plant, settings, passive_path, active_path, passive, active)
