"""The control loop's wall-clock latency, per control instant (pure; the plant node injects the clock).

For control instant k (k % control_period_steps == 0) the latency is the wall time from the plant's
publish of ``plant/pantograph_state`` stamped t_k (which starts sensors -> estimator -> controller)
to the first arrival at the plant of ``controller/actuator_force`` stamped t_k: the round trip of
one sample through the graph, in lock-step and in paced mode alike. A force stamped with an instant
the plant never published, or a repeated one, adds no sample. In paced mode an instant whose force
has not come when its step is due is also a late command (the scheduler counts it); its latency is
still recorded when the force comes, so the histogram shows by how much it missed.

On ``plant/loop_latency`` the samples go out in batches of :data:`BATCH_INSTANTS` consecutive control
instants (one JointState: name ``k_<step>`` and position = latency [s] per instant, NaN for an
instant whose force has not come, stamped with the batch's last instant), a batch once the instants
of the next batch have been published too (so a late force still makes it), the rest at the end:
~70 messages for a 12-span run instead of one publish (~70 us) per control instant.

The summary (the plant's JSON line, ``/diagnostics``, ``panto report``): samples, instants,
p50/p99/max in ms and a histogram on fixed edges (:data:`HISTOGRAM_EDGES_MS`), so runs compare.
"""
import bisect
import math

import numpy as np

BATCH_INSTANTS = 100

# Edges in ms: finer than the 1 ms control period below it, then decades (a stall of a loaded machine).
HISTOGRAM_EDGES_MS = (0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0, 100.0, 1000.0,
                      math.inf)


def histogram_label(low, high):
    """``le_0.5ms``-style key of the bin (low, high] for ``/diagnostics`` (keys carry no spaces)."""
    return f'gt_{low:g}ms' if math.isinf(high) else f'le_{high:g}ms'


def histogram_bin(value_ms):
    """Index of the bin (low, high] of :data:`HISTOGRAM_EDGES_MS` that holds ``value_ms`` (exactly 0 goes to the first)."""
    return min(max(bisect.bisect_left(HISTOGRAM_EDGES_MS, value_ms) - 1, 0), len(HISTOGRAM_EDGES_MS) - 2)


def histogram_counts(values_ms):
    """Counts per bin of :func:`histogram_bin`."""
    return np.bincount([histogram_bin(float(value)) for value in values_ms], minlength=len(HISTOGRAM_EDGES_MS) - 1)


class LoopLatency:
    """Publish and arrival wall times of every control instant 0, m, 2m, ... <= ``last_step``."""

    def __init__(self, last_step, control_period_steps, dt_ns):
        self.period = int(control_period_steps)
        self.dt_ns = int(dt_ns)
        self.control_dt_ns = self.period * self.dt_ns
        self.instants = last_step // self.period + 1
        self.published_s = np.full(self.instants, np.nan)
        self.latency_s = np.full(self.instants, np.nan)
        self.samples = 0
        # per bin, counted as the samples come: the 1 Hz /diagnostics status then costs no pass over them
        self.bin_counts = [0] * (len(HISTOGRAM_EDGES_MS) - 1)
        self.newest_published = -1      # index of the newest control instant published
        self.flushed = 0                # instants [0, flushed) already sent as batches

    def published(self, step, wall_s):
        """The state of ``step`` went out at ``wall_s``; only control instants are remembered."""
        if step % self.period == 0 and step // self.period < self.instants:
            self.published_s[step // self.period] = wall_s
            self.newest_published = max(self.newest_published, step // self.period)

    def force_arrived(self, t_ns, wall_s):
        """A force stamped ``t_ns`` came at ``wall_s``: its latency in s, or None (no such instant published,
        or not its first arrival)."""
        if t_ns < 0 or t_ns % self.control_dt_ns:
            return None
        index = t_ns // self.control_dt_ns
        if index >= self.instants or math.isnan(self.published_s[index]) or not math.isnan(self.latency_s[index]):
            return None
        latency = wall_s - self.published_s[index]
        self.latency_s[index] = latency
        self.samples += 1
        self.bin_counts[histogram_bin(latency * 1e3)] += 1
        return latency

    def due_batch(self):
        """``(first, stop)`` instant indices of the next batch to send (a whole batch published behind it), or None."""
        if self.newest_published - self.flushed < 2 * BATCH_INSTANTS:
            return None
        first = self.flushed
        self.flushed += BATCH_INSTANTS
        return first, self.flushed

    def final_batches(self):
        """The batches not sent yet, up to the newest published instant (at the end of the run)."""
        batches = []
        while self.flushed <= self.newest_published:
            first, self.flushed = self.flushed, min(self.flushed + BATCH_INSTANTS, self.newest_published + 1)
            batches.append((first, self.flushed))
        return batches

    def batch(self, first, stop):
        """``(stamp_ns, names, latencies_s)`` of instants [first, stop): stamped with the last instant's t."""
        names = [f'k_{index * self.period}' for index in range(first, stop)]
        return (stop - 1) * self.control_dt_ns, names, self.latency_s[first:stop].copy()

    def published_instants(self):
        return int(np.count_nonzero(~np.isnan(self.published_s)))

    def summary(self):
        """``{'samples', 'published_instants', 'p50_ms', 'p99_ms', 'max_ms', 'histogram': {'edges_ms', 'counts'}}``."""
        values_ms = self.latency_s[~np.isnan(self.latency_s)] * 1e3
        p50, p99 = np.percentile(values_ms, (50, 99)).tolist() if values_ms.size else (None, None)   # one partition
        return {'samples': int(values_ms.size), 'published_instants': self.published_instants(),
                'p50_ms': p50, 'p99_ms': p99,
                'max_ms': float(values_ms.max()) if values_ms.size else None,
                'histogram': {'edges_ms': [e if math.isfinite(e) else None for e in HISTOGRAM_EDGES_MS],
                              'counts': list(self.bin_counts)}}

    @staticmethod
    def warm_up():
        """numpy's first ``percentile`` call costs 12-27 ms (its lazy imports): make it here, before a paced
        run, not in the run's first 1 Hz status (a stall of 10-14 late steps about 1 s in, measured)."""
        np.percentile(np.zeros(2), (50, 99))

    def diagnostic_counts(self):
        """Integer values for ``/diagnostics``: samples, p50/p99/max in microseconds, one count per bin."""
        summary = self.summary()
        counts = {'samples': summary['samples'], 'published_instants': summary['published_instants']}
        for key in ('p50', 'p99', 'max'):
            value = summary[f'{key}_ms']
            counts[f'{key}_us'] = -1 if value is None else int(round(value * 1e3))
        edges = HISTOGRAM_EDGES_MS
        for i, count in enumerate(summary['histogram']['counts']):
            counts[histogram_label(edges[i], edges[i + 1])] = count
        return counts
