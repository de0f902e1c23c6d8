"""The composition root: the offline closed loop and every offline command, on one typed Scenario.

    from panto_sim.workbench import Scenario, run
    result = run(Scenario(speed_kmh=320.0, spans=12))
    result.statistics['std_N']          # what `panto simulate --speed 320 --spans 12 --json` prints

This is the only place that imports panto_estimator and panto_controller together with the plant
(the import rule: tests/test_layering.py); only the ``panto`` console script and tests import it.
"""
from panto_sim.workbench.loop import Result, run
from panto_sim.workbench.scenario import Scenario

__all__ = ['Result', 'Scenario', 'run']
