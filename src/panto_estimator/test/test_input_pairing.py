"""InputPairing: y_k goes with u_{k-1} by stamp, whatever the arrival order; a lost u_{k-1} is 0 N, flagged."""
from panto_estimator.input_pairing import InputPairing

DT_NS = 1_000_000


class FakeClock:
    """A clock the test moves by hand (the node injects time.monotonic)."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _pairing(timeout_s=1.0):
    clock = FakeClock()
    return InputPairing(DT_NS, timeout_s, clock=clock), clock


def test_first_step_needs_no_command_and_later_steps_wait_for_theirs():
    pairing, _ = _pairing()
    assert pairing.add_measurement(0, 'y0') == (True, 0)
    [step] = pairing.ready()
    assert (step.t_ns, step.measurement, step.previous_force_N, step.missing_command) == (0, 'y0', 0.0, False)
    pairing.add_measurement(DT_NS, 'y1')
    assert pairing.ready() == []                       # u_0 not there yet: wait
    assert pairing.is_next_previous_force(0)           # u_0 is what step 1 needs: predict ahead now
    pairing.add_command(0, 12.5)
    [step] = pairing.ready()
    assert (step.t_ns, step.previous_force_N, step.missing_command) == (DT_NS, 12.5, False)


def test_arrival_order_does_not_matter():
    """Commands before measurements, measurements out of turn: the same pairs, oldest first."""
    pairing, _ = _pairing()
    for t in (0, 1, 2):
        pairing.add_command(t * DT_NS, float(t + 1))
    pairing.add_measurement(2 * DT_NS, 'y2')
    pairing.add_measurement(0, 'y0')
    pairing.add_measurement(DT_NS, 'y1')
    steps = pairing.ready()
    assert [(s.t_ns, s.previous_force_N) for s in steps] == [(0, 0.0), (DT_NS, 1.0), (2 * DT_NS, 2.0)]
    assert not any(s.missing_command for s in steps)


def test_lost_command_after_timeout_or_when_a_newer_one_arrives():
    pairing, clock = _pairing(timeout_s=1.0)
    pairing.add_measurement(0, 'y0')
    pairing.ready()
    pairing.add_measurement(DT_NS, 'y1')
    clock.now = 0.5
    assert pairing.ready() == []                       # 0.5 s of the 1 s timeout
    clock.now = 1.6                                    # past the timeout from the first wait (0.5 s)
    [step] = pairing.ready()
    assert step.missing_command and step.previous_force_N == 0.0
    # a command stamped at or after t_k proves u_{k-1} lost: no wait at all
    pairing.add_measurement(2 * DT_NS, 'y2')
    pairing.add_command(2 * DT_NS, 5.0)
    [step] = pairing.ready()
    assert step.t_ns == 2 * DT_NS and step.missing_command


def test_stale_or_repeated_measurements_are_refused_and_buffers_are_bounded():
    pairing, _ = _pairing()
    pairing.add_measurement(DT_NS, 'y1')
    assert pairing.add_measurement(DT_NS, 'again') == (False, 0)
    pairing.add_command(0, 1.0)
    pairing.ready()
    assert pairing.add_measurement(0, 'old') == (False, 0)        # not newer than the last released step
    bounded = InputPairing(DT_NS, 1.0, clock=FakeClock(), buffer_limit=3)
    dropped = [bounded.add_command(t * DT_NS, 0.0) for t in range(5)]
    assert dropped == [0, 0, 0, 1, 1] and sorted(bounded.commands) == [2 * DT_NS, 3 * DT_NS, 4 * DT_NS]
