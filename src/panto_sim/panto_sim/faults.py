"""Plant-side faults: what a faulty sensor reports and what a faulty actuator applies.

* :class:`SensorFaults`: applied to y_k = x_k + v_k at each control instant (after the nominal
  noise, which keeps its own generator, so a fault never changes the noise stream), per channel,
  in this order: delay (the channel's value of ``steps`` instants ago), bias step and drift,
  extra noise, outliers, stuck-at (holds the value at ``start_s``), dropout (NaN = missing).
* :class:`ActuatorFaults`: applied to the force the (nominal) actuator model gives, once per plant
  step: dead time, lag, rate limit, saturation, loss (0 N or the last applied value from ``start_s``).

Each fault draws only from its own generator (``fault_rng``), a fixed number of draws per call.
Time is counted in calls (control instants / plant steps), as the nodes and the offline loop make them.
"""
import collections
import math

import numpy as np

from panto_msgs_py.fault_spec import fault_rng


class _SensorChannelFault:
    def __init__(self, fault, seed):
        self.fault = fault
        self.kind = fault.kind
        self.params = dict(fault.params)
        self.rng = fault_rng(seed, fault)
        self.history = collections.deque()
        self.held = None
        self.burst_left = 0
        self.count = 0                           # instants at which the fault changed the value

    def apply(self, value, time_s):
        p, kind, active = self.params, self.kind, self.fault.active(time_s)
        if kind == 'delay':
            self.history.append(value)
            if len(self.history) > p['steps'] + 1:
                self.history.popleft()
            if not active:
                return value
            self.count += 1
            return self.history[0] if len(self.history) > p['steps'] else math.nan
        if kind == 'noise':
            draw = self.rng.standard_normal()
            return value + p['std_m'] * draw if active else value
        if kind == 'outliers':
            hit, sign = self.rng.random(), self.rng.random()
            if active and hit < p['rate']:
                self.count += 1
                return value + (p['magnitude_m'] if sign < 0.5 else -p['magnitude_m'])
            return value
        if kind == 'dropout':
            draw = self.rng.random()
            if not active:
                self.burst_left = 0
                return value
            if self.burst_left == 0 and draw < p['probability']:
                self.burst_left = p['burst_steps']
            if self.burst_left > 0:
                self.burst_left -= 1
                self.count += 1
                return math.nan
            return value
        if kind == 'bias':
            if not active:
                return value
            self.count += 1
            return value + p['step_m'] + p['drift_m_per_s'] * (time_s - self.fault.start_s)
        if kind == 'stuck':
            if not active:
                self.held = None
                return value
            if self.held is None:
                self.held = value
            self.count += 1
            return self.held
        raise AssertionError(kind)


_SENSOR_ORDER = ('delay', 'bias', 'noise', 'outliers', 'stuck', 'dropout')
_ACTUATOR_ORDER = ('dead_time', 'lag', 'rate_limit', 'saturation', 'loss')


class SensorFaults:
    """The sensor faults of a :class:`~panto_msgs_py.fault_spec.FaultSpec`, one ``apply(y)`` per control instant."""

    def __init__(self, spec, seed, control_dt_s):
        faults = sorted(spec.sensors, key=lambda fault: (_SENSOR_ORDER.index(fault.kind), fault.index))
        self.channels = [_SensorChannelFault(fault, seed) for fault in faults]
        self.control_dt_s = float(control_dt_s)
        self.step = 0

    def apply(self, measurement):
        time_s = self.step * self.control_dt_s
        self.step += 1
        y = np.array(measurement, dtype=float)
        for channel in self.channels:
            index = channel.fault.channel
            y[index] = channel.apply(float(y[index]), time_s)
        return y

    def counts(self):
        """{'<kind>_ch<channel>': instants the fault changed the value}."""
        return {f'{c.kind}_ch{c.fault.channel}': c.count for c in self.channels}


class ActuatorFaults:
    """The actuator faults after the nominal actuator model; ``apply(command)`` once per plant step."""

    def __init__(self, spec, seed, dt_s, nominal=None):
        self.faults = sorted(spec.actuator, key=lambda fault: (_ACTUATOR_ORDER.index(fault.kind), fault.index))
        self.nominal = nominal
        self.dt = float(dt_s)
        self.step = 0
        self.buffers = {id(fault): collections.deque() for fault in self.faults}
        self.states = {id(fault): None for fault in self.faults}
        self.last_applied = 0.0
        self.limited_steps = 0                    # steps at which a fault changed the force

    def apply(self, command_N):
        force = float(command_N) if self.nominal is None else self.nominal.apply(command_N)
        time_s = self.step * self.dt
        self.step += 1
        before = force
        for fault in self.faults:
            force = self._one(fault, force, time_s)
        if force != before:
            self.limited_steps += 1
        self.last_applied = force
        return force

    def _one(self, fault, force, time_s):
        p, key = dict(fault.params), id(fault)
        active = fault.active(time_s)
        if fault.kind == 'dead_time':
            buffer = self.buffers[key]
            buffer.append(force)
            if len(buffer) > p['steps'] + 1:
                buffer.popleft()
            return (buffer[0] if len(buffer) > p['steps'] else 0.0) if active else force
        if fault.kind == 'lag':
            state = self.states[key] if self.states[key] is not None else 0.0   # the actuator starts at 0 N
            decay = math.exp(-self.dt / p['time_constant_s'])   # ZOH exact, as panto_sim.actuator.FirstOrderLag
            state = decay * state + (1.0 - decay) * force if active else force
            self.states[key] = state
            return state
        if fault.kind == 'rate_limit':
            previous = self.states[key]
            if active and previous is not None:
                step = p['rate_N_per_s'] * self.dt
                force = min(max(force, previous - step), previous + step)
            self.states[key] = force
            return force
        if fault.kind == 'saturation':
            return min(max(force, -p['limit_N']), p['limit_N']) if active else force
        if fault.kind == 'loss':
            if not active:
                self.states[key] = None
                return force
            if self.states[key] is None:
                self.states[key] = 0.0 if p['mode'] == 'zero' else self.last_applied
            return self.states[key]
        raise AssertionError(fault.kind)
