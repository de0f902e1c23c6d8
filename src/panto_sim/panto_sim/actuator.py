"""The actuator between the commanded and the applied force: plant-side physics, one call per plant step.

* :class:`DelayActuator`: pure delay of an integer number of steps (ring buffer);
* :class:`FirstOrderLag`: tau y' = u - y, discretised exactly for u held over each step (ZOH);
* :class:`ActuatorModel`: ``none`` | ``delay`` | ``lag`` by name, with its state inside, as the
  plant node and the offline runner apply it (``apply(command) -> applied``).

The model objects hold parameters only; the state is passed in and returned (Drake style).
"""
import dataclasses
import math

import numpy as np

from panto_msgs_py.errors import PantoInputError, require_range

ACTUATOR_KINDS = ('none', 'delay', 'lag')


@dataclasses.dataclass(frozen=True)
class DelayState:
    buffer: tuple
    head: int = 0


@dataclasses.dataclass(frozen=True)
class DelayActuator:
    """Pure delay of ``delay_steps`` control periods (ring buffer of the last commands)."""

    delay_steps: int

    def __post_init__(self):
        if isinstance(self.delay_steps, bool) or not isinstance(self.delay_steps, (int, np.integer)) \
                or not 0 <= self.delay_steps <= 100000:
            raise PantoInputError(f'actuator.delay_steps={self.delay_steps!r} must be an integer in [0, 100000]')

    def initial_state(self, initial_force_N=0.0):
        force = require_range('actuator.initial_force', initial_force_N, unit='N')
        return DelayState(buffer=(force,) * self.delay_steps, head=0)

    def step(self, state, u_command):
        """Return (u applied now, new state): the command of ``delay_steps`` steps ago."""
        command = require_range('actuator.u_command', u_command, unit='N')
        if self.delay_steps == 0:
            return command, state
        output = state.buffer[state.head]
        buffer = state.buffer[:state.head] + (command,) + state.buffer[state.head + 1:]
        return output, DelayState(buffer=buffer, head=(state.head + 1) % self.delay_steps)


@dataclasses.dataclass(frozen=True)
class FirstOrderLag:
    """Actuator lag tau y' = u - y, discretised exactly for u held over each step (ZOH)."""

    time_constant_s: float

    def __post_init__(self):
        object.__setattr__(self, 'time_constant_s',
                           require_range('actuator.time_constant', self.time_constant_s, 0.0, 10.0, low_open=True, unit='s'))

    def initial_state(self, initial_force_N=0.0):
        return require_range('actuator.initial_force', initial_force_N, unit='N')

    def step(self, state, u_command, dt):
        """Return (y(t + dt), new state) for u_command held over [t, t + dt]."""
        step = require_range('actuator.dt', dt, 0.0, low_open=True, unit='s')
        command = require_range('actuator.u_command', u_command, unit='N')
        decay = math.exp(-step / self.time_constant_s)
        y = decay * float(state) + (1.0 - decay) * command               # y_{k+1} = e^{-dt/tau} y_k + (1 - e^{-dt/tau}) u_k
        return y, y


class ActuatorModel:
    """The actuator of a run by name, with its state: ``apply(command)`` once per plant step.

    ``kind``: ``none`` (applied = commanded), ``delay`` (``delay_steps`` plant steps) or ``lag``
    (first-order, ``time_constant_s``).
    """

    def __init__(self, kind='none', dt_s=1e-3, delay_steps=0, time_constant_s=0.01):
        if kind not in ACTUATOR_KINDS:
            raise PantoInputError(f'actuator_model={kind!r} is not allowed: choose one of {", ".join(ACTUATOR_KINDS)}')
        self.kind = kind
        self.dt = dt_s
        self.model = {'none': None, 'delay': lambda: DelayActuator(int(delay_steps)),
                      'lag': lambda: FirstOrderLag(float(time_constant_s))}[kind]
        self.model = self.model() if self.model is not None else None
        self._state = self.model.initial_state(0.0) if self.model is not None else None

    def apply(self, command_N):
        if self.model is None:
            return float(command_N)
        if self.kind == 'delay':
            applied, self._state = self.model.step(self._state, command_N)
        else:
            applied, self._state = self.model.step(self._state, command_N, self.dt)
        return float(applied)
