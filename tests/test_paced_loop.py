"""The loop latency is recorded for every control instant, paced and lock-step (by counts, not time).

The four nodes in one process (graph_testing.Graph, as the composed deployment runs them). Paced at
a quarter of real time, with the controller's stale limit out of reach, every control instant the
plant publishes is answered; the plant records one latency per instant, the last ones once their
forces come after the plant has finished.
"""
import math

import numpy as np
import pytest

from graph_testing import SCENARIO, Graph


@pytest.mark.parametrize('mode', ['paced', 'lockstep'])
def test_every_control_instant_gets_a_loop_latency(mode):
    params = dict(SCENARIO, distance_m=10.0, control_period_steps=2, mode=mode, real_time_factor=0.25)
    graph = Graph(params, node_params={'controller': {'mode': mode, 'stale_after_periods': 1000000}},
                  executor='events')
    try:
        assert graph.run(timeout_s=120.0)
        latency = graph.plant.latency
        instants = graph.plant.last_step // 2 + 1
        assert latency.instants == instants == latency.published_instants()
        assert graph.spin(lambda: latency.samples == instants, 10.0), (latency.samples, instants)
        values = latency.latency_s
        assert np.all(np.isfinite(values)) and np.all(values > 0.0)
        summary = graph.plant.summary()['loop_latency']
        assert summary['samples'] == instants == sum(summary['histogram']['counts'])
        assert summary['p50_ms'] <= summary['p99_ms'] <= summary['max_ms'] == pytest.approx(values.max() * 1e3)
        controller = graph.nodes['controller']
        assert controller.diag.counts['stale_episodes'] == 0
        assert sum(controller.estimate_age_periods.values()) == controller.commands == instants
        if mode == 'lockstep':
            assert controller.estimate_age_periods == {0: instants}     # lock-step: never an old estimate
            assert all(v == 0 for v in graph.plant.diag.counts.values())
        else:
            assert graph.plant.summary()['mode'] == 'paced' and not math.isnan(latency.published_s[-1])
    finally:
        graph.close()
