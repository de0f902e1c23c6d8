"""The plant node's lock-step / paced scheduler without ROS: a fake wall clock, the effects recorded."""
import math

import pytest

from panto_msgs_py.errors import PantoInputError
from panto_sim.lockstep import FALLBACK_FORCE_N, LockstepScheduler, LockstepSettings, last_step

DT_S = 0.25                     # binary fractions: the clock arithmetic below is exact
DT_NS = 250_000_000


class Harness:
    """A scheduler whose plant steps are recorded as the commands they were given."""

    def __init__(self, fail_at_step=None, graph_missing=lambda: None, **settings):
        defaults = dict(mode='lockstep', control_period_steps=3, last_step=10, dt_s=DT_S, dt_ns=DT_NS,
                        actuator_timeout_s=5.0, wait_for_graph=False, startup_settle_s=1.0)
        self.now = 100.0
        self.commands = []          # command of every plant step, in order
        self.initial_published = 0
        self.counts = {}
        self.logged = []            # (key, reason, log_every) of every count with a reason
        self.errors = []
        self.graph_completions = 0
        self.fail_at_step = fail_at_step
        self.scheduler = LockstepScheduler(
            LockstepSettings(**{**defaults, **settings}), clock=lambda: self.now, step_plant=self.step_plant,
            publish_initial=self.publish_initial, count=self.count, report_error=self.errors.append,
            graph_missing=graph_missing, graph_complete=self.graph_complete)

    def step_plant(self, command_N):
        if len(self.commands) + 1 == self.fail_at_step:
            self.scheduler.fail(f'the plant diverged at step {self.fail_at_step}')
            return False
        self.commands.append(command_N)
        return True

    def publish_initial(self):
        self.initial_published += 1

    def count(self, key, reason=None, log_every=1000):
        self.counts[key] = self.counts.get(key, 0) + 1
        self.logged.append((key, reason, log_every))

    def graph_complete(self):
        self.graph_completions += 1

    def start(self):
        """Past the settle time: step 0 is published and (lock-step) its force awaited."""
        self.now += self.scheduler.settings.startup_settle_s
        self.scheduler.tick()

    def answer(self, step, force):
        self.scheduler.on_force(step * DT_NS, force)


def test_last_step_is_the_line_end_or_the_distance_or_duration_limit():
    assert last_step(100, 10.0, 1e-3) == 100
    assert last_step(100, 10.0, 1e-3, distance_m=0.5) == 50
    assert last_step(100, 10.0, 1e-3, duration_s=0.02) == 20
    assert last_step(100, 10.0, 1e-3, distance_m=0.5, duration_s=0.02) == 20
    assert last_step(100, 10.0, 1e-3, distance_m=5.0, duration_s=5.0) == 100      # never beyond the line
    # 0.3 / 0.1 = 2.9999999999999996 in floating point: three steps, not two.
    assert 0.3 / (1.0 * 0.1) < 3.0
    assert last_step(100, 1.0, 0.1, distance_m=0.3) == 3
    assert last_step(100, 1.0, 0.1, duration_s=0.3) == 3
    with pytest.raises(PantoInputError, match=r'^distance_m=0\.05 m / duration_s=0\.0 s is less than one step$'):
        last_step(100, 1.0, 0.1, distance_m=0.05)


def test_lockstep_waits_for_the_force_stamped_at_each_control_instant_and_holds_it_between():
    h = Harness(control_period_steps=3, last_step=10)
    h.now += 0.5
    h.scheduler.tick()                                # still settling
    assert h.scheduler.phase == 'settle' and h.initial_published == 0
    h.start()
    assert h.scheduler.phase == 'run' and h.initial_published == 1
    assert h.scheduler.awaiting == 0 and h.scheduler.wait_started == h.now and h.commands == []
    h.scheduler.tick()                                # nothing to do while waiting (no timeout yet)
    assert h.commands == []
    for instant, force in ((0, 1.0), (3, 2.0), (6, 3.0)):
        h.answer(instant, force)
        assert h.scheduler.step == instant + 3 and h.scheduler.awaiting == instant + 3
    assert h.commands == [1.0] * 3 + [2.0] * 3 + [3.0] * 3
    assert not h.scheduler.done
    h.answer(9, 4.0)                                  # the last step (10) is not a control instant: done
    assert h.commands[9:] == [4.0] and h.scheduler.step == 10
    assert h.scheduler.done and h.scheduler.finished_wall == h.now and h.counts == {}


def test_a_run_ending_at_a_control_instant_waits_for_its_answer():
    h = Harness(control_period_steps=3, last_step=9)
    h.start()
    for instant in (0, 3, 6):
        h.answer(instant, 1.0)
    assert h.scheduler.step == 9 and h.scheduler.awaiting == 9 and not h.scheduler.done
    h.answer(9, 1.0)
    assert h.scheduler.done and len(h.commands) == 9 and h.scheduler.awaiting is None


def test_late_unexpected_and_nonfinite_commands_are_counted_and_dropped():
    h = Harness(control_period_steps=2, last_step=20)
    h.answer(0, 1.0)                                  # before the run: no step is waiting
    assert h.counts == {'late_commands': 1} and h.commands == []
    h.start()
    h.answer(0, 1.0)
    assert h.scheduler.awaiting == 2
    h.answer(0, 9.0)                                  # a repeat of an older instant: late
    h.answer(4, 9.0)                                  # stamped in the future: unexpected
    assert h.counts == {'late_commands': 2, 'unexpected_commands': 1} and len(h.commands) == 2
    assert h.logged[1] == ('late_commands', f'force stamped 0 ns arrived after step 2 (t = {2 * DT_NS} ns) was '
                                            'already waiting: dropped', 1000)
    h.answer(2, math.nan)                             # refused, the fallback applies at once
    assert h.counts['nonfinite_commands'] == 1 and h.logged[-1][2] == 1
    assert h.commands == [1.0, 1.0, FALLBACK_FORCE_N, FALLBACK_FORCE_N] and h.scheduler.fallback_steps == [2]
    assert h.scheduler.awaiting == 4


def test_no_force_within_the_timeout_applies_the_fallback():
    h = Harness(control_period_steps=2, last_step=20, actuator_timeout_s=5.0)
    h.start()
    h.answer(0, 7.0)
    h.now += 5.0
    h.scheduler.tick()                                # exactly the timeout: not yet
    assert h.commands == [7.0, 7.0]
    h.now += 0.25
    h.scheduler.tick()
    assert h.counts == {'actuator_timeouts': 1} and h.scheduler.fallback_steps == [2]
    assert h.logged[0] == ('actuator_timeouts', 'no actuator force for step 2 (t = 0.500000 s) within 5 s: '
                                                'applying the fallback 0 N', 1)
    assert h.commands == [7.0, 7.0, 0.0, 0.0] and h.scheduler.awaiting == 4 and h.errors == []
    h.answer(2, 7.0)                                  # the answer that timed out, arriving afterwards: late
    assert h.counts['late_commands'] == 1


def test_stop_on_timeout_fails_the_run():
    h = Harness(control_period_steps=2, last_step=20, actuator_timeout_s=1.0, stop_on_timeout=True)
    h.start()
    h.now += 1.25
    h.scheduler.tick()
    assert h.scheduler.done and h.commands == [] and h.counts == {'actuator_timeouts': 1}
    line = 'no actuator force for step 0 (t = 0.000000 s) within actuator_timeout_s=1 s: stopping (stop_on_timeout)'
    assert h.errors == [line] and h.scheduler.error == line
    h.answer(0, 1.0)                                  # after the end: counted, not stepped
    assert h.commands == [] and h.counts['late_commands'] == 1


def test_a_failed_plant_step_ends_the_run_there():
    h = Harness(control_period_steps=4, last_step=20, fail_at_step=3)
    h.start()
    h.answer(0, 1.0)
    assert h.scheduler.done and h.scheduler.step == 2 and h.errors == ['the plant diverged at step 3']
    assert h.scheduler.awaiting is None


def test_the_graph_phase_waits_for_the_graph_then_settles():
    missing = ['subscriber on sensors/displacement (0/1)']
    h = Harness(wait_for_graph=True, graph_timeout_s=2.0, startup_settle_s=1.0,
                graph_missing=lambda: missing[0])
    assert h.scheduler.phase == 'graph'
    h.now += 2.0
    h.scheduler.tick()                                # at the timeout: still waiting
    assert h.scheduler.phase == 'graph' and not h.scheduler.done
    missing[0] = None
    h.scheduler.tick()
    assert h.scheduler.phase == 'settle' and h.graph_completions == 1 and h.scheduler.phase_started == h.now
    h.start()
    assert h.scheduler.phase == 'run' and h.scheduler.started_wall == h.now and h.graph_completions == 1


def test_an_incomplete_graph_fails_after_its_timeout():
    h = Harness(wait_for_graph=True, graph_timeout_s=2.0, graph_missing=lambda: 'publisher on x (0/1)')
    h.now += 2.25
    h.scheduler.tick()
    assert h.scheduler.done
    assert h.errors == ['the graph is incomplete after graph_timeout_s=2 s: no publisher on x (0/1)']
    h.scheduler.tick()                                # done: nothing more happens
    assert len(h.errors) == 1 and h.initial_published == 0


def test_waiting_for_the_graph_is_lockstep_only_unless_the_recorder_is_awaited():
    assert Harness(mode='paced', wait_for_graph=True).scheduler.phase == 'settle'
    assert Harness(mode='paced', wait_for_graph=False, wait_for_recorder=True).scheduler.phase == 'graph'
    assert Harness(mode='lockstep', wait_for_graph=True).scheduler.phase == 'graph'


def test_paced_arms_on_the_answer_to_the_initial_state_then_never_waits():
    h = Harness(mode='paced', control_period_steps=2, last_step=10, real_time_factor=1.0, actuator_timeout_s=5.0)
    h.start()
    assert h.initial_published == 1 and h.scheduler.phase == 'arm'
    h.now += 3.0                                      # the first pass through the graph is slow: no step yet
    h.scheduler.tick()
    assert h.commands == [] and h.counts == {}
    h.answer(0, 2.0)
    h.scheduler.tick()                                # the wall clock of the run starts at this tick
    assert h.scheduler.phase == 'run' and h.scheduler.started_wall == h.now and h.commands == []
    h.now += 0.5                                      # one control period: steps 0 and 1 with the answer
    h.scheduler.tick()
    assert h.commands == [2.0, 2.0] and h.counts == {}
    h.now += 1.0                                      # instants 2 and 4 unanswered: late, never waited for
    h.scheduler.tick()
    assert h.commands == [2.0] * 6 and h.counts == {'late_commands': 2}


def test_paced_without_an_answer_starts_after_actuator_timeout_s_and_counts_it():
    h = Harness(mode='paced', control_period_steps=2, last_step=10, real_time_factor=1.0, actuator_timeout_s=5.0)
    h.start()
    h.now += 4.75
    h.scheduler.tick()
    assert h.scheduler.phase == 'arm'
    h.now += 0.25
    h.scheduler.tick()
    assert h.scheduler.phase == 'run' and h.counts == {'actuator_timeouts': 1}
    assert h.logged[0][1].startswith('paced: no force for the initial state within actuator_timeout_s=5 s')


def test_paced_steps_on_the_wall_clock_with_the_latest_force_and_counts_late_instants():
    h = Harness(mode='paced', control_period_steps=2, last_step=10, real_time_factor=2.0, actuator_timeout_s=0.25)
    h.start()
    h.now += 0.25                                     # no answer to the initial state: the clock starts anyway
    h.scheduler.tick()
    del h.counts['actuator_timeouts'], h.logged[0]
    assert h.scheduler.awaiting is None and h.commands == []
    h.now += 0.5                                      # 0.5 s wall = 1 s simulated = 4 steps due
    h.scheduler.tick()
    assert h.commands == [0.0] * 4 and h.counts == {'late_commands': 2}    # instants 0 and 2: no force yet
    assert h.logged[0] == ('late_commands', 'paced: no force for step 0 when it was due; using the latest one', 1000)
    h.answer(4, 3.0)
    h.answer(3, 9.0)                                  # older than the latest: ignored
    h.answer(6, math.inf)                             # refused
    assert h.counts['nonfinite_commands'] == 1
    h.now += 0.25                                     # 6 steps due
    h.scheduler.tick()
    assert h.commands == [0.0] * 4 + [3.0] * 2 and h.counts['late_commands'] == 2   # instant 4 had its force
    h.now += 10.0                                     # far beyond the end: stops at the last step
    h.scheduler.tick()
    assert h.commands == [0.0] * 4 + [3.0] * 6 and h.counts['late_commands'] == 4   # instants 6 and 8 late
    assert h.scheduler.done and h.scheduler.step == 10


@pytest.mark.parametrize('jitter_s', [-0.05, 0.05])
def test_paced_ticks_with_jitter_take_one_control_period_each_and_an_answered_loop_is_never_late(jitter_s):
    # ticks on the due times of the control instants (as the node's timer runs), each a little early
    # or late: every tick takes exactly one control period (two steps), never none then four, so a
    # force answering each instant before the next tick is never late. Rounding down instead
    # (int(periods)) takes no step on every early tick: this test then fails.
    h = Harness(mode='paced', control_period_steps=2, last_step=40, real_time_factor=1.0)
    h.start()                                         # control period: 2 steps = 0.5 s wall
    h.answer(0, 0.0)                                  # the initial state's force
    h.scheduler.tick()                                # arms: the run's clock starts
    start = h.now
    for instant in range(1, 21):
        h.now = start + 0.5 * instant + (jitter_s if instant % 2 else -jitter_s)
        h.scheduler.tick()
        assert h.scheduler.step == 2 * instant
        h.answer(2 * instant, float(instant))         # the loop answers the new state before the next tick
    assert 'late_commands' not in h.counts and h.scheduler.done
    assert h.commands == [0.0, 0.0] + [float(i) for i in range(1, 20) for _ in range(2)]


def test_no_force_at_all_for_give_up_after_s_ends_the_run_after_the_fallbacks():
    # a dead loop (no controller): 0 N fallbacks every actuator_timeout_s, then one line and the end
    h = Harness(control_period_steps=1, last_step=1000, actuator_timeout_s=5.0, give_up_after_s=30.0)
    h.start()
    for _ in range(6):                                # 6 x 5.25 s = 31.5 s: the 6th tick is past 30 s
        h.now += 5.25
        h.scheduler.tick()
    assert h.scheduler.fallback_steps == [0, 1, 2, 3, 4] and h.commands == [0.0] * 5
    assert h.scheduler.done and h.errors == [
        'no controller/actuator_force for 30 s (none yet; give_up_after_s): is the controller running?']
    assert h.scheduler.error == h.errors[0]


def test_give_up_counts_from_the_last_force_of_any_stamp():
    h = Harness(control_period_steps=1, last_step=1000, actuator_timeout_s=100.0, give_up_after_s=10.0)
    h.start()
    h.answer(0, 1.0)
    h.answer(1, 2.0)                                  # the loop ran two steps
    h.now += 8.0
    h.answer(7, 3.0)                                  # an unexpected stamp, dropped: still a sign of life
    assert h.counts['unexpected_commands'] == 1
    h.now += 10.0
    h.scheduler.tick()                                # exactly 10 s since the last force: not yet
    assert not h.scheduler.done
    h.now += 0.25
    h.scheduler.tick()
    assert h.errors == ['no controller/actuator_force for 10 s (last at step 7; give_up_after_s): '
                        'is the controller running?']
    assert h.commands == [1.0, 2.0]


def test_the_graph_phase_and_the_settle_time_do_not_count_towards_give_up():
    h = Harness(wait_for_graph=True, graph_timeout_s=100.0, give_up_after_s=2.0, startup_settle_s=1.0,
                graph_missing=lambda: h.missing)
    h.missing = 'publisher on x (0/1)'
    h.now += 50.0
    h.scheduler.tick()
    h.missing = None
    h.scheduler.tick()                                # graph complete: settle
    h.start()                                         # step 0 published, its force awaited
    assert h.scheduler.phase == 'run' and not h.scheduler.done
    h.now += 2.25
    h.scheduler.tick()
    assert h.scheduler.done and h.errors[0].startswith('no controller/actuator_force for 2 s (none yet')
