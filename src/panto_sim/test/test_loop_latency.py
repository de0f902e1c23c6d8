"""panto_sim.loop_latency: one sample per control instant, first arrival only, right-closed bins."""
import math

import numpy as np

from panto_sim.loop_latency import BATCH_INSTANTS, HISTOGRAM_EDGES_MS, LoopLatency, histogram_counts


def test_one_sample_per_published_control_instant_first_arrival_only():
    latency = LoopLatency(last_step=10, control_period_steps=2, dt_ns=1000)
    for k in range(11):
        latency.published(k, 0.001 * k)            # steps 1, 3, ... are no control instants
    assert latency.instants == 6 and latency.published_instants() == 6
    assert latency.force_arrived(2000, 0.0025) == 0.0025 - 0.002      # the same float subtraction
    assert latency.force_arrived(2000, 0.0040) is None             # a repeated answer: no second sample
    assert latency.force_arrived(1000, 0.0040) is None             # no control instant
    assert latency.force_arrived(12000, 0.0040) is None            # beyond the last step
    assert latency.force_arrived(4000, 0.0075) == 0.0075 - 0.004
    summary = latency.summary()
    assert summary['samples'] == 2
    assert summary['max_ms'] == (0.0075 - 0.004) * 1e3
    assert summary['p50_ms'] == 0.5 * ((0.0025 - 0.002) * 1e3 + (0.0075 - 0.004) * 1e3)
    assert sum(summary['histogram']['counts']) == 2
    counts = latency.diagnostic_counts()
    assert counts['samples'] == 2 and counts['max_us'] == 3500 and counts['le_0.5ms'] == 1 and counts['le_5ms'] == 1


def test_force_for_an_instant_not_published_yet_adds_no_sample():
    latency = LoopLatency(last_step=4, control_period_steps=1, dt_ns=10)
    assert latency.force_arrived(30, 1.0) is None
    assert latency.summary()['samples'] == 0 and latency.summary()['p99_ms'] is None


def test_bins_are_right_closed_and_cover_everything():
    values = [0.0, 0.1, 0.1000001, 1.0, 1e6]
    counts = histogram_counts(values)
    assert len(counts) == len(HISTOGRAM_EDGES_MS) - 1 and counts.sum() == len(values)
    assert counts[0] == 2 and counts[1] == 1       # (0, 0.1] holds 0 and 0.1; 0.1000001 is in (0.1, 0.2]
    assert counts[list(HISTOGRAM_EDGES_MS).index(1.0) - 1] == 1
    assert counts[-1] == 1 and math.isinf(HISTOGRAM_EDGES_MS[-1])
    assert np.all(np.diff(HISTOGRAM_EDGES_MS) > 0)


def test_batches_cover_every_published_instant_once_in_order():

    period, last = 2, 2 * (2 * BATCH_INSTANTS + 37)
    latency = LoopLatency(last_step=last, control_period_steps=period, dt_ns=1000)
    sent = []
    for k in range(last + 1):
        latency.published(k, float(k))
        latency.force_arrived(k * 1000, k + 0.5)
        batch = latency.due_batch()
        if batch is not None:
            sent.append(batch)
    assert sent == [(0, BATCH_INSTANTS)]            # the second waits until a third batch is published
    sent += latency.final_batches()
    assert sent == [(0, BATCH_INSTANTS), (BATCH_INSTANTS, 2 * BATCH_INSTANTS), (2 * BATCH_INSTANTS, latency.instants)]
    stamp, names, values = latency.batch(*sent[-1])
    assert stamp == last * 1000 and names[-1] == f'k_{last}' and len(values) == 38 and np.all(values == 0.5)
    assert latency.final_batches() == []
