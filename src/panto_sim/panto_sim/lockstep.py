"""The plant node's scheduler as a pure state machine: lock-step and paced stepping, no rclpy.

The protocol is described in ``plant_node.py``. This class owns the decisions: which phase the
run is in (``graph`` -> ``settle`` -> (paced: ``arm`` ->) ``run``), which force stamp a control instant waits for,
which commands are late, unexpected or non-finite, when the 0 N fallback applies, when the run
ends. The node injects the wall clock and the effects (stepping and publishing the plant,
counting diagnostics, reporting an error), so the protocol is tested without ROS
(test_lockstep.py) with a fake clock.
"""
import dataclasses
import math

from panto_msgs_py import topics
from panto_msgs_py.errors import PantoInputError

FALLBACK_FORCE_N = 0.0


def last_step(total_steps, speed_m_per_s, dt_s, distance_m=0.0, duration_s=0.0):
    """The last step: the line end, or earlier after ``distance_m`` or ``duration_s`` (0 = no limit)."""
    last = total_steps
    if distance_m > 0.0:
        last = min(last, int(math.floor(distance_m / (speed_m_per_s * dt_s) + 1e-9)))
    if duration_s > 0.0:
        last = min(last, int(math.floor(duration_s / dt_s + 1e-9)))
    if last < 1:
        raise PantoInputError(f'distance_m={distance_m!r} m / duration_s={duration_s!r} s is less than one step')
    return last


@dataclasses.dataclass(frozen=True)
class LockstepSettings:
    """What the scheduler needs of the node's parameters (see PlantParameters for their meaning)."""

    mode: str                       # 'lockstep' or 'paced'
    control_period_steps: int       # m: a control instant every m steps
    last_step: int
    dt_s: float
    dt_ns: int
    actuator_timeout_s: float = 5.0
    stop_on_timeout: bool = False
    real_time_factor: float = 1.0
    wait_for_graph: bool = True
    wait_for_recorder: bool = False
    graph_timeout_s: float = 60.0
    startup_settle_s: float = 1.5
    give_up_after_s: float = 30.0


class LockstepScheduler:
    """Decides when the plant steps and with which command; the effects are injected.

    ``clock()``: wall-clock seconds (monotonic). ``step_plant(command_N) -> bool``: step the plant
    once with the command and publish the outputs; False if it failed (it then called ``fail``).
    ``publish_initial()``: publish the outputs of step 0. ``count(key, reason=None, log_every=...)``:
    count a diagnostic. ``graph_missing() -> str | None``: the first missing endpoint of the graph.
    ``graph_complete()``: called once when the graph is complete. ``report_error(line)``: the run
    failed with ``line`` (called once per failure, before the run is marked done).
    """

    def __init__(self, settings, *, clock, step_plant, publish_initial, count, report_error,
                 graph_missing=lambda: None, graph_complete=lambda: None):
        self.settings = s = settings
        self._clock = clock
        self._step_plant = step_plant
        self._publish_initial = publish_initial
        self._count = count
        self._report_error = report_error
        self._graph_missing = graph_missing
        self._graph_complete = graph_complete
        self.step = 0                        # the step whose outputs were published last
        self.command_N = 0.0                 # the command held between control instants
        self.awaiting = None                 # control step whose force is awaited (lockstep)
        self.wait_started = 0.0
        self.latest_force = (None, 0.0)      # (t_ns, force) of the newest force received (paced)
        self.fallback_steps = []
        self.done = False
        self.error = None
        self.started_wall = None
        self.finished_wall = None
        self.last_force_wall = None          # lock-step: when any force last arrived (run phase start before)
        self.last_force_step = None          # ... and the step its stamp names
        waits_for_graph = (s.mode == 'lockstep' and s.wait_for_graph) or s.wait_for_recorder
        self.phase = 'graph' if waits_for_graph else 'settle'
        self.phase_started = clock()

    # -- inputs -----------------------------------------------------------------------------
    def tick(self):
        """The periodic timer: advance the phase, step on the wall clock (paced), or time out a wait (lockstep)."""
        if self.done:
            return
        s = self.settings
        now = self._clock()
        if self.phase == 'graph':
            missing = self._graph_missing()
            if missing is None:
                self.phase, self.phase_started = 'settle', now
                self._graph_complete()
            elif now - self.phase_started > s.graph_timeout_s:
                self.fail(f'the graph is incomplete after graph_timeout_s={s.graph_timeout_s:g} s: no {missing}')
            return
        if self.phase == 'settle':
            if now - self.phase_started >= s.startup_settle_s:
                self.phase = 'arm' if s.mode == 'paced' else 'run'
                self.started_wall = self.last_force_wall = now
                self._publish_initial()
                self._after_publish()
            return
        if self.phase == 'arm':
            self._arm(now)
            return
        if s.mode == 'paced':
            self._paced(now)
            return
        if now - self.last_force_wall > s.give_up_after_s:
            # the per-step fallback alone would step a dead loop every actuator_timeout_s for hours
            last = 'none yet' if self.last_force_step is None else f'last at step {self.last_force_step}'
            self.fail(f'no {topics.ACTUATOR_FORCE} for {s.give_up_after_s:g} s ({last}; give_up_after_s): '
                      'is the controller running?')
            return
        if self.awaiting is not None and now - self.wait_started > s.actuator_timeout_s:
            t_s = self.awaiting * s.dt_s
            if s.stop_on_timeout:
                self._count('actuator_timeouts')
                self.fail(f'no actuator force for step {self.awaiting} (t = {t_s:.6f} s) within '
                          f'actuator_timeout_s={s.actuator_timeout_s:g} s: stopping (stop_on_timeout)')
                return
            self.fallback_steps.append(self.awaiting)
            self._count('actuator_timeouts', f'no actuator force for step {self.awaiting} (t = {t_s:.6f} s) '
                                             f'within {s.actuator_timeout_s:g} s: applying the fallback '
                                             f'{FALLBACK_FORCE_N:g} N', log_every=1)
            self._advance(FALLBACK_FORCE_N)

    def on_force(self, t_ns, force):
        """A decoded actuator force stamped ``t_ns``."""
        s = self.settings
        if s.mode == 'paced':
            if not math.isfinite(force):
                self._count('nonfinite_commands', f'{topics.ACTUATOR_FORCE}: force {force!r} at t = {t_ns} ns refused')
                return
            if self.latest_force[0] is None or t_ns > self.latest_force[0]:
                self.latest_force = (t_ns, force)
            return
        if self.phase == 'run' and not self.done:     # any force, even one dropped below: the loop is alive
            self.last_force_wall = self._clock()
            self.last_force_step = t_ns // s.dt_ns
        if self.awaiting is None or self.done:
            self._count('late_commands', f'force stamped {t_ns} ns arrived while no step was waiting')
            return
        expected = self.awaiting * s.dt_ns
        if t_ns < expected:
            self._count('late_commands', f'force stamped {t_ns} ns arrived after step {self.awaiting} '
                                         f'(t = {expected} ns) was already waiting: dropped')
            return
        if t_ns > expected:
            self._count('unexpected_commands', f'force stamped {t_ns} ns while waiting for {expected} ns: dropped')
            return
        if not math.isfinite(force):
            self._count('nonfinite_commands', f'force {force!r} N for step {self.awaiting} refused: applying '
                                              f'the fallback {FALLBACK_FORCE_N:g} N', log_every=1)
            self.fallback_steps.append(self.awaiting)
            force = FALLBACK_FORCE_N
        self._advance(force)

    def fail(self, line):
        """End the run with an error (the node's plant divergence comes here too)."""
        self.error = line
        self._report_error(line)
        self.finish()

    def finish(self):
        if not self.done:
            self.done = True
            self.finished_wall = self._clock()

    # -- stepping -----------------------------------------------------------------------------
    def _after_publish(self):
        """Lock-step: wait at a control instant (and after the last step, for its answer)."""
        k = self.step
        if self.settings.mode != 'lockstep':
            return
        if k % self.settings.control_period_steps == 0:
            self.awaiting, self.wait_started = k, self._clock()
        elif k >= self.settings.last_step:
            self.finish()
        else:                   # cannot happen: _advance always stops at a control instant or the end
            self._advance(self.command_N)

    def _advance(self, force):
        """Lock-step: the force for the awaited control step is known; run the next m steps."""
        self.awaiting = None
        if self.step >= self.settings.last_step:
            self.finish()
            return
        self.command_N = float(force)
        for _ in range(self.settings.control_period_steps):
            if not self._step_once():
                return
            if self.step >= self.settings.last_step:
                break
        self._after_publish()

    def _arm(self, now):
        """Paced: the wall clock of the run starts once the loop has answered the initial state.

        The first pass through the graph pays its first-time costs (caches, the first message on
        each link: 2-5 ms measured); a real rig arms once its controller is live, so those are not
        counted as late commands of the run's first steps. Only the start waits: from then on no
        force is ever waited for. No answer within ``actuator_timeout_s``: the clock starts anyway
        (counted as an actuator timeout), and the missing forces are late commands as always.
        """
        s = self.settings
        if self.latest_force[0] is None:
            if now - self.started_wall < s.actuator_timeout_s:
                return
            self._count('actuator_timeouts', f'paced: no force for the initial state within actuator_timeout_s='
                                             f'{s.actuator_timeout_s:g} s: the wall clock starts without it', log_every=1)
        self.phase = 'run'
        self.started_wall = now

    def _paced(self, now):
        s = self.settings
        # The plant is stepped to the control instant NEAREST to the wall clock, not the last one
        # passed: the ticks run at the control period from the start of the run, i.e. on the due
        # times themselves, and rounding down would make every tick that fires a little early take
        # no step and the next one two, the second before its force could arrive (33 % late
        # commands measured at 1 kHz with a 0.4 ms loop). Rounding to the nearest instant leaves
        # half a control period of timer jitter on either side.
        periods = (now - self.started_wall) * s.real_time_factor / (s.dt_s * s.control_period_steps)
        due = int(periods + 0.5) * s.control_period_steps
        while not self.done and self.step < min(due, s.last_step):
            k = self.step
            if k % s.control_period_steps == 0:
                t_ns, force = self.latest_force
                if t_ns is None or t_ns < k * s.dt_ns:
                    self._count('late_commands', f'paced: no force for step {k} when it was due; using the '
                                                 'latest one', log_every=1000)
                if t_ns is not None:
                    self.command_N = force
            if not self._step_once():
                return
        if self.step >= s.last_step:
            self.finish()

    def _step_once(self):
        if not self._step_plant(self.command_N):
            return False
        self.step += 1
        return True

