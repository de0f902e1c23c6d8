"""Link faults of the graph, applied by the SENDING node so the lock-step graph stays deterministic.

A :class:`LinkChannel` sits between what a stage computes and what its node publishes (and what
the offline loop passes on): at each control instant ``transmit(value)`` returns what the
receiver gets. A dropped message is modelled as what the receiver is then left with:

* ``sensors/displacement``: a sample of NaN, i.e. a missing measurement (the estimator predicts only);
* ``controller/actuator_force``: the last delivered force (the plant's zero-order hold keeps it).

A delay of d control periods delivers the value sent d periods earlier (NaN / 0 N before the
first). Drops are Bernoulli(drop_rate) per control instant inside [start_s, stop_s), drawn from
the fault's own generator (:func:`panto_msgs_py.fault_spec.fault_rng`): one draw per instant.
"""
import collections
import math

import numpy as np

from panto_msgs_py.fault_spec import fault_rng

DISPLACEMENT_LINK = 'sensors/displacement'
FORCE_LINK = 'controller/actuator_force'


class LinkChannel:
    """Drop and delay on one link; ``transmit`` once per control instant, in order."""

    def __init__(self, fault, seed, control_dt_s):
        self.fault = fault
        self.topic = fault.kind
        self.drop_rate = float(fault.get('drop_rate'))
        self.delay_steps = int(fault.get('delay_steps'))
        self.control_dt_s = float(control_dt_s)
        self.rng = fault_rng(seed, fault)
        self.step = 0
        self.sent = collections.deque()
        self.last_delivered = None
        self.dropped = 0

    def _lost(self, value):
        if self.topic == DISPLACEMENT_LINK:
            return np.full(np.shape(value), np.nan)
        return self.last_delivered if self.last_delivered is not None else 0.0

    def transmit(self, value):
        """What the receiver gets at this control instant for ``value`` sent now."""
        time_s = self.step * self.control_dt_s
        self.step += 1
        draw = self.rng.random()                     # one draw per instant, active or not (stream independent of window)
        if not self.fault.active(time_s):
            self.sent.clear()
            delivered = value
        else:
            self.sent.append(value)
            if len(self.sent) > self.delay_steps:
                delivered = self.sent.popleft()
            else:
                delivered = self._lost(value) if self.topic == DISPLACEMENT_LINK else 0.0
            if draw < self.drop_rate:
                self.dropped += 1
                delivered = self._lost(value)
        if self.topic == FORCE_LINK:
            delivered = float(delivered)
            if math.isfinite(delivered):
                self.last_delivered = delivered
        return delivered


def link_channel(spec, topic, seed, control_dt_s):
    """The :class:`LinkChannel` of ``topic`` in ``spec`` (a FaultSpec), or None when that link is healthy."""
    fault = spec.link(topic) if spec is not None else None
    return LinkChannel(fault, seed, control_dt_s) if fault is not None else None
