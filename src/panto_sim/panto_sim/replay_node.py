"""The replay node: a recorded run published again on its topics, with ``/clock`` from its stamps.

The file's messages are grouped by log time (= the sim stamp t_k, panto_sim.mcap_offline and the
recorder both write it so) and published group by group, in stamp order: first ``/clock`` = t_k,
then the group's messages as recorded (the wire CDR bytes, untouched). ``controller/gain`` and any
other one-shot (TRANSIENT_LOCAL) topic is published once, before the first group.

Pacing:

* ``rate: 0.0`` (default): as fast as the graph follows. With ``wait_for`` (e.g.
  ``estimator/state``) the next group goes out only when a message stamped >= t_k arrived on that
  topic, so a fresh node downstream processes every step:
  lock-step; no answer within ``wait_timeout_s`` stops the replay with one line and exit status 1
  (the node downstream is dead: going on would publish the rest into nothing, a warning per
  step). ``wait_after`` names the topic whose groups need that answer (default: every group
  that holds a replayed message; e.g. ``sensors/displacement`` when the control period is > 1).
* ``rate: r`` > 0: group t_k is due at wall time t0 + (t_k - t_0) / r (1.0 = the recorded rate).

``topics`` (list) restricts what is replayed (``/clock`` is always generated unless ``clock`` is
false; the recorded ``/clock`` itself is never republished). Before the first group the node waits
up to ``start_timeout_s`` for a subscriber on every replayed topic (and a publisher of
``wait_for``). It stops when the file is done and reports one JSON line on stdout.
"""
import dataclasses
import json
import os
import sys
import time

from mcap.exceptions import McapError
from rclpy.node import Node

from panto_msgs_py import topics
from panto_msgs_py.cdr import encode_clock, leading_stamp_ns
from panto_msgs_py.errors import PantoInputError
from panto_msgs_py.param_schema import REQUIRED, param_field
from panto_msgs_py.record_feed import FED_TOPIC_PRODUCER, RecordFeedParameters
from panto_msgs_py.recording import RecordingError, step_groups
from panto_msgs_py.ros_record_feed import RecordFeed, StepPublisher
from panto_msgs_py.ros_node import declare_node_parameters, run_node
from panto_msgs_py.ros_topics import msg_class, qos_profile
from panto_msgs_py.scenario_params import EXIT_FAILURE


@dataclasses.dataclass(frozen=True)
class ReplayParameters(RecordFeedParameters):
    """Parameters of the ``replay`` node."""

    input: str = param_field(REQUIRED, 'MCAP run file to replay', read_only=True)
    topics: list[str] = param_field([], 'topics to replay; empty = every recorded topic', read_only=True)
    rate: float = param_field(0.0, 'replay speed relative to the recording; 0 = step by step, as fast as followed',
                              '', 0.0, 1000.0, read_only=True)
    clock: bool = param_field(True, 'publish /clock = t_k before the messages of each step', read_only=True)
    wait_for: str = param_field('', 'topic whose message stamped >= t_k releases the next step (rate 0); '
                                    'empty = do not wait', read_only=True)
    wait_after: str = param_field('', 'only steps holding this topic wait for wait_for; empty = every step',
                                  read_only=True)
    # 10 s: far above any stall of a busy 2-core machine (the plant's 5 s), short enough to wait for
    wait_timeout_s: float = param_field(10.0, 'wall-clock wait for wait_for; then stop (exit 1)', 's', 0.001,
                                        3600.0, read_only=True)
    start_timeout_s: float = param_field(10.0, 'wall-clock wait for subscribers before the first step', 's', 0.0,
                                         3600.0, read_only=True)
    settle_s: float = param_field(0.2, 'extra wait after the subscribers are there (DDS matching)', 's', 0.0,
                                  60.0, read_only=True)


def load_groups(path, wanted, skipped=None):
    """:func:`panto_msgs_py.recording.step_groups` of the ``input`` file; one line if it holds nothing to replay.

    Corrupt chunks are skipped into ``skipped`` (the node warns about each, once).
    """
    try:
        return step_groups(path, wanted, skipped)
    except RecordingError as error:
        raise PantoInputError(f'input={path}: {error.reason}') from None
    except (McapError, OSError, ValueError) as error:
        raise PantoInputError(f'input={path}: cannot read ({" ".join(str(error).split())})') from None


class ReplayNode(Node):
    """Publishes a run file again; drive it with :func:`run_replay` (or ``main``)."""

    def __init__(self, argv=None, **node_options):
        super().__init__('replay', **node_options)
        self.params = p = declare_node_parameters(self, ReplayParameters, argv)
        if not os.path.isfile(p.input):
            raise PantoInputError(f'input={p.input!r}: no such file')
        for name in list(p.topics) + [n for n in (p.wait_for, p.wait_after) if n]:
            if name not in topics.TOPICS and name.lstrip('/') not in topics.TOPICS:
                raise PantoInputError(f'{name!r} is not a panto topic; known: {", ".join(topics.TOPICS)}')
        self.skipped = []
        self.one_shot, self.groups = load_groups(p.input, list(p.topics) or None, self.skipped)
        for part in self.skipped:
            self.get_logger().warning(f'{part}: replaying the rest')
        names = {name for name, _ in self.one_shot} | {name for _, group in self.groups for name, _ in group}
        # record_feed: the replay stands in for the producers it replays, feeds included, so a recorder
        # on the feeds records the replay as it records a live graph (ros_record_feed.StepPublisher)
        self._feeds = {}
        no_feed = RecordFeed(self, 'plant', False)
        self._pubs = {}
        for name in sorted(names) + ([topics.CLOCK] if p.clock else []):
            name = topics.topic_spec(name).name
            producer = FED_TOPIC_PRODUCER.get(name) if p.record_feed else None
            if producer is not None and producer not in self._feeds:
                self._feeds[producer] = RecordFeed(self, producer, True)
            self._pubs[name] = StepPublisher(self, name, self._feeds.get(producer, no_feed))
        self.wait_for = topics.topic_spec(p.wait_for).name if p.wait_for else None
        self.wait_after = topics.topic_spec(p.wait_after).name if p.wait_after else None
        self.answered_ns = -1
        if self.wait_for:
            spec = topics.topic_spec(self.wait_for)
            self.create_subscription(msg_class(spec), spec.name, self._on_answer, qos_profile(spec), raw=True)
        self.index = 0
        self.last_group_size = 0
        self.published = 0
        self.wait_timeouts = 0
        self.phase = 'start'
        self.phase_since = time.monotonic()
        self.awaiting_ns = None
        self.wall_start = None
        self.done = False
        self.exit_code = 0
        self.get_logger().info(f'replaying {len(self.groups)} steps of {p.input} on {len(self._pubs)} topics '
                               f'({"rate " + format(p.rate, "g") if p.rate > 0 else "step by step"}'
                               f'{", waiting for " + self.wait_for if self.wait_for else ""})')

    def _on_answer(self, data):
        try:
            self.answered_ns = max(self.answered_ns, leading_stamp_ns(data))
        except ValueError:
            pass

    # -- scheduling
    def _ready_to_start(self):
        p = self.params
        now = time.monotonic()
        if self.phase == 'start':
            complete = all(pub.publisher.get_subscription_count() > 0 or self._fed_and_taken(name)
                           for name, pub in self._pubs.items())
            if self.wait_for:
                complete = complete and self.count_publishers(self.wait_for) > 0
            if complete or now - self.phase_since > p.start_timeout_s:
                if not complete:
                    self.get_logger().warning('subscribers incomplete after start_timeout_s: starting anyway')
                self.phase, self.phase_since = 'settle', now
            return False
        if self.phase == 'settle':
            if now - self.phase_since < p.settle_s:
                return False
            for name, data in self.one_shot:     # TRANSIENT_LOCAL: published whoever listens yet
                self._pubs[name].publisher.publish(data)
            self.phase = 'run'
            self.wall_start = now
        return True

    def _fed_and_taken(self, name):
        feed = self._feeds.get(FED_TOPIC_PRODUCER.get(name))
        return feed is not None and feed.subscriber_count() > 0

    def _needs_answer(self, group):
        if not self.wait_for:
            return False
        if self.wait_after is None:
            return bool(group)
        return any(name == self.wait_after for name, _ in group)

    def advance(self):
        """Publish what is due now; returns the seconds the caller may spin before calling again."""
        if self.done:
            return 0.05
        if not self._ready_to_start():
            return 0.01
        p = self.params
        if self.awaiting_ns is not None:
            if self.answered_ns >= self.awaiting_ns:
                self.awaiting_ns = None
            elif time.monotonic() - self.phase_since > p.wait_timeout_s:
                self.wait_timeouts += 1
                print(f'replay: error: no {self.wait_for} stamped >= {self.awaiting_ns} ns within '
                      f'wait_timeout_s={p.wait_timeout_s:g} s (step {self.index}/{len(self.groups)}): '
                      f'is the node publishing {self.wait_for} running?', file=sys.stderr, flush=True)
                self.exit_code = EXIT_FAILURE
                self.done = True
                return 0.0
            else:
                return 0.001
        if self.index >= len(self.groups):
            self.done = True
            return 0.0
        t_ns, group = self.groups[self.index]
        if p.rate > 0.0:
            due = self.wall_start + (t_ns - self.groups[0][0]) / 1e9 / p.rate
            wait = due - time.monotonic()
            if wait > 0:
                return min(wait, 0.01)
        self._publish_group(t_ns, group)
        self.index += 1
        if self._needs_answer(group) and p.rate == 0.0:
            self.awaiting_ns = t_ns
            self.phase_since = time.monotonic()
            return 0.001
        return 0.0

    def _publish_group(self, t_ns, group):
        if self.params.clock:
            self._pubs[topics.CLOCK].publish(encode_clock(t_ns))
        for name, data in group:
            self._pubs[name].publish(data)
            self.published += 1
        self.last_group_size = len(group) + 1

    def summary(self):
        return {'steps': self.index, 'messages': self.published, 'wait_timeouts': self.wait_timeouts,
                'input': self.params.input, 'exit_code': self.exit_code,
                'skipped': [dataclasses.asdict(part) for part in self.skipped]}

    def finish(self):
        for feed in self._feeds.values():
            feed.close()
        print(json.dumps(self.summary()), flush=True)


def run_replay(executor, node, timeout_s=None):
    """Spin ``executor`` (with ``node`` and whatever listens) until the replay is done or the deadline."""
    deadline = None if timeout_s is None else time.monotonic() + timeout_s
    while not node.done and (deadline is None or time.monotonic() < deadline):
        spin_pending(executor, node.advance(), node.last_group_size + 2)
    return node.done


def spin_pending(executor, pause_s, drain):
    """One ``spin_once(pause_s)``, then up to ``drain`` more without waiting: the callbacks a group caused
    run before the next group goes out, so subscribers in this executor keep up with the replay."""
    executor.spin_once(timeout_sec=pause_s)
    for _ in range(drain):
        executor.spin_once(timeout_sec=0.0)


def drive(executor, node):
    """One pacing step of :func:`panto_msgs_py.ros_node.run_node`'s loop: publish what is due, then spin."""
    spin_pending(executor, node.advance(), node.last_group_size + 2)


def main(args=None):
    """The Jazzy main() shape (ros_node.run_node), driving :meth:`ReplayNode.advance` between spins."""
    sys.exit(run_node(ReplayNode, args, prog='replay', drive=drive))


if __name__ == '__main__':
    main()
