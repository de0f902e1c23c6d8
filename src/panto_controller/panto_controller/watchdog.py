"""The controller's stale-estimate watchdog, on simulated time (pure policy; the node injects the stamps).

In lock-step the clock stops while the plant waits, so a wall-clock watchdog would call a merely
slow graph stale; on sim time, "stale" means the plant has passed ``stale_after_periods`` control
instants (through its own timeout fallback) without an estimate. The controller then answers every
further control instant on ``/clock`` with the passive force until estimates come back.

Paced mode (``late_estimates_count_as_fresh``): the plant does not wait, so a pipeline that is a few
periods behind delivers estimates stamped at or before an instant the watchdog has already answered.
In lock-step such an estimate is simply dropped, and it does not refresh the watchdog (it cannot
happen there but after a real stall). In paced mode dropping it *and* not counting it as fresh is a
trap: every later /clock instant then looks stale too, is answered passively, and every estimate
that follows is "late" again; the controller never acts again (issue 11: 29 stale episodes at
--rtf 1.0). So in paced mode a late estimate still proves the input alive (it refreshes
``last_estimate_ns``), and "stale" means what it says: no estimate at all, however old, for
``stale_after_periods`` control periods. A real controller on hardware works the same way: it uses
the newest sample it has, one step old if need be.
"""
import dataclasses


@dataclasses.dataclass
class StaleWatchdog:
    """Tracks the newest estimate and the last answered instant; says when to answer passively."""

    control_dt_ns: int
    stale_after_periods: int
    last_answered_ns: int = -1
    last_estimate_ns: int = 0
    stale: bool = False
    late_estimates_count_as_fresh: bool = False     # paced mode (module docstring)

    def accept_estimate(self, t_ns):
        """An estimate stamped ``t_ns`` came: 'late' (its instant was answered already: drop it),
        'resumed' (the first after a stale episode) or 'ok'."""
        if t_ns <= self.last_answered_ns:
            if self.late_estimates_count_as_fresh and t_ns > self.last_estimate_ns:
                self.last_estimate_ns = t_ns
                self.stale = False
            return 'late'
        self.last_estimate_ns = t_ns
        if self.stale:
            self.stale = False
            return 'resumed'
        return 'ok'

    def answered(self, t_ns):
        self.last_answered_ns = t_ns

    def on_clock(self, t_ns):
        """/clock reads ``t_ns``: None (nothing to do), or ``(periods without an estimate, episode_started)``
        when the instant must be answered with the passive force."""
        if t_ns % self.control_dt_ns or t_ns <= self.last_answered_ns:
            return None
        periods = (t_ns - self.last_estimate_ns) // self.control_dt_ns
        if periods < self.stale_after_periods:
            return None
        started, self.stale = not self.stale, True
        return periods, started
