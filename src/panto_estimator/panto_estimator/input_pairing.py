"""Pairing of the estimator's two inputs by stamp: y_k with u_{k-1}, never by arrival order.

Step k of the filter needs the measurement y_k (stamped t_k) and the force u_{k-1} applied over
the last control period (stamped t_{k-1} = t_k - control period; u_{-1} = 0 N at t_0). Both come
on their own topics in any order; :class:`InputPairing` buffers them by stamp and releases the
steps that can run, oldest first. If u_{k-1} never comes (the plant then applied its 0 N
fallback), step k runs with 0 N after ``force_timeout_s`` of the injected clock, or at once when
a command stamped t_k or later shows that u_{k-1} is lost; such a step is flagged ``missing``.
Pure logic: the node injects its clock and counts what this returns.
"""
import dataclasses
import time

BUFFER_LIMIT = 1000
FALLBACK_FORCE_N = 0.0       # what the plant applies when no force came (its actuator fallback)


@dataclasses.dataclass(frozen=True)
class PairedStep:
    """One filter step that can run: y_k at ``t_ns`` with the force u_{k-1}."""

    t_ns: int
    measurement: object
    previous_force_N: float
    missing_command: bool        # u_{k-1} never came: the plant's 0 N fallback is used


class InputPairing:
    """Buffers y_k and u_k by stamp and yields the filter steps that can run (see the module notes)."""

    def __init__(self, control_dt_ns, force_timeout_s, clock=time.monotonic, buffer_limit=BUFFER_LIMIT):
        self.control_dt_ns = int(control_dt_ns)
        self.force_timeout_s = float(force_timeout_s)
        self.clock = clock
        self.buffer_limit = int(buffer_limit)
        self.measurements = {}            # t_ns -> y_k
        self.commands = {}                # t_ns -> u_k
        self.last_ns = None               # stamp of the last step released
        self._waiting_since = None

    def add_measurement(self, t_ns, measurement):
        """Buffer y_k; returns (accepted, dropped_for_space). A stamp not newer than the last is refused."""
        if (self.last_ns is not None and t_ns <= self.last_ns) or t_ns in self.measurements:
            return False, 0
        self.measurements[t_ns] = measurement
        return True, self._trim(self.measurements)

    def add_command(self, t_ns, force_N):
        """Buffer u_k; returns the number of entries dropped for space."""
        self.commands[t_ns] = force_N
        return self._trim(self.commands)

    def is_next_previous_force(self, t_ns):
        """Is a command stamped ``t_ns`` the u_{k-1} of the next measurement (so the prediction can run now)?"""
        return t_ns == self.last_ns

    def _trim(self, buffer):
        dropped = 0
        while len(buffer) > self.buffer_limit:
            del buffer[min(buffer)]
            dropped += 1
        return dropped

    def ready(self):
        """Release every step that can run now, oldest first (a list of :class:`PairedStep`)."""
        steps = []
        while self.measurements:
            t_ns = min(self.measurements)
            previous = t_ns - self.control_dt_ns
            missing = False
            if previous < 0:
                force = FALLBACK_FORCE_N          # u_{-1}: nothing applied before t_0
            elif previous in self.commands:
                force = self.commands[previous]
            else:
                newer = any(t >= t_ns for t in self.commands)
                now = self.clock()
                if self._waiting_since is None:
                    self._waiting_since = now
                if not newer and now - self._waiting_since < self.force_timeout_s:
                    break                         # wait for u_{k-1}
                force, missing = FALLBACK_FORCE_N, True
            self._waiting_since = None
            measurement = self.measurements.pop(t_ns)
            for t in [t for t in self.commands if t < previous]:
                del self.commands[t]
            self.last_ns = t_ns
            steps.append(PairedStep(t_ns, measurement, force, missing))
        return steps
