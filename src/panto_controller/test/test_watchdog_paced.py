"""StaleWatchdog in paced mode: a late estimate still proves the input alive; lock-step is unchanged."""
from panto_controller.watchdog import StaleWatchdog

PERIOD_NS = 1000


def _stall_then_backlog(watchdog):
    """Estimates 0..4 answered, then a stall: /clock reaches 10 (stale), then the backlog 5..10 arrives,
    then /clock 11 and 12. Returns the verdicts of the backlog and the two clocks after it."""
    for k in range(5):
        assert watchdog.accept_estimate(k * PERIOD_NS) == 'ok'
        watchdog.answered(k * PERIOD_NS)
    for k in range(5, 11):
        verdict = watchdog.on_clock(k * PERIOD_NS)
        if verdict is not None:
            watchdog.answered(k * PERIOD_NS)
    assert watchdog.stale and watchdog.last_answered_ns == 10 * PERIOD_NS
    backlog = [watchdog.accept_estimate(k * PERIOD_NS) for k in range(5, 11)]
    clocks = [watchdog.on_clock(k * PERIOD_NS) for k in (11, 12)]
    return backlog, clocks


def test_paced_late_backlog_ends_the_stale_episode():
    watchdog = StaleWatchdog(PERIOD_NS, stale_after_periods=5, late_estimates_count_as_fresh=True)
    backlog, clocks = _stall_then_backlog(watchdog)
    assert backlog == ['late'] * 6                      # their instants were answered: not answered again
    assert watchdog.last_estimate_ns == 10 * PERIOD_NS and not watchdog.stale
    assert clocks == [None, None]                       # the input is alive: no further passive answer
    assert watchdog.accept_estimate(11 * PERIOD_NS) == 'ok'


def test_lockstep_late_backlog_keeps_the_episode_as_before():
    watchdog = StaleWatchdog(PERIOD_NS, stale_after_periods=5)
    backlog, clocks = _stall_then_backlog(watchdog)
    assert backlog == ['late'] * 6
    assert watchdog.last_estimate_ns == 4 * PERIOD_NS and watchdog.stale
    assert clocks == [(7, False), (8, False)]           # still stale: (11 - 4) and (12 - 4) periods
