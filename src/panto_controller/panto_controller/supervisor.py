"""Safety supervisor around the control law: fall back to the passive force when feedback is unsafe.

The requirement (issue 14) is that the controller never does worse than no control. The passive
pantograph is the safe state: it is what the line was designed for. The supervisor watches what
the controller stage sees at each control instant and switches to the law's passive force
(0 N, or u_l with Eq. 25) when

* the estimate is implausible: a displacement |x_hat_i| above ``supervisor_displacement_bound`` or
  a velocity above ``supervisor_velocity_bound`` (about 2.5x / 3.5x the largest of a healthy run at
  280-360 km/h: 0.04 m, 0.44 m/s), the sign that the estimator follows a faulty sensor, or
* the command has been saturated (|u| >= u_max) for ``supervisor_saturation_s`` in a row: a law
  that pushes at its bound that long is not regulating (actuator loss, a wrong model).

It comes back after ``supervisor_recover_s`` without any trigger (hysteresis), so it does not
chatter. The law keeps running while passive (its washouts follow the estimate), so feedback resumes
from a settled state. Each transition is kept once in ``transitions`` (time, new mode, reason).

:class:`SupervisedLaw` has the law's interface (``initial_state``, ``command``, ``passive_force_N``)
and also carries the ``controller/actuator_force`` link fault (panto_msgs_py.link_faults): the
controller node is that link's sender.
"""
import dataclasses

from panto_msgs_py.link_faults import FORCE_LINK, link_channel
from panto_msgs_py.param_check import check_fields
from panto_msgs_py.param_schema import param_field


@dataclasses.dataclass(frozen=True)
class SupervisorSettings:
    """Settings of the safety supervisor; fields = controller node parameters. Off by default."""

    supervisor: bool = param_field(False, 'safety supervisor: passive force when the estimate is implausible or '
                                          'the command saturates too long', read_only=True)
    supervisor_displacement_bound: float = param_field(0.1, 'passive when any |x_hat_i| exceeds this', 'm',
                                                       0.001, 10.0, read_only=True)
    supervisor_velocity_bound: float = param_field(1.5, 'passive when any |x_hat_i\'| exceeds this', 'm/s',
                                                   0.01, 100.0, read_only=True)
    supervisor_saturation_s: float = param_field(0.2, 'passive after |u| >= u_max this long in a row', 's',
                                                 0.0, 100.0, read_only=True, low_open=True)
    supervisor_recover_s: float = param_field(0.5, 'back to feedback after this long without a trigger', 's',
                                              0.0, 100.0, read_only=True)

    def __post_init__(self):
        check_fields(self)


class Supervisor:
    """The mode machine: ``step(estimate, force, u_max) -> passive?`` once per control instant."""

    def __init__(self, settings, control_dt_s):
        self.settings = settings
        self.dt = float(control_dt_s)
        self.step_count = 0
        self.passive = False
        self.saturated_s = 0.0
        self.clear_s = 0.0
        self.passive_steps = 0
        self.transitions = []                 # (time_s, 'passive' | 'active', reason)

    def _trigger(self, estimate, force, u_max):
        s = self.settings
        values = estimate.tolist() if hasattr(estimate, 'tolist') else list(estimate)     # floats: cheap abs/max
        positions, velocities = values[0::2], values[1::2]
        if max(abs(v) for v in positions) > s.supervisor_displacement_bound:
            return f'|x_hat| above {s.supervisor_displacement_bound:g} m'
        if max(abs(v) for v in velocities) > s.supervisor_velocity_bound:
            return f'|x_hat\'| above {s.supervisor_velocity_bound:g} m/s'
        self.saturated_s = self.saturated_s + self.dt if abs(force) >= u_max else 0.0
        if self.saturated_s >= s.supervisor_saturation_s - 1e-12:
            return f'|u| at u_max = {u_max:g} N for {self.saturated_s:.3f} s'
        return None

    def step(self, estimate, force, u_max):
        time_s = self.step_count * self.dt
        self.step_count += 1
        reason = self._trigger(estimate, force, u_max)
        if reason is not None:
            self.clear_s = 0.0
            if not self.passive:
                self.passive = True
                self.transitions.append((time_s, 'passive', reason))
        elif self.passive:
            self.clear_s += self.dt
            if self.clear_s >= self.settings.supervisor_recover_s - 1e-12:
                self.passive = False
                self.saturated_s = 0.0
                self.transitions.append((time_s, 'active', f'no trigger for {self.clear_s:.3f} s'))
        self.passive_steps += self.passive
        return self.passive


class SupervisedHost:
    """A controller host (panto_controller.plugin.ControllerHost) behind the supervisor (when on) and
    the force link fault (when given); the rest of the host (passive force, refusals) shows through."""

    def __init__(self, host, settings, control_dt_s, u_max_N, *, faults=None, seed=0):
        self.host = host
        self.u_max_N = float(u_max_N)
        self.supervisor = Supervisor(settings, control_dt_s) if settings.supervisor else None
        self.link = link_channel(faults, FORCE_LINK, seed, control_dt_s)

    def __getattr__(self, name):           # passive_force_N, uses_measurements, refusals, is_stock, ...
        return getattr(self.host, name)

    def command(self, observation):
        force = self.host.command(observation)
        if self.supervisor is not None and self.supervisor.step(observation.state, force, self.u_max_N):
            force = self.host.passive_force_N
        if self.link is not None:
            force = self.link.transmit(force)
        return force

    def counts(self):
        """Statistics of the run: control instants passive and transitions (None fields when off)."""
        supervisor = self.supervisor
        return {'supervisor_passive_steps': supervisor.passive_steps if supervisor else 0,
                'supervisor_transitions': len(supervisor.transitions) if supervisor else 0,
                'supervisor_steps': supervisor.step_count if supervisor else 0,
                'dropped_commands': self.link.dropped if self.link else 0}


def supervised(host, settings, control_dt_s, u_max_N, *, faults=None, seed=0):
    """``host`` itself when neither the supervisor nor a force link fault is on (the paper's loop, untouched)."""
    if host is None or (not settings.supervisor and (faults is None or faults.link(FORCE_LINK) is None)):
        return host
    return SupervisedHost(host, settings, control_dt_s, u_max_N, faults=faults, seed=seed)
